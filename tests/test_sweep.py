"""The sweep: grid expansion, the command line end to end, common random numbers, summaries."""

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.proportion import proportion_confint

from jaxnav import sweep
from jaxnav.engine import stats
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import parse

TINY = ["duration_s=3", "trials=6", "chunk_size=8", "record=0"]


def test_grid_expansion_of_lists_ranges_and_groups():
    plan = parse(
        [
            "cluster_size=0.5,0.7",
            "scenario=exp1,exp4",
            "noise.latency_s=range(0,0.3,0.1)",
            "seed=3",
            "trials=10",
            "hydra.run.dir=/tmp/x",
        ]
    )
    assert plan.run_dir == "/tmp/x" and plan.fixed == ["seed=3", "trials=10"]
    assert plan.swept == ["cluster_size", "scenario", "noise.latency_s"]
    pts = plan.points()
    assert len(pts) == 2 * 2 * 3
    assert {p["scenario"] for p in pts} == {"exp1", "exp4"}
    assert sorted({float(p["noise.latency_s"]) for p in pts}) == pytest.approx([0.0, 0.1, 0.2])


def test_named_sweep_expands_to_its_overrides():
    plan = parse(["sweep=paper"])
    assert dict(plan.axes)["scenario"] == ["exp1", "exp2", "exp3", "exp4"]
    # The command line's own overrides come after the named sweep's and win.
    assert dict(parse(["sweep=paper", "noise=paper"]).axes) == {
        "scenario": ["exp1", "exp2", "exp3", "exp4"]
    }
    with pytest.raises(ConfigError, match="sweep=nope: no such sweep; known: .*paper"):
        parse(["sweep=nope"])
    with pytest.raises(ConfigError, match="takes one value"):
        parse(["trials=10,20"])


@pytest.fixture(scope="module")
def two_grids(tmp_path_factory):
    a, _ = sweep.run_sweep(
        ["duration_s=3", "trials=40", "chunk_size=32", "record=0", "cluster_size=0.5,0.6"],
        out_dir=tmp_path_factory.mktemp("a"),
    )
    b, _ = sweep.run_sweep(
        ["duration_s=3", "trials=40", "chunk_size=96", "record=0", "cluster_size=0.4,0.5,0.7"],
        out_dir=tmp_path_factory.mktemp("b"),
    )
    return a, b


@pytest.mark.slow
def test_same_trial_same_metrics_whatever_the_chunking_and_other_grid_points(two_grids, tmp_path):
    a, b = two_grids
    # One grid point alone: the other points of a grid are its padding's (GRID_POINTS).
    alone, _ = sweep.run_sweep(
        [
            "duration_s=3",
            "trials=40",
            "chunk_size=32",
            "record=0",
            "figures=false",
            "cluster_size=0.5",
        ],
        out_dir=tmp_path,
    )
    ra = a[a.cluster_size == 0.5].set_index("trial")
    metrics = [c for c in ra.columns if c not in ("cluster_size", "seed", "grid_point")]
    for rb in (b[b.cluster_size == 0.5], alone):  # alone: no cluster_size column
        pd.testing.assert_frame_equal(ra[metrics], rb.set_index("trial")[metrics], check_exact=True)


def test_grids_of_up_to_eight_points_are_one_program():
    """A sweep's grid is padded to a whole multiple of GRID_POINTS: the default job's one
    point and three cluster sizes lower to the same program (the compilation cache's key),
    nine points to another."""
    import jax

    from jaxnav.engine import batch, config, runner

    params, static = config.paper_params(4, "paper", ["duration_s=1"])
    texts = {}
    for n in (1, 3, runner.GRID_POINTS + 1):
        grid = batch.stack([params._replace(cluster_size=0.5 + 0.1 * i) for i in range(n)])
        run = runner.Runner(static, 0, False, grid, devices=jax.local_devices()[:1])
        texts[n] = run.lower(runner.LANES).as_text()
    assert texts[1] == texts[3] != texts[runner.GRID_POINTS + 1]


