"""The whole calibration: ``python -m jaxnav.calibrate`` (its outputs are listed in
``jaxnav.calibrate``)."""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from omegaconf import DictConfig, OmegaConf

from jaxnav import cli, tracker
from jaxnav.calibrate import posterior
from jaxnav.calibrate.candidates import Batch
from jaxnav.calibrate.distance import excluded, loss, percentile_ranks
from jaxnav.calibrate.settings import (
    HELD_OUT_TRIAL0,
    CalibrateConfig,
    compose_calibrate,
    split_args,
)
from jaxnav.calibrate.targets import load_targets
from jaxnav.engine import config, population, rundir, stats
from jaxnav.engine.config import ConfigError, laws
from jaxnav.engine.plan import NOT_SWEPT, override_key

log = logging.getLogger("jaxnav.calibrate")


def preset_text(
    names: list[str], values: np.ndarray, cfg: DictConfig, base: list[str], header: str
) -> str:
    """A ``conf/noise`` preset (``# @package _global_``) that composes to the fitted model:
    every noise value of the base model as composed (``cfg``: one scenario's config of it),
    every other key the base's overrides set, then each fitted key, exactly. A group choice
    of the base other than ``noise=`` (``controller=proportional``) is no value a preset can
    hold: the header names it, to be given beside the preset.

    Args:
        names: the fitted keys (dotted, ``noise.slip_sigma``).
        values: (D,) their fitted values, in ``names``' order.
        cfg: one scenario's composed config of the base model.
        base: the base model's overrides (``calibrate.base`` and the command line's).
        header: text written at the top, each line a comment.

    Returns:
        the preset's YAML text.
    """
    tree = OmegaConf.create({"noise": OmegaConf.to_container(cfg.noise, resolve=True)})
    keys, others, noise = [], [], "paper"
    for o in base:
        key = override_key(o).lstrip("+~")
        if key == "noise":
            noise = o.split("=", 1)[1]  # the last wins, as in Hydra
        elif key in config.GROUPS:
            others.append(o)
        elif (
            not key.startswith("hydra")
            and key not in NOT_SWEPT
            and key.split(".")[0] not in config.RUN_GROUPS  # how runs are kept: no model
        ):
            keys.append(key)
    # The base preset's own keys beyond noise.* (noise=calibrated's robot, controller and
    # scenario values), then the base's own overrides.
    for key in [*config.file_keys("noise", noise, config.search_dirs(base)), *keys]:
        OmegaConf.update(tree, key, OmegaConf.select(cfg, key), merge=False)
    for k, v in zip(names, values, strict=True):
        OmegaConf.update(tree, k, float(v), merge=False)
    if others:
        header += f"\nfitted with {' '.join(others)}: run this preset with them"
    lines = "".join(f"# {line}\n" for line in header.splitlines())
    body = yaml.safe_dump(OmegaConf.to_container(tree), sort_keys=False)
    return f"# @package _global_\n{lines}{body}"


def sweep_text(
    model: list[str], names: list[str], values: np.ndarray, scenarios: list[str], header: str
) -> str:
    """A sweep file: the scenarios, the model's overrides and the fitted values (exact).

    Args:
        model: the model's overrides (the base model's, as the fit composed it).
        names: the fitted keys (dotted).
        values: (D,) their fitted values, in ``names``' order.
        scenarios: the scenarios the sweep runs.
        header: text written at the top, each line a comment.

    Returns:
        the sweep file's YAML text (``python -m jaxnav.sweep sweep=FILE`` runs it).
    """
    fitted = [f"{k}={config.exact(v)}" for k, v in zip(names, values, strict=True)]
    body = {"overrides": [f"scenario={','.join(scenarios)}", *model, *fitted]}
    return "".join(f"# {line}\n" for line in header.splitlines()) + yaml.safe_dump(
        body, sort_keys=False
    )


