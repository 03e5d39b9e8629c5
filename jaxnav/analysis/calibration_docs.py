"""Regenerate the calibration's documented results (``docs/calibration.md``).

``python -m analysis.calibration_docs [--out DIR] [--generations N] [--holdout-generations N]
[--trials N] [--ship]``

1. the fit to the paper's Tables 1-8 of each model of ``MODELS`` (``DIR/fit`` for the
   shipped preset's, ``DIR/NAME/fit`` for the others): the shipped preset's parameters
   (``FIT``), then with the paper's mixed starts (``MIXED``), under each speed-limit rule;
2. each model's four leave-one-experiment-out fits (``holdout_expN`` beside its fit), and
   the models scored on them: the held-out experiments' tracking values inside;
3. with ``--ship``: the fit's preset of the model best on the held-out experiments becomes
   ``conf/noise/calibrated.yaml`` if it is better there than the shipped preset's model
   (the runs of the steps below, which run ``noise=calibrated``, are then run again);
4. ``python -m jaxnav.sweep sweep=paper noise=paper,calibrated trials=200`` (``DIR/check``),
   scored against the issue's targets: the paper's tracking and formation values inside the
   simulated distributions, the simulated tracking medians against the paper's, exp 4's median
   time to reach its saddle, each experiment's failures and where they end; and every
   target value's percentile rank under ``noise=calibrated``;
5. the calibrated model with larger robot-to-robot sensor differences (``SENSORS``,
   ``DIR/sensors_*``), scored the same way, with each experiment's success rate;
6. exp 4 from the ridge's upper end (``DIR/exp4_*``): how often the cluster holds the deep
   saddle, or stops at the shallow one, against the start below the maximum; and from the
   upper end under the model's other readings (``EXP4_RULES``, ``DIR/exp4_rules``);
7. the calibrated model measured as the paper measured (``MEASURED``, ``DIR/measured``):
   the errors from the tracking system's poses, trials running on past their goal, and
   (``UPLINK``, ``DIR/uplink``) the readings, and the poses, reaching the workstation over
   the WiFi like the commands, scored the same way;
8. the posterior over ``FIT``'s parameters (``POSTERIOR``, ``DIR/posterior``;
   ``jaxnav.calibrate.posterior``): which the paper's values pin down, the posterior
   predictive rank of each, and the values no parameter set within the ranges reaches;

and rewrites the page's tables, its generated blocks (``jaxnav.analysis.blocks``), and
``DIR/calibration_results.md`` with the same tables. A step whose output is already in
``DIR`` is not run again. The ranks are each measured trial's among single simulated trials,
and "inside" is ``jaxnav.engine.stats.INSIDE``, as the results contract defines them.
"""

from __future__ import annotations

import functools
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from jaxnav import calibrate
from jaxnav.analysis import blocks, paper
from jaxnav.engine import config, runner, stats

PAGE = blocks.DOCS / "calibration.md"
SHIPPED = config.CONF_DIR / "noise" / "calibrated.yaml"
FIT = [
    "noise.sensor_sigma",
    "noise.banding_sigma",
    "noise.footprint_m",
    "noise.latency_s",
    "noise.latency_jitter_s",
    "noise.dropout_prob",
    "noise.tracking_delay_s",
    "noise.wheel_radius_sigma",
    "noise.motor_gain_sigma",
    "noise.slip_sigma",
    "noise.sensor_gain_sigma",
    "noise.sensor_offset_sigma",
    "robot.v_max_m_s",
    "controller.k_d",
    "controller.k_beta",
    "controller.k_phi",
    "scenario.start_lateral_m",
    "scenario.start_heading_rad",
    "scenario.formation_jitter_m",
    "scenario.heading_jitter_rad",
]


