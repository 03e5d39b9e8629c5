"""Statistical summaries of per-trial results, one row per grid point.

Intervals come from libraries: Wilson score intervals from statsmodels, bootstrap intervals of
the mean from scipy. Diverged and out-of-bounds trials are counted and excluded from the error
statistics. Below them, the one definition of a measured value's percentile rank among
simulated ones and of "inside" (the results contract, docs/sweeps.md); last, the paired
comparison of two results on the same trials (``paired_tests``: exact McNemar test of the
successes, paired t-test of the tracking errors), which the tuner's verdicts and
``python -m jaxnav.runs compare`` share.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
from scipy import stats as sps
from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.proportion import proportion_confint

from jaxnav.engine.columns import PRIMITIVE_ERRORS


def wilson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Wilson score interval of a proportion k / n.

    Args:
        k: the number of successes.
        n: the number of trials; 0 gives (NaN, NaN).
        alpha: one minus the interval's confidence level (0.05: a 95% interval).

    Returns:
        The interval's (lower, upper) bounds, in [0, 1].
    """
    if n == 0:
        return (np.nan, np.nan)
    lo, hi = proportion_confint(k, n, alpha=alpha, method="wilson")
    return float(lo), float(hi)


def bootstrap_mean(x: np.ndarray, seed: int = 0, n_resamples: int = 2000) -> tuple[float, float]:
    """Percentile bootstrap 95% interval of the mean of the finite values of ``x``: NaN
    for fewer than two (one value has no spread to resample), [x, x] for values all x.

    Args:
        x: (n,) the sample; its non-finite values are left out.
        seed: the resampling's seed (the same seed and sample: the same interval).
        n_resamples: the number of bootstrap resamples.

    Returns:
        The interval's (lower, upper) bounds, in the unit of ``x``.
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return (np.nan, np.nan)
    if np.all(x == x[0]):
        return (float(x[0]), float(x[0]))
    # Resample in batches of about 10^7 values, so memory stays flat with the sample size.
    r = sps.bootstrap(
        (x,),
        np.mean,
        n_resamples=n_resamples,
        confidence_level=0.95,
        method="percentile",
        rng=np.random.default_rng(seed),
        batch=max(1, int(1e7 // len(x))),
    )
    return float(r.confidence_interval.low), float(r.confidence_interval.high)


def describe(x: np.ndarray, stem: str, unit: str) -> dict:
    """Mean with its bootstrap interval, median, std and p95 of the finite values ``x``, as
    ``{stem}_mean{unit}``, ``{stem}_mean_lo{unit}``, ... (NaN when there are none).

    Args:
        x: (n,) the finite values (the caller leaves out the others).
        stem: the columns' stem, such as ``tracking_rms``.
        unit: the columns' unit suffix, such as ``_m`` (``""`` for none).

    Returns:
        Column name -> value: ``{stem}_mean{unit}``, ``{stem}_mean_lo{unit}`` and
            ``{stem}_mean_hi{unit}`` (the bootstrap interval, ``bootstrap_mean``),
            ``{stem}_median{unit}``, ``{stem}_std{unit}`` (with Bessel's correction; NaN for
            fewer than two values) and ``{stem}_p95{unit}``.
    """
    some = len(x) > 0
    lo, hi = bootstrap_mean(x)
    return {
        f"{stem}_mean{unit}": float(np.mean(x)) if some else np.nan,
        f"{stem}_mean_lo{unit}": lo,
        f"{stem}_mean_hi{unit}": hi,
        f"{stem}_median{unit}": float(np.median(x)) if some else np.nan,
        f"{stem}_std{unit}": float(np.std(x, ddof=1)) if len(x) > 1 else np.nan,
        f"{stem}_p95{unit}": float(np.percentile(x, 95)) if some else np.nan,
    }


def summarize_group(df: pd.DataFrame) -> dict:
    """Summary statistics of the trials of one grid point.

    Diverged and out-of-bounds trials are counted and left out of the error statistics;
    collapsed formations stay in them.

    Args:
        df: the point's rows of ``results.parquet``, one per trial (columns ``success``,
            ``acquired``, ``diverged``, ``out_of_bounds``, ``t_acquire_s``, the errors of
            ``jaxnav.engine.columns.PRIMITIVE_ERRORS``, ...).

    Returns:
        Summary column -> value: ``n``, the success and acquisition rates with their Wilson
            intervals, each primitive's error statistics (``describe``), the formation errors'
            means, the median acquisition time, the median time to goal of the trials that
            reached it, a mission's legs, and the counts ``n_diverged``,
            ``n_out_of_bounds``, ``n_collapsed`` and ``n_excluded``.
    """
    n = len(df)
    bad = df["diverged"].astype(bool) | df["out_of_bounds"].astype(bool)
    ok = df[~bad]
    k_succ, k_acq = int(df["success"].sum()), int(df["acquired"].sum())
    row = {"n": n, "success_rate": k_succ / n if n else np.nan}
    row["success_lo"], row["success_hi"] = wilson(k_succ, n)
    row["acquired_rate"] = k_acq / n if n else np.nan
    row["acquired_lo"], row["acquired_hi"] = wilson(k_acq, n)
    for e in PRIMITIVE_ERRORS:
        x = ok[e.column].to_numpy(float) if e.column in ok else np.array([])
        x = x[np.isfinite(x)]
        if len(x) or e.column == "tracking_rms_m":  # tracking columns always: the contract
            row.update(describe(x, e.stem, e.unit))
    for c in ok.columns:
        if c.startswith("rms_"):  # formation errors: rms_d2_m -> rms_d2_mean_m
            stem, _, unit = c.rpartition("_")
            row[f"{stem}_mean_{unit}"] = float(ok[c].mean())
    row["t_acquire_median_s"] = float(ok["t_acquire_s"].median())
    # Of the trials that reached the goal (t_goal_s is NaN for the others): the success
    # rate says how many did.
    row["t_goal_median_s"] = float(df["t_goal_s"].median())
    if "legs_done" in df:  # a mission: how far trials got, and when each leg ended
        row["legs_done_mean"] = float(df["legs_done"].mean())
        for c in (c for c in df.columns if c.startswith("t_leg")):
            row[c.replace("_s", "_median_s")] = float(df[c].median())
    row["n_diverged"] = int(df["diverged"].sum())
    row["n_out_of_bounds"] = int(df["out_of_bounds"].sum())
    # Collapsed formations fail, but their errors are the model's and stay in the statistics.
    row["n_collapsed"] = int(df["collapsed"].sum()) if "collapsed" in df else 0
    row["n_excluded"] = int(bad.sum())
    return row


def summarize(results: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """One summary row per combination of the ``by`` columns (the swept parameters).

    Args:
        results: the per-trial rows (``results.parquet``).
        by: the columns to group by, the swept parameters; empty: one row for all trials.

    Returns:
        One row per combination, in order of first appearance (NaN keys kept): the ``by``
            columns, then ``summarize_group``'s columns.
    """
    if not by:
        return pd.DataFrame([summarize_group(results)])
    rows = []
    for key, g in results.groupby(by, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(by, key, strict=True)), **summarize_group(g)})
    return pd.DataFrame(rows)


# --- A measured value in a simulated distribution: its percentile rank, and "inside" ---------
# The one definition the results contract (docs/sweeps.md) states; the paper comparison, the
# fidelity page and the calibration all use these.

RANK_KIND = "mean"  # scipy's percentileofscore: the share below, ties counted half
INSIDE = (5.0, 95.0)  # ranks inside: the central 90 % of the simulated distribution
MEAN_RANK_DRAWS = 20000  # random k-subsets when there are more than this many


def percentile_rank(values: np.ndarray, score: float) -> float:
    """Percentile rank of ``score`` among the simulated values: the percentage of them
    below it, ties counted half (``scipy.stats.percentileofscore``, kind "mean"), in
    [0, 100]; NaN when there are none.

    Args:
        values: (n,) the simulated values.
        score: the measured value, in the unit of ``values``.

    Returns:
        The rank, in [0, 100] (NaN when ``values`` is empty).
    """
    values = np.asarray(values, np.float64)
    if len(values) == 0:
        return np.nan
    return float(sps.percentileofscore(values, score, kind=RANK_KIND))


def mean_rank(
    values: np.ndarray, mean: float, k: int, draws: int = MEAN_RANK_DRAWS, seed: int = 0
) -> float:
    """Percentile rank of ``mean``, the mean of ``k`` measured trials, among the means of
    ``k`` simulated trials drawn without replacement from ``values``: like with like,
    since a mean of k trials spreads less than one trial. Every k-subset when there are at
    most ``draws`` of them (and for k = 1, where it is ``percentile_rank`` exactly);
    else ``draws`` random subsets from ``seed``, so the rank is reproducible. NaN when n < k.

    Args:
        values: (n,) the simulated trials' values.
        mean: the mean of the measured trials, in the unit of ``values``.
        k: the number of measured trials behind ``mean``.
        draws: the most k-subsets to enumerate; beyond it, this many random subsets.
        seed: the seed of the random subsets.

    Returns:
        The rank, in [0, 100] (NaN when n < k).
    """
    values = np.asarray(values, np.float64)
    n = len(values)
    if n < k:
        return np.nan
    if k == 1:  # the means of one trial are the trials
        return percentile_rank(values, mean)
    if math.comb(n, k) <= draws:
        subsets = np.array(list(itertools.combinations(range(n), k)))
    else:
        # The k smallest of n uniform keys index a uniformly random k-subset.
        keys = np.random.default_rng(seed).random((draws, n))
        subsets = np.argpartition(keys, k - 1, axis=1)[:, :k]
    return percentile_rank(values[subsets].mean(axis=1), mean)


def inside(rank: np.ndarray | float) -> np.ndarray:
    """Whether each percentile rank lies inside ``INSIDE`` (bounds included); a NaN rank
    (no simulated values) is not inside.

    Args:
        rank: (...) percentile ranks, in [0, 100] (``percentile_rank``, ``mean_rank``).

    Returns:
        (...) booleans, the same shape as ``rank``.
    """
    rank = np.asarray(rank, np.float64)
    lo, hi = INSIDE
    return (rank >= lo) & (rank <= hi)


def _kept(trials: pd.DataFrame) -> np.ndarray:
    """(n,) bool: the trials whose errors the statistics keep (neither diverged nor off the
    mat, as ``jaxnav.stats.summarize_group``)."""
    return ~(trials["diverged"].to_numpy(bool) | trials["out_of_bounds"].to_numpy(bool))


def _mean_test(diff: np.ndarray) -> tuple[float, float, float, float]:
    """Mean of the paired differences ``diff``, its 95% t interval and the two-sided p-value
    of the paired t-test of a zero mean (no interval and p = 1 with fewer than two
    differences; all equal, p = 1 when they are 0 and 0 when they are not)."""
    if len(diff) < 2:
        return (float(diff[0]), np.nan, np.nan, 1.0) if len(diff) else (np.nan,) * 3 + (1.0,)
    if np.all(diff == diff[0]):  # no spread: the t statistic is 0/0 or infinite
        return float(diff[0]), float(diff[0]), float(diff[0]), float(diff[0] == 0)
    t = sps.ttest_1samp(diff, 0.0)
    ci = t.confidence_interval(0.95)
    return float(diff.mean()), float(ci.low), float(ci.high), float(t.pvalue)


def paired_tests(start: pd.DataFrame, cand: pd.DataFrame) -> dict:
    """The two raw paired comparisons of ``cand`` with ``start`` on the same trials (rows in
    trial order), each two-sided: successes by the exact McNemar test of the paired outcomes
    (``mcnemar_p``; ``wins``/``losses``: the trials only ``cand``/only ``start`` succeeded
    in), and tracking RMS by the paired t-test of the differences ``cand - start`` over the
    trials where both have one (neither diverged nor off the mat): their mean, its 95% t
    interval (``tracking_diff_lo_m``, ``tracking_diff_hi_m``) and ``tracking_p``.

    The t-test, not the Wilcoxon signed-rank test: the criterion is the mean tracking RMS
    (what a user's mean will be), and the signed-rank test answers another question (a shift
    of the typical trial), which a candidate that tracks better in most trials and much
    worse in a few would pass. With ~200 pairs the mean's sampling distribution is close to
    normal even for the skewed differences of tracking errors; the null-rate measurement
    (``jaxnav.tune.multiplicity``) includes such a tail.

    Args:
        start: the reference's per-trial rows (``success``, ``tracking_rms_m``,
            ``diverged``, ``out_of_bounds``), in trial order.
        cand: the candidate's rows on the same trials, in the same order.

    Returns:
        ``wins``, ``losses``, ``success_diff`` ((wins - losses) / trials), ``mcnemar_p``
        (1 when no trial differs), ``tracking_diff_mean_m``, ``tracking_diff_lo_m``,
        ``tracking_diff_hi_m`` [m] and ``tracking_p``.
    """
    a, b = start["success"].to_numpy(bool), cand["success"].to_numpy(bool)
    wins, losses = int(np.sum(~a & b)), int(np.sum(a & ~b))
    table = [[np.sum(a & b), losses], [wins, np.sum(~a & ~b)]]
    p = float(mcnemar(table, exact=True).pvalue) if wins + losses else 1.0
    both = _kept(start) & _kept(cand)
    diff = cand["tracking_rms_m"].to_numpy(float) - start["tracking_rms_m"].to_numpy(float)
    mean, lo, hi, p_track = _mean_test(diff[both & np.isfinite(diff)])
    return {
        "wins": wins,
        "losses": losses,
        "success_diff": (wins - losses) / len(a),
        "mcnemar_p": p,
        "tracking_diff_mean_m": mean,
        "tracking_diff_lo_m": lo,
        "tracking_diff_hi_m": hi,
        "tracking_p": p_track,
    }
