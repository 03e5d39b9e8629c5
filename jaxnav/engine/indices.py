"""Sensitivity indices of a design's outputs, with their Monte Carlo noise accounted for.

The estimators behind ``python -m jaxnav.sensitivity`` (which explains the method): each
output of a trial (:data:`OUTPUTS`, from a ``results.parquet`` row), as a (points, trials)
matrix (:func:`trial_matrix`), each point's estimate the mean over its trials
(:func:`point_means`); SALib's Sobol' (``design=saltelli``) or Morris (``design=morris``)
indices of those estimates, each interval combining SALib's bootstrap over the design's points
with the spread over trial resamples (:func:`indices`); the share of the estimates' variance
that trial noise explains (:func:`noise_share`); and each output against each factor, the
others averaged (:func:`response`). Pure computation on arrays and tables: reading and writing
a run directory is :func:`analysis.sensitivity.analyze_run`'s.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import numpy as np
import pandas as pd
from scipy import stats as sps

from jaxnav.engine import design as design_mod
from jaxnav.engine.config import ConfigError

DEFAULT_REPLICATES = 50
CONF_LEVEL = 0.95
POINT_RESAMPLES = 200  # SALib's bootstrap over the design's points
RESPONSE_BINS = 8


@dataclasses.dataclass(frozen=True)
class Output:
    """An output: ``per_trial(results, duration_s)`` gives each row's value (NaN: left out of
    its point's mean)."""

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
    results: pd.DataFrame, per_trial, n_points: int, duration_s: float = np.nan
) -> np.ndarray:
    """(n_points, trials) values of one output, rows in grid-point order, columns by trial
    (``results`` as ``results.parquet``: one row per grid point and trial)."""
    r = results.sort_values(["grid_point", "trial"], kind="stable")
    trials = int(r["trial"].max()) + 1
    if len(r) != n_points * trials:
        raise ValueError(f"{len(r)} rows, not {n_points} points x {trials} trials")
    return np.asarray(per_trial(r, duration_s), float).reshape(n_points, trials)


def point_means(values: np.ndarray, trials: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Each point's mean over the trials ``trials`` (default all) of ``values`` (P, T), and
    how many points had no value (imputed with the mean of the others, so that the
    estimators see every point)."""
    v = values if trials is None else values[:, trials]
    with warnings.catch_warnings():  # a point without values: imputed below
        warnings.simplefilter("ignore", RuntimeWarning)
        y = np.nanmean(v, axis=1)
    missing = ~np.isfinite(y)
    if missing.all():
        return y, int(missing.sum())
    y[missing] = np.mean(y[~missing])
    return y, int(missing.sum())


def noise_share(values: np.ndarray) -> float:
    """Share of the variance of the points' means (``values`` (P, T)) that trial noise
    explains, as far as common random numbers leave it: a two-way analysis of variance
    without replication, points x trials. The trials' main effect (a trial that is good or
    bad at every point) shifts all points alike and cancels; the interaction is the noise
    that differs between points. Its variance, over T for a mean of T trials, over the
    variance across points (NaN where undefined)."""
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
    y, _ = point_means(values)
    spread = np.var(y, ddof=1)
    if dof < 1 or not spread > 0:
        return np.nan
    return float(np.sum(resid**2) / dof / np.mean(ok.sum(axis=1)) / spread)


def _robust_sd(x) -> float:
    """The spread of replicates as a standard deviation from their interquartile range: one
    replicate that draws an outlying trial at many points can make an estimator explode, and
    must not set the interval alone."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return 0.0
    q1, q3 = np.percentile(x, [25, 75])
    return float((q3 - q1) / (2 * sps.norm.ppf(0.75)))