# The paper's mixed starts (Section IV: "on the feature, off the feature, aligned and
# misaligned"): the shares of each condition fitted, their bands at their defaults.
MIXED = ["scenario.start_off_prob", "scenario.start_misaligned_prob"]
# The models fitted, by name: (fitted keys, base overrides beyond calibrate.base). The first
# is the shipped preset's model; the others are the candidates that may replace it.
MODELS = {
    "shipped": (FIT, []),
    "mixed": (FIT + MIXED, []),
    "mixed_formation": (FIT + MIXED, ["robot.saturation=formation"]),
}
# The posterior: rejection ABC over the shipped preset's parameters (FIT) on the fit's loss.
POSTERIOR = ["calibrate.method=abc", "calibrate.abc_samples=1024", "calibrate.abc_accept=0.05"]
# The runs of noise=calibrated: run again when another preset is shipped.
CALIBRATED_RUNS = ["check", "sensors_*", "measured", "uplink"]


# Sensor differences beyond the fit's: what larger ones do to the calibrated model.
SENSORS = {
    "gain": "noise.sensor_gain_sigma=0.05,0.1",
    "offset": "noise.sensor_offset_sigma=0.02,0.05",
}
# Like with like: the calibrated model's errors measured from the tracking system's poses, as
# the paper's tables were, and its trials running on past their goal, as the paper's did.
MEASURED = ["sim.metric_poses=truth,tracked", "scenario.stop_at_goal=true,false"]
# The readings (and poses) over the WiFi, the other choices at their defaults.
UPLINK = ["sim.uplink=readings,readings_and_poses"]


def fit_argv(generations: int, holdout: str | None = None, model: str = "shipped") -> list[str]:
    """The overrides of ``python -m jaxnav.calibrate`` that fit a model of ``MODELS``.

    Args:
        generations: CMA-ES generations of the fit (``calibrate.generations``).
        holdout: the experiment to leave out of the fit (``holdout=``, e.g. ``"exp1"``);
            None or empty: fit all four.
        model: the model's name in ``MODELS`` (its fitted keys and base overrides).

    Returns:
        The overrides, ``params=[...]`` first.
    """
    keys, base = MODELS[model]
    return [
        f"params=[{','.join(keys)}]",
        f"calibrate.generations={generations}",
        *([f"calibrate.base=[noise=paper,{','.join(base)}]"] if base else []),
        *([f"holdout={holdout}"] if holdout else []),
    ]


def model_dir(out: Path, model: str) -> Path:
    """Where a model's fits are (``fit``, ``holdout_expN``).

    Args:
        out: the calibration's output directory (``DIR``).
        model: the model's name in ``MODELS``.

    Returns:
        ``out`` itself for the shipped preset's model, ``out / model`` for the others.
    """
    return out if model == "shipped" else out / model


def run_fit(out: Path, argv: list[str]) -> Path:
    """Run the calibration ``argv`` into ``out`` (``jaxnav.calibrate.calibrate``), unless
    its ``validation.csv`` is already there.

    Args:
        out: the fit's output directory.
        argv: the calibration's overrides (``fit_argv``).

    Returns:
        ``out``.
    """
    if not (out / "validation.csv").exists():
        calibrate.calibrate(argv, out)
    return out


