"""Controller design by gradient (jaxnav.tune): the smoothed simulator's gradients, its limit
tau -> 0, the optimiser on a known optimum, bad input, and the tuned YAML run by the sweep."""

from __future__ import annotations

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
import yaml
from omegaconf import OmegaConf

from jaxnav import config, rollout, sweep, tune
from jaxnav.config import ConfigError

NAMES = ("cluster_size", "v_x", "v_y", "omega_z", "margin")


def _short(seconds: float, noise: str = "none"):
    """Exp 4, a short horizon, as the tuner trains it (tune.train_overrides)."""
    cfg = config.compose(["scenario=exp4", f"noise={noise}", *tune.TuneConfig().train_overrides,
                          f"duration_s={seconds}"])
    params, static = config.build(cfg)
    return jax.tree.map(jnp.asarray, params), static


def test_smoothed_gradients_agree_with_central_differences():
    params, static = _short(1.5)
    keys = tune.iteration_keys(0, 0, 2)
    theta = jnp.array([0.5, 0.1, 0.12, 0.3, 0.02])
    tau = jnp.float32(0.05)

    def f(th):
        return tune.batch_objective(th, tau, keys, params, NAMES, static, tune.Weights(),
                                    remat=True, truncate=0)[0]

    grad = np.asarray(jax.jit(jax.grad(f))(theta))
    f_jit = jax.jit(f)
    h = 2e-3 * np.asarray(theta)
    fd = np.array([(float(f_jit(theta.at[i].add(h[i]))) - float(f_jit(theta.at[i].add(-h[i]))))
                   / (2 * h[i]) for i in range(len(NAMES))])
    assert np.all(np.isfinite(grad)) and np.abs(grad).max() > 1e-3  # not a vanishing gradient
    # Measured: agreement to 1e-3 relative (float32); quantized encoders gave 1.5-4x errors.
    np.testing.assert_allclose(grad, fd, rtol=0.02, atol=1e-3 * np.abs(fd).max())


def test_smoothed_rollout_converges_to_the_exact_one_and_is_it_at_tau_zero():
    params, static = _short(1.5)
    key = jax.random.key(3)
    start = jnp.array([float(params.cluster_size), *(float(getattr(params.nav, n))
                                                     for n in NAMES[1:])])
    poses = jax.jit(lambda p: rollout.rollout(p, key, static, record=True)[1].pose)
    exact = np.asarray(poses(params))  # the config's own params: smooth_tau = 0
    taus = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5)
    got = {tau: np.asarray(poses(tune.with_values(params, NAMES, start, jnp.float32(tau))))
           for tau in (0.0, *taus)}
    assert np.array_equal(got[0.0], exact)  # tau = 0 is the exact simulator, bit for bit
    err = np.array([np.abs(got[tau] - exact).max() for tau in taus])  # [m]
    # Measured: 0.073, 0.016, 0.0017, 7e-9, 0 m. (Over longer horizons the bang-bang chatter
    # needs smaller tau before trajectories agree; they do, at 1e-6 over 4 s.)
    assert err[0] > 1e-2 and np.all(np.diff(err) <= 0) and err[-1] < 1e-6, err


def test_optimiser_finds_a_known_optimum_inside_the_intervals():
    # A bowl whose minimum, at a known point inside a bounded and a half-bounded interval,
    # the reparameterised Adam loop must reach; the loss also sees the annealed tau.
    ivs = [tune.Interval("a", 0.2, 1.0), tune.Interval("b", 0.0, math.inf)]
    target = jnp.array([0.83, 0.05])
    seen = []

    def loss(theta, tau, i):
        j = jnp.sum(((theta - target) / jnp.array([0.8, 0.1])) ** 2)
        return j, {"objective": j, "tau": tau}

    tc = tune.TuneConfig(iterations=150, lr=0.2, warmup=5, tau0=0.1, tau_end=0.001)
    u0 = np.array([ivs[0].inverse(0.3), ivs[1].inverse(1.0)], np.float32)
    u, hist = tune.optimise(loss, u0, tc, lambda u: jnp.stack(
        [iv.forward(u[k]) for k, iv in enumerate(ivs)]), seen.append)
    theta = np.array([iv.forward(jnp.asarray(u[k])) for k, iv in enumerate(ivs)])
    np.testing.assert_allclose(theta, target, atol=5e-3)
    assert len(seen) == 150 and hist["objective"].iloc[-1] < 1e-3 * hist["objective"].iloc[0]
    np.testing.assert_allclose(hist["tau"].iloc[[0, -1]], [0.1, 0.001], rtol=1e-5)
    for iv, x in zip(ivs, (0.2, 0.0), strict=True):  # a start on the edge starts inside
        assert np.isfinite(iv.inverse(x)) and iv.forward(jnp.float32(iv.inverse(x))) > x