def validation_table(
    targets: pd.DataFrame, before: pd.DataFrame, after: pd.DataFrame, holdout: str | None
) -> pd.DataFrame:
    """The validation: each target value's percentile rank in the simulated distribution of
    the start and of the fit.

    Args:
        targets: the measured values (``scenario``, ``metric``, ``value`` columns).
        before: the start's results rows on the held-out trials (``scenario`` column).
        after: the fit's results rows on the same trials.
        holdout: the scenario left out of the fit; None: none.

    Returns:
        ``targets`` with ``fitted`` (its scenario was fitted), and for ``start`` and
        ``calibrated``: ``rank_*`` (``distance.percentile_ranks``), ``inside_*`` (the rank
        inside ``jaxnav.engine.stats.INSIDE``) and ``sim_median_*`` (the median of the usable
        simulated trials of the value's scenario and metric).
    """
    t = targets.copy()
    t["fitted"] = t["scenario"] != holdout
    for label, sim in (("start", before), ("calibrated", after)):
        t[f"rank_{label}"] = percentile_ranks(sim, targets)
        t[f"inside_{label}"] = stats.inside(t[f"rank_{label}"])
        med = {
            (s, m): np.nanmedian(g.loc[~excluded(g), m].to_numpy(np.float64))
            for s, g in sim.groupby("scenario")
            for m in targets["metric"].unique()
        }
        t[f"sim_median_{label}"] = [
            med.get((s, m), np.nan) for s, m in zip(t.scenario, t.metric, strict=True)
        ]
    return t


def summary_lines(val: pd.DataFrame, before: pd.DataFrame, after: pd.DataFrame) -> list[str]:
    """The counts the issue's targets name, before and after: target values inside the
    simulated range, measured/simulated tracking median ratios, the held-out scenario's
    tracking values inside, and exp 4's median time to goal.

    Args:
        val: ``validation_table``'s table.
        before: the start's results rows on the held-out trials.
        after: the fit's results rows on the same trials.

    Returns:
        the summary, one sentence a line.
    """
    out = []
    track = val[val.metric == "tracking_rms_m"]
    form = val[val.metric.str.startswith("rms_")]
    lo, hi = stats.INSIDE
    for label in ("start", "calibrated"):
        med_ratio = [
            float(np.median(g["value"]) / g[f"sim_median_{label}"].iloc[0])
            for _, g in track.groupby("scenario")
        ]
        out.append(
            f"{label}: tracking values inside the simulated {lo:g}-{hi:g}% range "
            f"{int(track[f'inside_{label}'].sum())}/{len(track)}; formation values "
            f"{int(form[f'inside_{label}'].sum())}/{len(form)}; measured/simulated tracking "
            f"median ratios {', '.join(f'{r:.2f}' for r in med_ratio)}"
        )
    held = val[~val.fitted]
    if len(held):
        tr = held[held.metric == "tracking_rms_m"]
        out.append(
            f"held out ({held.scenario.iloc[0]}): tracking values inside "
            f"{int(tr['inside_start'].sum())}/{len(tr)} before, "
            f"{int(tr['inside_calibrated'].sum())}/{len(tr)} after"
        )
    for label, sim in (("start", before), ("calibrated", after)):
        goal = sim[sim.scenario == "exp4"]
        if goal["goal_reached"].any():
            out.append(
                f"{label}: exp4 median time to goal "
                f"{np.nanmedian(goal['t_goal_s']):.1f} s (paper: about 70 s), "
                f"goal reached in {goal['goal_reached'].mean():.0%} of trials"
            )
    return out


def report_text(lines: list[str], *tables: pd.DataFrame) -> str:
    """A report in Markdown: ``lines`` as a list, then each table.

    Args:
        lines: the summary, one sentence a line.
        *tables: the tables, in order.

    Returns:
        The text.
    """
    parts = ["\n".join(f"- {line}" for line in lines)]
    parts += [t.to_markdown(index=False, floatfmt=".4g") for t in tables]
    return "\n\n".join(parts) + "\n"


