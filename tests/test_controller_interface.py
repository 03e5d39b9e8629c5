"""The controller interface (jaxnav.controller): a law written for one trial, from outside the
model, runs in the engine's batched step. The paper's stack written as such a law, from the
model's public functions, gives the shipped controller's trials exactly; a law without state
and one with its own state (an integrator) run; shapes batch per trial."""

import dataclasses
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav import batch, config, navigation, supervisor
from jaxnav.model import controller


class PaperAsUserLaw:
    """The reading filter, the state machine (eqs. 6-7, hysteresis, dwell), eqs. 3-5 and the
    size law, for one trial, its parameters a dict of NavParams' fields."""

    @staticmethod
    def init(params, obs):
        return (jnp.zeros_like(obs.z), jnp.float32(1.0), jnp.int32(0))

    @staticmethod
    def step(params, state, obs):
        nav = navigation.NavParams(**params)
        z_prev, s_prev, pending = state
        first = obs.t_s == 0
        z = navigation.filtered(nav, z_prev, obs.z, obs.dt_s, first)
        s, pending = supervisor.switch(nav, s_prev, pending, z, obs.dt_s, first)
        v = navigation.command(nav, z, s)
        size = navigation.next_size(nav, obs.size_m, z, s, obs.dt_s)
        return (z, s, pending), jaxnav.Action(v=v, s=s, size_m=size)


def _run(params, static, n=24):
    keys = batch.trial_keys(0, np.arange(n))
    tiled = jax.tree.map(lambda x: jnp.broadcast_to(x, (n, *jnp.shape(x))), params)
    res, final, _ = batch.simulate(tiled, keys, static)
    return {k: np.asarray(v) for k, v in res.items()}, final


def _with_law(params, static, law, own):
    law = controller.of(law, "user")
    return params._replace(law={law.name: own}), dataclasses.replace(static, law=law)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["paper", "filtered"])
def test_the_paper_stack_as_a_user_law_gives_the_shipped_trials(preset):
    params, static = config.paper_params(
        4, "paper", [f"controller={preset}", "duration_s=30", "controller.size_rate_m_s=0.02"]
    )
    shipped, _ = _run(params, static)
    user, _ = _run(*_with_law(params, static, PaperAsUserLaw, params.nav._asdict()))
    for k in shipped:
        np.testing.assert_array_equal(user[k], shipped[k], err_msg=k)


@pytest.mark.slow
def test_a_law_without_state_and_one_with_an_integrator_run():
    params, static = config.paper_params(1, "none", ["duration_s=20"])

    def straight(p, obs):  # drive along x at a constant speed: never straddles
        return jaxnav.Action(v=jnp.stack([p["v"], 0.0 * p["v"], 0.0 * p["v"]]), s=p["v"] * 0.0)

    res, _ = _run(*_with_law(params, static, straight, {"v": jnp.float32(0.05)}))
    assert not res["acquired"].any() and np.isfinite(res["final_x_m"]).all()

    class Integrator:  # counts its steps: the state threads through the scan
        @staticmethod
        def init(p, obs):
            return jnp.float32(0.0)

        @staticmethod
        def step(p, count, obs):
            return count + 1.0, jaxnav.Action(v=jnp.zeros(3) + 0.0 * count)

    _, final = _run(*_with_law(params, static, Integrator, {}))
    n_steps = np.asarray(final.t)
    # A trial that is done stops stepping: its count is the steps it ran.
    assert (np.asarray(final.ctrl) <= n_steps).all() and (np.asarray(final.ctrl) > 0).all()


def test_not_a_law_is_refused():
    with pytest.raises(TypeError, match="a law is a function"):
        controller.of(42, "mylaws:gain")


def test_the_documented_example_runs_as_the_page_shows_it():
    from pathlib import Path

    page = (Path(__file__).parents[1] / "docs" / "controllers.md").read_text()
    section = page[page.index("## The controller interface") :]
    code = section[section.index("```python\n") + len("```python\n") :]
    code = code[: code.index("```")]
    scope: dict = {}
    exec(compile(code, "docs/controllers.md", "exec"), scope)  # noqa: S102
    results = scope["results"]
    assert len(np.asarray(results["success"])) == 8
    assert np.asarray(results["acquired"]).all()  # s defaults to 1: acquired from the start
    assert not np.asarray(results["diverged"]).any()