def test_tuner_finds_the_brute_force_optimum_of_a_simulated_objective():
    # One parameter of the real smoothed objective (exp 4, 3 s, four fixed trials, fixed tau):
    # its minimum by brute force over a grid, then the tuner's own loop (reparameterised Adam)
    # from 0.45 m.
    params, static = _short(3.0)
    keys = tune.iteration_keys(0, 0, 4)
    tau, names = jnp.float32(0.05), ("cluster_size",)

    def loss(theta, tau_, i):
        return tune.batch_objective(theta, tau_, keys, params, names, static, tune.Weights())

    f = jax.jit(lambda x: loss(jnp.stack([x]), tau, 0)[0])
    grid = np.arange(0.22, 0.6, 0.005)
    values = np.array([float(f(jnp.float32(x))) for x in grid])
    best = grid[np.argmin(values)]
    assert 0.25 < best < 0.32  # an interior minimum (measured: 0.2775 m)
    iv = tune.Interval("cluster_size", 0.2, math.inf)
    tc = tune.TuneConfig(iterations=80, lr=0.05, warmup=3, tau0=0.05, tau_end=0.05)
    u, hist = tune.optimise(loss, np.array([iv.inverse(0.45)], np.float32), tc,
                            lambda u: jnp.stack([iv.forward(u[0])]))
    x = float(iv.forward(jnp.asarray(u[0])))
    assert abs(x - best) < 0.02  # from 0.17 m away; the bottom is flat
    assert float(f(jnp.float32(x))) - values.min() < 2e-4 * values.min()


@pytest.mark.parametrize("argv, words", [
    (["params=[s_off]"], ["params=s_off", "not continuous", "cluster_size, v_x"]),
    (["params=[speed]"], ["params=speed", "not a tunable parameter", "omega_z"]),
    (["params=[v_x,v_x]"], ["v_x,v_x", "twice"]),
    (["tune.lr=-1"], ["tune.lr=-1", "> 0"]),
    (["tune.batchsize=4"], ["batchsize", "no such key"]),
    (["tune.validation_seed=0"], ["tune.validation_seed=0", "another seed"]),
    (["cluster_size=0.5,0.7"], ["cluster_size=0.5,0.7", "one configuration"]),
    (["controller.v_x=0.4"], ["controller.v_x=0.4", "[0, 0.3]", "tune.upper.v_x"]),
    (["clustr_size=0.5"], ["clustr_size", "did you mean cluster_size?"]),
    (["field=hill_top"], ["scenario.primitive=extremum", "scenario.formation=triad",
                          "primitive=feature"]),
])
def test_bad_input_is_a_config_error_naming_parameter_value_and_allowed(argv, words, tmp_path):
    with pytest.raises(ConfigError) as err:
        tune.tune(argv, out_dir=tmp_path)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert not list(tmp_path.iterdir())  # refused before anything ran or was written


def test_command_line_bad_input_exits_2_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "jaxnav.tune", "params=[dwell_s]"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "jaxnav.tune: error: params=dwell_s: not continuous; params takes continuous "
        "parameters among " + ", ".join(tune.TUNABLE)]


def test_tuner_end_to_end_writes_a_tuned_yaml_the_sweep_runs_as_is(tmp_path):
    argv = ["scenario=exp4", "noise=paper", "params=[cluster_size,v_y]",
            "tune.iterations=3", "tune.batch=2", "tune.duration_s=1.5", "tune.warmup=0",
            "tune.validation_trials=3", "tune.figures=false"]
    done = tune.tune(argv, out_dir=tmp_path)
    hist = pd.read_csv(tmp_path / "history.csv")
    assert list(hist["iteration"]) == [0, 1, 2]
    assert {"objective", "tau", "cluster_size", "v_y", "grad_norm"} <= set(hist)
    assert np.all(np.isfinite(hist[["objective", "grad_norm"]]))
    assert hist["v_y"].iloc[0] == pytest.approx(0.1) and hist["v_y"].iloc[-1] != hist["v_y"][0]
    # tuned.yaml: the base overrides, then the tuned values, in the sweeps/ format.
    overrides = yaml.safe_load(done["tuned_yaml"].read_text())["overrides"]
    assert overrides[:2] == ["scenario=exp4", "noise=paper"]
    assert [o.split("=")[0] for o in overrides[2:]] == ["cluster_size", "controller.v_y"]
    # The validation ran it through the sweep engine as is: its resolved config holds the
    # tuned values, on the held-out seed, the exact simulator and the scenario's duration.
    tuned_cfg = OmegaConf.load(tmp_path / "validation" / "tuned" / "config.yaml")
    assert tuned_cfg.cluster_size == pytest.approx(done["tuned"]["cluster_size"], rel=1e-5)
    assert tuned_cfg.controller.v_y == pytest.approx(done["tuned"]["v_y"], rel=1e-5)
    assert tuned_cfg.seed == 1000 and tuned_cfg.duration_s is None
    assert tuned_cfg.noise.quantize is True
    val = pd.read_csv(tmp_path / "validation.csv")
    assert list(val["candidate"]) == ["start", "tuned"] and list(val["n"]) == [3, 3]
    assert (val["success_lo"] <= val["success_rate"]).all()
    header = (tmp_path / "validation.md").read_text().splitlines()[0]
    assert header.split("|")[1].strip() == "candidate" and "success_lo" in header
    # And sweep=PATH takes it from the command line's parser too.
    plan = sweep.parse([f"sweep={done['tuned_yaml']}", "trials=2"])
    assert plan.fixed[:len(overrides)] == overrides


def test_sweep_refuses_a_missing_or_malformed_sweep_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        sweep.named_sweep(str(tmp_path / "nope.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("cluster_size: 0.5\n")
    with pytest.raises(ConfigError, match="no list under the key overrides"):
        sweep.named_sweep(str(bad))
