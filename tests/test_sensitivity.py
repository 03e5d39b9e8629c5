"""Designs and sensitivity indices: the Ishigami function and linear functions with known
indices through the same design, row layout and estimation code as a sweep; a design's
points are its rows' parameters; a design sweep shards and resumes like a grid; bad input."""

import subprocess
import sys

import jax
import numpy as np
import pandas as pd
import pytest

from jaxnav import runs, sensitivity, sweep
from jaxnav.engine import catalog, config, design, indices
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import build_grid, column_value, parse
from jaxnav.engine.rundir import IncompleteSweep, finish, flat_rows, load_plan

FLOAT = design.KeyInfo("float")


def _factor(key, values, log=False):
    return design.factor(key, values, log, key_info=lambda k: FLOAT)


def _rows(dsg, model, trials, noise=None):
    """A results frame as a sweep writes it (one row per point and trial, the points' values
    in their columns, grid point major) with the model's output ``y``; ``noise(point,
    trial)`` is added."""
    points = dsg.points()
    g, t = flat_rows(len(points), trials)
    frame = pd.DataFrame([{k: column_value(points[i][k]) for k in dsg.names} for i in g])
    x = np.column_stack([f.numeric(frame[f.key]) for f in dsg.factors])
    y = model(x) + (0.0 if noise is None else noise(g, t))
    return frame.assign(grid_point=g, trial=t, y=y)


def _values(dsg, frame):
    return {"y": indices.trial_matrix(frame, lambda r, d: r["y"].to_numpy(), dsg.n_points())}


