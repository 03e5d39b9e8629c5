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
from scipy.stats import binom

from jaxnav import runs, sweep, tracker, tune
from jaxnav.engine import catalog, config
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import named_sweep
from jaxnav.model import rollout
from jaxnav.tune import multiplicity

NAMES = ("cluster_size", "v_x", "v_y", "omega_z", "margin")


def _short(seconds: float, noise: str = "none"):
    """Exp 4, a short horizon, as the tuner trains it (tune.train_overrides)."""
    cfg = config.compose(
        [
            "scenario=exp4",
            f"noise={noise}",
            *tune.TuneConfig().train_overrides,
            f"duration_s={seconds}",
        ]
    )
    params, static = config.build(cfg)
    return jax.tree.map(jnp.asarray, params), static


@pytest.mark.slow
def test_smoothed_gradients_agree_with_central_differences():
    params, static = _short(1.5)
    keys = tune.iteration_keys(0, 0, 2)
    theta = jnp.array([0.5, 0.1, 0.12, 0.3, 0.02])
    tau = jnp.float32(0.05)

    def f(th):
        return tune.batch_objective(
            th, tau, keys, params, NAMES, static, tune.Weights(), remat=True, truncate=0
        )[0]

    grad = np.asarray(jax.jit(jax.grad(f))(theta))
    f_jit = jax.jit(f)
    h = 2e-3 * np.asarray(theta)
    fd = np.array(
        [
            (float(f_jit(theta.at[i].add(h[i]))) - float(f_jit(theta.at[i].add(-h[i]))))
            / (2 * h[i])
            for i in range(len(NAMES))
        ]
    )
    assert np.all(np.isfinite(grad)) and np.abs(grad).max() > 1e-3  # not a vanishing gradient
    # Measured: agreement to 1e-3 relative (float32); quantized encoders gave 1.5-4x errors.
    np.testing.assert_allclose(grad, fd, rtol=0.02, atol=1e-3 * np.abs(fd).max())


def test_smoothed_rollout_converges_to_the_exact_one_and_is_it_at_tau_zero():
    params, static = _short(1.5)
    key = jax.random.key(3)
    start = jnp.array(
        [float(params.cluster_size), *(float(getattr(params.nav, n)) for n in NAMES[1:])]
    )
    poses = jax.jit(lambda p: rollout.rollout(p, key, static, record=True)[1].pose)
    exact = np.asarray(poses(params))  # the config's own params: smooth_tau = 0
    taus = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5)
    got = {
        tau: np.asarray(poses(tune.with_values(params, NAMES, start, jnp.float32(tau))))
        for tau in (0.0, *taus)
    }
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
    u, hist = tune.optimise(
        loss,
        u0,
        tc,
        lambda u: jnp.stack([iv.forward(u[k]) for k, iv in enumerate(ivs)]),
        seen.append,
    )
    theta = np.array([iv.forward(jnp.asarray(u[k])) for k, iv in enumerate(ivs)])
    np.testing.assert_allclose(theta, target, atol=5e-3)
    assert len(seen) == 150 and hist["objective"].iloc[-1] < 1e-3 * hist["objective"].iloc[0]
    np.testing.assert_allclose(hist["tau"].iloc[[0, -1]], [0.1, 0.001], rtol=1e-5)
    for iv, x in zip(ivs, (0.2, 0.0), strict=True):  # a start on the edge starts inside
        assert np.isfinite(iv.inverse(x)) and iv.forward(jnp.float32(iv.inverse(x))) > x


@pytest.mark.slow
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
    u, hist = tune.optimise(
        loss, np.array([iv.inverse(0.45)], np.float32), tc, lambda u: jnp.stack([iv.forward(u[0])])
    )
    x = float(iv.forward(jnp.asarray(u[0])))
    assert abs(x - best) < 0.02  # from 0.17 m away; the bottom is flat
    assert float(f(jnp.float32(x))) - values.min() < 2e-4 * values.min()


@pytest.mark.parametrize(
    "argv, words",
    [
        (["params=[s_off]"], ["params=s_off", "not continuous", "cluster_size, v_x"]),
        (["params=[speed]"], ["params=speed", "not a tunable parameter", "omega_z"]),
        (["params=[v_x,v_x]"], ["v_x,v_x", "twice"]),
        (["tune.lr=-1"], ["tune.lr=-1", "> 0"]),
        (["tune.batchsize=4"], ["batchsize", "no such key"]),
        (["tune.validation_seed=0"], ["tune.validation_seed=0", "another seed"]),
        (["cluster_size=0.5,0.7"], ["cluster_size=0.5,0.7", "one configuration"]),
        (["controller.v_x=0.4"], ["controller.v_x=0.4", "[0, 0.3]", "tune.upper.v_x"]),
        (["clustr_size=0.5"], ["clustr_size", "did you mean cluster_size?"]),
        (
            ["field=hill_top"],
            ["scenario.primitive=extremum", "scenario.formation=triad", "primitive=feature"],
        ),
    ],
)
def test_bad_input_is_a_config_error_naming_parameter_value_and_allowed(argv, words, tmp_path):
    with pytest.raises(ConfigError) as err:
        tune.tune(argv, out_dir=tmp_path)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert not list(tmp_path.iterdir())  # refused before anything ran or was written