def _sobol_point(design: design_mod.Design, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S1 and ST (D,) of point estimates ``y`` with SALib's estimators (no bootstrap)."""
    from SALib.analyze import sobol

    d = len(design.factors)
    if not np.ptp(y) > 0:
        return np.full(d, np.nan), np.full(d, np.nan)
    z = (y - y.mean()) / y.std()  # as SALib's analyze normalises
    a, b, ab, _ = sobol.separate_output_values(z, d, design.n, design.second_order)
    return (
        np.array([sobol.first_order(a, ab[:, j], b) for j in range(d)]),
        np.array([sobol.total_order(a, ab[:, j], b) for j in range(d)]),
    )


def _morris_point(design, u, y, seed):
    from SALib.analyze import morris

    si = morris.analyze(
        design.problem(),
        u,
        y,
        num_resamples=2,
        conf_level=CONF_LEVEL,
        num_levels=design.morris_levels,
        seed=seed,
    )
    return np.asarray(si["mu_star"]), np.asarray(si["sigma"])


def indices(
    design: design_mod.Design,
    values: dict[str, np.ndarray],
    replicates: int = DEFAULT_REPLICATES,
    conf_level: float = CONF_LEVEL,
    seed: int = 0,
) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """Sensitivity indices of each output to each of the design's factors.

    **Arguments**
    - ``design``: a ``saltelli`` or ``morris`` design;
    - ``values``: output name -> (P, T) per-trial values (NaN: left out), rows the design's
      points in order, columns the trials (the same trial keys at every point);
    - ``replicates``: trial resamples for the Monte Carlo noise (0: none).

    **Returns** (indices, second-order indices or None): one row per output and parameter,
    with ``S1``, ``ST`` (Sobol') or ``mu_star``, ``sigma``, ``mu`` (Morris), each interval as
    ``*_lo`` / ``*_hi``, its parts ``*_conf_points`` and ``*_sd_trials``, and per output
    ``noise_share`` and ``n_imputed``.
    """
    from SALib.analyze import morris, sobol

    if design.kind not in ("saltelli", "morris"):
        raise ConfigError(
            f"design={design.kind}: indices need design=saltelli (Sobol') or design=morris"
        )
    z = sps.norm.ppf(0.5 + conf_level / 2)
    rng = np.random.default_rng(seed)
    problem, names = design.problem(), design.names
    u = design.unit_samples() if design.kind == "morris" else None
    rows, second = [], []
    for name, v in values.items():
        if v.shape[0] != design.n_points():
            raise ValueError(f"{name}: {v.shape[0]} points, the design has {design.n_points()}")
        y, n_imputed = point_means(v)
        t = v.shape[1]
        draws = [rng.integers(0, t, t) for _ in range(replicates)] if t > 1 else []
        base = {"output": name, "noise_share": noise_share(v), "n_imputed": n_imputed}
        if design.kind == "saltelli":
            if np.ptp(y) > 0:
                si = sobol.analyze(
                    problem,
                    y,
                    calc_second_order=design.second_order,
                    num_resamples=POINT_RESAMPLES,
                    conf_level=conf_level,
                    seed=seed,
                )
                est = {"S1": si["S1"], "ST": si["ST"]}
                conf = {"S1": si["S1_conf"], "ST": si["ST_conf"]}
                if design.second_order:
                    for i in range(len(names)):
                        for j in range(i + 1, len(names)):
                            second.append(
                                {
                                    "output": name,
                                    "parameter_1": names[i],
                                    "parameter_2": names[j],
                                    "S2": si["S2"][i, j],
                                    "S2_conf": si["S2_conf"][i, j],
                                }
                            )
            else:  # a constant output: no variance to share out
                est = conf = {k: np.full(len(names), np.nan) for k in ("S1", "ST")}
            reps = [_sobol_point(design, point_means(v, d)[0]) for d in draws]
            rep = {"S1": [r[0] for r in reps], "ST": [r[1] for r in reps]}
        else:
            si = morris.analyze(
                problem,
                u,
                y,
                num_resamples=POINT_RESAMPLES,
                conf_level=conf_level,
                num_levels=design.morris_levels,
                seed=seed,
            )
            est = {
                "mu_star": np.asarray(si["mu_star"]),
                "sigma": np.asarray(si["sigma"]),
                "mu": np.asarray(si["mu"]),
            }
            conf = {"mu_star": np.asarray(si["mu_star_conf"])}
            reps = [_morris_point(design, u, point_means(v, d)[0], seed) for d in draws]
            rep = {"mu_star": [r[0] for r in reps], "sigma": [r[1] for r in reps]}
        for j, key in enumerate(names):
            row = {**base, "parameter": key}
            for k, e in est.items():
                row[k] = float(e[j])
                c = float(conf[k][j]) if k in conf else 0.0
                sd = _robust_sd([r[j] for r in rep.get(k, [])])
                half = z * np.hypot(c / z, sd)
                row[f"{k}_lo"], row[f"{k}_hi"] = row[k] - half, row[k] + half
                row[f"{k}_conf_points"], row[f"{k}_sd_trials"] = c, sd
            rows.append(row)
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
    estimates of the design's independent points (:meth:`~jaxnav.design.Design.
    independent_rows`) in ``bins`` equal-count bins of the factor (by level for a listed
    factor), the mean of each bin with a t interval. One row per output, factor and bin."""
    rows = []
    keep = design.independent_rows()
    for name, v in values.items():
        y, _ = point_means(v)
        y = y[keep]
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
                yb = y[sel]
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
                        "n_points": int(sel.sum()),
                        "mean": float(np.mean(yb)),
                        "mean_lo": float(np.mean(yb) - half),
                        "mean_hi": float(np.mean(yb) + half),
                    }
                )
    return pd.DataFrame(rows)


def check_outputs(outputs: list[str]) -> list[str]:
    """``outputs``, each a name in :data:`OUTPUTS` (else :class:`ConfigError`)."""
    unknown = [o for o in outputs if o not in OUTPUTS]
    if unknown:
        raise ConfigError(
            f"outputs={','.join(outputs)}: no output {unknown[0]}; allowed: {', '.join(OUTPUTS)}"
        )
    return outputs