def test_the_warm_started_search_gives_the_same_rows_whatever_the_chunking(tmp_path):
    """``sim.centerline_search=warm``: which lanes need the full search, and in how many
    rounds, depends on the chunk's other trials; a trial's row does not (exp 3, whose
    inflection the warm search cannot always prove)."""
    args = [
        "scenario=exp3",
        "noise=paper",
        "duration_s=12",
        "trials=24",
        "record=0",
        "figures=false",
        "sim.centerline_search=warm",
    ]
    a, _ = sweep.run_sweep([*args, "chunk_size=8"], out_dir=tmp_path / "a")
    b, _ = sweep.run_sweep([*args, "chunk_size=24"], out_dir=tmp_path / "b")
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_swept_values_reach_the_rows_that_ran_with_them(tmp_path):
    res, _ = sweep.run_sweep(
        ["duration_s=6", "trials=8", "noise=none", "record=0", "noise.tracking_sigma_x_m=0.0,0.03"],
        out_dir=tmp_path,
    )
    low = res[res["noise.tracking_sigma_x_m"] == 0.0]
    high = res[res["noise.tracking_sigma_x_m"] == 0.03]
    # Same starts (common random numbers): every noisy row differs, and formations suffer.
    assert (high["rms_d2_m"].to_numpy() != low["rms_d2_m"].to_numpy()).all()
    for col in ("rms_d2_m", "rms_d3_m", "rms_beta3_rad"):
        assert high[col].mean() > 1.3 * low[col].mean(), col


def test_summary_agrees_with_an_independent_computation(two_grids):
    a, _ = two_grids
    summ = stats.summarize(a, ["cluster_size"])
    for _, row in summ.iterrows():
        g = a[a.cluster_size == row.cluster_size]
        ok = g[~(g.diverged | g.out_of_bounds)]
        k = int(g.success.sum())
        lo, hi = proportion_confint(k, len(g), method="wilson")
        assert row.n == len(g) and row.success_rate == pytest.approx(k / len(g))
        assert (row.success_lo, row.success_hi) == pytest.approx((lo, hi))
        t = ok.tracking_rms_m.dropna().to_numpy()
        assert row.tracking_rms_mean_m == pytest.approx(t.mean())
        assert row.tracking_rms_median_m == pytest.approx(np.median(t))
        assert row.tracking_rms_p95_m == pytest.approx(np.percentile(t, 95))
        assert row.rms_d3_mean_m == pytest.approx(ok.rms_d3_m.mean())
        if len(np.unique(t)) > 1:
            ci = sps.bootstrap(
                (t,), np.mean, method="percentile", rng=np.random.default_rng(0)
            ).confidence_interval
            assert row.tracking_rms_mean_lo_m == pytest.approx(ci.low, rel=0.05)
            assert row.tracking_rms_mean_hi_m == pytest.approx(ci.high, rel=0.05)


@pytest.mark.slow
def test_command_line_end_to_end(tmp_path):
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "jaxnav.sweep",
        "cluster_size=0.5,0.7",
        *TINY[:-1],
        "record=2",
        f"hydra.run.dir={out}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(out / "summary.csv")
    assert "rows done, 1 program(s) compiled" in proc.stderr  # two grid points, one program
    assert "trajectories.parquet (1 program(s) compiled)" in proc.stderr  # recorded trials
    for f in (
        "config.yaml",
        "results.parquet",
        "summary.csv",
        "summary.md",
        "sweep.log",
        "trajectories.parquet",
    ):
        assert (out / f).stat().st_size > 0, f
    res = pd.read_parquet(out / "results.parquet")
    assert len(res) == 12
    for col in (
        "cluster_size",
        "trial",
        "seed",
        "success",
        "tracking_rms_m",
        "t_acquire_s",
        "rms_d2_m",
        "rms_beta5_rad",
        "out_of_bounds",
        "diverged",
    ):
        assert col in res.columns
    summ = pd.read_csv(out / "summary.csv")
    assert list(summ.cluster_size) == [0.5, 0.7]
    traj = pd.read_parquet(out / "trajectories.parquet")
    assert len(traj) == 2 * 2 * 30  # 2 grid points x 2 recorded trials x 30 steps
    # A recorded trial is the trial of the same key in the batch: same metrics.
    for (cs, trial), g in traj.groupby(["cluster_size", "trial"]):
        row = res[(res.cluster_size == cs) & (res.trial == trial)].iloc[0]
        on = g[g.active & (g.s.cummax() == 1)]
        assert np.sqrt(np.mean(on.tracking_err_m**2)) == pytest.approx(row.tracking_rms_m, rel=1e-3)