def test_command_line_bad_input_exits_2_with_one_line():
    proc = subprocess.run(
        [sys.executable, "-m", "jaxnav.tune", "params=[dwell_s]"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "jaxnav.tune: error: params=dwell_s: not continuous; params takes continuous "
        "parameters among " + ", ".join(tune.TUNABLE) + ", or a law's of your own, "
        "controller.params.NAME"
    ]


# The documented example at a tiny budget; both methods keep three candidates beside the
# start, so the exact validation compiles once for the two.
SMALL = [
    "scenario=exp4",
    "params=[cluster_size,v_x,v_y,omega_z,margin]",
    "tune.batch=2",
    "tune.duration_s=1.5",
    "tune.warmup=0",
    "tune.validation_trials=6",
    "tune.figures=false",
]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """method -> (method, output directory, tune's result), each run once per module."""
    done = {}

    def run(method):
        if method not in done:
            extra = (
                ["tune.iterations=2", "tune.candidates=2"]
                if method == "gradient"
                else [
                    "tune.method=cmaes",
                    "tune.iterations=2",
                    "tune.popsize=4",
                    "tune.candidates=1",
                ]
            )
            out = tmp_path_factory.mktemp(method)
            done[method] = (method, out, tune.tune([*SMALL, *extra], out_dir=out))
        return done[method]

    return run


@pytest.mark.slow
def test_the_run_directories_are_found_compared_and_logged_with_their_history(small_run, tmp_path):
    """Both methods' directories, read back as ``jaxnav.runs`` reads them: the command,
    its settings, its verdict; compared row by row (the validation's candidates); logged to
    MLflow with the history as one step per iteration."""
    _, grad, done = small_run("gradient")
    _, cma, _ = small_run("cmaes")
    run = catalog.read(grad)
    assert run.command == "tune" and run.finished and run.headline["verdict"] == done["verdict"]
    assert run.config["tune.method"] == "gradient" and run.config["scenario.name"] == "exp4"
    assert run.overrides == [*SMALL, "tune.iterations=2", "tune.candidates=2"]
    listed = runs.list_table(grad.parent, ["command=tune", "tune.method=gradient"])
    assert list(listed["dir"]) == [grad.name] and listed["headline"][0] == done["verdict"]
    keys = runs.differing_keys(run, catalog.read(cma)).set_index("key")
    assert keys.loc["tune.method", "A"] == "gradient" and keys.loc["tune.method", "B"] == "cmaes"
    rows = runs.side_by_side(run, catalog.read(cma))
    assert set(rows["candidate"]) >= {"start"}
    start = rows[(rows["candidate"] == "start") & (rows["value"] == "success_rate")]
    assert start["B - A"].tolist() == ["0"]  # the start on the same held-out trials
    pytest.importorskip("mlflow")
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'store.db'}"
    parent = tracker.log_to_mlflow(grad, uri)
    client = MlflowClient(tracking_uri=uri)
    history = pd.read_csv(grad / "history.csv")
    steps = client.get_metric_history(parent, "history/objective")
    assert [m.step for m in steps] == list(history["iteration"])
    assert [m.value for m in steps] == pytest.approx(list(history["objective"]), rel=1e-12)
    assert "tuned.yaml" in {a.path for a in client.list_artifacts(parent)}


@pytest.mark.slow
@pytest.mark.parametrize("method", ["gradient", "cmaes"])
def test_the_returned_candidate_validates_no_worse_than_the_start(small_run, method):
    _, out, done = small_run(method)
    val = pd.read_csv(out / "validation.csv")
    assert val["candidate"][0] == "start" and len(val) == 3 and list(val["n"]) == [6] * 3
    assert val["chosen"].sum() == 1
    chosen = val[val["chosen"]].iloc[0]
    trials = pd.read_parquet(out / "validation" / "trials.parquet")
    start = trials[trials["candidate"] == "start"].reset_index(drop=True)
    mine = trials[trials["candidate"] == chosen["candidate"]].reset_index(drop=True)
    # No worse by the stated criterion: the start itself, or a verdict of better, and then at
    # least as many successes on the same trials.
    assert chosen["candidate"] == "start" or tune.paired_verdict(start, mine)["better"]
    assert mine["success"].sum() >= start["success"].sum()
    about = yaml.safe_load(done["tuned_yaml"].read_text())["tune"]
    assert about["beats_start"] == (chosen["candidate"] != "start") == done["beats_start"]
    assert about["method"] == method and about["chosen"] == chosen["candidate"]
    hist = pd.read_csv(out / "history.csv")
    assert list(hist["iteration"]) == [0, 1] and np.all(np.isfinite(hist["objective"]))
    steps = 15 * 2 * (1 if method == "gradient" else 4)  # 1.5 s at 10 Hz, 2 trials
    assert list(hist["sim_steps"]) == [steps, 2 * steps]


