"""Population optimisation (CMA-ES) of a batch-evaluated loss, for the tuner and calibration.

``cma_minimize`` asks the ``cmaes`` package's ``cmaes.CMA`` for a whole generation,
hands it to the caller as one ``(popsize, D)`` array (the caller runs it as one batch of the
engine), and tells the losses back. The search runs in the unit box ``[0, 1]^D`` mapped
affinely onto ``[lower, upper]``, so ``sigma0`` is a fraction of each parameter's range and
parameters of different units are searched alike.

Bounds are kept by reflection: CMA-ES samples ``z`` unconstrained and the candidate is
``lower + (upper - lower) tri(z)``, ``tri`` the period-2 triangle wave folding the real line
onto [0, 1]. (Resampling until inside, the package's own bounds, lets the step size grow
without limit when the optimum lies on a bound: measured on a quadratic whose minimum is a
corner of the box, sigma reached 28 box widths in 55 generations.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd
from cmaes import CMA

from jaxnav.engine.config import ConfigError

Evaluate = Callable[[np.ndarray], np.ndarray]


def fold(z: np.ndarray) -> np.ndarray:
    """The triangle wave of period 2 onto [0, 1]: the identity on [0, 1], mirrored beyond.

    Args:
        z: (...) points of the real line (the search's unconstrained coordinates).

    Returns:
        (...) the points folded onto [0, 1].
    """
    return 1.0 - np.abs(np.mod(z, 2.0) - 1.0)


def _check(
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    sigma0: float,
    generations: int,
    popsize: int | None,
    names: Sequence[str],
) -> None:
    """``ConfigError`` naming the first bad argument."""
    if x0.ndim != 1 or x0.size == 0 or lower.shape != x0.shape or upper.shape != x0.shape:
        raise ConfigError(
            f"x0, lower, upper: shapes {x0.shape}, {lower.shape}, {upper.shape};"
            f" all must be the same (D,) with D >= 1"
        )
    for i, n in enumerate(names):
        if not (np.isfinite(lower[i]) and np.isfinite(upper[i]) and lower[i] < upper[i]):
            raise ConfigError(
                f"bounds of {n}: [{lower[i]:g}, {upper[i]:g}]; CMA-ES needs "
                f"finite bounds with lower < upper"
            )
        if not lower[i] <= x0[i] <= upper[i]:
            raise ConfigError(f"x0 of {n}: {x0[i]:g}; must be in [{lower[i]:g}, {upper[i]:g}]")
    if not 0.0 < sigma0 <= 1.0:
        raise ConfigError(f"sigma0={sigma0:g}: a fraction of each range; must be in (0, 1]")
    if generations < 1:
        raise ConfigError(f"generations={generations}: must be >= 1")
    if popsize is not None and popsize < 4:  # below 4 the package's weights divide by zero
        raise ConfigError(f"popsize={popsize}: must be >= 4 (or None: 4 + 3 ln D)")
    if len(set(names)) != len(names):
        raise ConfigError(f"names={list(names)}: a name given twice")


def cma_minimize(
    evaluate: Evaluate,
    x0: Sequence[float],
    lower: Sequence[float],
    upper: Sequence[float],
    *,
    sigma0: float,
    generations: int,
    popsize: int | None = None,
    seed: int = 0,
    callback: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
    names: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Minimise ``evaluate`` by CMA-ES within the box ``[lower, upper]``.

    Args:
        evaluate: ``X (popsize, D)`` in natural units, every row within the bounds ->
            losses ``(popsize,)``; non-finite losses rank behind every finite one.
        x0: ``(D,)`` start, the search distribution's first mean, within the bounds.
        lower: ``(D,)`` finite lower bounds, ``lower < upper``.
        upper: ``(D,)`` finite upper bounds.
        sigma0: the first step size as a fraction of each range, in (0, 1].
        generations: how many generations to run (the only stopping rule), at least 1.
        popsize: candidates per generation, at least 4 (default ``4 + floor(3 ln D)``).
        seed: the sampler's seed (same seed and losses: same candidates).
        callback: ``callback(generation, X, losses)`` after each generation's evaluation.
        names: the parameters' names, for the history's columns, D distinct ones (default
            ``x0, x1, ...``).

    Returns:
        The history, one row per generation: ``generation``, ``best_loss`` and
            ``mean_loss`` (over the generation's finite losses), the generation's best candidate
            (a column per parameter, natural units), ``mean_<name>`` the search distribution's
            mean that generation was drawn from (natural units, folded into the box), ``sigma``
            its step size (unit box) and ``n_evaluations`` (cumulative).

    Raises:
        ConfigError: naming the first bad argument: shapes of ``x0``, ``lower``, ``upper``
            that are not one (D,), bounds that are not finite with ``lower < upper``, an
            ``x0`` outside them, ``sigma0`` outside (0, 1], ``generations < 1``,
            ``popsize < 4``, or ``names`` not D distinct names.
        ValueError: if ``evaluate`` returns other than one loss per candidate.
    """
    start, lo, hi = (np.asarray(a, np.float64) for a in (x0, lower, upper))
    names = [f"x{i}" for i in range(start.size)] if names is None else list(names)
    if len(names) != start.size:
        raise ConfigError(f"names={names}: {len(names)} names for D={start.size} parameters")
    _check(start, lo, hi, sigma0, generations, popsize, names)
    width = hi - lo

    def natural(z: np.ndarray) -> np.ndarray:
        # clip: rounding in the map must not leave the box
        return np.clip(lo + width * fold(z), lo, hi)

    opt = CMA(mean=(start - lo) / width, sigma=sigma0, seed=seed, population_size=popsize)
    rows = []
    for g in range(generations):
        mean = natural(opt.mean)
        sigma = float(opt._sigma)  # the package exposes no public getter
        z = np.stack([opt.ask() for _ in range(opt.population_size)])
        x = natural(z)
        losses = np.asarray(evaluate(x), np.float64)
        if losses.shape != (opt.population_size,):
            raise ValueError(
                f"evaluate returned shape {losses.shape}; expected "
                f"({opt.population_size},), one loss per candidate"
            )
        finite = np.isfinite(losses)
        ranked = np.where(finite, losses, np.inf)
        opt.tell(list(zip(z, ranked, strict=True)))
        if callback is not None:
            callback(g, x, losses)
        best = int(np.argmin(ranked))
        rows.append(
            {
                "generation": g,
                "best_loss": float(ranked[best]),
                "mean_loss": float(losses[finite].mean()) if finite.any() else np.nan,
                **dict(zip(names, x[best].tolist(), strict=True)),
                **{f"mean_{n}": float(m) for n, m in zip(names, mean, strict=True)},
                "sigma": sigma,
                "n_evaluations": (g + 1) * opt.population_size,
            }
        )
    return pd.DataFrame(rows)