def plot_history(history: pd.DataFrame, names: list[str], ranges: dict, stem: Path) -> list[Path]:
    """The loss (best and mean of each generation, log scale) and the search mean of each
    fitted key as a fraction of its range, over the generations.

    Args:
        history: ``jaxnav.engine.population.cma_minimize``'s history (``generation``,
            ``best_loss``, ``mean_loss``, ``mean_<name>``).
        names: the fitted keys.
        ranges: ``{key: [lo, hi]}`` of each fitted key.
        stem: the figure's path without suffix (its directory is made).

    Returns:
        the files written, ``stem.pdf`` and ``stem.png``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    ax0.plot(history.generation, history.best_loss, label="best of generation")
    ax0.plot(history.generation, history.mean_loss, label="generation mean", alpha=0.6)
    ax0.set(
        xlabel="generation", ylabel="loss (mean relative CRPS + w_fail x failures)", yscale="log"
    )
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


def calibrate(argv: list[str], out_dir: str | Path | None = None) -> dict:
    """Run a calibration (see the ``jaxnav.calibrate`` docstring) into ``out_dir``.

    Args:
        argv: the command line's overrides: the model's, ``calibrate.KEY=VALUE``,
            ``params=``, ``targets=``, ``holdout=`` and ``hydra.run.dir=DIR``.
        out_dir: the output directory; None: ``hydra.run.dir``, else
            ``outputs/calibrate/DATE/TIME``.

    Returns:
        ``names`` (the fitted keys), ``start`` (the search's start, clipped into the
        ranges) and ``fitted`` (the best candidate), (D,) each; ``history`` and
        ``validation`` (DataFrames); ``summary`` (``summary_lines``); ``out`` (the output
        directory); ``fit_s`` (the search's seconds) and ``cluster_steps`` (simulated in
        all, validation included).

    Raises:
        ConfigError: if ``holdout`` is not a scenario of the targets, or leaves no target
            to fit (and as ``compose_calibrate`` and ``load_targets`` raise it).
    """
    model, own, run_dir = split_args(argv)
    cc = compose_calibrate(own)
    targets = load_targets(cc.targets)
    scenarios = list(dict.fromkeys(targets["scenario"]))
    if cc.holdout is not None and cc.holdout not in scenarios:
        raise ConfigError(
            f"holdout={cc.holdout}: not a scenario of the targets; holdout must "
            f"be one of {', '.join(scenarios)}"
        )
    fit_targets = targets[targets.scenario != cc.holdout]
    if fit_targets.empty:
        raise ConfigError(f"holdout={cc.holdout}: leaves no target to fit")
    base = [*cc.base, *model]
    cfgs = {s: config.compose([f"scenario={s}", *base]) for s in scenarios}
    names, ranges = list(cc.params), cc.range_of()
    for k in names:  # a user's law's parameter: the range its controller file gives it
        if laws.is_param(k) and k not in ranges:
            ranges[k] = list(laws.param_range(cfgs[scenarios[0]], k, "the calibration"))
    lo = np.array([ranges[k][0] for k in names], np.float64)
    hi = np.array([ranges[k][1] for k in names], np.float64)
    # The search starts from the first scenario's values (clipped into the ranges); the start
    # that is validated is the base model itself, each scenario with its own values.
    x0 = np.clip([float(OmegaConf.select(cfgs[scenarios[0]], k)) for k in names], lo, hi)
    popsize = cc.popsize or 4 + int(3 * np.log(len(names)))
    tracker.check(base)
    out = cli.tool_output(out_dir, run_dir, "calibrate")
    rundir.write_record(out, "calibrate", argv, cfgs[scenarios[0]], cc)
    # Chunks of one generation's rows (within chunk_size): one compiled program throughout.
    fit = Batch(
        cfgs, names, popsize, cc.seed, min(cc.chunk_size, popsize * len(scenarios) * cc.trials)
    )
    fit_scenarios = [s for s in scenarios if s != cc.holdout]
    t0 = time.perf_counter()

    def evaluate(X: np.ndarray) -> np.ndarray:
        sim = fit.run(X, cc.trials)
        sim = sim[sim.scenario.isin(fit_scenarios)]
        return np.array(
            [loss(sim[sim.candidate == i], fit_targets, cc.w_fail) for i in range(len(X))]
        )

    def report(g, X, losses):
        log.info(
            "generation %d/%d: best loss %.4f (%.0f s)",
            g + 1,
            cc.generations,
            np.nanmin(losses),
            time.perf_counter() - t0,
        )

    post_lines: list[str] = []
    if cc.method == "abc":
        X = posterior.prior_sample(lo, hi, cc.abc_samples, cc.seed)
        losses, rows = posterior.evaluate(
            lambda Xb: fit.run(Xb, cc.trials),
            lambda part: loss(part[part.scenario.isin(fit_scenarios)], fit_targets, cc.w_fail),
            X,
            popsize,
        )
        keep = posterior.accepted(losses, cc.abc_accept)
        if not keep.any():
            raise ConfigError(
                f"calibrate.method=abc: none of the {len(X)} prior sets has a finite loss "
                "(every trial of every set failed or diverged); narrow the ranges"
            )
        shrink = posterior.shrinkage(X, keep, names, lo, hi)
        # The posterior predictive on held-out trials: not the ones that chose the sets.
        held = posterior.rows_of(
            lambda Xb: fit.run(Xb, cc.trials, HELD_OUT_TRIAL0), X[keep], popsize
        )
        checks, n_inside = posterior.predictive(rows, held, targets, len(X))
        checks["fitted"] = checks.scenario != cc.holdout
        history = pd.DataFrame(X, columns=names).assign(
            loss=losses, accepted=keep, n_inside=n_inside
        )
        post_lines = posterior.summary_lines(shrink, checks, n_inside, int(keep.sum()))
        shrink.to_csv(out / "posterior.csv", index=False)
        checks.to_csv(out / "predictive.csv", index=False)
        (out / "posterior.md").write_text(report_text(post_lines, shrink, checks))
        best = X[int(np.nanargmin(losses))]  # the point: the prior's set of smallest loss
        search = f"ABC: {len(X)} prior sets ({int(keep.sum())} accepted)"
    else:
        history = population.cma_minimize(
            evaluate,
            x0,
            lo,
            hi,
            sigma0=cc.sigma0,
            generations=cc.generations,
            popsize=popsize,
            seed=cc.seed,
            callback=report,
            names=names,
        )
        # The fit: the best candidate met, on the fit's trials (common keys: a deterministic
        # loss).
        best_row = history.loc[history.best_loss.idxmin()]
        best = np.array([best_row[n] for n in names])
        search = f"{cc.generations} generations x {popsize} candidates"
    fit_s = time.perf_counter() - t0
    # Validation: start and fit on held-out trials, as one batch of two candidates.
    sims = fit.run(
        np.stack([np.full_like(best, np.nan), best]), cc.validation_trials, HELD_OUT_TRIAL0
    )
    before, after = (sims[sims.candidate == i] for i in (0, 1))
    val = validation_table(targets, before, after, cc.holdout)
    lines = summary_lines(val, before, after) + post_lines
    steps = fit.steps_run
    header = (
        f"python -m jaxnav.calibrate {' '.join(argv)}\n"
        f"fitted: {', '.join(f'{k}={v:.4g}' for k, v in zip(names, best, strict=True))}"
        f"\n{search} x {len(fit_scenarios)} "
        f"scenarios x {cc.trials} trials; fit {fit_s:.0f} s, {steps:.3g} cluster-steps "
        f"in all\n" + "\n".join(lines)
    )
    (out / "calibrated.yaml").write_text(preset_text(names, best, cfgs[scenarios[0]], base, header))
    (out / "sweep.yaml").write_text(sweep_text(base, names, best, scenarios, header))
    history.to_csv(out / "history.csv", index=False)
    val.to_csv(out / "validation.csv", index=False)
    (out / "validation.md").write_text(report_text(lines, val))
    if cc.figures and cc.method == "cmaes":
        plot_history(history, names, ranges, out / "figures" / "calibrate_history")
    rundir.write_outcome(
        out,
        "calibrate",
        summary=lines,
        fitted={k: float(v) for k, v in zip(names, best, strict=True)},
    )
    tracker.log_run(out)
    return {
        "names": names,
        "start": x0,
        "fitted": best,
        "history": history,
        "validation": val,
        "summary": lines,
        "out": out,
        "fit_s": fit_s,
        "cluster_steps": steps,
    }


def help_text(argv: list[str]) -> str:
    """``--help``: usage, the calibration's keys with the values ``argv`` gives them.

    Args:
        argv: the command line, Hydra's flags removed.

    Returns:
        the help text.
    """
    cc = compose_calibrate(split_args(argv)[1])
    return cli.tool_help(
        "python -m jaxnav.calibrate [--help] [--config-dir DIR] [model overrides] "
        "[params=[a,b,...]] [targets=paper|FILE.csv] [holdout=SCENARIO]",
        sys.modules[__package__].__doc__.split("\n\n")[1],  # jaxnav.calibrate's
        OmegaConf.structured(cc),
        CalibrateConfig,
        "calibrate",
        (f"keys with a range to fit (params=[...]): {', '.join(cc.range_of())}", ""),
    )


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.calibrate``: run the calibration (``jaxnav.cli.tool_main``:
    ``--help``, ``--cfg job`` and ``--info`` answered instead; bad input one line on stderr
    and exit status 2), then print its summary and the path of ``calibrated.yaml``.

    Args:
        argv: the command line; None: ``sys.argv[1:]``.
    """
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(message)s")
    res = cli.tool_main(
        "jaxnav.calibrate",
        sys.argv[1:] if argv is None else argv,
        help_text,
        lambda a: OmegaConf.to_yaml(OmegaConf.structured(compose_calibrate(split_args(a)[1]))),
        calibrate,
    )
    if res is None:
        return
    for line in res["summary"]:
        print(line)
    print(res["out"] / "calibrated.yaml")