def _obs():
    return controller.example_observation("five")


def test_a_law_with_the_documented_outputs_passes_the_check():
    for law, params in (
        (PaperAsUserLaw, config.paper_params(1)[0].nav._asdict()),
        (lambda p, obs: jaxnav.Action(v=jnp.zeros(3)), {}),
    ):
        controller.check(controller.of(law, "ok"), params, _obs())
    assert controller.example_observation("triad").z.shape == (3,)


@pytest.mark.parametrize(
    "law, message",
    [
        (lambda p, obs: jaxnav.Action(v=jnp.zeros(2)), r"Action.v is float32\[2\]; .*shape \(3,\)"),
        (lambda p, obs: jaxnav.Action(v=jnp.zeros(3, jnp.int32)), r"Action.v is int32\[3\]"),
        (lambda p, obs: jaxnav.Action(v=jnp.zeros(3), s=jnp.ones(5)), r"Action.s is float32\[5\]"),
        (lambda p, obs: jnp.zeros(3), "not an Action"),
        (
            lambda p, obs: jaxnav.Action(v=obs.z[:3] * p["gain"]),
            "fails on one trial's observation: KeyError",
        ),
    ],
)
def test_a_law_with_wrong_outputs_is_refused_in_one_line(law, message):
    with pytest.raises(ValueError, match=message) as err:
        controller.check(controller.of(law, "mylaws:bad"), {}, _obs())
    assert "law mylaws:bad" in str(err.value) and "\n" not in str(err.value)


def test_a_law_whose_state_changes_shape_is_refused():
    class Growing:
        @staticmethod
        def init(p, obs):
            return jnp.zeros(2)

        @staticmethod
        def step(p, state, obs):
            return jnp.zeros(3), jaxnav.Action(v=jnp.zeros(3))

    with pytest.raises(ValueError, match="step's state .* is not init's"):
        controller.check(controller.of(Growing, "mylaws:growing"), {}, _obs())


LAWS = """
import jax.numpy as jnp
import jaxnav

def forward(params, obs):
    return jaxnav.Action(v=jnp.stack([params["v"], 0.0, 0.0]))

class Laws:
    class Counter:
        @staticmethod
        def init(params, obs):
            return jnp.float32(0.0)

        @staticmethod
        def step(params, state, obs):
            return state + 1.0, jaxnav.Action(v=jnp.zeros(3))

gain = 0.4
"""


@pytest.fixture
def user_dir(tmp_path, monkeypatch):
    (tmp_path / "mylaws_t29.py").write_text(LAWS)
    (tmp_path / "broken_t29.py").write_text("import jax\nraise RuntimeError('no weights here')\n")
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    for name in ("mylaws_t29", "broken_t29"):
        sys.modules.pop(name, None)


def test_a_law_by_name_from_the_working_directory(user_dir):
    from jaxnav.engine.config import laws

    fwd = laws.load("mylaws_t29:forward")
    controller.check(fwd, {"v": jnp.float32(0.1)}, controller.example_observation())
    counter = laws.load("mylaws_t29:Laws.Counter")
    controller.check(counter, {}, controller.example_observation())
    assert fwd.name == "mylaws_t29:forward"


@pytest.mark.parametrize(
    "spec, message",
    [
        ("mylaws_t29", r"controller.law=mylaws_t29: not allowed; a law is MODULE:NAME"),
        ("nowhere_t29:pi", r"module nowhere_t29 does not import: ModuleNotFoundError: No module"),
        ("broken_t29:pi", r"module broken_t29 does not import: RuntimeError: no weights here"),
        ("mylaws_t29:pi", r"module mylaws_t29 has no pi"),
        ("mylaws_t29:gain", r"not a law: float: a law is a function"),
    ],
)
def test_a_law_that_does_not_load_is_refused_in_one_line(user_dir, spec, message):
    from jaxnav.engine.config import ConfigError, laws

    with pytest.raises(ConfigError, match=message) as err:
        laws.load(spec)
    assert "\n" not in str(err.value)
