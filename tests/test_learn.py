"""The learned controller (jaxnav.learn): the policy as a controller against its own forward
pass in NumPy, a resumed search equal to an uninterrupted one, the selection refusing a
policy worse than the paper's law, and the command end to end (a run started again in its
directory resumes)."""

import numpy as np
import pandas as pd
import pytest

from jaxnav import runs
from jaxnav.engine import catalog
from jaxnav.learn import job, policy, train
from jaxnav.model import controller


def numpy_policy(weights: dict, z: np.ndarray, d: float, scale: float, bounds) -> tuple:
    """The policy written again in NumPy: features, tanh layers, bounds, the criterion."""
    z1, z2, z3, z4, z5 = z
    x = d * np.array([z2 - z4, z3 - z5, z2 - z3, z4 - z5, z1 - z2, z1 - z3]) / scale
    for k in range(len(weights) // 2):
        x = np.tanh(x @ np.asarray(weights[f"w{k}"], np.float64) + weights[f"b{k}"])
    s = 1.0 if (d * (z1 - z2) > 0 and d * (z1 - z3) > 0) else -1.0
    return np.asarray(bounds) * x, s


@pytest.mark.parametrize("d", [1.0, -1.0])
def test_the_policy_as_a_controller_is_its_forward_pass(d):
    rng = np.random.default_rng(3)
    hidden = (8, 5)
    flat = rng.normal(0, 0.7, policy.size(hidden)).astype(np.float32)
    weights = policy.unflatten(flat, hidden)
    params = {
        "weights": weights,
        "feature_scale": np.float32(0.1),
        "v_long_m_s": np.float32(0.1),
        "v_lat_m_s": np.float32(0.1),
        "omega_rad_s": np.float32(0.3),
    }
    law = controller.of(policy.mlp, "mlp")
    controller.check(law, params, controller.example_observation())
    for _ in range(20):
        z = rng.uniform(0.2, 0.8, 5).astype(np.float32)
        obs = controller.example_observation()._replace(z=z, direction=np.float32(d))
        _, action = law.step(params, law.init(params, obs), obs)
        v, s = numpy_policy(weights, z.astype(np.float64), d, 0.1, (0.1, 0.1, 0.3))
        np.testing.assert_allclose(np.asarray(action.v), v, rtol=2e-5, atol=1e-6)
        assert float(action.s) == s
    np.testing.assert_array_equal(policy.flatten(weights), flat.astype(np.float64))


def test_a_resumed_search_is_the_uninterrupted_one(tmp_path):
    target = np.linspace(-1, 1, 12)

    def evaluate(X, g):
        return np.sum((X - target) ** 2, axis=1) + 0.01 * g

    whole = train.search(evaluate, np.zeros(12), 0.3, 8, 6, 5, tmp_path / "whole.pkl")

    class Killed(Exception):
        pass

    def dies_at_5(X, g):
        if g == 5:
            raise Killed
        return evaluate(X, g)

    with pytest.raises(Killed):
        train.search(dies_at_5, np.zeros(12), 0.3, 8, 6, 5, tmp_path / "part.pkl")
    resumed = train.search(evaluate, np.zeros(12), 0.3, 8, 6, 5, tmp_path / "part.pkl")
    np.testing.assert_array_equal(resumed["mean"], whole["mean"])
    np.testing.assert_array_equal(resumed["best"], whole["best"])
    assert resumed["history"] == whole["history"]
    assert whole["history"][-1]["best_loss"] < whole["history"][0]["best_loss"]
    # Other settings do not resume another search's state.
    other = train.search(evaluate, np.zeros(12), 0.2, 2, 6, 5, tmp_path / "part.pkl")
    assert len(other["history"]) == 2


def _rows(scenario, controller_name, track, success):
    n = len(track)
    return pd.DataFrame(
        {
            "scenario": scenario,
            "controller": controller_name,
            "trial": np.arange(n),
            "tracking_rms_m": track,
            "success": success,
            "acquired": True,
            "diverged": False,
            "out_of_bounds": False,
            "collapsed": False,
            "t_goal_s": 30.0,
            "t_acquire_s": 1.0,
        }
    )


def test_the_selection_refuses_a_policy_worse_than_the_papers_law():
    rng = np.random.default_rng(0)
    base = rng.uniform(0.06, 0.1, 200)
    ok = np.ones(200, bool)
    lower = base - 0.01 + rng.normal(0, 0.002, 200)
    higher = base + 0.01 + rng.normal(0, 0.002, 200)
    fewer = ok.copy()
    fewer[:30] = False

    def table(mine_a, mine_b, success_b=ok):
        rows = pd.concat(
            [
                _rows("exp1", "paper", base, ok),
                _rows("exp1", "learned", mine_a, ok),
                _rows("exp2", "paper", base, ok),
                _rows("exp2", "learned", mine_b, success_b),
            ]
        )
        return job.verdict_table(rows, ["exp1", "exp2"])

    better, text = job.overall(table(lower, lower))
    assert better and "exp1: better: lower tracking RMS" in text
    better, text = job.overall(table(lower, higher))
    assert not better and "exp2: worse: higher tracking RMS" in text and "keep the paper's" in text
    better, text = job.overall(table(lower, lower, fewer))
    assert not better and "exp2: worse: fewer successes" in text
    better, _ = job.overall(table(base, base))
    assert not better


@pytest.mark.slow
def test_the_command_end_to_end_and_started_again_resumes(tmp_path):
    args = [
        "learn.scenarios=[exp4]",
        "learn.variants=['scenario=exp1 cluster_size=0.6']",
        "learn.generations=2",
        "learn.popsize=4",
        "learn.trials=1",
        "learn.duration_s=3",
        "learn.validation_trials=3",
        "learn.figures=false",
        "duration_s=4",
    ]
    first = job.learn(args, tmp_path)
    for name in (
        "conf/controller/learned.yaml",
        "conf/controller/learned.npz",
        "history.csv",
        "checkpoint.pkl",
        "validation.csv",
        "validation/results.parquet",
    ):
        assert (tmp_path / name).is_file(), name
    assert len(first["history"]) == 2 and set(first["validation"].controller) == {
        "paper",
        "learned",
    }
    again = job.learn(args, tmp_path)  # nothing left to run: the same result
    pd.testing.assert_frame_equal(again["history"], first["history"])
    pd.testing.assert_frame_equal(again["validation"], first["validation"])
    # The directory as jaxnav.runs reads it: one run of the learner, finished, its verdict.
    run = catalog.read(tmp_path)
    assert run.command == "learn" and run.finished and run.overrides == args
    assert run.headline == {"verdict": first["verdict"], "better": first["better"]}
    assert run.config["learn.generations"] == 2 and run.config["scenario.name"] == "exp4"
    assert list(runs.list_table(tmp_path, ["command=learn"])["dir"]) == [str(tmp_path)]
    table = runs.side_by_side(run, run)
    assert set(table["B - A"]) <= {"0", ""} and {"paper", "learned"} <= set(table["controller"])


@pytest.mark.parametrize(
    "arg, message",
    [
        ("learn.scenarios=[exp9]", "scenario=exp9: no such scenario"),
        ("learn.variants=['scenario=exp4 noise.bogus=1']", "noise.bogus: no such key"),
        ("learn.hidden=[0]", r"learn.hidden=\[0\]: layer widths must be >= 1"),
        ("learn.validation_seed=0", "the training seed; the held-out trials need another seed"),
        ("learn.init=zeros", "learn.init=zeros: not allowed"),
    ],
)
def test_bad_input_is_refused_before_anything_is_written(tmp_path, arg, message):
    from jaxnav.engine.config import ConfigError

    with pytest.raises(ConfigError, match=message) as err:
        job.learn([arg], tmp_path / "run")
    assert "\n" not in str(err.value) and not (tmp_path / "run").exists()