def ishigami(x, a=7.0, b=0.1):
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def ishigami_indices(a=7.0, b=0.1, variance=False):
    """Analytic S1 and ST of the Ishigami function on [-pi, pi]^3 (or its variance)."""
    pi4, pi8 = np.pi**4, np.pi**8
    v1 = 0.5 * (1 + b * pi4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    if variance:
        return v
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v


def _within(table, col, expected):
    t = table.set_index("parameter")
    for key, e in expected.items():
        lo, hi = t.loc[key, f"{col}_lo"], t.loc[key, f"{col}_hi"]
        assert lo <= e <= hi, f"{col} of {key}: {e:.4f} not in [{lo:.4f}, {hi:.4f}]"
        assert hi - lo < 0.25, f"{col} of {key}: interval [{lo:.3f}, {hi:.3f}] too wide"


@pytest.fixture(scope="module")
def ishigami_design():
    return design.make(
        "saltelli", 1024, [_factor(f"x{i}", (-np.pi, np.pi)) for i in (1, 2, 3)], seed=1
    )


def test_ishigami_sobol_indices_match_the_analytic_values(ishigami_design):
    dsg = ishigami_design
    # Trial noise common to every point (common random numbers) shifts every estimate alike.
    rng = np.random.default_rng(0)
    eps = rng.normal(size=4)
    frame = _rows(dsg, ishigami, 4, noise=lambda g, t: eps[t])
    table, second = indices.indices(dsg, _values(dsg, frame), conf_level=0.99)
    s1, st = ishigami_indices()
    _within(table, "S1", dict(zip(dsg.names, s1, strict=True)))
    _within(table, "ST", dict(zip(dsg.names, st, strict=True)))
    assert table.noise_share.max() < 1e-9  # common noise cancels from every comparison
    assert (table.ST_sd_trials < 1e-9).all()
    s13 = second.set_index(["parameter_1", "parameter_2"]).loc[("x1", "x3")]
    assert s13.S2_lo <= st[0] - s1[0] <= s13.S2_hi
    s12 = second.set_index(["parameter_1", "parameter_2"]).loc[("x1", "x2")]
    assert s12.S2_lo <= 0.0 <= s12.S2_hi


def test_independent_trial_noise_is_taken_out_of_the_indices(ishigami_design):
    """Noise that differs between points, a fifth of the points' means' variance: the
    noise share measures it, and the indices stay those of the noise-free function (SALib's
    estimators on the points' means shrink S1 by that fifth and inflate ST)."""
    dsg = ishigami_design
    rng = np.random.default_rng(1)
    sigma, trials = 3.0, 4
    noise = rng.normal(scale=sigma, size=(dsg.n_points(), trials))
    frame = _rows(dsg, ishigami, trials, noise=lambda g, t: noise[g, t])
    table, _ = indices.indices(dsg, _values(dsg, frame))
    v_f = ishigami_indices(variance=True)
    expected = (sigma**2 / trials) / (v_f + sigma**2 / trials)
    assert table.noise_share.iloc[0] == pytest.approx(expected, rel=0.1)
    s1, st = ishigami_indices()
    t = table.set_index("parameter")
    for col, true in (("S1", s1), ("ST", st)):
        for key, e in zip(dsg.names, true, strict=True):
            assert t.loc[key, f"{col}_lo"] <= e <= t.loc[key, f"{col}_hi"], (col, key)
    assert t.loc["x2", "S1"] == pytest.approx(s1[1], abs=0.05)  # not 0.44 (1 - 1/5)


ADDITIVE_S = np.array([0.64, 0.29, 0.07, 0.0])  # three factors and a dummy


def _additive(n, trials, share, seed, shared=0.0):
    """Indices of y = sum a_j x_j + noise, x_j on [0, 1] (S1 = ST = ADDITIVE_S, variance
    1): the noise's share ``share`` of a point's mean over ``trials``; of its variance the
    fraction ``shared`` is a trial's shock times x_0, the same at every point (as common
    random numbers make it), the rest independent between points and trials."""
    fs = [_factor(f"x{i}", (0.0, 1.0)) for i in range(4)]
    dsg = design.make("saltelli", n, fs, seed=seed, second_order=False)
    u = dsg.unit_samples()
    sigma2 = share / (1 - share) * trials
    rng = np.random.default_rng(seed)
    own = rng.normal(scale=np.sqrt(sigma2 * (1 - shared)), size=(len(u), trials))
    common = rng.normal(scale=np.sqrt(sigma2 * shared * 3), size=trials)[None, :] * u[:, :1]
    y = (u @ np.sqrt(ADDITIVE_S * 12))[:, None] + own + common
    return indices.indices(dsg, {"y": y})[0].set_index("parameter")


def _covers(t, col):
    return (t[f"{col}_lo"] <= ADDITIVE_S) & (ADDITIVE_S <= t[f"{col}_hi"])


def test_the_issues_noisy_additive_check():
    """N = 256, 4 trials, noise 94 % of the points' means' variance: the dummy's ST
    interval holds 0 and every factor's S1 and ST intervals hold its index (SALib's
    estimators: S1 0.11-0.19 and ST 0.81-0.94 for every factor)."""
    t = _additive(256, 4, 0.94, seed=0)
    assert t.noise_share.iloc[0] > 0.9
    assert t.loc["x3", "ST_lo"] <= 0.0 <= t.loc["x3", "ST_hi"]
    assert _covers(t, "S1").all() and _covers(t, "ST").all()


@pytest.mark.parametrize("shared", [0.0, 0.5])
def test_noisy_indices_are_unbiased_and_their_intervals_cover(shared):
    """Half the points' means' variance noise (N = 1024, 4 trials), independent or half of
    it shared by all points: over 20 studies the mean S1 and ST are the true ones within
    three standard errors, and the 95 % intervals hold the true ones in at least 80 % of
    the studies for each index (not 95 %: with four trials the shared noise's variance is
    known only roughly, and some intervals are unbounded)."""
    studies = [_additive(1024, 4, 0.5, seed=s, shared=shared) for s in range(20)]
    for col in ("S1", "ST"):
        est = np.array([t[col].to_numpy() for t in studies])
        se = est.std(axis=0, ddof=1) / np.sqrt(len(studies))
        assert (np.abs(est.mean(axis=0) - ADDITIVE_S) < 3 * se + 1e-3).all(), col
        coverage = np.mean([_covers(t, col).to_numpy() for t in studies], axis=0)
        assert (coverage >= 0.8).all(), (col, coverage)
    widths = np.array([(t.ST_hi - t.ST_lo).to_numpy() for t in studies])
    if shared == 0:  # the rows alone determine the error: every interval bounded, narrow
        assert np.isfinite(widths).all() and np.median(widths) < 0.5


def test_the_noise_share_is_a_share():
    """Pure noise: the estimate of the noise's variance often exceeds the spread it is part
    of; the share stays at most 1, and reaches it."""
    rng = np.random.default_rng(3)
    shares = [indices.noise_share(rng.normal(size=(8, 4))) for _ in range(50)]
    assert max(shares) == 1.0 and min(shares) > 0.2


def test_an_analysis_gives_the_same_table_every_time(ishigami_design):
    rng = np.random.default_rng(4)
    noise = rng.normal(size=(ishigami_design.n_points(), 4))
    frame = _rows(ishigami_design, ishigami, 4, noise=lambda g, t: noise[g, t])
    first, s2_first = indices.indices(ishigami_design, _values(ishigami_design, frame))
    again, s2_again = indices.indices(ishigami_design, _values(ishigami_design, frame))
    pd.testing.assert_frame_equal(first, again, check_exact=True)
    pd.testing.assert_frame_equal(s2_first, s2_again, check_exact=True)


def test_too_few_trials_are_refused(ishigami_design):
    frame = _rows(ishigami_design, ishigami, 2)
    with pytest.raises(ConfigError, match=r"trials=2: .*trials >= 3"):
        indices.indices(ishigami_design, _values(ishigami_design, frame))


@pytest.fixture(scope="module")
def linear_factors():
    # y = 1 x1 + 2 x2 + 3 x3 + 4 x4, x1 on [0, 2], x2 on [1, 3], x3 one of 0, 1 and x4 one
    # of 0, 1, 2 (listed factors).
    return [
        _factor("x1", (0.0, 2.0)),
        _factor("x2", (1.0, 3.0)),
        design.factor("x3", ["0", "1"], key_info=lambda k: FLOAT),
        design.factor("x4", ["0", "1", "2"], key_info=lambda k: FLOAT),
    ]


def _linear(x):
    return x @ np.array([1.0, 2.0, 3.0, 4.0])


def test_linear_function_sobol_indices(linear_factors):
    dsg = design.make("saltelli", 1024, linear_factors, seed=2, second_order=False)
    frame = _rows(dsg, _linear, 3)
    table, second = indices.indices(dsg, _values(dsg, frame), conf_level=0.99)
    # a^2 (hi - lo)^2 / 12 for a range; a^2 times the levels' variance for a listed factor
    var = np.array([1 * 4 / 12, 4 * 4 / 12, 9 / 4, 16 * 2 / 3])
    s = dict(zip(dsg.names, var / var.sum(), strict=True))
    _within(table, "S1", s)
    _within(table, "ST", s)
    assert second is None


def test_linear_function_morris_effects(linear_factors):
    """An elementary effect is the change over the factor's whole range: a (hi - lo) for a
    range, a (last - first level) for a listed one, however many levels the Morris step
    crosses; sigma 0 and every interval [mu*, mu*] (no noise)."""
    dsg = design.make("morris", 40, linear_factors, seed=3)
    frame = _rows(dsg, _linear, 3)
    table, _ = indices.indices(dsg, _values(dsg, frame))
    t = table.set_index("parameter")
    np.testing.assert_allclose(t.mu_star, [2.0, 4.0, 3.0, 8.0], rtol=1e-5)
    np.testing.assert_allclose(t.sigma, 0.0, atol=1e-4)
    np.testing.assert_allclose(t.mu, t.mu_star, rtol=1e-5)
    np.testing.assert_allclose(t.mu_star_hi - t.mu_star_lo, 0.0, atol=1e-4)


def test_morris_effects_of_ranges_are_salibs():
    """For factors that are all ranges, the effects are SALib's, computed independently."""
    from SALib.analyze import morris

    fs = [_factor(f"x{i}", (-np.pi, np.pi)) for i in (1, 2, 3)]
    dsg = design.make("morris", 30, fs, seed=5)
    u = dsg.unit_samples()
    y = ishigami(-np.pi + 2 * np.pi * u)
    ours, _ = indices.indices(dsg, {"y": np.repeat(y[:, None], 3, axis=1)})
    si = morris.analyze(dsg.problem(), u, y, num_levels=dsg.morris_levels, num_resamples=10)
    for k in ("mu_star", "mu", "sigma"):
        np.testing.assert_allclose(ours[k], si[k], rtol=1e-9, atol=1e-12)


def test_morris_intervals_carry_the_trials_noise(linear_factors):
    dsg = design.make("morris", 40, linear_factors, seed=3)
    rng = np.random.default_rng(6)
    noise = rng.normal(scale=0.5, size=(dsg.n_points(), 8))
    frame = _rows(dsg, _linear, 8, noise=lambda g, t: noise[g, t])
    t = indices.indices(dsg, _values(dsg, frame))[0].set_index("parameter")
    assert ((t.mu_lo <= [2.0, 4.0, 3.0, 8.0]) & ([2.0, 4.0, 3.0, 8.0] <= t.mu_hi)).all()
    assert (t.mu_hi > t.mu_lo).all() and (t.sigma_hi > t.sigma_lo).all()


def test_designs_sample_their_ranges_and_levels():
    f = [
        _factor("a", (0.1, 10.0), log=True),
        _factor("b", (-1.0, 1.0)),
        design.factor("c", ["2", "5", "7"], key_info=lambda k: FLOAT),
    ]
    for kind, n, size in (
        ("lhs", 30, 30),
        ("sobol", 32, 32),
        ("saltelli", 8, 64),
        ("morris", 5, 20),
    ):
        dsg = design.make(kind, n, f, seed=0)
        pts = dsg.points()
        assert len(pts) == size == dsg.n_points()
        a = f[0].numeric([p["a"] for p in pts])
        b = f[1].numeric([p["b"] for p in pts])
        assert (a >= 0.1).all() and (a <= 10).all() and (abs(b) <= 1).all()
        assert {p["c"] for p in pts} <= {"2", "5", "7"}
        assert all(float(p["a"]) == float(np.float32(p["a"])) for p in pts)  # float32 values
        assert design.from_dict(dsg.to_dict(), lambda k: FLOAT).points() == pts
    odd = design.make("lhs", 4, [_factor("a", (0.123456789, 1 / 3))])
    assert design.from_dict(odd.to_dict(), lambda k: FLOAT) == odd  # ranges recorded exactly
    lhs = design.make("lhs", 300, f, seed=0).points()
    assert np.median(np.log10([float(p["a"]) for p in lhs])) == pytest.approx(0.0, abs=0.05)
    counts = pd.Series([p["c"] for p in lhs]).value_counts()
    assert counts.to_dict() == {"2": 100, "5": 100, "7": 100}  # a Latin hypercube's shares


# ---------------------------------------------------------------------------------------------
# Through the simulator: tiny trials.

DESIGN = [
    "scenario=exp1",
    "noise=paper",
    "design=lhs",
    "points=4",
    "duration_s=3",
    "noise.sensor_sigma=interval(0,0.01)",
    "cluster_size=log_interval(0.4,0.6)",
    "noise.quantize=false,true",
    "trials=6",
    "chunk_size=8",
    "figures=false",
]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("design")
    results, _ = sweep.run_sweep(DESIGN, out_dir=out)
    return out, results


def test_a_designs_points_are_its_rows_parameters(reference):
    out, results = reference
    plan = parse(DESIGN)
    points = plan.points()
    assert load_plan(out).points() == points
    for g, pt in enumerate(points):
        rows = results[results.grid_point == g]
        assert len(rows) == 6
        for k, v in pt.items():
            assert (rows[k] == column_value(v)).all()
    params = build_grid(plan).params
    for g, pt in enumerate(points):  # the values the model ran with: float32 of the points
        assert params.noise.sensor_sigma[g] == np.float32(pt["noise.sensor_sigma"])
        assert params.cluster_size[g] == np.float32(pt["cluster_size"])
        assert params.noise.quantize[g] == (pt["noise.quantize"] == "True")
    # Built without Hydra per point, yet the same Params as composing each point.
    for g in (1, 3):
        by_hydra, _ = config.build(
            config.compose(plan.fixed + [f"{k}={v}" for k, v in points[g].items()])
        )
        jax.tree.map(
            np.testing.assert_array_equal,
            jax.tree.map(lambda x, g=g: np.asarray(x)[g], params),
            by_hydra,
        )


def test_a_design_sweep_shards_and_resumes_like_a_grid(reference, tmp_path):
    out, results = reference
    run = tmp_path / "sharded"
    sweep.run_sweep([*DESIGN, "shards=2", "shard=0", f"hydra.run.dir={run}"])
    with pytest.raises(IncompleteSweep, match="shard 1 lacks rows 12..23"):
        finish(run)
    again, _ = sweep.run_sweep([f"resume={run}"])  # the design comes back from sweep.yaml
    pd.testing.assert_frame_equal(again, results, check_exact=True)


@pytest.mark.parametrize(
    "args, message",
    [
        (["noise.sensor_sigma=interval(0,0.01)"], "a range needs a design"),
        (["points=8"], "points=8: only for a design"),
        (["design=lhs", "noise.sensor_sigma=interval(0,0.01)"], "needs points=N"),
        (["design=foo", "points=8", "noise.sensor_sigma=interval(0,1)"], "design=foo: not allowed"),
        (["design=lhs", "points=8"], "no factors"),
        (["design=sobol", "points=100", "noise.sensor_sigma=interval(0,1)"], "power of two"),
        (
            ["design=lhs", "points=8", "noise.sensr_sigma=interval(0,1)"],
            "noise.sensr_sigma: no such key; did you mean noise.sensor_sigma",
        ),
        (["design=lhs", "points=8", "noise=none,paper"], "noise is not a numeric key"),
        (["design=lhs", "points=8", "scenario.goal=saddle,end"], "scenario.goal is not a numeric"),
        (["design=lhs", "points=8", "noise.sensor_sigma=interval(0.5,0.1)"], "not a range"),
        (["design=lhs", "points=8", "noise.sensor_sigma=log_interval(0,0.1)"], "needs lo > 0"),
        (
            ["design=lhs", "points=8", "noise.dropout_prob=interval(0,1.5)"],
            r"noise.dropout_prob=1.5 not allowed; noise.dropout_prob must be in \[0, 1\]",
        ),
        (["design=lhs", "points=8", "sim.n_band_modes=interval(1,9)"], "list its values"),
        (["design=lhs", "points=8", "noise.quantize=false,maybe"], "noise.quantize=maybe"),
        (["design=lhs", "points=8", "trials=interval(1,9)"], "a runner key"),
        (
            ["design=morris", "points=8", "morris_levels=3", "cluster_size=interval(0.4,0.6)"],
            "morris_levels=3: not allowed",
        ),
    ],
)
def test_bad_designs_are_refused_before_anything_is_built(args, message):
    with pytest.raises(ConfigError, match=message):
        parse(args)


def test_a_point_that_breaks_a_rule_between_keys_is_named():
    plan = parse(
        [
            "design=lhs",
            "points=4",
            "noise.latency_s=interval(0.7,0.9)",
            "noise.latency_jitter_s=0.4",
        ]
    )
    with pytest.raises(ConfigError, match=r"design point 0 \(noise.latency_s=.*longer than"):
        build_grid(plan)


def test_sensitivity_command_refuses_bad_input_with_status_2():
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "jaxnav.sensitivity",
            "design=saltelli",
            "points=8",
            "noise.sensor_sigma=interval(0,0.01)",
            "outputs=success,speed",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "jaxnav.sensitivity: error: outputs=success,speed: no output speed; allowed: success, "
        "tracking_rms_m, t_goal_s, formation_rms_m, out_of_bounds"
    ]
    with pytest.raises(ConfigError, match=r"trials=2: not allowed; .*trials >= 3"):
        sensitivity.run(
            ["design=saltelli", "points=8", "cluster_size=interval(0.4,0.6)", "trials=2"]
        )
    with pytest.raises(ConfigError, match="design=lhs: indices need design=saltelli"):
        sensitivity.run(["design=lhs", "points=8", "noise.sensor_sigma=interval(0,0.01)"])


