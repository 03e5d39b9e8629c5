"""Calibrate the model to a testbed: ``python -m jaxnav.calibrate``.

Fits chosen parameters (``params=[noise.latency_jitter_s, robot.v_max_m_s, ...]``, each within
the physically plausible range ``conf/calibrate.yaml`` gives it) to measured per-trial errors:
by default the paper's Tables 1-8 (``analysis/paper_values.yaml``: five tracking RMS errors and
one trial's seven formation errors per experiment), or a lab's own CSV of trials
(``targets=FILE.csv``: one row per trial, a ``scenario`` column naming a ``conf/scenario``
choice, and metric columns named as in ``results.parquet``, e.g. ``tracking_rms_m``,
``rms_d4_m``). One parameter set serves every experiment: one testbed.

**The distance.** Each measured value ``y`` of a metric in a scenario is scored against the
simulated distribution of that metric by the continuous ranked probability score,
``CRPS = E|X - y| - E|X - X'| / 2`` (X, X' independent simulated trials; the unbiased
ensemble estimator), divided by the mean measured value of that metric and scenario so that
metrics of different units count alike; the loss is the mean, over the kinds of measurement
(tracking errors, formation errors, and each other metric such as exp 4's time to reach its
saddle), of the mean over their measured values, plus ``w_fail`` times the fraction of
simulated trials that diverged, left the mat, never acquired the feature or never reached
their goal (the paper's trials all did).

CRPS is a proper scoring rule (its expectation is smallest when the simulated distribution
is the one the measurements come from), it needs no density estimate,
and it is defined for one measured value (a formation table) as for five (the tracking
tables): a likelihood would need a density of the simulated errors from a few dozen trials, and
a quantile distance quantiles that five values do not have. (Scoring rules of ensembles are a
few lines of NumPy; no library of the project's dependencies has them.)

**The search.** CMA-ES (:func:`jaxnav.population.cma_minimize`) in the unit box of the ranges;
each generation's candidates x scenarios run as one batch of the exact simulator, every
candidate on the same trial keys (common random numbers: candidates differ by their values,
not by their dice), compiled once for the whole fit.

**Outputs** (``hydra.run.dir=DIR``, default ``outputs/calibrate/DATE/TIME``):
``calibrated.yaml`` (a ``noise`` group preset that sets everything the fit changed, robot and
controller keys too: copy it to ``conf/noise/`` and run ``noise=NAME``), ``sweep.yaml`` (a
sweep file that ``python -m jaxnav.sweep sweep=DIR/sweep.yaml`` runs as is), ``history.csv``
and ``figures/calibrate_history.{pdf,png}``, and ``validation.csv`` / ``validation.md``: every
target value's percentile rank in the simulated distribution of the start and of the fit, on
``validation_trials`` held-out trials per scenario (trial indices no fit trial uses).
``holdout=exp3`` leaves a scenario out of the fit and reports its ranks among the rest.
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from omegaconf import DictConfig, OmegaConf
from scipy import stats as sps

from analysis import paper
from jaxnav import cli
from jaxnav.engine import batch, config, population
from jaxnav.engine.config import Allowed, ConfigError, param
from jaxnav.engine.runner import Runner

log = logging.getLogger("jaxnav.calibrate")

CALIBRATE_YAML = config.CONF_DIR / "calibrate.yaml"
FORMATION = paper.FORMATION
# The per-trial metrics a target may name (results.parquet columns).
# t_reach_s: when the held visit of a point goal began (t_goal_s less the scenario's hold_s).
METRICS = ("tracking_rms_m", *(f"rms_{k}" for k in FORMATION), "t_reach_s", "t_acquire_s")
# Validation trials start here, past any fit's trial indices (fold_in keys: independent).
HELD_OUT_TRIAL0 = 1 << 20


@dataclasses.dataclass
class CalibrateConfig:
    """The calibration's keys (``calibrate.*`` on the command line; defaults in
    ``conf/calibrate.yaml``)."""

    params: list[str] = dataclasses.field(default_factory=list)
    targets: str = "paper"
    holdout: str | None = None
    base: list[str] = dataclasses.field(default_factory=lambda: ["noise=paper"])
    trials: int = param(32, config.AT_LEAST_1)
    generations: int = param(16, config.AT_LEAST_1)
    popsize: int | None = param(None, Allowed(4.0))
    sigma0: float = param(0.25, Allowed(0.0, 1.0, lo_open=True))
    seed: int = param(0, Allowed(0, 2**32 - 1))
    validation_trials: int = param(200, config.AT_LEAST_1)
    w_fail: float = param(1.0, config.NON_NEGATIVE)
    chunk_size: int = param(2048, config.AT_LEAST_1)
    figures: bool = True
    # {group: {key: [lo, hi]}}: calibrate.ranges.noise.slip_sigma=[0,0.3] on the command line
    ranges: dict[str, dict[str, list[float]]] = dataclasses.field(default_factory=dict)

    def range_of(self) -> dict[str, list[float]]:
        """The ranges by dotted key (``noise.slip_sigma``)."""
        return {f"{g}.{k}": r for g, keys in self.ranges.items() for k, r in keys.items()}


def split_args(argv: list[str]) -> tuple[list[str], list[str], str | None]:
    """(overrides of the simulated model, ``calibrate.*`` dotlist, output directory) of a
    command line; ``params=``, ``targets=`` and ``holdout=`` need no prefix."""
    return cli.split_tool_args(argv, "calibrate", ("params", "targets", "holdout"))


def compose_calibrate(dotlist: list[str]) -> CalibrateConfig:
    """``conf/calibrate.yaml`` over :class:`CalibrateConfig`, then ``dotlist``; every value
    checked (:class:`ConfigError` names a bad one)."""
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(CalibrateConfig),
                              OmegaConf.load(CALIBRATE_YAML), OmegaConf.from_dotlist(dotlist))
    except Exception as err:
        e = str(config.explain(err))
        raise ConfigError(e if e.startswith("calibrate.") else f"calibrate.{e}") from err
    config.check_allowed(cfg, CalibrateConfig, "calibrate.")
    cc: CalibrateConfig = OmegaConf.to_object(cfg)
    ranges = cc.range_of()
    if not cc.params:
        raise ConfigError("params=[]: nothing to fit; name keys among " + ", ".join(ranges))
    if len(set(cc.params)) < len(cc.params):
        raise ConfigError(f"params={','.join(cc.params)}: a key named twice")
    for k in cc.params:
        if k not in ranges:
            raise ConfigError(f"params={k}: no plausible range for it in calibrate.ranges; "
                              f"fit keys among {', '.join(ranges)}, or give its range "
                              f"(calibrate.ranges.{k}=[lo,hi])")
    for k, r in ranges.items():
        if len(r) != 2 or not r[0] < r[1]:
            raise ConfigError(f"calibrate.ranges.{k}={r}: not a range; write [lo, hi] with "
                              f"lo < hi")
    return cc


# ---------------------------------------------------------------------------------------------
# Targets


def paper_targets() -> pd.DataFrame:
    """The paper's Tables 1-8 (and exp 4's time to its saddle) as targets, from
    ``analysis/paper_values.yaml``: one row per measured value (scenario, metric, value in
    the results' units, table)."""
    values = paper.paper_values()
    rows = []
    for scn in paper.EXPERIMENTS:
        ref = values[scn]
        rows += [{"scenario": scn, "metric": "tracking_rms_m", "value": v / 1e3,
                  "table": int(ref["tracking_table"])} for v in ref["tracking_rms_mm"]]
        rows += [{"scenario": scn, "metric": f"rms_{k}", "value": float(ref["formation"][k]),
                  "table": int(ref["formation_table"])} for k in FORMATION]
        if "saddle_reached_s" in ref:
            rows.append({"scenario": scn, "metric": "t_reach_s",
                         "value": float(ref["saddle_reached_s"]),
                         "table": int(ref["formation_table"])})
    return pd.DataFrame(rows)


def csv_targets(path: str | Path) -> pd.DataFrame:
    """A lab's trials as targets: a CSV with one row per trial, a ``scenario`` column (a
    ``conf/scenario`` choice) and metric columns among :data:`METRICS` (empty cells: not
    measured). Refused, naming the problem, when it is not such a file."""
    path = Path(path)
    name = f"targets={path}"
    if not path.is_file():
        raise ConfigError(f"{name}: no such file; targets is 'paper' or a CSV of trials")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ConfigError(f"{name}: not a CSV file ({type(err).__name__})") from err
    if "scenario" not in table:
        raise ConfigError(f"{name}: no 'scenario' column; the file needs one naming each "
                          f"trial's conf/scenario choice")
    unknown = [c for c in table.columns if c != "scenario" and c not in METRICS]
    if unknown:
        raise ConfigError(f"{name}: unknown column(s) {', '.join(unknown)}; metric columns "
                          f"are among {', '.join(METRICS)}")
    known = {p.stem for p in (config.CONF_DIR / "scenario").glob("*.yaml")}
    bad = sorted(set(table["scenario"].astype(str)) - known)
    if bad:
        raise ConfigError(f"{name}: scenario(s) {', '.join(bad)} not in conf/scenario; known: "
                          f"{', '.join(sorted(known))}")
    long = table.melt(id_vars="scenario", var_name="metric", value_name="value")
    long["value"] = pd.to_numeric(long["value"], errors="coerce")
    if long["value"].isna().all() and len(long):
        raise ConfigError(f"{name}: no numeric metric value in the file")
    long = long.dropna(subset=["value"])
    if (long["value"] < 0).any():
        row = long[long["value"] < 0].iloc[0]
        raise ConfigError(f"{name}: {row.metric}={row.value:g} in a {row.scenario} trial; "
                          f"errors and times are >= 0")
    return long.assign(scenario=long["scenario"].astype(str), table=0).reset_index(drop=True)


def load_targets(spec: str) -> pd.DataFrame:
    return paper_targets() if spec == "paper" else csv_targets(spec)


# ---------------------------------------------------------------------------------------------
# The distance


def crps(sample: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Continuous ranked probability score of measured values ``y`` (m,) under the empirical
    distribution of ``sample`` (n,), n >= 2: ``mean|X - y| - sum_{i != j}|X_i - X_j| / (2 n
    (n - 1))`` (the unbiased, "fair" ensemble estimator). Returns (m,)."""
    x = np.sort(np.asarray(sample, np.float64))
    n = len(x)
    spread = 2.0 * np.sum((2.0 * np.arange(1, n + 1) - n - 1) * x) / (n * (n - 1))
    return np.abs(x[None, :] - np.asarray(y, np.float64)[:, None]).mean(axis=1) - 0.5 * spread


def excluded(rows: pd.DataFrame) -> pd.Series:
    """Trials that count in no error distribution: diverged, off the mat, never acquired."""
    return (rows["diverged"].astype(bool) | rows["out_of_bounds"].astype(bool)
            | ~rows["acquired"].astype(bool))


def kind(metric: str) -> str:
    """The loss's groups: tracking, formation, and each other metric on its own."""
    return ("tracking" if metric == "tracking_rms_m"
            else "formation" if metric.startswith("rms_") else metric)


def loss(sim: pd.DataFrame, targets: pd.DataFrame, w_fail: float) -> float:
    """The calibration loss of one candidate's simulated trials ``sim`` (results rows with a
    ``scenario`` column) against ``targets`` (see the module docstring); inf when a scored
    metric has fewer than two usable simulated trials."""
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
    return float(np.mean([np.concatenate(v).mean() for v in terms.values()])
                 + w_fail * np.mean(fails))


def percentile_ranks(sim: pd.DataFrame, targets: pd.DataFrame) -> np.ndarray:
    """Each target value's percentile rank (0-100, ties half) among the usable simulated
    trials of its scenario and metric (NaN if there are none)."""
    out = np.full(len(targets), np.nan)
    for i, (scn, metric, y) in enumerate(targets[["scenario", "metric", "value"]].itertuples(
            index=False)):
        rows = sim[sim["scenario"] == scn]
        x = rows.loc[~excluded(rows), metric].to_numpy(np.float64)
        x = x[np.isfinite(x)]
        if len(x):
            out[i] = sps.percentileofscore(x, y, kind="mean")
    return out


# ---------------------------------------------------------------------------------------------
# Running candidates as one batch


class Batch:
    """Candidates x scenarios as one compiled program, every candidate on the same trials.

    ``cfgs``: the composed model of each scenario (the start); a candidate sets the fitted
    keys in each and rebuilds its Params with :func:`jaxnav.config.build` (one code path from
    config to Params), so a candidate's grid point is exactly what ``python -m jaxnav.sweep``
    builds from the same overrides. The grid always holds ``n_candidates`` candidates (fewer
    are padded) and every call runs chunks of one size: the fit and its validation share one
    compiled program.
    """

    def __init__(self, cfgs: dict[str, DictConfig], names: list[str], n_candidates: int,
                 seed: int, chunk_rows: int):
        self.cfgs, self.names, self.seed = cfgs, names, seed
        self.scenarios = list(cfgs)
        self.n_candidates, self.chunk_rows = n_candidates, chunk_rows
        self.runner: Runner | None = None
        self.static = None
        self.chunk = 0
        self.steps_run = 0

    def configs(self, x: np.ndarray) -> list[DictConfig]:
        """The composed config of each scenario with the values ``x`` (D,) set; a NaN keeps
        each scenario's own value (the start of a fit over a per-scenario key)."""
        out = []
        for scn in self.scenarios:
            cfg = self.cfgs[scn].copy()
            for k, v in zip(self.names, x, strict=True):
                if not np.isnan(v):
                    OmegaConf.update(cfg, k, float(v))
            config.validate(cfg)
            out.append(cfg)
        return out

    def _set_grid(self, X: np.ndarray) -> None:
        pad = self.n_candidates - len(X)
        if pad < 0:
            raise ValueError(f"{len(X)} candidates; this batch holds {self.n_candidates}")
        X = np.concatenate([X, np.repeat(X[-1:], pad, 0)])
        params, static = batch.stack_grid([config.build(c) for x in X
                                           for c in self.configs(x)])
        # One program for the whole fit: effects traced even for a candidate with none.
        static = dataclasses.replace(static, testbed=True)
        if self.runner is None:
            self.runner, self.static = Runner(static, self.seed, False, params), static
            self.chunk = self.runner.chunk_size(self.chunk_rows, self.chunk_rows)
        elif static != self.static:
            raise ValueError(f"the candidates changed a shape-setting key: {static}")
        else:
            self.runner.set_grid(params)

    def run(self, X: np.ndarray, trials: int, trial0: int = 0) -> pd.DataFrame:
        """Results rows of ``trials`` trials (indices trial0...) of every candidate (rows of
        ``X``, at most ``n_candidates``) in every scenario, as one batch."""
        X = np.atleast_2d(np.asarray(X, np.float64))
        self._set_grid(X)
        n_points = len(X) * len(self.scenarios)
        grid_idx = np.repeat(np.arange(n_points), trials)
        trial_idx = np.tile(np.arange(trial0, trial0 + trials), n_points)
        parts = []
        for a in range(0, len(grid_idx), self.chunk):
            res, _ = self.runner(grid_idx[a:a + self.chunk], trial_idx[a:a + self.chunk],
                                 self.chunk)
            parts.append(pd.DataFrame(res))
        self.steps_run += len(grid_idx) * self.static.n_steps
        out = pd.concat(parts, ignore_index=True)
        out.insert(0, "trial", trial_idx)
        out.insert(0, "scenario", np.array(self.scenarios)[grid_idx % len(self.scenarios)])
        out.insert(0, "candidate", grid_idx // len(self.scenarios))
        hold_s = out["scenario"].map({s: float(c.scenario.hold_s) for s, c in self.cfgs.items()})
        out["t_reach_s"] = out["t_goal_s"] - hold_s
        return out


# ---------------------------------------------------------------------------------------------
# Outputs


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def preset_text(names: list[str], values: np.ndarray, base: list[str], header: str) -> str:
    """A ``conf/noise`` preset (``# @package _global_``) that sets the base noise preset's
    values and then every fitted key, robot and controller keys included."""
    noise = next((b.split("=", 1)[1] for b in base if b.startswith("noise=")), "paper")
    tree: dict[str, Any] = {"noise": dict(OmegaConf.to_container(
        OmegaConf.load(config.CONF_DIR / "noise" / f"{noise}.yaml")))}
    for k, v in zip(names, values, strict=True):
        group, key = k.split(".", 1)
        tree.setdefault(group, {})[key] = float(_fmt(v))
    lines = "".join(f"# {line}\n" for line in header.splitlines())
    return f"# @package _global_\n{lines}" + yaml.safe_dump(tree, sort_keys=False)


def sweep_text(model: list[str], names: list[str], values: np.ndarray, scenarios: list[str],
               header: str) -> str:
    """A sweep file: the scenarios, the model's overrides and the fitted values."""
    fitted = [f"{k}={_fmt(v)}" for k, v in zip(names, values, strict=True)]
    body = {"overrides": [f"scenario={','.join(scenarios)}", *model, *fitted]}
    return "".join(f"# {line}\n" for line in header.splitlines()) + yaml.safe_dump(
        body, sort_keys=False)


def validation_table(targets: pd.DataFrame, before: pd.DataFrame, after: pd.DataFrame,
                     holdout: str | None) -> pd.DataFrame:
    t = targets.copy()
    t["fitted"] = t["scenario"] != holdout
    for label, sim in (("start", before), ("calibrated", after)):
        t[f"rank_{label}"] = percentile_ranks(sim, targets)
        t[f"inside_{label}"] = (t[f"rank_{label}"] >= 5) & (t[f"rank_{label}"] <= 95)
        med = {(s, m): np.nanmedian(g.loc[~excluded(g), m].to_numpy(np.float64))
               for s, g in sim.groupby("scenario") for m in targets["metric"].unique()}
        t[f"sim_median_{label}"] = [med.get((s, m), np.nan)
                                    for s, m in zip(t.scenario, t.metric, strict=True)]
    return t


def summary_lines(val: pd.DataFrame, before: pd.DataFrame, after: pd.DataFrame) -> list[str]:
    """The counts the issue's targets name, before and after."""
    out = []
    track = val[val.metric == "tracking_rms_m"]
    form = val[val.metric.str.startswith("rms_")]
    for label in ("start", "calibrated"):
        med_ratio = [float(np.median(g["value"]) / g[f"sim_median_{label}"].iloc[0])
                     for _, g in track.groupby("scenario")]
        out.append(
            f"{label}: tracking values inside the simulated 5-95% range "
            f"{int(track[f'inside_{label}'].sum())}/{len(track)}; formation values "
            f"{int(form[f'inside_{label}'].sum())}/{len(form)}; measured/simulated tracking "
            f"median ratios {', '.join(f'{r:.2f}' for r in med_ratio)}")
    held = val[~val.fitted]
    if len(held):
        tr = held[held.metric == "tracking_rms_m"]
        out.append(f"held out ({held.scenario.iloc[0]}): tracking values inside "
                   f"{int(tr['inside_start'].sum())}/{len(tr)} before, "
                   f"{int(tr['inside_calibrated'].sum())}/{len(tr)} after")
    for label, sim in (("start", before), ("calibrated", after)):
        goal = sim[sim.scenario == "exp4"]
        if goal["goal_reached"].any():
            out.append(f"{label}: exp4 median time to goal "
                       f"{np.nanmedian(goal['t_goal_s']):.1f} s (paper: about 70 s), "
                       f"goal reached in {goal['goal_reached'].mean():.0%} of trials")
    return out


def plot_history(history: pd.DataFrame, names: list[str], ranges: dict, stem: Path
                 ) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    ax0.plot(history.generation, history.best_loss, label="best of generation")
    ax0.plot(history.generation, history.mean_loss, label="generation mean", alpha=0.6)
    ax0.set(xlabel="generation", ylabel="loss (mean relative CRPS + w_fail x failures)",
            yscale="log")
    ax0.legend(frameon=False)
    for n in names:
        lo, hi = ranges[n]
        ax1.plot(history.generation, (history[f"mean_{n}"] - lo) / (hi - lo), label=n)
    ax1.set(xlabel="generation", ylabel="search mean, fraction of its range", ylim=(0, 1))
    ax1.legend(frameon=False, fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(s) for s in (".pdf", ".png")]
    for p in paths:
        fig.savefig(p, dpi=150)
    plt.close(fig)
    return paths


# ---------------------------------------------------------------------------------------------
# The calibration


def calibrate(argv: list[str], out_dir: str | Path | None = None) -> dict:
    """Run a calibration (see the module docstring) into ``out_dir``; returns the fitted
    values, the history and the validation table."""
    model, own, run_dir = split_args(argv)
    cc = compose_calibrate(own)
    targets = load_targets(cc.targets)
    scenarios = list(dict.fromkeys(targets["scenario"]))
    if cc.holdout is not None and cc.holdout not in scenarios:
        raise ConfigError(f"holdout={cc.holdout}: not a scenario of the targets; holdout must "
                          f"be one of {', '.join(scenarios)}")
    fit_targets = targets[targets.scenario != cc.holdout]
    if fit_targets.empty:
        raise ConfigError(f"holdout={cc.holdout}: leaves no target to fit")
    base = [*cc.base, *model]
    cfgs = {s: config.compose([f"scenario={s}", *base]) for s in scenarios}
    names, ranges = list(cc.params), cc.range_of()
    lo = np.array([ranges[k][0] for k in names], np.float64)
    hi = np.array([ranges[k][1] for k in names], np.float64)
    # The search starts from the first scenario's values (clipped into the ranges); the start
    # that is validated is the base model itself, each scenario with its own values.
    x0 = np.clip([float(OmegaConf.select(cfgs[scenarios[0]], k)) for k in names], lo, hi)
    popsize = cc.popsize or 4 + int(3 * np.log(len(names)))
    out = Path(out_dir or run_dir or Path("outputs") / "calibrate"
               / datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S"))
    out.mkdir(parents=True, exist_ok=True)
    # Chunks of one generation's rows (within chunk_size): one compiled program throughout.
    fit = Batch(cfgs, names, popsize, cc.seed,
                min(cc.chunk_size, popsize * len(scenarios) * cc.trials))
    fit_scenarios = [s for s in scenarios if s != cc.holdout]
    t0 = time.perf_counter()

    def evaluate(X: np.ndarray) -> np.ndarray:
        sim = fit.run(X, cc.trials)
        sim = sim[sim.scenario.isin(fit_scenarios)]
        return np.array([loss(sim[sim.candidate == i], fit_targets, cc.w_fail)
                         for i in range(len(X))])

    def report(g, X, losses):
        log.info("generation %d/%d: best loss %.4f (%.0f s)", g + 1, cc.generations,
                 np.nanmin(losses), time.perf_counter() - t0)

    history = population.cma_minimize(evaluate, x0, lo, hi, sigma0=cc.sigma0,
                                      generations=cc.generations, popsize=popsize,
                                      seed=cc.seed, callback=report, names=names)
    fit_s = time.perf_counter() - t0
    # The fit: the best candidate met, on the fit's trials (common keys: a deterministic loss).
    best_row = history.loc[history.best_loss.idxmin()]
    best = np.array([best_row[n] for n in names])
    # Validation: start and fit on held-out trials, as one batch of two candidates.
    sims = fit.run(np.stack([np.full_like(best, np.nan), best]), cc.validation_trials,
                   HELD_OUT_TRIAL0)
    before, after = (sims[sims.candidate == i] for i in (0, 1))
    val = validation_table(targets, before, after, cc.holdout)
    lines = summary_lines(val, before, after)
    steps = fit.steps_run
    header = (f"python -m jaxnav.calibrate {' '.join(argv)}\n"
              f"fitted: {', '.join(f'{k}={_fmt(v)}' for k, v in zip(names, best, strict=True))}"
              f"\n{cc.generations} generations x {popsize} candidates x {len(fit_scenarios)} "
              f"scenarios x {cc.trials} trials; fit {fit_s:.0f} s, {steps:.3g} cluster-steps "
              f"in all\n" + "\n".join(lines))
    (out / "calibrated.yaml").write_text(preset_text(names, best, base, header))
    (out / "sweep.yaml").write_text(sweep_text(base, names, best, scenarios, header))
    history.to_csv(out / "history.csv", index=False)
    val.to_csv(out / "validation.csv", index=False)
    (out / "validation.md").write_text(
        "\n".join(f"- {line}" for line in lines) + "\n\n"
        + val.to_markdown(index=False, floatfmt=".4g") + "\n")
    if cc.figures:
        plot_history(history, names, ranges, out / "figures" / "calibrate_history")
    return {"names": names, "start": x0, "fitted": best, "history": history,
            "validation": val, "summary": lines, "out": out, "fit_s": fit_s,
            "cluster_steps": steps}


def help_text(argv: list[str]) -> str:
    """``--help``: usage, the calibration's keys with the values ``argv`` gives them."""
    cc = compose_calibrate(split_args(argv)[1])
    return cli.tool_help(
        "python -m jaxnav.calibrate [--help] [--config-dir DIR] [model overrides] "
        "[params=[a,b,...]] [targets=paper|FILE.csv] [holdout=SCENARIO]",
        __doc__.split("\n\n")[1], OmegaConf.structured(cc), CalibrateConfig, "calibrate",
        (f"keys with a range to fit (params=[...]): {', '.join(cc.range_of())}", ""))


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(message)s")
    res = cli.tool_main(
        "jaxnav.calibrate", sys.argv[1:] if argv is None else argv, help_text,
        lambda a: OmegaConf.to_yaml(OmegaConf.structured(compose_calibrate(split_args(a)[1]))),
        calibrate)
    if res is None:
        return
    for line in res["summary"]:
        print(line)
    print(res["out"] / "calibrated.yaml")


if __name__ == "__main__":
    main()
