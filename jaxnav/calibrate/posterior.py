"""A posterior, not only a point: ``python -m jaxnav.calibrate calibrate.method=abc``.

Rejection approximate Bayesian computation on the fit's own distance: ``abc_samples``
parameter sets from the prior, uniform on the ranges (a scrambled Sobol sequence,
``scipy.stats.qmc``: the box covered evenly), each run on the fit's trials (the same keys
for every set, as in the search) and scored by the fit's loss (the CRPS of ``distance``);
the ``abc_accept`` fraction with the smallest loss is the posterior sample (the tolerance is
that quantile of the loss). From it:

- ``shrinkage``: which parameters the data pin down, each one's posterior 5-95 % interval
  against its prior's (``PINNED``: the interval at most half as wide), and which they leave
  free;
- ``predictive``: each target value's percentile rank in the posterior predictive
  distribution (the accepted sets' simulated trials pooled), and the best rank any set of
  the prior reaches: a value that no set within the ranges puts inside
  ``jaxnav.engine.stats.INSIDE`` is one the model cannot reach there (misspecification,
  not a matter of the fit).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd
from scipy.stats import qmc

from jaxnav.calibrate.distance import percentile_ranks
from jaxnav.engine import stats

# A parameter is pinned when its posterior 5-95 % interval is at most this fraction of its
# prior's.
PINNED = 0.5


def prior_sample(lo: np.ndarray, hi: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` parameter sets uniform on the box [lo, hi] (scrambled Sobol points).

    Args:
        lo: (D,) each parameter's lower bound.
        hi: (D,) its upper bound.
        n: the number of sets.
        seed: the scrambling's seed.

    Returns:
        (n, D) the sets.
    """
    sobol = qmc.Sobol(len(lo), scramble=True, seed=seed)
    # Sobol points are balanced in blocks of powers of two; n need not be one.
    return qmc.scale(sobol.random(1 << max(0, int(np.ceil(np.log2(n)))))[:n], lo, hi)


def rows_of(run: Callable[[np.ndarray], pd.DataFrame], X: np.ndarray, batch: int) -> pd.DataFrame:
    """Every set of ``X`` run, ``batch`` sets at a time.

    Args:
        run: (P, D) sets, P at most ``batch`` -> their results rows, ``candidate`` the row
            of the set (``jaxnav.calibrate.Batch.run``).
        X: (n, D) the sets.
        batch: sets per run.

    Returns:
        Every set's rows, ``candidate`` its row of ``X``.
    """
    return pd.concat(
        [
            run(X[a : a + batch]).assign(candidate=lambda d, a=a: d.candidate + a)
            for a in range(0, len(X), batch)
        ],
        ignore_index=True,
    )


def evaluate(
    run: Callable[[np.ndarray], pd.DataFrame],
    score: Callable[[pd.DataFrame], float],
    X: np.ndarray,
    batch: int,
) -> tuple[np.ndarray, pd.DataFrame]:
    """Every set of ``X`` run (``rows_of``) and scored.

    Args:
        run: as ``rows_of``'s (on the fit's trials).
        score: one set's rows -> its loss.
        X: (n, D) the sets.
        batch: sets per run.

    Returns:
        (n,) the losses, and every set's rows, ``candidate`` its row of ``X``.
    """
    rows = rows_of(run, X, batch)
    return np.array([score(rows[rows.candidate == i]) for i in range(len(X))]), rows


def accepted(losses: np.ndarray, accept: float) -> np.ndarray:
    """The sets whose loss is within the ``accept`` quantile (at least one; a NaN loss never).

    Args:
        losses: (n,) each set's loss.
        accept: the fraction to accept, in (0, 1].

    Returns:
        (n,) bool.
    """
    finite = np.isfinite(losses)
    k = max(1, int(round(accept * finite.sum())))
    order = np.argsort(np.where(finite, losses, np.inf), kind="stable")
    keep = np.zeros(len(losses), bool)
    keep[order[:k]] = True
    return keep & finite