def target_scores(results: pd.DataFrame, by: str = "noise") -> pd.DataFrame:
    """Per value of column ``by``: the issue's target quantities from a ``sweep=paper`` run,
    and each experiment's success rate.

    The columns: how many of the paper's 20 tracking and 28 formation values lie inside the
    simulated distributions (``jaxnav.engine.stats.inside`` of each value's percentile rank
    among single simulated trials), the paper's tracking median over the simulated one per
    experiment (trials that count in no error distribution left out), exp 4's median time to
    its saddle [s] (``t_goal_s`` less the scenario's ``hold_s``) and the share of its trials
    that reached it, each experiment's success rate, and its failed trials with how many of
    them end behind their start (``behind_start``).

    Args:
        results: the rows of a ``sweep=paper`` run (its ``results.parquet``), all four
            experiments at every value of ``by``.
        by: the column whose values are the table's rows (``"noise"``, or a swept key such as
            ``"noise.sensor_gain_sigma"``).

    Returns:
        One row per value of ``by``, in the order they first appear (format its columns with
        ``SCORE_FMT``).
    """
    targets = calibrate.paper_targets()
    rows = []
    hold_s = float(config.compose(["scenario=exp4"]).scenario.hold_s)
    for value, sim in results.groupby(by, sort=False):
        sim = sim.assign(t_reach_s=sim["t_goal_s"] - hold_s)
        rank = calibrate.percentile_ranks(sim, targets)
        inside = stats.inside(rank)
        track = targets.metric == "tracking_rms_m"
        form = targets.metric.str.startswith("rms_")
        medians = []
        for exp in paper.EXPERIMENTS:
            g = sim[(sim.scenario == exp) & ~calibrate.excluded(sim)]
            measured = targets[track & (targets.scenario == exp)]["value"]
            medians.append(np.median(measured) / np.nanmedian(g["tracking_rms_m"]))
        exp4 = sim[sim.scenario == "exp4"]
        success = sim.groupby("scenario")["success"].mean()
        rows.append(
            {
                by: str(value),
                "tracking inside (of 20)": int(inside[track].sum()),
                "formation inside (of 28)": int(inside[form].sum()),
                "paper / simulated tracking median, exp 1-4": ", ".join(
                    f"{m:.2f}" for m in medians
                ),
                "exp 4 median time to saddle (s)": float(np.nanmedian(exp4["t_reach_s"])),
                "exp 4 saddle reached": f"{exp4['goal_reached'].mean():.1%}",
                "success, exp 1-4": ", ".join(f"{success[e]:.0%}" for e in paper.EXPERIMENTS),
                "failed / of them ending behind their start, exp 1-4": ", ".join(
                    "{} / {}".format(*behind_start(sim[sim.scenario == e], e))
                    for e in paper.EXPERIMENTS
                ),
            }
        )
    return pd.DataFrame(rows)


SCORE_FMT = ("g", "g", "g", "g", ".1f", "g", "g", "g")  # target_scores' columns: times .1f


def behind_start(rows: pd.DataFrame, scenario: str) -> tuple[int, int]:
    """(failed trials, those of them whose final position projects onto the centerline
    behind the start, against the direction of travel) of one scenario's rows.

    Args:
        rows: one scenario's result rows (columns ``success``, ``final_x_m`` and
            ``final_y_m`` [m]).
        scenario: that scenario's name (``"exp1"`` ... ``"exp4"``), whose field, start
            (``scenario.start_v``) and direction of travel (``scenario.travel_sign``) the
            projection uses.

    Returns:
        (failed trials, those of them that end behind their start).
    """
    from jaxnav import field

    params = _params(scenario)
    failed = rows[~rows["success"].astype(bool)]
    v = np.asarray(
        field.value_and_projection_at(
            params.field,
            np.asarray(failed["final_x_m"], np.float32),
            np.asarray(failed["final_y_m"], np.float32),
        )[2]
    )
    back = np.sign(v - float(params.scenario.start_v)) != float(params.scenario.travel_sign)
    return len(failed), int(back.sum())


@functools.cache
def _params(scenario: str):
    return config.build(config.compose([f"scenario={scenario}", "noise=none"]))[0]


def rank_table(results: pd.DataFrame, noise: str) -> pd.DataFrame:
    """Every target value's percentile rank among ``noise``'s simulated trials: one row per
    metric, one column per experiment (the tracking row lists the five trials).

    Args:
        results: the rows of a ``sweep=paper`` run that swept ``noise`` (its
            ``results.parquet``).
        noise: the noise condition whose trials rank the targets (e.g. ``"calibrated"``).

    Returns:
        The ranks (0-100, ties half) as text, integers from 1 up and 0, one decimal below 1;
        blank where an experiment has no such metric.
    """
    hold_s = float(config.compose(["scenario=exp4"]).scenario.hold_s)
    sim = results[results["noise"] == noise]
    sim = sim.assign(t_reach_s=sim["t_goal_s"] - hold_s)
    targets = calibrate.paper_targets()
    targets["rank"] = calibrate.percentile_ranks(sim, targets)
    table = targets.groupby(["metric", "scenario"], sort=False)["rank"].apply(
        lambda r: ", ".join(f"{x:.0f}" if x >= 1 or x == 0 else f"{x:.1f}" for x in r)
    )
    return table.unstack("scenario").fillna("")


