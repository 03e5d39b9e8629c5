"""The one definition of a measured value's percentile rank among simulated ones, of the rank
of a mean of k measured trials among simulated means of k, and of "inside"
(jaxnav.engine.stats), against brute force; and the paper comparison and the calibration
using them alike."""

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from jaxnav import calibrate
from jaxnav.analysis import calibration_docs, paper
from jaxnav.engine import stats


def brute_rank(values, score):
    """Percentage of ``values`` below ``score``, ties counted half."""
    values = np.asarray(values)
    return 100 * (np.mean(values < score) + 0.5 * np.mean(values == score))


def brute_mean_rank(values, mean, k):
    """The rank of ``mean`` among the means of every k-subset of ``values``."""
    return brute_rank([np.mean(s) for s in itertools.combinations(values, k)], mean)


def test_the_rank_is_the_share_below_with_ties_half():
    v = np.array([1.0, 2.0, 2.0, 3.0, 5.0])
    assert stats.percentile_rank(v, 2.0) == pytest.approx(100 * (1 + 2 / 2) / 5)
    assert stats.percentile_rank(v, 0.0) == 0 and stats.percentile_rank(v, 9.0) == 100
    assert np.isnan(stats.percentile_rank([], 1.0))


def test_the_mean_rank_against_every_subset_and_against_random_ones():
    rng = np.random.default_rng(3)
    v = np.round(rng.normal(0.0, 1.0, 9), 1)  # rounded: tied means occur
    for k, mean in ((2, 0.3), (3, -0.2), (5, 0.45)):
        assert stats.mean_rank(v, mean, k) == pytest.approx(brute_mean_rank(v, mean, k))
    # More subsets than draws: random ones, near the exact rank and the same every time.
    w = rng.normal(0.0, 1.0, 14)  # 2002 subsets of five
    score = w.mean() + 0.6 * w.std()
    exact = brute_mean_rank(w, score, 5)
    drawn = stats.mean_rank(w, score, 5, draws=1500)
    assert math.comb(14, 5) > 1500 and abs(drawn - exact) < 4
    assert stats.mean_rank(w, score, 5, draws=1500) == drawn
    # A mean of five spreads less than one trial: the same score ranks further out.
    assert exact > stats.percentile_rank(w, score) + 10


def test_the_mean_rank_of_one_trial_is_the_plain_rank_and_needs_k_trials():
    v = np.random.default_rng(0).normal(size=50)
    for score in (-1.0, 0.1, v[7]):
        assert stats.mean_rank(v, score, 1, draws=10) == stats.percentile_rank(v, score)
    assert np.isnan(stats.mean_rank(v[:4], 0.0, 5))


def test_inside_is_the_central_ninety_percent_bounds_included():
    assert stats.INSIDE == (5.0, 95.0)
    np.testing.assert_array_equal(
        stats.inside([0, 4.99, 5, 50, 95, 95.01, 100, np.nan]),
        [False, False, True, True, True, False, False, False],
    )


def synthetic_results(n: int, seed: int = 0) -> pd.DataFrame:
    """A sweep=paper-like results frame of one noise condition, n trials per experiment,
    every metric drawn around the paper's value (tracking: a spread of 15 % of it)."""
    rng = np.random.default_rng(seed)
    table = paper.paper_table()
    rows = []
    for exp in paper.EXPERIMENTS:
        ref = table[table.experiment == exp].set_index("quantity")["paper"]
        frame = {"scenario": exp, "noise": "paper", "trial": np.arange(n)}
        for q in paper.QUANTITIES:
            centre = ref[q.name] / q.scale
            frame[q.metric] = centre * rng.normal(0.93, 0.15, n)
        rows.append(pd.DataFrame(frame))
    out = pd.concat(rows, ignore_index=True)
    out = out.assign(diverged=False, out_of_bounds=False, acquired=True, success=True)
    return out.assign(
        goal_reached=True, t_goal_s=30.0, t_reach_s=25.0, final_x_m=0.0, final_y_m=0.0
    )


def test_the_papers_tracking_mean_is_ranked_among_simulated_means_of_five():
    """Formation errors (one trial) among single trials; the tracking mean of five among the
    means of every five of the 20 simulated trials, which ranks it far higher."""
    results = synthetic_results(20)
    long = paper.distributions(results).set_index(["experiment", "quantity"])
    ref = paper.paper_table().set_index(["experiment", "quantity"])["paper"]
    for exp in paper.EXPERIMENTS:
        sim = results[results.scenario == exp]
        v, mean = sim["tracking_rms_m"].to_numpy() * 1e3, ref[(exp, "tracking RMS")]
        rank = long.loc[(exp, "tracking RMS"), "percentile"]
        assert rank == pytest.approx(brute_mean_rank(v, mean, 5))
        assert rank > brute_rank(v, mean) + 10  # clearly not the single-trial rank
        d4 = long.loc[(exp, "d4"), "percentile"]
        assert d4 == pytest.approx(brute_rank(sim["rms_d4_m"], ref[(exp, "d4")]))


def test_the_paper_comparison_and_the_calibration_share_one_inside(monkeypatch):
    """Move the one definition of inside: the paper comparison, the calibration's validation
    and the calibration page's counts all follow it."""
    results = synthetic_results(40, seed=1)
    targets = calibrate.paper_targets()
    rank = calibrate.percentile_ranks(results, targets)
    monkeypatch.setattr(stats, "INSIDE", (20.0, 80.0))
    narrow = (rank >= 20) & (rank <= 80)
    track = (targets.metric == "tracking_rms_m").to_numpy()
    assert narrow[track].sum() != ((rank >= 5) & (rank <= 95))[track].sum()  # it matters here

    long = paper.distributions(results)
    np.testing.assert_array_equal(long["inside"], (long.percentile >= 20) & (long.percentile <= 80))
    val = calibrate.validation_table(targets, results, results, None)
    np.testing.assert_array_equal(val["inside_start"], narrow)
    scores = calibration_docs.target_scores(results).iloc[0]
    assert scores["tracking inside (of 20)"] == narrow[track].sum()
    form = targets.metric.str.startswith("rms_").to_numpy()
    assert scores["formation inside (of 28)"] == narrow[form].sum()
