"""Sensitivity indices of a design's outputs, with the trials' noise taken out.

The estimators behind ``python -m jaxnav.sensitivity`` (which explains the method): each
output of a trial (``OUTPUTS``, from a ``results.parquet`` row), as a (points, trials)
matrix (``trial_matrix``). Sobol' indices (``design=saltelli``) are those of the
conditional mean, the output averaged over the trials' dice: Saltelli's (2010) first-order,
Jansen's total and Saltelli's (2002) second-order estimators with every product of two
points' means replaced by its unbiased estimate from the paired trials (``u_products``),
which takes the trials' noise out of the numerators and the variance alike
(``sobol_terms``). Morris' elementary effects (``design=morris``) are changes over a
factor's whole range, listed factors included (``morris_effects``). Every interval is a
normal interval from the estimator's error over the design's rows and over the trials
(``ratio_interval``); nothing is resampled at random, so an analysis of a run directory
gives the same table every time. Also: the share of the points' means' variance that is
trial noise (``noise_share``), and each output against each factor, the others averaged
(``response``). Pure computation on arrays and tables: reading and writing a run
directory is ``jaxnav.analysis.sensitivity.analyze_run``'s.

SALib samples the designs and lays out the Saltelli blocks; its analysers are not used: they
see one value per point, the trials' noise left in, and scale a listed factor's Morris
effects by the grid's step rather than by the factor's range.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from jaxnav.engine import design as design_mod
from jaxnav.engine.config import ConfigError

CONF_LEVEL = 0.95
MIN_TRIALS = 3  # the intervals' jackknife over trials leaves two out of three
RESPONSE_BINS = 8


@dataclasses.dataclass(frozen=True)
class Output:
    """An output of a trial.

    Attributes:
        name: its name, as ``outputs=`` and the tables give it.
        label: its label in figures, with its unit.
        per_trial: ``per_trial(results, duration_s)`` gives each row's value (NaN: left out
            of its point's mean), from ``results.parquet``'s rows and the trial's length
            [s].
    """

    name: str
    label: str
    per_trial: Callable[[pd.DataFrame, float], np.ndarray]


def _excluded(r: pd.DataFrame) -> np.ndarray:
    """Diverged and out-of-bounds trials, left out of error statistics as in the summary."""
    return (r["diverged"].astype(bool) | r["out_of_bounds"].astype(bool)).to_numpy()


def _error(column: str):
    def per_trial(r: pd.DataFrame, duration_s: float) -> np.ndarray:
        return np.where(_excluded(r), np.nan, r[column].to_numpy(float))

    return per_trial


def _formation_rms(r: pd.DataFrame, duration_s: float) -> np.ndarray:
    """RMS over the formation's distances of their RMS errors (rms_d2_m, ... ) [m]."""
    cols = [c for c in r.columns if c.startswith("rms_") and c.endswith("_m")]
    v = np.sqrt(np.mean(np.square(r[cols].to_numpy(float)), axis=1))
    return np.where(_excluded(r), np.nan, v)


def _time_to_goal(r: pd.DataFrame, duration_s: float) -> np.ndarray:
    """Time the goal was reached [s]; censored at the trial's length where it was not."""
    t = r["t_goal_s"].to_numpy(float)
    return np.where(np.isfinite(t), t, duration_s)


OUTPUTS = {
    o.name: o
    for o in [
        Output("success", "success rate", lambda r, d: r["success"].to_numpy(float)),
        Output("tracking_rms_m", "tracking RMS (m)", _error("tracking_rms_m")),
        Output("t_goal_s", "time to goal (s)", _time_to_goal),
        Output("formation_rms_m", "formation RMS (m)", _formation_rms),
        Output(
            "out_of_bounds", "out-of-bounds rate", lambda r, d: r["out_of_bounds"].to_numpy(float)
        ),
    ]
}
DEFAULT_OUTPUTS = ["success", "tracking_rms_m", "t_goal_s", "formation_rms_m", "out_of_bounds"]


