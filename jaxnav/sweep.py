"""The main job: ``python -m jaxnav.sweep [overrides]``.

Every override is Hydra's syntax; a comma list (``cluster_size=0.5,0.7,0.8``), a range
(``noise.latency_s=range(0,0.5,0.1)``) or a list of group choices (``scenario=exp1,exp4``)
makes a sweep axis, and all axes together form a Cartesian grid. ``sweep=NAME`` adds the
overrides of ``sweeps/NAME.yaml`` (the command line's own come after them and win).

The whole grid times ``trials`` runs as one compiled program: grid points and trials
flattened into one batch axis, in fixed-size chunks (the last one padded), each chunk split
evenly across all local JAX devices. Trial k's key is ``fold_in(key(seed), k)`` at every grid
point (common random numbers), so its result does not depend on the chunk, the devices or the
rest of the grid. Values are validated before anything compiles; chunks are written as they
finish, and ``resume=DIR`` finishes an interrupted sweep.
"""

from __future__ import annotations

import logging
import signal
import sys
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf

from jaxnav import cli, tracker
from jaxnav.engine import columns, config, plan, rundir, runner


def run_sweep(
    overrides: list[str],
    out_dir: str | Path | None = None,
    progress: bool = False,
    track: bool = True,
) -> tuple[pd.DataFrame, pd.DataFrame] | None:
    """Run a sweep as the command line does: ``jaxnav.engine.runner.run_sweep`` (what it
    writes, checks and raises is said there), then, once the sweep is finished, its figures
    (``jaxnav.analysis.figures.after_run``; none with ``figures=false``), their log lines in
    the sweep's log, and, with ``tracker=mlflow``, the finished run directory logged to
    MLflow (``jaxnav.tracker.log_run``, which never stops the sweep).

    Args:
        overrides: Hydra overrides, as on the command line (without Hydra's flags).
        out_dir: the output directory; None: ``resume=``, else ``hydra.run.dir=``, else
            ``outputs/DATE/TIME`` (``jaxnav.engine.rundir.run_dir_of``).
        progress: show a progress bar of the chunks.
        track: log to the tracker; False for a command that logs the directory itself once
            its own outputs are there (``jaxnav.sensitivity``).

    Returns:
        (results, summary) DataFrames, or None for ``shard=I`` (no figures then).

    Raises:
        ConfigError: as ``jaxnav.engine.runner.run_sweep``; for ``tracker=mlflow`` without
            MLflow (``jaxnav.tracker.check``), before anything runs.
    """
    parsed = plan.parse(overrides)  # bad input refused before anything runs
    tracker.check(parsed.fixed)
    out = Path(out_dir) if out_dir is not None else rundir.run_dir_of(parsed)
    done = runner.run_sweep(overrides, out_dir=out, progress=progress)
    if done is not None:
        from jaxnav.analysis import figures  # matplotlib only when there are figures to draw

        with rundir.logging_to(out):
            figures.after_run(out)
        if track:
            tracker.log_run(out)
    return done


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.sweep``: Hydra's flags (``--help``, ``--cfg job``, ``--info``)
    print and return; else run the sweep (``run_sweep``, with a progress bar) and print its
    summary (``print_summary``), or, for ``shard=I``, where its rows are and how to merge
    them. SIGTERM ends it as Ctrl-C does.

    Args:
        argv: the command line after the program's name; None: ``sys.argv[1:]``.

    Raises:
        SystemExit: with status 130 when interrupted (Ctrl-C or SIGTERM; finished chunks are
            kept and the message says how to resume), and as ``jaxnav.cli.cli_errors`` says
            (2 bad input, 1 rows missing, 3 a refused write).
    """
    runner.use_all_cpu_cores()
    runner.use_compilation_cache()
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    signal.signal(signal.SIGTERM, cli.interrupt)
    argv = sys.argv[1:] if argv is None else argv
    out = None
    try:
        with cli.cli_errors("jaxnav.sweep"):
            flags, argv = cli.hydra_flags(argv)
            if flags.help or flags.info or flags.cfg:
                print(
                    cli.sweep_help("python -m jaxnav.sweep", __doc__, argv)
                    if flags.help
                    else cli.info_text(argv)
                    if flags.info
                    else composed_configs(argv)
                )
                return
            out = rundir.run_dir_of(plan.parse(argv))
            done = run_sweep(argv, out_dir=out, progress=True)
    except KeyboardInterrupt:
        where = f"; finished chunks are in {out / 'chunks'}" if out else ""
        print(
            f"\njaxnav.sweep: interrupted{where}; to finish the sweep run: "
            f"python -m jaxnav.sweep resume={out}",
            file=sys.stderr,
        )
        sys.exit(130)
    if done is None:
        print(
            f"jaxnav.sweep: this shard's rows are in {out / 'chunks'}; when every shard has "
            f"finished: python -m jaxnav.merge {out}",
            file=sys.stderr,
        )
        return
    print_summary(done[1], out)


def composed_configs(overrides: list[str]) -> str:
    """``--cfg job``: the composed config of each grid point, as YAML, each under a comment
    that names its point.

    Args:
        overrides: the command line's overrides (Hydra's flags split off).

    Returns:
        The YAML documents, one per grid point, in grid order.
    """
    parsed = plan.parse(overrides)
    parts = []
    for g, point in enumerate(parsed.points()):
        cfg = config.compose(parsed.fixed + [f"{k}={v}" for k, v in point.items()])
        name = ", ".join(f"{k}={v}" for k, v in point.items()) or "the only one"
        parts.append(f"# grid point {g}: {name}\n{OmegaConf.to_yaml(cfg)}")
    return "\n".join(parts)


def print_summary(summary: pd.DataFrame, out: Path) -> None:
    """The command line's report on stdout: the summary's main columns, then the path of
    summary.csv.

    The columns: the swept ones, ``n``, the success rate with its interval, mean, median and
    p95 of each primitive's error that has values (else of the first), the median time to
    acquire and ``n_excluded``.

    Args:
        summary: the sweep's summary, one row per grid point (``summary.csv``).
        out: the sweep's output directory, which holds ``summary.csv``.
    """
    swept = list(summary.columns[1 : summary.columns.get_loc("n")])  # after grid_point

    def shown(e: columns.ErrorColumn) -> list[str]:
        return [e.summary_column(q) for q in ("mean", "median", "p95")]

    errors = [
        shown(e)
        for e in columns.PRIMITIVE_ERRORS
        if e.summary_column("mean") in summary and summary[e.summary_column("mean")].notna().any()
    ]
    show = [
        *swept,
        "n",
        "success_rate",
        "success_lo",
        "success_hi",
        *(sum(errors, []) or shown(columns.PRIMITIVE_ERRORS[0])),
        "t_acquire_median_s",
        "n_excluded",
    ]
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(summary[show].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(out / "summary.csv")


if __name__ == "__main__":
    main()
