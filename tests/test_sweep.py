"""The sweep: grid expansion, the command line end to end, common random numbers, summaries."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.proportion import proportion_confint

from jaxnav import stats, sweep

TINY = ["duration_s=4", "trials=6", "chunk_size=8"]


def test_grid_expansion_of_lists_ranges_and_groups():
    runner, fixed, axes, run_dir = sweep.parse(
        ["cluster_size=0.5,0.7", "scenario=exp1,exp4", "noise.latency_s=range(0,0.3,0.1)",
         "seed=3", "trials=10", "hydra.run.dir=/tmp/x"])
    assert runner["trials"] == 10 and run_dir == "/tmp/x" and fixed == ["seed=3"]
    keys = [k for k, _ in axes]
    assert keys == ["cluster_size", "scenario", "noise.latency_s"]
    pts = sweep.grid(axes)
    assert len(pts) == 2 * 2 * 3
    assert {p["scenario"] for p in pts} == {"exp1", "exp4"}
    assert sorted({float(p["noise.latency_s"]) for p in pts}) == pytest.approx([0.0, 0.1, 0.2])


def test_named_sweep_expands_to_its_overrides():
    _, _, axes, _ = sweep.parse(["sweep=paper"])
    assert dict(axes)["scenario"] == ["exp1", "exp2", "exp3", "exp4"]
    with pytest.raises(SystemExit, match="known sweeps"):
        sweep.parse(["sweep=nope"])


@pytest.fixture(scope="module")
def two_grids(tmp_path_factory):
    a, _ = sweep.run_sweep(["duration_s=4", "trials=40", "chunk_size=32",
                            "cluster_size=0.5,0.6"], out_dir=tmp_path_factory.mktemp("a"))
    b, _ = sweep.run_sweep(["duration_s=4", "trials=40", "chunk_size=96",
                            "cluster_size=0.4,0.5,0.7"], out_dir=tmp_path_factory.mktemp("b"))
    return a, b


def test_same_trial_same_metrics_whatever_the_chunking_and_other_grid_points(two_grids):
    a, b = two_grids
    ra = a[a.cluster_size == 0.5].set_index("trial")
    rb = b[b.cluster_size == 0.5].set_index("trial")
    metrics = [c for c in ra.columns if c not in ("cluster_size", "seed")]
    pd.testing.assert_frame_equal(ra[metrics], rb[metrics], check_exact=True)


def test_swept_values_reach_the_rows_that_ran_with_them(tmp_path):
    res, _ = sweep.run_sweep(["duration_s=6", "trials=8", "noise=none",
                              "noise.tracking_sigma_x_m=0.0,0.03"], out_dir=tmp_path)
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
            ci = sps.bootstrap((t,), np.mean, method="percentile",
                               rng=np.random.default_rng(0)).confidence_interval
            assert row.tracking_rms_mean_lo_m == pytest.approx(ci.low, rel=0.05)
            assert row.tracking_rms_mean_hi_m == pytest.approx(ci.high, rel=0.05)


def test_command_line_end_to_end(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "jaxnav.sweep", "cluster_size=0.5,0.7", *TINY,
           f"hydra.run.dir={out}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(out / "summary.csv")
    assert "1 compilation(s)" in proc.stderr
    for f in ("config.yaml", "results.parquet", "summary.csv", "summary.md", "sweep.log"):
        assert (out / f).stat().st_size > 0, f
    res = pd.read_parquet(out / "results.parquet")
    assert len(res) == 12
    for col in ("cluster_size", "trial", "seed", "success", "tracking_rms_m", "t_acquire_s",
                "rms_d2_m", "rms_beta5_rad", "out_of_bounds", "diverged"):
        assert col in res.columns
    summ = pd.read_csv(out / "summary.csv")
    assert list(summ.cluster_size) == [0.5, 0.7]
