"""Candidates in the exact simulator: their per-trial results on held-out trials, and the
paired verdict against the start."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from statsmodels.stats.contingency_tables import mcnemar

from jaxnav.engine import batch, stats
from jaxnav.model import rollout
from jaxnav.model.rollout import Params
from jaxnav.tune.objective import Weights, with_values
from jaxnav.tune.settings import TuneConfig


@functools.partial(jax.jit, static_argnames=("names", "static"))
def exact_results(
    thetas: jax.Array, keys: jax.Array, base: Params, names: tuple[str, ...], static: rollout.Static
) -> dict[str, jax.Array]:
    """Per-trial metrics (:func:`jaxnav.rollout.results`) of candidates ``thetas`` (P, k)
    [natural units] on trials ``keys`` (B,), the same trials for every candidate, in the
    exact simulator (smooth_tau = 0); each value (P, B). One batch of P x B trials."""
    n_cand, n_trials = thetas.shape[0], keys.shape[0]
    params = jax.vmap(lambda th: with_values(base, names, th, 0.0))(thetas)
    flat = jax.tree.map(lambda x: jnp.repeat(x, n_trials, axis=0), params)
    res, _, _ = batch.simulate(flat, keys[jnp.tile(jnp.arange(n_trials), n_cand)], static)
    return jax.tree.map(lambda x: x.reshape(n_cand, n_trials), res)


def exact_objective(res: dict[str, np.ndarray], horizon_s: float, w: Weights) -> np.ndarray:
    """The objective's exact counterpart per trial (same shape as ``res``'s values): tracking
    RMS [m] (the cluster size when there is none) + ``w_time`` x time to goal / horizon (1
    when never reached) + ``w_fail`` x (1 - success)."""
    track = np.where(
        np.isfinite(res["tracking_rms_m"]), res["tracking_rms_m"], res["cluster_size_final_m"]
    )
    t_goal = np.asarray(res["t_goal_s"], np.float64)
    time_frac = np.where(np.isfinite(t_goal), t_goal / horizon_s, 1.0)
    fail = 1.0 - np.asarray(res["success"], np.float64)
    return track + w.w_time * time_frac + w.w_fail * fail


def _kept(trials: pd.DataFrame) -> np.ndarray:
    """(n,) bool: the trials whose errors the statistics keep (neither diverged nor off the
    mat, as :func:`jaxnav.stats.summarize_group`)."""
    return ~(trials["diverged"].to_numpy(bool) | trials["out_of_bounds"].to_numpy(bool))


def paired_verdict(start: pd.DataFrame, cand: pd.DataFrame, alpha: float = 0.05) -> dict:
    """Is ``cand`` better than ``start``, on the same trials (rows in trial order)?

    Better: a success rate significantly higher (exact McNemar test of the paired outcomes,
    p < alpha) with a tracking RMS not significantly higher; or a success rate at least the
    start's with a tracking RMS significantly lower. The tracking RMS is compared by the
    paired differences over the trials where both have one (neither diverged nor off the
    mat): significant when their bootstrap 95% interval of the mean excludes 0.
    """
    a, b = start["success"].to_numpy(bool), cand["success"].to_numpy(bool)
    table = [[np.sum(a & b), np.sum(a & ~b)], [np.sum(~a & b), np.sum(~a & ~b)]]
    p = float(mcnemar(table, exact=True).pvalue) if table[0][1] + table[1][0] else 1.0
    both = _kept(start) & _kept(cand)
    diff = cand["tracking_rms_m"].to_numpy(float) - start["tracking_rms_m"].to_numpy(float)
    diff = diff[both & np.isfinite(diff)]
    mean = float(diff.mean()) if len(diff) else np.nan
    lo, hi = stats.bootstrap_mean(diff) if len(diff) else (np.nan, np.nan)
    more, fewer = int(np.sum(~a & b)), int(np.sum(a & ~b))
    if more > fewer and p < alpha and not lo > 0:
        verdict, better = "better: more successes", True
    elif more >= fewer and hi < 0:
        verdict, better = "better: lower tracking RMS", True
    elif fewer > more and p < alpha:
        verdict, better = "worse: fewer successes", False
    elif lo > 0:
        verdict, better = "worse: higher tracking RMS", False
    else:
        verdict, better = "not better", False
    return {
        "better": better,
        "verdict": verdict,
        "success_diff": (more - fewer) / len(a),
        "mcnemar_p": p,
        "tracking_diff_mean_m": mean,
        "tracking_diff_lo_m": lo,
        "tracking_diff_hi_m": hi,
    }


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
    "verdict",
    "chosen",
]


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
    column), one summary row per candidate with its :func:`paired_verdict` against the
    start, and the row of the chosen one: among those better than the start the one with
    the most successes, then the lowest tracking RMS mean; the start when none is."""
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
    rows = []
    for i, df in enumerate(trials):
        verdict = {"better": False, "verdict": "start"} if i == 0 else paired_verdict(trials[0], df)
        rows.append(
            {
                "candidate": labels[i],
                **stats.summarize_group(df),
                "t_goal_median_s": float(df["t_goal_s"].median()),
                **verdict,
                **dict(zip(names, np.asarray(thetas[i], float).tolist(), strict=True)),
            }
        )
    table = pd.DataFrame(rows)
    better = table.index[table["better"]]
    chosen = 0
    if len(better):
        chosen = int(
            table.loc[better]
            .sort_values(["success_rate", "tracking_rms_mean_m"], ascending=[False, True])
            .index[0]
        )
    table["chosen"] = table.index == chosen
    table = table[
        [c for c in VALIDATION_COLUMNS if c in table]
        + [c for c in table if c not in VALIDATION_COLUMNS]
    ]
    return pd.concat(trials, ignore_index=True), table, chosen


def kept_iterations(n_iterations: int, k: int) -> list[int]:
    """``k`` evenly spaced iterations in 1..n_iterations (the last included): the iterates
    kept as candidates, each the parameters after that many steps."""
    return sorted({int(round(x)) for x in np.linspace(0, n_iterations, k + 1)[1:]})