def test_a_program_compiled_for_one_device_runs_on_another_as_its_own_compilation():
    # runner.on_device: the sweep compiles its program once and loads it onto each other
    # device; what it computes there must be what that device's own compilation computes.
    code = """
import jax, jax.numpy as jnp, numpy as np
from jax.sharding import SingleDeviceSharding
from jaxnav.engine import runner
d0, d1 = jax.local_devices()
f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) * 1.5 + x * x))
spec = lambda d: jax.ShapeDtypeStruct((1000,), np.float32, sharding=SingleDeviceSharding(d))
moved = runner.on_device(f.lower(spec(d0)).compile(), d1)
x = jax.device_put(np.linspace(0, 9, 1000, dtype=np.float32), d1)
out = moved(x)
assert out.devices() == {d1}, out.devices()
assert np.array_equal(np.asarray(out), np.asarray(f.lower(spec(d1)).compile()(x)))
"""
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr


@pytest.mark.slow
def test_one_program_is_compiled_under_its_own_lock_one_compiler_at_a_time(tmp_path):
    """``runner.one_compiler``: while one compiler holds a program's lock (on the compilation
    cache's directory), another that needs the same program waits for it, and then finds it
    in the cache; another program's lock is its own."""
    import threading

    import jax

    from jaxnav.engine import runner

    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        lowered = jax.jit(lambda x: x + 1).lower(1.0)
        other = jax.jit(lambda x: x * 2).lower(1.0)
        order = []

        def second():
            with runner.one_compiler(lowered):
                order.append("second in")

        with runner.one_compiler(lowered):
            waiting = threading.Thread(target=second)
            waiting.start()
            waiting.join(0.5)
            assert waiting.is_alive()  # held off by the first
            with runner.one_compiler(other):  # no wait for another program
                order.append("other")
            order.append("first out")
        waiting.join(10)
        assert order == ["other", "first out", "second in"]
        assert len(list((tmp_path / "locks").glob("*.lock"))) == 2
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def test_two_devices_give_the_same_results_as_one(tmp_path):
    import jax

    assert len(jax.local_devices()) == 1  # this process: one CPU device
    args = [
        "duration_s=12",
        "trials=80",
        "record=0",
        "figures=false",
        "noise=paper",
        "cluster_size=0.5,0.6",
        "chunk_size=128",
    ]
    one, _ = sweep.run_sweep(args, out_dir=tmp_path / "one")
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    proc = subprocess.run(
        [sys.executable, "-m", "jaxnav.sweep", *args, f"hydra.run.dir={tmp_path / 'two'}"],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "on 2 device(s)" in proc.stderr
    two = pd.read_parquet(tmp_path / "two" / "results.parquet")
    # Bit for bit: the bang-bang laws turn any last-bit difference into another trajectory
    # within seconds (an SPMD-partitioned program, which rounds differently, fails this).
    pd.testing.assert_frame_equal(one, two, check_exact=True)


def test_a_grid_over_model_choices_runs_each_point_with_the_program_of_a_sweep_of_it_alone():
    """``robot.saturation``, the mixed starts (``scenario.start_off_prob`` above 0),
    ``sim.metric_poses``, ``sim.uplink`` and ``scenario.stop_at_goal`` trace other code: a
    grid over them gets one program per kind, and a point with the defaults (``per_robot``,
    no mixture, true poses, no uplink, stopping at the goal) runs the program a sweep of it
    alone runs, so its rows are those of that sweep whatever the rest of the grid."""
    from jaxnav.engine import config
    from jaxnav.engine.plan import build_grid

    grid = build_grid(
        parse(
            [
                "robot.saturation=per_robot,formation",
                "scenario.start_off_prob=0,0.5",
                "sim.metric_poses=truth,tracked",
                "sim.uplink=none,readings",
                "scenario.stop_at_goal=true,false",
            ]
        )
    )
    statics, which = grid.programs
    kinds = [
        (s.saturation, s.mixed_starts, s.metric_poses, s.uplink, s.stop_at_goal) for s in statics
    ]
    assert sorted(kinds) == sorted(
        (sat, mixed, poses, up, stop)
        for sat in ("per_robot", "formation")
        for mixed in (False, True)
        for poses in ("truth", "tracked")
        for up in ("none", "readings")
        for stop in (False, True)
    )
    for point, k in zip(grid.points, which, strict=True):
        alone = config.build(config.compose([f"{key}={v}" for key, v in point.items()]))[1]
        assert statics[k] == alone, point