EXP4 = ["scenario=exp4", "noise=paper", "duration_s=150", "trials=96", "record=0", "figures=false"]
EXP4_RUNS = {
    "deep": ["scenario.start_v=0.85,0.7", "scenario.goal_saddle=2"],
    "shallow": ["scenario.start_v=0.85,0.7", "scenario.goal_saddle=1"],
    "below": [],
}  # scenario=exp4's own start: its first saddle is the deep one
# Exp 4 from the ridge's upper end to the deep saddle under the model's other readings: the
# speed-limit rule, the readings over the WiFi, the start heading (aligned, or the
# scenario's spread of up to 45 degrees).
EXP4_RULES = [
    "scenario.start_v=0.85",
    "scenario.goal_saddle=2",
    "robot.saturation=per_robot,formation",
    "sim.uplink=none,readings",
    "scenario.start_heading_rad=0,0.785",
]


def sweep_rows(run: Path, overrides: list[str]) -> pd.DataFrame:
    """The rows of ``python -m jaxnav.sweep`` with ``overrides`` in ``run``, the sweep run
    only if its ``results.parquet`` is not there yet.

    Args:
        run: the sweep's output directory.
        overrides: its overrides.

    Returns:
        Its results.
    """
    if not (run / "results.parquet").exists():
        runner.run_sweep(overrides, out_dir=run)
    return pd.read_parquet(run / "results.parquet")


def exp4_start_rows(out: Path) -> pd.DataFrame:
    """Exp 4 from the ridge's upper end (start_v 0.85, 0.7) and from its own start: the
    deep saddle reached and held, the shallow one held, ends near the shallow one.

    Runs the sweeps of ``EXP4_RUNS`` (``EXP4``'s 96 trials, 150 s each) into
    ``out/exp4_deep``, ``out/exp4_shallow`` and ``out/exp4_below``, each unless its
    ``results.parquet`` is already there.

    Args:
        out: the calibration's output directory (``DIR``).

    Returns:
        One row per start from the ridge's upper end, then one for ``scenario=exp4``'s own
        start: the share holding each saddle, the median time to hold it [s], the share ending
        within 0.4 m of the shallow saddle and the median tracking RMS [mm].
    """
    runs = {
        name: sweep_rows(out / f"exp4_{name}", [*EXP4, *extra]) for name, extra in EXP4_RUNS.items()
    }
    own = float(config.compose(["scenario=exp4"]).scenario.start_v)
    rows = []
    for v, deep in runs["deep"].groupby("scenario.start_v", sort=False):
        sh = runs["shallow"][runs["shallow"]["scenario.start_v"] == v]
        rows.append(
            {
                "start (centerline y, field units)": v,
                **_reached(deep, "deep"),
                **_reached(sh, "shallow"),
                "end within 0.4 m of the shallow saddle": (
                    f"{(sh['centre_goal_dist_m'] < 0.4).mean():.0%}"
                ),
                "tracking RMS median (mm)": _tracking_mm(deep),
            }
        )
    below = runs["below"]
    rows.append(
        {
            "start (centerline y, field units)": f"{own} (`scenario=exp4`)",
            **_reached(below, "deep"),
            "tracking RMS median (mm)": _tracking_mm(below),
        }
    )
    return pd.DataFrame(rows).fillna("")