def shrinkage(
    X: np.ndarray, keep: np.ndarray, names: list[str], lo: np.ndarray, hi: np.ndarray
) -> pd.DataFrame:
    """Each parameter's prior and posterior: what the data pin down.

    Args:
        X: (n, D) the prior's sets.
        keep: (n,) the accepted ones (``accepted``).
        names: the D parameters' keys.
        lo: (D,) the prior's lower bounds.
        hi: (D,) its upper bounds.

    Returns:
        One row per parameter: ``param``, ``lo``, ``hi``, the posterior's ``median``,
        ``p5`` and ``p95``, ``width_ratio`` (its 5-95 % interval over the prior's, 0.9 of
        the range) and ``pinned`` (``width_ratio`` at most ``PINNED``).
    """
    post = X[keep]
    p5, med, p95 = np.percentile(post, [5, 50, 95], axis=0)
    ratio = (p95 - p5) / (0.9 * (hi - lo))
    return pd.DataFrame(
        {
            "param": names,
            "lo": lo,
            "hi": hi,
            "median": med,
            "p5": p5,
            "p95": p95,
            "width_ratio": ratio,
            "pinned": ratio <= PINNED,
        }
    )


def predictive(
    rows: pd.DataFrame, posterior_rows: pd.DataFrame, targets: pd.DataFrame, n: int
) -> tuple[pd.DataFrame, np.ndarray]:
    """Posterior predictive checks, one per target value, and the misspecification tests:
    each value alone, and all of them at once.

    Args:
        rows: the prior's ``n`` sets' results rows (``evaluate``), ``candidate`` the set.
        posterior_rows: the accepted sets' rows on other trials than those that chose them
            (a check on the choosing trials would be optimistic).
        targets: the measured values (``scenario``, ``metric``, ``value``).
        n: the prior's sets.

    Returns:
        ``targets`` with ``rank_posterior`` (the value's percentile rank among
        ``posterior_rows`` pooled) and ``inside_posterior``; ``best_rank`` (of every prior
        set's rank, the nearest to 50) and ``reachable`` (some set of the prior puts it
        inside ``stats.INSIDE``); and (n,) how many of the values each set puts inside at
        once.
    """
    out = targets.reset_index(drop=True).copy()
    out["rank_posterior"] = percentile_ranks(posterior_rows, out)
    out["inside_posterior"] = stats.inside(out["rank_posterior"])
    each = np.stack([percentile_ranks(rows[rows.candidate == i], out) for i in range(n)])
    nearest = np.nanargmin(np.where(np.isnan(each), np.inf, np.abs(each - 50.0)), axis=0)
    out["best_rank"] = each[nearest, np.arange(len(out))]
    out["reachable"] = stats.inside(each).any(axis=0)
    return out, stats.inside(each).sum(axis=1)


def summary_lines(
    shrink: pd.DataFrame, checks: pd.DataFrame, n_inside: np.ndarray, k: int
) -> list[str]:
    """The posterior in sentences: the sets accepted, the pinned and the free parameters,
    the values inside the posterior predictive, the values no set reaches, and the most
    values one set reaches at once.

    Args:
        shrink: ``shrinkage``'s table.
        checks: ``predictive``'s table.
        n_inside: (n,) the values each prior set puts inside (``predictive``'s second).
        k: the accepted sets.

    Returns:
        One sentence a line.
    """
    lo, hi = stats.INSIDE
    pinned = ", ".join(shrink.param[shrink.pinned]) or "none"
    free = ", ".join(shrink.param[~shrink.pinned]) or "none"
    missed = checks[~checks.reachable]
    named = "; ".join(
        f"{r.scenario} {r.metric} {r.value:.4g} (best rank {r.best_rank:.0f})"
        for r in missed.itertuples()
    )
    n = len(n_inside)
    return [
        f"posterior: {k} of {n} prior sets accepted (the {k / n:.0%} of smallest loss)",
        f"pinned (posterior 5-95% at most {PINNED:g} of the prior's): {pinned}",
        f"free: {free}",
        f"posterior predictive: {int(checks.inside_posterior.sum())}/{len(checks)} target "
        f"values inside the {lo:g}-{hi:g}% range",
        f"out of the model's reach (no prior set puts them inside): {len(missed)}/"
        f"{len(checks)}" + (f": {named}" if named else ""),
        f"one set at a time: at most {int(n_inside.max())}/{len(checks)} values inside at once "
        f"(prior set {int(np.argmax(n_inside))})",
    ]