def test_the_validation_is_what_the_sweep_gives_for_tuned_yaml(small_run, tmp_path):
    # tuned.yaml runs as is; on the held-out seed it reproduces the returned candidate's
    # validation trials (its values exact). One method suffices: the
    # path from the candidate to the YAML is shared.
    _, out, done = small_run("cmaes")
    overrides = yaml.safe_load(done["tuned_yaml"].read_text())["overrides"]
    assert overrides[0] == "scenario=exp4"
    results, _ = sweep.run_sweep(
        [f"sweep={done['tuned_yaml']}", "trials=6", "seed=1000", "record=0", "figures=false"],
        out_dir=tmp_path,
    )
    trials = pd.read_parquet(out / "validation" / "trials.parquet")
    val = pd.read_csv(out / "validation.csv")
    mine = trials[trials["candidate"] == val[val["chosen"]]["candidate"].iloc[0]]
    np.testing.assert_array_equal(results["success"], mine["success"])
    np.testing.assert_allclose(results["tracking_rms_m"], mine["tracking_rms_m"], rtol=1e-3)
    for name, value in done["tuned"].items():
        key = tune.TUNABLE[name][1]
        # Exactly the candidate's value (tuned.yaml once kept 6 significant digits).
        assert OmegaConf.select(OmegaConf.load(tmp_path / "config.yaml"), key) == value


def _trials(success, track, out=None):
    n = len(success)
    return pd.DataFrame(
        {
            "success": success,
            "tracking_rms_m": track,
            "diverged": np.zeros(n, bool),
            "out_of_bounds": np.zeros(n, bool) if out is None else out,
        }
    )


def test_paired_verdict_against_brute_force_cases():
    rng = np.random.default_rng(0)
    track = 0.06 + 0.01 * rng.standard_normal(200)
    ok = np.ones(200, bool)
    start = _trials(ok, track)
    lower = tune.paired_verdict(start, _trials(ok, track - 0.002))
    assert lower["better"] and lower["verdict"] == "better: lower tracking RMS"
    np.testing.assert_allclose(lower["tracking_diff_mean_m"], -0.002, rtol=1e-6)
    assert not tune.paired_verdict(start, _trials(ok, track))["better"]  # the same: not better
    # Lower tracking but one success fewer: never better.
    one_less = ok.copy()
    one_less[3] = False
    assert not tune.paired_verdict(start, _trials(one_less, track - 0.002))["better"]
    # 12 successes more (McNemar exact p = 2 * 0.5^12) with equal tracking: better.
    fewer = ok.copy()
    fewer[:12] = False
    more = tune.paired_verdict(_trials(fewer, track), _trials(ok, track))
    assert more["better"] and more["mcnemar_p"] == pytest.approx(2 * 0.5**12)
    worse = tune.paired_verdict(_trials(ok, track), _trials(fewer, track))
    assert worse["verdict"] == "worse: fewer successes" and worse["success_diff"] == -0.06
    # Trials off the mat in either run are left out of the paired tracking differences.
    off = np.zeros(200, bool)
    off[:100] = True
    shifted = track.copy()
    shifted[:100] += 1.0
    half = tune.paired_verdict(start, _trials(ok, shifted - 0.002, off))
    np.testing.assert_allclose(half["tracking_diff_mean_m"], -0.002, rtol=1e-6)


def test_a_candidate_better_alone_is_not_better_among_six_by_holm():
    # Tracking 1 mm lower, +-5.5 mm alternating: paired t-test p = 0.011. Alone its two routes
    # are adjusted together (p x 2: better); among six candidates, five of them the start
    # again, its p is the smallest of twelve (p x 12 > 0.05: not better).
    track = 0.06 + 0.01 * np.random.default_rng(0).standard_normal(200)
    ok = np.ones(200, bool)
    start = _trials(ok, track)
    cand = _trials(ok, track - 0.001 + 0.0055 * (-1.0) ** np.arange(200))
    alone = tune.paired_verdict(start, cand)
    assert 0.05 / 12 < alone["tracking_p"] < 0.025
    assert alone["verdict"] == "better: lower tracking RMS"
    assert alone["tracking_p_holm"] == pytest.approx(2 * alone["tracking_p"])
    family = tune.family_verdicts(start, [cand, *[start] * 5])
    assert [v["verdict"] for v in family] == ["not better"] * 6
    assert family[0]["tracking_p_holm"] == pytest.approx(12 * alone["tracking_p"])
    assert family[0]["tracking_p"] == alone["tracking_p"]  # the raw p is the same
    # Uncorrected, the same family calls it better.
    assert tune.family_verdicts(start, [cand, *[start] * 5], holm=False)[0]["better"]


