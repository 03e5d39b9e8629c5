"""The distance between measured trials and the simulated distribution (CRPS), and the
percentile ranks the validation reports."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxnav.engine import stats


def crps(sample: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Continuous ranked probability score of measured values under the empirical
    distribution of a sample: ``mean|X - y| - sum_{i != j}|X_i - X_j| / (2 n (n - 1))``
    (the unbiased, "fair" ensemble estimator).

    Args:
        sample: (n,) simulated values, n >= 2.
        y: (m,) measured values, in ``sample``'s units.

    Returns:
        (m,) the score of each measured value, in ``sample``'s units.
    """
    x = np.sort(np.asarray(sample, np.float64))
    n = len(x)
    spread = 2.0 * np.sum((2.0 * np.arange(1, n + 1) - n - 1) * x) / (n * (n - 1))
    return np.abs(x[None, :] - np.asarray(y, np.float64)[:, None]).mean(axis=1) - 0.5 * spread


def excluded(rows: pd.DataFrame) -> pd.Series:
    """Trials that count in no error distribution: diverged, off the mat, never acquired.

    Args:
        rows: results rows (``diverged``, ``out_of_bounds`` and ``acquired`` columns).

    Returns:
        bool per row, True for an excluded trial.
    """
    return (
        rows["diverged"].astype(bool)
        | rows["out_of_bounds"].astype(bool)
        | ~rows["acquired"].astype(bool)
    )


def kind(metric: str) -> str:
    """The loss's groups: tracking, formation, and each other metric on its own.

    Args:
        metric: a target's metric (a results column, ``METRICS``).

    Returns:
        ``tracking`` for ``tracking_rms_m``, ``formation`` for ``rms_*``, else ``metric``.
    """
    return (
        "tracking"
        if metric == "tracking_rms_m"
        else "formation"
        if metric.startswith("rms_")
        else metric
    )


def loss(sim: pd.DataFrame, targets: pd.DataFrame, w_fail: float) -> float:
    """The calibration loss of one candidate's simulated trials against the targets (see
    the ``jaxnav.calibrate`` docstring): the mean over kinds (``kind``) of the mean relative
    CRPS of their measured values, plus ``w_fail`` times the failing fraction of simulated
    trials (``excluded``, or goal not reached), averaged over the scenarios.

    Args:
        sim: one candidate's results rows with a ``scenario`` column.
        targets: the measured values (``scenario``, ``metric``, ``value`` columns).
        w_fail: weight of the failing fraction.

    Returns:
        the loss; inf when a scored metric has fewer than two usable simulated trials.
    """
    terms: dict[str, list] = {}
    fails = []
    for scn, tg in targets.groupby("scenario", sort=False):
        rows = sim[sim["scenario"] == scn]
        bad = excluded(rows)
        fails.append(float((bad | ~rows["goal_reached"].astype(bool)).mean()))
        for metric, t in tg.groupby("metric", sort=False):
            x = rows.loc[~bad, metric].to_numpy(np.float64)
            x = x[np.isfinite(x)]
            if len(x) < 2:
                return np.inf
            scale = max(float(t["value"].mean()), 1e-12)
            terms.setdefault(kind(metric), []).append(crps(x, t["value"].to_numpy()) / scale)
    return float(
        np.mean([np.concatenate(v).mean() for v in terms.values()]) + w_fail * np.mean(fails)
    )


def percentile_ranks(sim: pd.DataFrame, targets: pd.DataFrame) -> np.ndarray:
    """Each target value's percentile rank (``jaxnav.engine.stats.percentile_rank``:
    0-100, ties half) among the usable simulated trials of its scenario and metric. Each
    target is one measured trial, so single trials are its like.

    Args:
        sim: results rows with a ``scenario`` column.
        targets: the measured values (``scenario``, ``metric``, ``value`` columns).

    Returns:
        (len(targets),) ranks in [0, 100], NaN where no usable simulated trial is left.
    """
    out = np.full(len(targets), np.nan)
    for i, (scn, metric, y) in enumerate(
        targets[["scenario", "metric", "value"]].itertuples(index=False)
    ):
        rows = sim[sim["scenario"] == scn]
        x = rows.loc[~excluded(rows), metric].to_numpy(np.float64)
        x = x[np.isfinite(x)]
        out[i] = stats.percentile_rank(x, y)
    return out