def exp4_rule_rows(out: Path) -> pd.DataFrame:
    """Exp 4 from the ridge's upper end (start_v 0.85) to the deep saddle under each
    combination of ``EXP4_RULES`` (``EXP4``'s 96 trials, 150 s each, into
    ``out/exp4_rules`` unless its ``results.parquet`` is there).

    Args:
        out: the calibration's output directory (``DIR``).

    Returns:
        One row per combination: the share holding the deep saddle, the median time to
        hold it [s] and the median tracking RMS [mm].
    """
    results = sweep_rows(out / "exp4_rules", [*EXP4, *EXP4_RULES])
    keys = [axis.split("=")[0] for axis in EXP4_RULES[2:]]
    rows = []
    for values, g in results.groupby(keys, sort=False):
        rows.append(
            {
                **dict(zip(keys, values, strict=True)),
                **_reached(g, "deep"),
                "tracking RMS median (mm)": _tracking_mm(g),
            }
        )
    return pd.DataFrame(rows)


def _reached(rows: pd.DataFrame, which: str) -> dict:
    """Share of trials that reached and held their saddle, and their median time [s]."""
    hit = rows["goal_reached"].astype(bool)
    return {
        f"hold the {which} saddle": f"{hit.mean():.0%}",
        f"median time to hold the {which} (s, incl. the 5 s hold)": (
            f"{rows.loc[hit, 't_goal_s'].median():.0f}" if hit.any() else ""
        ),
    }


def _tracking_mm(rows: pd.DataFrame) -> str:
    return f"{1000 * rows.loc[~calibrate.excluded(rows), 'tracking_rms_m'].median():.0f}"


def posterior_text(run: Path) -> str:
    """The posterior's block: its summary, each parameter's prior and posterior, and each
    target value's posterior predictive rank with the best rank any prior set reaches.

    Args:
        run: the ABC calibration's directory (``posterior.csv``, ``predictive.csv``,
            ``history.csv``).

    Returns:
        Markdown.
    """
    from jaxnav.calibrate import posterior

    shrink = pd.read_csv(run / "posterior.csv")
    checks = pd.read_csv(run / "predictive.csv")
    samples = pd.read_csv(run / "history.csv")
    lines = posterior.summary_lines(
        shrink, checks, samples.n_inside.to_numpy(), int(samples.accepted.sum())
    )
    cols = ["scenario", "metric", "value", "rank_posterior", "best_rank", "reachable"]
    return "\n".join(
        [
            *[f"- {line}" for line in lines],
            "",
            shrink.to_markdown(index=False, floatfmt=".4g"),
            "",
            checks[cols].to_markdown(index=False, floatfmt=".4g"),
        ]
    )


def model_rows(out: Path) -> pd.DataFrame:
    """The models of ``MODELS`` side by side: each fit's validation on all four experiments
    (tracking and formation values inside, exp 4's median time to its saddle) and the
    held-out experiments' tracking values inside, per experiment and in all.

    Args:
        out: the calibration's output directory (``model_dir`` of each model).

    Returns:
        One row per model, in ``MODELS``' order.
    """
    rows = []
    for name, (keys, base) in MODELS.items():
        where = model_dir(out, name)
        val = pd.read_csv(where / "fit" / "validation.csv")
        held = holdout_rows(where)["after (of 5)"]
        rows.append(
            {
                "model": name,
                "fitted keys": len(keys),
                "base": " ".join(base) or "-",
                "tracking inside (of 20)": int(
                    val.loc[val.metric == "tracking_rms_m", "inside_calibrated"].sum()
                ),
                "formation inside (of 28)": int(
                    val.loc[val.metric.str.startswith("rms_"), "inside_calibrated"].sum()
                ),
                "held-out tracking inside, exp 1-4 (of 5 each)": ", ".join(map(str, held)),
                "held out in all (of 20)": int(held.sum()),
            }
        )
    return pd.DataFrame(rows)


def best_model(models: pd.DataFrame) -> str:
    """The model most of whose held-out values lie inside; the shipped preset's on a tie
    (it is replaced only by a better one).

    Args:
        models: ``model_rows``' table.

    Returns:
        The model's name.
    """
    score = models.set_index("model")["held out in all (of 20)"]
    return str(score.idxmax()) if score.max() > score["shipped"] else "shipped"


