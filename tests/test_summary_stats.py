"""The per-point summary's intervals where they are degenerate: undefined for one trial,
a point for trials that all agree; otherwise the bootstrap's, against scipy's."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from jaxnav.engine import stats


def _trials(tracking):
    n = len(tracking)
    return pd.DataFrame(
        {
            "success": [True] * n,
            "acquired": [True] * n,
            "diverged": [False] * n,
            "out_of_bounds": [False] * n,
            "tracking_rms_m": tracking,
            "t_acquire_s": [1.0] * n,
            "t_goal_s": [30.0] * n,
        }
    )


def test_one_trial_has_no_interval():
    row = stats.summarize_group(_trials([0.07]))
    assert row["tracking_rms_mean_m"] == 0.07
    assert np.isnan(row["tracking_rms_mean_lo_m"]) and np.isnan(row["tracking_rms_mean_hi_m"])
    assert np.isnan(row["tracking_rms_std_m"])
    assert np.isnan(stats.bootstrap_mean(np.array([0.07, np.nan]))).all()


def test_the_time_to_goal_is_the_median_of_the_trials_that_reached_it():
    df = _trials([0.05, 0.06, 0.07, 0.08]).assign(t_goal_s=[12.0, np.nan, 40.0, 20.0])
    assert stats.summarize_group(df)["t_goal_median_s"] == 20.0  # of 12, 20, 40
    none = stats.summarize_group(df.assign(t_goal_s=np.nan))
    assert np.isnan(none["t_goal_median_s"])


def test_equal_trials_have_a_point_interval_and_others_scipys():
    assert stats.bootstrap_mean(np.full(5, 0.07)) == (0.07, 0.07)
    x = np.random.default_rng(0).normal(size=40)
    expected = sps.bootstrap(
        (x,), np.mean, n_resamples=2000, method="percentile", rng=np.random.default_rng(0)
    ).confidence_interval
    assert stats.bootstrap_mean(x) == pytest.approx((expected.low, expected.high))