def test_false_better_rate_of_the_selection_under_a_null_is_at_most_alpha():
    # Synthetic families (jaxnav.tune.multiplicity.family): the start and six candidates on
    # 200 trials, success and tracking RMS paired by trial, all from one distribution. The
    # rate at which any candidate is called better must be at most alpha = 0.05, within the
    # Monte Carlo allowance of 300 families: at most the count that a true rate of 0.05
    # exceeds with probability 0.001 (binomial: 28 of 300, 9.3 %). Measured on these
    # families: Holm 2 of 300 (0.7 %); each comparison alone at 0.05 35 (11.7 %), and the
    # rule before Holm (a bootstrap interval for the tracking) 36 (12 %).
    n = 300
    allowed = binom.ppf(0.999, n, 0.05)
    holm = multiplicity.called_better(n, seed=1).any(axis=1)
    uncorrected = multiplicity.called_better(n, seed=1, holm=False).any(axis=1)
    assert holm.sum() <= allowed < uncorrected.sum(), (holm.sum(), allowed, uncorrected.sum())
    # Not by calling nothing better: a candidate at 99 % success (the others 95 %) tracking
    # 25 % lower is found in most families (measured 90 %).
    better = multiplicity.called_better(n, seed=2, better=multiplicity.CLEARLY_BETTER)
    assert better[:, 0].mean() >= 0.8


def test_clip_by_percentile_against_numpy():
    rng = np.random.default_rng(1)
    g = rng.standard_normal((32, 5)) * rng.lognormal(0, 2, (32, 1))
    g[7] = np.nan
    norm = np.linalg.norm(g, axis=1)
    finite = np.isfinite(norm)
    limit = np.percentile(norm[finite], 90)
    expected = np.mean(g[finite] * np.minimum(1, limit / norm[finite])[:, None], axis=0)
    got = np.asarray(tune.clip_by_percentile(jnp.asarray(g), 90.0))
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    # At the 100th percentile nothing is scaled: the mean of the finite rows.
    np.testing.assert_allclose(
        np.asarray(tune.clip_by_percentile(jnp.asarray(g), 100.0)),
        g[finite].mean(axis=0),
        rtol=1e-5,
    )


def test_exact_objective_by_hand():
    res = {
        "tracking_rms_m": np.array([[0.05, np.nan]]),
        "cluster_size_final_m": np.array([[0.5, 0.5]]),
        "t_goal_s": np.array([[30.0, np.nan]]),
        "success": np.array([[True, False]]),
    }
    w = tune.Weights(w_time=0.1, w_fail=0.3)
    np.testing.assert_allclose(
        tune.exact_objective(res, 60.0, w), [[0.05 + 0.1 * 0.5, 0.5 + 0.1 + 0.3]]
    )


def test_cmaes_needs_a_bounded_box(tmp_path):
    with pytest.raises(ConfigError, match="tune.upper.band: not set; tune.method=cmaes"):
        tune.tune(["scenario=exp4", "params=[band]", "tune.method=cmaes"], out_dir=tmp_path)
    with pytest.raises(ConfigError, match="tune.method=adam: .*gradient, cmaes"):
        tune.tune(["tune.method=adam"], out_dir=tmp_path)


def test_sweep_refuses_a_missing_or_malformed_sweep_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        named_sweep(str(tmp_path / "nope.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("cluster_size: 0.5\n")
    with pytest.raises(ConfigError, match="no list under the key overrides"):
        named_sweep(str(bad))


@pytest.mark.parametrize(("n", "k"), [(30, 5), (60, 5), (5, 5), (2, 5), (1, 8), (7, 3)])
def test_the_kept_iterations_are_evenly_spaced_steps_with_the_last(n, k):
    """``k`` iterates of ``n`` steps: the last among them, each between 1 and ``n`` (never
    the start, which a CMA-ES run has no generation for), as many as there are steps at
    most, and their gaps within one of n / k."""
    from jaxnav.tune.validation import kept_iterations

    kept = kept_iterations(n, k)
    assert kept[-1] == n and kept[0] >= 1 and kept == sorted(set(kept))
    assert len(kept) == min(n, k)
    gaps = np.diff([0, *kept])
    assert np.all(np.abs(gaps - n / k) < 1 + 1e-9) or k > n
