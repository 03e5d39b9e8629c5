"""Candidates in the exact simulator: their per-trial results on held-out trials, and the
paired verdict against the start, the candidates one family of comparisons (Holm)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from statsmodels.stats.multitest import multipletests

from jaxnav.engine import batch, stats
from jaxnav.engine.stats import paired_tests
from jaxnav.model import rollout
from jaxnav.model.rollout import Params
from jaxnav.tune.objective import Weights, with_values
from jaxnav.tune.settings import TuneConfig


@functools.partial(jax.jit, static_argnames=("names", "static"))
def exact_results(
    thetas: jax.Array, keys: jax.Array, base: Params, names: tuple[str, ...], static: rollout.Static
) -> dict[str, jax.Array]:
    """Per-trial metrics (``jaxnav.rollout.results``) of candidates ``thetas`` (P, k)
    [natural units] on trials ``keys`` (B,), the same trials for every candidate, in the
    exact simulator (smooth_tau = 0); each value (P, B). One batch of P x B trials, compiled
    once per ``names`` and ``static`` (static arguments of ``jax.jit``).

    Args:
        thetas: (P, k) the candidates' values of the tuned parameters [natural units].
        keys: (B,) the trials' keys.
        base: the parameters the tuned ones are set in (``with_values``).
        names: the tuned parameters, in the columns' order of ``thetas``.
        static: the simulation's static settings.

    Returns:
        Metric name -> (P, B) values, candidate by trial.
    """
    n_cand, n_trials = thetas.shape[0], keys.shape[0]
    params = jax.vmap(lambda th: with_values(base, names, th, 0.0))(thetas)
    flat = jax.tree.map(lambda x: jnp.repeat(x, n_trials, axis=0), params)
    res, _, _ = batch.simulate(flat, keys[jnp.tile(jnp.arange(n_trials), n_cand)], static)
    return jax.tree.map(lambda x: x.reshape(n_cand, n_trials), res)


def exact_objective(res: dict[str, np.ndarray], horizon_s: float, w: Weights) -> np.ndarray:
    """The objective's exact counterpart per trial (same shape as ``res``'s values): tracking
    RMS [m] (the final cluster size when there is none) + ``w_time`` x time to goal / horizon
    (1 when never reached) + ``w_fail`` x (1 - success).

    Args:
        res: per-trial metrics (``exact_results``): ``tracking_rms_m``,
            ``cluster_size_final_m``, ``t_goal_s`` and ``success``, all of one shape.
        horizon_s: the trials' horizon [s] (``n_steps`` x ``dt_s``).
        w: the weights (``w_time``, ``w_fail`` [m]; the widths are not used).

    Returns:
        The objective of each trial [m].
    """
    track = np.where(
        np.isfinite(res["tracking_rms_m"]), res["tracking_rms_m"], res["cluster_size_final_m"]
    )
    t_goal = np.asarray(res["t_goal_s"], np.float64)
    time_frac = np.where(np.isfinite(t_goal), t_goal / horizon_s, 1.0)
    fail = 1.0 - np.asarray(res["success"], np.float64)
    return track + w.w_time * time_frac + w.w_fail * fail


def _label(t: dict, alpha: float) -> tuple[str, bool]:
    """The verdict of one candidate's ``paired_tests`` ``t`` with its adjusted p-values
    (``mcnemar_p_holm``, ``tracking_p_holm``): "better" on an adjusted p, "worse" (and the
    guard that the tracking is not significantly higher) on a raw one."""
    higher = t["tracking_diff_mean_m"] > 0 and t["tracking_p"] < alpha
    if t["wins"] > t["losses"] and t["mcnemar_p_holm"] < alpha and not higher:
        return "better: more successes", True
    if t["wins"] >= t["losses"] and t["tracking_diff_mean_m"] < 0 and t["tracking_p_holm"] < alpha:
        return "better: lower tracking RMS", True
    if t["losses"] > t["wins"] and t["mcnemar_p"] < alpha:
        return "worse: fewer successes", False
    if higher:
        return "worse: higher tracking RMS", False
    return "not better", False


def family_verdicts(
    start: pd.DataFrame, cands: list[pd.DataFrame], alpha: float = 0.05, holm: bool = True
) -> list[dict]:
    """Which of the candidates ``cands`` are better than ``start``, on the same trials (rows
    in trial order), as one family of comparisons: each candidate's ``paired_tests`` and
    verdict (``better``, ``verdict``), its p-values raw and Holm-adjusted
    (``mcnemar_p_holm``, ``tracking_p_holm``).

    Better: a success rate significantly higher with a tracking RMS not significantly
    higher; or a success rate at least the start's with a tracking RMS significantly lower.
    A candidate with fewer successes is never better. Significant for "better" means a
    Holm-adjusted p < ``alpha`` (statsmodels' ``multipletests``) over the family of every
    route to "better" of every candidate: 2 x len(cands) two-sided p-values (McNemar and
    tracking for each). The chance that any candidate of the family is called better when
    none is (the family-wise error) is then at most ``alpha``, whatever the dependence
    between the comparisons (the McNemar test is exact; the t-test's level holds as far as
    the mean difference is near normal); each comparison at ``alpha`` alone allows up to
    about the sum over the family.

    The "worse" labels ("worse: fewer successes", "worse: higher tracking RMS", from the raw
    p < ``alpha``), and the guard that a candidate better by its successes does not track
    significantly worse, are per comparison, not corrected: they are warnings that select
    nothing, where a false alarm costs nothing and a missed one hides a regression.
    ``holm=False`` adjusts nothing (each comparison at ``alpha`` alone), to measure what the
    correction does (``jaxnav.tune.multiplicity``).

    Args:
        start: the start's per-trial rows (the columns ``paired_tests`` reads).
        cands: each candidate's rows on the same trials.
        alpha: the significance level (family-wise for "better").
        holm: Holm-adjust the "better" p-values over the family; False: none.

    Returns:
        One dict per candidate, in order: ``better`` (bool), ``verdict`` (its label), the
        ``paired_tests`` entries, ``mcnemar_p_holm`` and ``tracking_p_holm`` (the raw
        p-values when ``holm`` is False).
    """
    return pair_verdicts([(start, c) for c in cands], alpha, holm)


def pair_verdicts(
    pairs: list[tuple[pd.DataFrame, pd.DataFrame]], alpha: float = 0.05, holm: bool = True
) -> list[dict]:
    """``family_verdicts`` of pairs (reference, candidate), each on its own trials: the
    family of every pair's two routes to "better" (a learned policy against the paper's law
    in each of several scenarios, ``jaxnav.learn``).

    Args:
        pairs: (reference rows, candidate rows), each pair on trials of its own, rows in
            trial order.
        alpha: the significance level.
        holm: Holm-adjust the 2 x len(pairs) p-values as one family; False: none.

    Returns:
        One verdict dict per pair, as ``family_verdicts``'s.
    """
    tests = [paired_tests(start, c) for start, c in pairs]
    raw = np.array([[t["mcnemar_p"], t["tracking_p"]] for t in tests]).reshape(-1)
    adj = multipletests(raw, alpha, method="holm")[1] if holm and len(raw) else raw
    out = []
    for t, (p_s, p_t) in zip(tests, adj.reshape(-1, 2), strict=True):
        t = {**t, "mcnemar_p_holm": float(p_s), "tracking_p_holm": float(p_t)}
        verdict, better = _label(t, alpha)
        out.append({"better": better, "verdict": verdict, **t})
    return out


def paired_verdict(start: pd.DataFrame, cand: pd.DataFrame, alpha: float = 0.05) -> dict:
    """Is ``cand`` better than ``start``, on the same trials (rows in trial order)? The
    verdict of ``family_verdicts`` for a family of this one candidate (its two routes
    to "better" Holm-adjusted together).

    Args:
        start: the start's per-trial rows.
        cand: the candidate's rows on the same trials.
        alpha: the significance level.

    Returns:
        The candidate's verdict dict (``family_verdicts``).
    """
    return family_verdicts(start, [cand], alpha)[0]


VALIDATION_COLUMNS = [
    "candidate",
    "n",
    "success_rate",
    "success_lo",
    "success_hi",
    "tracking_rms_mean_m",
    "tracking_rms_mean_lo_m",
    "tracking_rms_mean_hi_m",
    "tracking_rms_median_m",
    "t_goal_median_s",
    "n_out_of_bounds",
    "n_collapsed",
    "mcnemar_p",
    "mcnemar_p_holm",
    "tracking_p",
    "tracking_p_holm",
    "verdict",
    "chosen",
]


def chosen_row(table: pd.DataFrame) -> int:
    """The row of ``table`` (one per candidate, row 0 the start) to return: among those
    ``better`` the one with the highest ``success_rate``, then the lowest
    ``tracking_rms_mean_m``; 0 (the start) when none is.

    Args:
        table: the validation table, a default integer index, a bool ``better`` column.

    Returns:
        The chosen row's index.
    """
    better = table[table["better"]]
    if better.empty:
        return 0
    ranked = better.sort_values(["success_rate", "tracking_rms_mean_m"], ascending=[False, True])
    return int(ranked.index[0])


def validate_candidates(
    thetas: np.ndarray,
    labels: list[str],
    params: Params,
    names: tuple[str, ...],
    static: rollout.Static,
    tc: TuneConfig,
) -> tuple[pd.DataFrame, pd.DataFrame, int]:
    """Candidates ``thetas`` (P, k), row 0 the start, on the held-out trials (the sweep's
    keys ``fold_in(key(tune.validation_seed), trial)``, the same for every candidate) in the
    exact simulator ``params``/``static``. Returns the per-trial rows (a ``candidate``
    column), one summary row per candidate with its verdict against the start
    (``family_verdicts``: the P - 1 candidates one family, Holm-adjusted), and the row
    of the chosen one (``chosen_row``).

    Args:
        thetas: (P, k) the candidates' values [natural units], row 0 the start.
        labels: (P,) their names in the tables (``start`` first).
        params: the exact simulator's parameters the tuned ones are set in.
        names: the tuned parameters, in the columns' order of ``thetas``.
        static: the exact simulator's static settings.
        tc: the tuner's settings (``validation_seed``, ``validation_trials``).

    Returns:
        The per-trial rows of every candidate, the summary table (``VALIDATION_COLUMNS``
        first, then the rest, the parameters' values among them) and the chosen row.
    """
    keys = batch.trial_keys(tc.validation_seed, np.arange(tc.validation_trials))
    res = {
        k: np.asarray(v)
        for k, v in exact_results(
            jnp.asarray(thetas, jnp.float32), keys, params, names, static
        ).items()
    }
    trials = [
        pd.DataFrame({k: v[i] for k, v in res.items()}).assign(
            candidate=label, trial=np.arange(tc.validation_trials)
        )
        for i, label in enumerate(labels)
    ]
    verdicts = [{"better": False, "verdict": "start"}, *family_verdicts(trials[0], trials[1:])]
    rows = [
        {
            "candidate": labels[i],
            **stats.summarize_group(df),
            **verdict,
            **dict(zip(names, np.asarray(thetas[i], float).tolist(), strict=True)),
        }
        for i, (df, verdict) in enumerate(zip(trials, verdicts, strict=True))
    ]
    table = pd.DataFrame(rows)
    chosen = chosen_row(table)
    table["chosen"] = table.index == chosen
    table = table[
        [c for c in VALIDATION_COLUMNS if c in table]
        + [c for c in table if c not in VALIDATION_COLUMNS]
    ]
    return pd.concat(trials, ignore_index=True), table, chosen


def kept_iterations(n_iterations: int, k: int) -> list[int]:
    """``k`` evenly spaced iterations in 1..n_iterations (the last included): the iterates
    kept as candidates, each the parameters after that many steps.

    Rounded to integers, repeats dropped: with ``k > n_iterations`` fewer than ``k`` come
    back. Never iteration 0: the start is validated beside the candidates anyway, and a
    CMA-ES run has no generation before its first.

    Args:
        n_iterations: the steps taken (``tune.iterations``).
        k: how many to keep (``tune.candidates``).

    Returns:
        The iterations, sorted.
    """
    return sorted({max(1, int(round(x))) for x in np.linspace(0, n_iterations, k + 1)[1:]})