def holdout_rows(out: Path) -> pd.DataFrame:
    """The leave-one-experiment-out fits: per held-out experiment, how many of its five
    tracking values lie inside before and after the fit, their ranks after, and the fitted
    sensor gain and offset sigmas.

    Args:
        out: the calibration's output directory, holding each fit in ``holdout_expN``
            (its ``validation.csv`` and ``calibrated.yaml``).

    Returns:
        One row per experiment of ``jaxnav.analysis.paper.EXPERIMENTS``.
    """
    rows = []
    for exp in paper.EXPERIMENTS:
        val = pd.read_csv(out / f"holdout_{exp}" / "validation.csv")
        held = val[(val.scenario == exp) & (val.metric == "tracking_rms_m")]
        fitted = yaml.safe_load((out / f"holdout_{exp}" / "calibrated.yaml").read_text())
        rows.append(
            {
                "held out": exp,
                "tracking inside before (of 5)": int(held.inside_start.sum()),
                "after (of 5)": int(held.inside_calibrated.sum()),
                "ranks after": ", ".join(f"{r:.0f}" for r in held.rank_calibrated),
                "sensor gain, offset fitted": "{sensor_gain_sigma:.3f}, "
                "{sensor_offset_sigma:.4f}".format(**fitted["noise"]),
            }
        )
    return pd.DataFrame(rows)


HEADINGS = {
    "targets": "Targets",
    "measured": "Measured as the paper measured",
    "sensors": "Larger sensor differences",
    "exp4_starts": "Exp 4 from the ridge's upper end",
    "exp4_rules": "Exp 4 from the upper end under the model's readings",
    "holdout": "Leave one experiment out",
    "posterior": "The posterior",
    "models": "The models compared",
    "fit": "The fit (conf/noise/calibrated.yaml)",
}  # the page's generated blocks, and the headings of calibration_results.md


def measured_scores(results: pd.DataFrame, axes: list[str] = MEASURED) -> pd.DataFrame:
    """``target_scores`` of a sweep over model choices, one row per combination of them.

    Args:
        results: the rows of ``sweep=paper noise=calibrated`` over ``axes``.
        axes: the sweep's axes (``MEASURED``, ``UPLINK``).

    Returns:
        ``target_scores`` by a column ``measured`` that names each combination
        (``sim.metric_poses=tracked, scenario.stop_at_goal=False``).
    """
    keys = [axis.split("=")[0] for axis in axes]
    named = (
        results[keys]
        .astype(str)
        .apply(lambda row: ", ".join(f"{k}={v}" for k, v in zip(keys, row, strict=True)), axis=1)
    )
    return target_scores(results.assign(measured=named), by="measured")