def trial_matrix(
    results: pd.DataFrame,
    per_trial: Callable[[pd.DataFrame, float], np.ndarray],
    n_points: int,
    duration_s: float = np.nan,
) -> np.ndarray:
    """(n_points, trials) values of one output, rows in grid-point order, columns by trial.

    Args:
        results: as ``results.parquet``: one row per grid point and trial (columns
            ``grid_point``, ``trial`` and those ``per_trial`` reads).
        per_trial: the output's ``Output.per_trial``.
        n_points: the number of grid points.
        duration_s: a trial's length [s], which ``per_trial`` may use (the time to goal of a
            trial that did not reach it).

    Returns:
        (n_points, trials) the output's values (NaN: left out), trials = the largest
            ``trial`` + 1.

    Raises:
        ValueError: if ``results`` does not hold one row per point and trial.
    """
    r = results.sort_values(["grid_point", "trial"], kind="stable")
    trials = int(r["trial"].max()) + 1
    if len(r) != n_points * trials:
        raise ValueError(f"{len(r)} rows, not {n_points} points x {trials} trials")
    return np.asarray(per_trial(r, duration_s), float).reshape(n_points, trials)


def point_means(values: np.ndarray) -> np.ndarray:
    """Each point's mean over its trials with a value.

    Args:
        values: (P, T) per-trial values (NaN: no value).

    Returns:
        (P,) the means (NaN for a point with none).
    """
    with warnings.catch_warnings():  # a point without values: NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(values, axis=1)