@pytest.mark.slow
def test_the_command_analyses_a_run_the_same_way_every_time(tmp_path):
    """A Sobol' study through the simulator, then ``analyze=DIR`` twice: every file of
    indices, intervals and response curves the same, byte for byte."""
    run_dir = tmp_path / "study"
    sensitivity.run(
        [
            "scenario=exp1",
            "noise=paper",
            "design=saltelli",
            "points=4",
            "duration_s=3",
            "noise.sensor_sigma=interval(0,0.01)",
            "cluster_size=interval(0.4,0.6)",
            "trials=3",
            "chunk_size=32",
            f"hydra.run.dir={run_dir}",
        ]
    )
    names = ("indices.csv", "indices_s2.csv", "response.csv")
    first = {n: (run_dir / n).read_bytes() for n in names}
    for _ in range(2):
        sensitivity.run([f"analyze={run_dir}"])
        assert {n: (run_dir / n).read_bytes() for n in names} == first
    table = pd.read_csv(run_dir / "indices.csv")
    assert {"S1_lo", "S1_hi", "ST_lo", "ST_hi"} <= set(table.columns)
    # As jaxnav.runs reads it: a sensitivity study, finished, its largest index per output.
    run = catalog.read(run_dir)
    assert (
        run.command == "sensitivity"
        and run.finished
        and set(run.axes)
        == {
            "noise.sensor_sigma",
            "cluster_size",
        }
    )
    assert run.headline["largest"] == sensitivity.largest(table)
    for output, rows in table.dropna(subset=["ST"]).groupby("output"):
        top = rows.loc[rows["ST"].idxmax()]
        assert run.headline["largest"][output].startswith(f"{top['parameter']} (ST ")
    listed = runs.list_table(tmp_path, ["command=sensitivity"])
    assert list(listed["dir"]) == ["study"] and listed["grid"][0].startswith("saltelli: 2 factors")


def test_the_pages_tables_show_unbounded_and_undefined_intervals_as_such():
    from jaxnav.analysis import sensitivity_docs

    table = pd.DataFrame(
        {
            "output": ["success", "success"],
            "parameter": ["a", "b"],
            "noise_share": [0.5, 0.5],
            "ST": [0.42, np.nan],
            "ST_lo": [-np.inf, np.nan],
            "ST_hi": [np.inf, np.nan],
        }
    )
    text = sensitivity_docs.index_table(table, "ST")
    assert "| `a` | 0.42 [-∞, ∞] |" in text and "| `b` | n/a |" in text
    assert "| *noise share* | 0.50 |" in text