def page_blocks(
    out: Path,
    results: pd.DataFrame,
    sensors: list[pd.DataFrame],
    starts: pd.DataFrame,
    measured: pd.DataFrame,
) -> dict[str, str]:
    """The page's generated blocks, by key (``HEADINGS``): the check sweep's target scores
    and ranks (``results``), the scores measured as the paper measured, the sensor sweeps'
    scores, exp 4's starts, the leave-one-out fits and the shipped preset (the fit's, after
    ``--ship``).

    Args:
        out: the calibration's output directory, holding the leave-one-out fits
            (``holdout_rows``).
        results: the rows of the check sweep (``sweep=paper noise=paper,calibrated``).
        sensors: the sensor sweeps' ``target_scores``, one table per entry of ``SENSORS``.
        starts: exp 4's starts (``exp4_start_rows``).
        measured: ``measured_scores`` of the ``MEASURED`` and ``UPLINK`` sweeps.

    Returns:
        Block key -> its Markdown text.
    """
    trials = int(results.groupby(["scenario", "noise"]).size().max())
    return {
        "targets": "\n".join(
            [
                f"{trials} trials per experiment and noise condition:",
                "",
                target_scores(results).to_markdown(index=False, floatfmt=SCORE_FMT),
                "",
                "Percentile ranks of the paper's values under noise=calibrated (each measured "
                "trial on its own):",
                "",
                rank_table(results, "calibrated").to_markdown(),
            ]
        ),
        "measured": measured.to_markdown(index=False, floatfmt=SCORE_FMT),
        "sensors": "\n\n".join(t.to_markdown(index=False, floatfmt=SCORE_FMT) for t in sensors),
        "exp4_starts": starts.to_markdown(index=False),
        "exp4_rules": exp4_rule_rows(out).to_markdown(index=False),
        "holdout": holdout_rows(out).to_markdown(index=False),
        "models": model_rows(out).to_markdown(index=False),
        "posterior": posterior_text(out / "posterior"),
        # The shipped preset: what noise=calibrated, and so every table above, runs.
        "fit": "\n".join(["```yaml", SHIPPED.read_text().rstrip(), "```"]),
    }


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): run what ``--out`` lacks, rewrite the
    page's blocks and ``DIR/calibration_results.md``, and print both paths.

    Options: ``--out DIR`` (default ``runs/calibration_docs``), ``--generations N`` (the
    fit's CMA-ES generations, 48), ``--holdout-generations N`` (each leave-one-out fit's,
    16), ``--trials N`` (trials per point of the check and sensor sweeps, 200), ``--ship``.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    from jaxnav import cli

    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/calibration_docs", help="output directory")
    ap.add_argument("--generations", type=int, default=48, help="CMA-ES generations of the fit")
    ap.add_argument(
        "--holdout-generations",
        type=int,
        default=16,
        help="CMA-ES generations of each leave-one-out fit",
    )
    ap.add_argument("--trials", type=int, default=200, help="trials per check sweep point")
    ap.add_argument(
        "--ship",
        action="store_true",
        help="write the preset of the model best on the held-out experiments to "
        "conf/noise/calibrated.yaml, if better there than the shipped preset's model (else "
        "the shipped preset is left as it is, not refitted)",
    )
    args = ap.parse_args(argv)
    runner.use_all_cpu_cores()
    runner.use_compilation_cache()
    out = Path(args.out)
    for model in MODELS:
        where = model_dir(out, model)
        run_fit(where / "fit", fit_argv(args.generations, model=model))
        for exp in paper.EXPERIMENTS:
            run_fit(where / f"holdout_{exp}", fit_argv(args.holdout_generations, exp, model))
    run_fit(out / "posterior", [f"params=[{','.join(FIT)}]", *POSTERIOR])
    best = best_model(model_rows(out))
    print(f"best on the held-out experiments: {best}")
    if args.ship and best != "shipped":
        shutil.copy(model_dir(out, best) / "fit" / "calibrated.yaml", SHIPPED)
        for pattern in CALIBRATED_RUNS:  # they ran the preset shipped before
            for run in out.glob(pattern):
                shutil.rmtree(run)

    def paper_sweep(name: str, overrides: list[str]) -> pd.DataFrame:
        """The rows of ``sweep=paper`` with ``overrides`` in ``DIR/name``, run if missing."""
        return sweep_rows(
            out / name,
            ["sweep=paper", *overrides, f"trials={args.trials}", "record=0", "figures=false"],
        )

    results = paper_sweep("check", ["noise=paper,calibrated"])
    sensors = [
        target_scores(
            paper_sweep(f"sensors_{name}", ["noise=calibrated", axis]), axis.split("=")[0]
        )
        for name, axis in SENSORS.items()
    ]
    measured = pd.concat(
        [
            measured_scores(paper_sweep("measured", ["noise=calibrated", *MEASURED])),
            measured_scores(paper_sweep("uplink", ["noise=calibrated", *UPLINK]), UPLINK),
        ]
    )
    starts = exp4_start_rows(out)
    generated = page_blocks(out, results, sensors, starts, measured)
    (out / "calibration_results.md").write_text(
        "".join(f"## {HEADINGS[key]}\n\n{text}\n\n" for key, text in generated.items())
    )
    for key, text in generated.items():
        blocks.replace_block(PAGE, "calibration_docs", key, text)
    print(out / "calibration_results.md")
    print(PAGE)


if __name__ == "__main__":
    main()