def delete_one_means(values: np.ndarray) -> np.ndarray:
    """(T, P): each point's mean over its trials with a value, trial t left out (row t).

    Args:
        values: (P, T) per-trial values (NaN: no value).

    Returns:
        (T, P) the leave-one-out means (NaN where no other trial has a value).
    """
    ok = np.isfinite(values)
    v = np.where(ok, values, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (v.sum(axis=1)[None, :] - v.T) / (ok.sum(axis=1)[None, :] - ok.T)


def u_products(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unbiased estimates of E[a] E[b], per row, from the paired trials of ``a`` and ``b``:
    the U-statistic ``(sum a sum b - sum ab) / (n (n - 1))`` over the n trials where both
    have a value. The plain product of the two means is biased by their covariance over n,
    which is the trials' noise (shared or not between the two points); this is not.

    Args:
        a: (R, T) one point's values per row (the same trial in a column, NaN: no value).
        b: (R, T) the other point's, trials paired with ``a``'s.

    Returns:
        The estimates with all trials (R,), and with trial t left out (T, R); NaN where
            fewer than two trials remain.
    """
    ok = np.isfinite(a) & np.isfinite(b)
    a0, b0 = np.where(ok, a, 0.0), np.where(ok, b, 0.0)
    n, sa, sb, sab = ok.sum(1), a0.sum(1), b0.sum(1), (a0 * b0).sum(1)
    nt, sat, sbt = n[None] - ok.T, sa[None] - a0.T, sb[None] - b0.T
    sabt = sab[None] - (a0 * b0).T
    with np.errstate(invalid="ignore", divide="ignore"):
        full = np.where(n >= 2, (sa * sb - sab) / (n * (n - 1.0)), np.nan)
        left_out = np.where(nt >= 2, (sat * sbt - sabt) / (nt * (nt - 1.0)), np.nan)
    return full, left_out


def _jackknife_cov(x: np.ndarray, y: np.ndarray, axis: int = 0) -> np.ndarray:
    """Jackknife covariance of two estimates from their T leave-one-out values along
    ``axis`` (NaN values left out)."""
    ok = np.isfinite(x) & np.isfinite(y)
    t = ok.sum(axis=axis)
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        x, y = np.where(ok, x, np.nan), np.where(ok, y, np.nan)
        dx = x - np.nanmean(x, axis=axis, keepdims=True)
        dy = y - np.nanmean(y, axis=axis, keepdims=True)
        return (t - 1.0) / t * np.nansum(dx * dy, axis=axis)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """An index with its interval (NaN: undefined; infinite: the data bound it on neither
    side).

    Attributes:
        value: the index.
        lo: the interval's lower end.
        hi: the interval's upper end.
        conf_rows: the half-width the design's rows alone would give.
        sd_trials: the standard error that the trials every point shares add.
    """

    value: float
    lo: float
    hi: float
    conf_rows: float
    sd_trials: float


UNDEFINED = Estimate(np.nan, np.nan, np.nan, np.nan, np.nan)


def _mean_covariance(g, g_out, h, h_out) -> tuple[np.ndarray, np.ndarray]:
    """The 2 x 2 covariance of (mean g, mean h) over rows as two parts: the rows' (their
    sample covariance over R), and that of the trials every row shares (the jackknife
    over trials of the means, less what the rows' part already holds: each row's own
    jackknife covariance over R; floored at 0)."""
    r = len(g)
    rows = np.cov(np.vstack([g, h])) / r
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        means = np.nanmean(g_out, axis=1), np.nanmean(h_out, axis=1)
    pairs = [(means[0], means[0]), (means[0], means[1]), (means[1], means[1])]
    each = [(g_out, g_out), (g_out, h_out), (h_out, h_out)]
    shared = [
        float(_jackknife_cov(*m)) - float(np.nanmean(_jackknife_cov(*e, axis=0))) / r
        for m, e in zip(pairs, each, strict=True)
    ]
    vgg, vhh = max(shared[0], 0.0), max(shared[2], 0.0)
    vgh = float(np.clip(shared[1], -np.sqrt(vgg * vhh), np.sqrt(vgg * vhh)))
    return rows, np.array([[vgg, vgh], [vgh, vhh]])


def fieller(g_bar: float, h_bar: float, cov: np.ndarray, z: float) -> tuple[float, float]:
    """Fieller's interval of the ratio g_bar / h_bar of two normal means: the thetas with
    (g_bar - theta h_bar)^2 <= z^2 var(g - theta h). Exact where the delta method fails, a
    denominator hardly clear of 0: the interval is then unbounded, (-inf, inf).

    Args:
        g_bar: the numerator's mean.
        h_bar: the denominator's mean.
        cov: (2, 2) the covariance of (g_bar, h_bar).
        z: the quantile that sets the level (1.96 for a normal 95% interval).

    Returns:
        The interval's (lower, upper) ends; (-inf, inf) where it is unbounded.
    """
    (vgg, vgh), (_, vhh) = cov
    a = h_bar**2 - z**2 * vhh
    b = g_bar * h_bar - z**2 * vgh
    c = g_bar**2 - z**2 * vgg
    disc = b * b - a * c
    if not a > 0 or disc < 0:
        return -np.inf, np.inf
    root = np.sqrt(disc)
    return float((b - root) / a), float((b + root) / a)


def ratio_interval(
    g: np.ndarray,
    g_out: np.ndarray,
    h: np.ndarray,
    h_out: np.ndarray,
    conf_level: float = CONF_LEVEL,
) -> Estimate:
    """The estimate mean(g) / mean(h) over the design's rows, with its interval.

    A row is one Saltelli block or Morris trajectory. The means' error has two parts, as in
    a crossed design of rows and trials (``_mean_covariance``); the interval is Fieller's
    (``fieller``), with Student's quantile at the Welch-Satterthwaite degrees of freedom of
    the two parts (R - 1 for the rows', T - 1 for the trials': with four trials, the
    trials' part is known only roughly). The estimate is undefined (NaN) where
    mean(h) <= 0 (no variance left once the noise is taken out; its interval then is
    unbounded, as a rule); the interval is undefined with fewer than three trials, and the
    estimate with it with fewer than two rows.

    Args:
        g: (R,) each row's numerator term (NaN: the row left out).
        g_out: (T, R) the same with trial t left out (row t).
        h: (R,) each row's denominator term (NaN: the row left out).
        h_out: (T, R) the same with trial t left out.
        conf_level: the interval's confidence level.

    Returns:
        The estimate, its interval and the interval's parts.
    """
    use = np.isfinite(g) & np.isfinite(h)
    if use.sum() < 2:
        return UNDEFINED
    g, h, g_out, h_out = g[use], h[use], g_out[:, use], h_out[:, use]
    r, t = len(g), g_out.shape[0]
    g_bar, h_bar = float(np.mean(g)), float(np.mean(h))
    theta = g_bar / h_bar if h_bar > 0 else np.nan
    if t < MIN_TRIALS:
        return Estimate(theta, np.nan, np.nan, np.nan, np.nan)
    rows, shared = _mean_covariance(g, g_out, h, h_out)
    if not h_bar > 0:  # no parts to size: Fieller's interval at the normal quantile
        if not np.any(rows + shared) and h_bar == 0:
            return UNDEFINED  # a constant output: no variance to share out
        lo, hi = fieller(g_bar, h_bar, rows + shared, float(sps.norm.ppf(0.5 + conf_level / 2)))
        return Estimate(theta, lo, hi, np.nan, np.nan)
    grad = np.array([1.0, -g_bar / h_bar]) / h_bar  # the delta method's, for the parts' sizes
    v_rows, v_trials = float(grad @ rows @ grad), float(grad @ shared @ grad)
    dof_terms = v_rows**2 / (r - 1) + v_trials**2 / (t - 1)
    dof = (v_rows + v_trials) ** 2 / dof_terms if dof_terms > 0 else np.inf
    q = float(sps.t.ppf(0.5 + conf_level / 2, dof))
    lo, hi = fieller(g_bar, h_bar, rows + shared, q)
    return Estimate(theta, lo, hi, q * np.sqrt(v_rows), np.sqrt(v_trials))


def noise_share(values: np.ndarray) -> float:
    """Share of the variance of the points' means that is trial noise, as far as common
    random numbers leave it: a two-way analysis of variance without replication, points x
    trials. The trials' main effect (a trial that is good or bad at every point) shifts all
    points alike and cancels; the interaction is the noise that differs between points.

    Args:
        values: (P, T) per-trial values (NaN: no value); points with fewer than two values
            are left out.

    Returns:
        The interaction's variance, over T for a mean of T trials, over the variance across
            points, at most 1 (a spread that is all noise; the estimate of the noise can
            exceed the spread it is part of); NaN where undefined.
    """
    values = values[np.isfinite(values).sum(axis=1) >= 2]  # points with a spread
    ok = np.isfinite(values)
    n_p, n_t = values.shape
    if n_t < 2 or n_p < 2:
        return np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        row = np.nanmean(values, axis=1, keepdims=True)
        col = np.nanmean(values - row, axis=0, keepdims=True)
    resid = np.where(ok, values - row - np.nan_to_num(col), 0.0)
    dof = ok.sum() - n_p - n_t + 1
    spread = np.var(point_means(values), ddof=1)
    if dof < 1 or not spread > 0:
        return np.nan
    return float(min(np.sum(resid**2) / dof / np.mean(ok.sum(axis=1)) / spread, 1.0))


# An index's per-row terms by key ("V", ("S1", j), ("S2", j, k), ("mu_star", j), ...): the
# numerator over all trials (N,) and with each trial left out (T, N).
Terms = dict[Any, tuple[np.ndarray, np.ndarray]]


def sobol_terms(design: design_mod.Design, values: np.ndarray) -> Terms:
    """Each Sobol' index's per-row terms (numerator g, with trial t left out) and the
    variance's (key ``"V"``). Keys ``("S1", j)``, ``("ST", j)``, ``("S2", j, k)``. Each
    term is built from ``u_products``, so its expectation is that of the noise-free
    conditional mean f:

    - V: (f_A - f_B)^2 / 2, the variance;
    - S1 (Saltelli 2010): f_B (f_ABj - f_A);
    - ST (Jansen): (f_A - f_ABj)^2 / 2;
    - S2 (Saltelli 2002, as SALib): f_BAj f_ABk - f_A f_B, less the S1 terms of j and k.

    Args:
        design: a ``saltelli`` design.
        values: (P, T) per-trial values (NaN: no value), laid out as SALib's Saltelli
            sample: per base row i a block A, AB_1..AB_D, (BA_1..BA_D,) B.

    Returns:
        Key -> (terms with all trials (N,), trial t left out (T, N)), N the base rows.
    """
    d, n = len(design.factors), design.n
    step = values.shape[0] // n
    v = values - np.nanmean(values)  # centred: the products' spread does not grow with it
    blocks = v.reshape(n, step, -1)
    a, b = blocks[:, 0], blocks[:, step - 1]
    ab = [blocks[:, 1 + j] for j in range(d)]

    def half(x):
        full, out = u_products(x, x)
        return 0.5 * full, 0.5 * out

    terms: Terms = {"V": half(a - b)}
    for j in range(d):
        terms["S1", j] = u_products(b, ab[j] - a)
        terms["ST", j] = half(a - ab[j])
    if design.second_order:
        ba = [blocks[:, 1 + d + j] for j in range(d)]
        base = u_products(a, b)
        for j in range(d):
            for k in range(j + 1, d):
                cross = u_products(ba[j], ab[k])
                terms["S2", j, k] = tuple(
                    c - o - s1j - s1k
                    for c, o, s1j, s1k in zip(
                        cross, base, terms["S1", j], terms["S1", k], strict=True
                    )
                )
    return terms


def factor_positions(design: design_mod.Design, u: np.ndarray) -> np.ndarray:
    """(P, D) each point's position in each factor's whole range, in [0, 1]: the unit sample
    for a range, the level's index over (levels - 1) for a listed factor (as
    ``jaxnav.design.Factor.values`` maps it).

    Args:
        design: the design whose factors ``u``'s columns are.
        u: (P, D) the points' unit samples (``Design.unit_samples``).

    Returns:
        (P, D) the positions.
    """
    pos = np.array(u, float)
    for j, f in enumerate(design.factors):
        if f.levels:
            k = len(f.levels)
            pos[:, j] = np.minimum((u[:, j] * k).astype(int), k - 1) / (k - 1)
    return pos


def morris_effects(design: design_mod.Design, y: np.ndarray) -> np.ndarray:
    """(N, D) elementary effects of point values ``y`` on the design's N trajectories: each
    step's change of ``y`` over the change of the one factor it moves, as a fraction of
    that factor's whole range (``factor_positions``). For a linear response a x over a
    range or over equally spaced levels, the effect is the change over the whole range.

    Args:
        design: a ``morris`` design.
        y: (..., P) values of the design's points, in run order.

    Returns:
        (..., N, D) the effects (leading axes of ``y`` carry through).
    """
    d = len(design.factors)
    pos = factor_positions(design, design.unit_samples()).reshape(design.n, d + 1, d)
    dpos = np.diff(pos, axis=1)  # (N, D, D): step s moves one factor
    moved = np.argmax(np.abs(dpos), axis=2)  # (N, D)
    dx = np.take_along_axis(dpos, moved[..., None], axis=2)[..., 0]
    dy = np.diff(y.reshape(*y.shape[:-1], design.n, d + 1), axis=-1)
    ee = np.full(dy.shape, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        np.put_along_axis(ee, np.broadcast_to(moved, dy.shape), dy / dx, axis=-1)
    return ee


def morris_terms(design: design_mod.Design, values: np.ndarray) -> Terms:
    """Per-trajectory terms of mu* (|EE|), mu (EE) and sigma^2 (the squared deviation
    from mu, with Bessel's factor) of each factor j, from the points' means.

    Args:
        design: a ``morris`` design.
        values: (P, T) per-trial values (NaN: no value).

    Returns:
        Key ``(stat, j)`` (stat ``mu_star``, ``mu`` or ``sigma2``) -> (all trials (N,),
            trial t left out (T, N)).
    """
    ee = morris_effects(design, point_means(values))  # (N, D)
    ee_out = morris_effects(design, delete_one_means(values))  # (T, N, D)
    terms: Terms = {}
    for j in range(len(design.factors)):
        e, e_out = ee[:, j], ee_out[:, :, j]
        r = np.isfinite(e).sum()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            dev = (e - np.nanmean(e)) ** 2 * r / max(r - 1, 1)
            dev_out = (e_out - np.nanmean(e_out, axis=1, keepdims=True)) ** 2 * r / max(r - 1, 1)
        terms["mu_star", j] = (np.abs(e), np.abs(e_out))
        terms["mu", j] = (e, e_out)
        terms["sigma2", j] = (dev, dev_out)
    return terms


def _columns(stat: str, e: Estimate) -> dict:
    return {
        stat: e.value,
        f"{stat}_lo": e.lo,
        f"{stat}_hi": e.hi,
        f"{stat}_conf_rows": e.conf_rows,
        f"{stat}_sd_trials": e.sd_trials,
    }


def _sqrt_estimate(e: Estimate) -> Estimate:
    """sigma from sigma^2: the interval's ends mapped, the lower one at least 0."""
    root = lambda x: np.sqrt(max(x, 0.0)) if np.isfinite(x) else np.nan  # noqa: E731
    return Estimate(root(e.value), root(e.lo), root(e.hi), np.nan, np.nan)


def indices(
    design: design_mod.Design,
    values: dict[str, np.ndarray],
    conf_level: float = CONF_LEVEL,
) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """Sensitivity indices of each output to each of the design's factors.

    Args:
        design: a ``saltelli`` or ``morris`` design.
        values: output name -> (P, T) per-trial values (NaN: left out), rows the design's
            points in order, columns the trials (the same trial keys at every point), T >= 3
            (``MIN_TRIALS``).
        conf_level: the intervals' confidence level.

    Returns:
        The indices and the second-order indices (None where there are none: Morris,
            ``second_order=false`` or a single factor). The indices: one row per output
            and parameter, with ``S1``, ``ST`` (Sobol', of the conditional mean) or
            ``mu_star``, ``mu``, ``sigma`` (Morris, per whole range), each interval as
            ``*_lo`` / ``*_hi``, its parts ``*_conf_rows`` and ``*_sd_trials``
            (``Estimate``), and per output ``noise_share`` and ``n_rows_left_out`` (rows
            without two trials with a value at every point they need, left out of every
            index of that output). The second-order indices: one row per output and pair
            of parameters, ``S2`` and its interval's columns.

    Raises:
        ConfigError: for a design that is neither ``saltelli`` nor ``morris``, or fewer
            than ``MIN_TRIALS`` trials.
        ValueError: if an output's values have other than the design's number of points.
    """
    if design.kind not in ("saltelli", "morris"):
        raise ConfigError(
            f"design={design.kind}: indices need design=saltelli (Sobol') or design=morris"
        )
    names = design.names
    rows, second = [], []
    for name, v in values.items():
        if v.shape[0] != design.n_points():
            raise ValueError(f"{name}: {v.shape[0]} points, the design has {design.n_points()}")
        if v.shape[1] < MIN_TRIALS:
            raise ConfigError(
                f"trials={v.shape[1]}: too few to take the trials' noise out of the indices; "
                f"sensitivity indices need trials >= {MIN_TRIALS}"
            )
        terms = sobol_terms(design, v) if design.kind == "saltelli" else morris_terms(design, v)
        keep = np.logical_and.reduce([np.isfinite(g) for g, _ in terms.values()])
        h, h_out = terms.pop("V", (np.ones(len(keep)), np.ones((v.shape[1], len(keep)))))
        est = {
            key: ratio_interval(np.where(keep, g, np.nan), g_out, h, h_out, conf_level)
            for key, (g, g_out) in terms.items()
        }
        base = {
            "output": name,
            "noise_share": noise_share(v),
            "n_rows_left_out": int((~keep).sum()),
        }
        for j, key in enumerate(names):
            row = {**base, "parameter": key}
            if design.kind == "saltelli":
                row |= _columns("S1", est["S1", j]) | _columns("ST", est["ST", j])
            else:
                row |= _columns("mu_star", est["mu_star", j]) | _columns("mu", est["mu", j])
                row |= _columns("sigma", _sqrt_estimate(est["sigma2", j]))
            rows.append(row)
        for key in (k for k in terms if k[0] == "S2"):
            second.append(
                {
                    "output": name,
                    "parameter_1": names[key[1]],
                    "parameter_2": names[key[2]],
                    **_columns("S2", est[key]),
                }
            )
    table = pd.DataFrame(rows)
    first = ["output", "parameter"]
    table = table[first + [c for c in table.columns if c not in first]]
    return table, (pd.DataFrame(second) if second else None)


def response(
    design: design_mod.Design,
    points: list[dict[str, str]],
    values: dict[str, np.ndarray],
    bins: int = RESPONSE_BINS,
    conf_level: float = CONF_LEVEL,
) -> pd.DataFrame:
    """Each output against each factor, the other factors averaged over the design: the
    estimates of the design's independent points (``jaxnav.design.Design.
    independent_rows``) in ``bins`` equal-count bins of the factor (by level for a listed
    factor), the mean of each bin with a t interval.

    Args:
        design: the design (its factors and independent points).
        points: the design's points, key -> value string (``Design.points``).
        values: output name -> (P, T) per-trial values (NaN: left out), rows the design's
            points in order.
        bins: the number of equal-count bins of a range (a listed factor has one per level).
        conf_level: the intervals' confidence level.

    Returns:
        One row per output, factor and bin: ``output``, ``parameter``, ``x`` (the bin's
            mean factor value, or its level), ``n_points``, ``mean``, ``mean_lo`` and
            ``mean_hi``.
    """
    rows = []
    keep = design.independent_rows()
    for name, v in values.items():
        y = point_means(v)[keep]
        for f in design.factors:
            x = f.numeric([points[g][f.key] for g in keep])
            if f.levels:
                groups = [(float(a), x == a) for a in np.unique(x)]
            else:
                edges = np.quantile(x, np.linspace(0, 1, bins + 1))
                idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
                groups = [
                    (float(np.mean(x[idx == b])), idx == b) for b in range(bins) if (idx == b).any()
                ]
            for centre, sel in groups:
                yb = y[sel & np.isfinite(y)]  # a point without values counts in no bin
                half = (
                    sps.t.ppf(0.5 + conf_level / 2, len(yb) - 1) * sps.sem(yb)
                    if len(yb) > 1
                    else np.nan
                )
                rows.append(
                    {
                        "output": name,
                        "parameter": f.key,
                        "x": centre,
                        "n_points": len(yb),
                        "mean": float(np.mean(yb)) if len(yb) else np.nan,
                        "mean_lo": float(np.mean(yb) - half),
                        "mean_hi": float(np.mean(yb) + half),
                    }
                )
    return pd.DataFrame(rows)


def check_outputs(outputs: list[str]) -> list[str]:
    """``outputs``, each a name in ``OUTPUTS``.

    Args:
        outputs: output names (``outputs=``).

    Returns:
        ``outputs`` itself.

    Raises:
        ConfigError: naming the first name that is not in ``OUTPUTS``.
    """
    unknown = [o for o in outputs if o not in OUTPUTS]
    if unknown:
        raise ConfigError(
            f"outputs={','.join(outputs)}: no output {unknown[0]}; allowed: {', '.join(OUTPUTS)}"
        )
    return outputs
