"""Global sensitivity analysis of a sweep's outputs to its parameters:
``python -m jaxnav.sensitivity [overrides] [outputs=a,b] [analyze=DIR]``.

The overrides are a sweep's (``jaxnav.sweep``) with a design (``jaxnav.design``):
``design=saltelli`` for Sobol' first-order and total indices (second-order too, unless
``second_order=false``), ``design=morris`` for Morris' mu*, mu and sigma, the cheap screening
step; ``trials=`` at least 3. The sweep runs as any sweep does (chunked, sharded, resumable)
into its directory; then the indices of each output (``jaxnav.engine.indices``).
``analyze=DIR`` computes them again from a finished run without running anything; the same
run gives the same table every time.

**Trial noise.** A point's mean over T trials carries the trials' noise, which acts as an
input no parameter owns: left in, it deflates every first-order index and inflates every
total one. The Sobol' indices are those of the conditional mean, the output averaged over
the trials' dice: each estimator's products of two points' means are replaced by their
unbiased estimates from the paired trials, which takes the noise out. Each interval carries
the error over the design's rows and over the trials (the trials every point shares, under
common random numbers, by a jackknife over trials), Fieller's interval of the ratio with
Student's quantile. ``noise_share`` is the share of the variance of the points' means that
is trial noise (at most 1). Morris' elementary effects are changes over a factor's whole
range, listed factors included, from the points' means; their intervals carry the same two
errors.

Writes into the run directory ``indices.csv`` and ``indices.md`` (one row per output and
parameter), ``indices.tex`` (``jaxnav.analysis.tables``), ``indices_s2.csv`` (second-order
Sobol' indices), ``response.csv`` (each output against each parameter, the others averaged)
and figures (``jaxnav.analysis.sensitivity``). The last line printed is the path of indices.csv.
"""

from __future__ import annotations

import logging
import signal
import sys
from pathlib import Path

import pandas as pd

from jaxnav import cli, sweep, tracker
from jaxnav.analysis.sensitivity import analyze_run
from jaxnav.engine import config, indices, rundir
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import parse

KEYS = ("outputs", "analyze")  # this command's own keys


def split_args(argv: list[str]) -> tuple[list[str], dict]:
    """(the sweep's overrides, this command's own keys: outputs, analyze).

    Args:
        argv: the command line, Hydra's flags removed.

    Returns:
        the other arguments, in order, and ``{"outputs": [names], "analyze": DIR}`` for
        those given (``outputs`` checked by ``jaxnav.engine.indices.check_outputs``, a
        ``ConfigError`` for an unknown one).
    """
    own, rest = {}, []
    for a in argv:
        key, sep, value = a.partition("=")
        if sep and key in KEYS:
            own[key] = value
        else:
            rest.append(a)
    if "outputs" in own:
        own["outputs"] = indices.check_outputs([o for o in own["outputs"].split(",") if o])
    return rest, own


def run(argv: list[str], progress: bool = False) -> tuple[Path, pd.DataFrame]:
    """Run the design's sweep (unless ``analyze=DIR``), then its analysis; returns (run
    directory, indices). The sweep runs with ``figures=false`` unless ``figures=`` is given.

    Args:
        argv: the command line, Hydra's flags removed: the sweep's overrides and
            ``outputs=``, ``analyze=``.
        progress: show the sweep's progress bar.

    Returns:
        the run directory and the indices table (``jaxnav.analysis.sensitivity.analyze_run``).

    Raises:
        ConfigError: if neither a design nor ``resume=`` is given, if the design is not
            ``saltelli`` or ``morris``, or if ``trials`` (of a new run) is below
            ``jaxnav.engine.indices.MIN_TRIALS``; ``analyze_run`` raises it for a run
            directory that holds no design run.
    """
    overrides, own = split_args(argv)
    if "analyze" in own:
        out = Path(own["analyze"])
    else:
        plan = parse(overrides)  # refuses bad input before anything compiles
        if plan.design is None and plan.resume is None:
            raise ConfigError(
                "jaxnav.sensitivity: needs a design: design=saltelli (Sobol' "
                "indices) or design=morris, points=N and parameters as "
                "interval(lo,hi)"
            )
        if plan.design is not None and plan.design.kind not in ("saltelli", "morris"):
            raise ConfigError(
                f"design={plan.design.kind}: indices need design=saltelli (Sobol') or design=morris"
            )
        trials = config.compose(plan.fixed).trials if plan.resume is None else None
        if trials is not None and trials < indices.MIN_TRIALS:
            raise ConfigError(
                f"trials={trials}: not allowed; sensitivity indices take the trials' noise "
                f"out and need trials >= {indices.MIN_TRIALS}"
            )
        out = rundir.run_dir_of(plan)
        figures = [o for o in overrides if o.startswith("figures=")]
        sweep.run_sweep(
            overrides + ([] if figures else ["figures=false"]),
            out_dir=out,
            progress=progress,
            track=False,
        )
    table = analyze_run(out, own.get("outputs"))
    rundir.write_outcome(out, "sensitivity", largest=largest(table))
    tracker.log_run(out)
    return out, table


def largest(table: pd.DataFrame) -> dict[str, str]:
    """Per output, the parameter with the largest total index (``ST``; Morris: ``mu_star``)
    and its value: the headline ``python -m jaxnav.runs list`` shows.

    Args:
        table: the indices (``jaxnav.analysis.sensitivity.analyze_run``).

    Returns:
        output -> ``PARAMETER (ST 0.62)``.
    """
    col = "ST" if "ST" in table else "mu_star"
    found = {}
    for output, rows in table.dropna(subset=[col]).groupby("output", sort=False):
        top = rows.loc[rows[col].idxmax()]
        found[str(output)] = f"{top['parameter']} ({col} {top[col]:.3g})"
    return found


def help_text(argv: list[str]) -> str:
    """``--help``: usage, what the command does, its own keys and the outputs.

    Args:
        argv: the command line, Hydra's flags removed (unused: the text is the same for
            every command line).

    Returns:
        the help text.
    """
    outputs = "\n".join(f"  {name:18s} {o.label}" for name, o in indices.OUTPUTS.items())
    return "\n".join(
        [
            "usage: python -m jaxnav.sensitivity [overrides] [outputs=a,b] [analyze=DIR]",
            "",
            __doc__.split("\n\n")[1].strip(),
            "",
            "the command's own keys:",
            "  outputs=a,b       the outputs to analyse (default: all of them)",
            "  analyze=DIR       compute the indices again from a finished run, run nothing",
            "",
            "outputs:",
            outputs,
            "",
            "the sweep's keys, designs and ranges: python -m jaxnav.sweep --help",
            "",
        ]
    )


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.sensitivity``: run (``jaxnav.cli.tool_main``: ``--help``, ``--cfg
    job`` and ``--info`` answered instead; bad input one line on stderr and exit status 2),
    then print the indices' main columns and, last, the path of ``indices.csv``.

    Args:
        argv: the command line; None: ``sys.argv[1:]``.

    Raises:
        SystemExit: with status 130 when interrupted (Ctrl-C or SIGTERM); finished chunks
            are kept.
    """
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    signal.signal(signal.SIGTERM, cli.interrupt)
    argv = sys.argv[1:] if argv is None else argv
    try:
        res = cli.tool_main(
            "jaxnav.sensitivity",
            argv,
            help_text,
            lambda a: sweep.composed_configs(split_args(a)[0]),
            lambda a: run(a, progress=True),
        )
    except KeyboardInterrupt:
        print(
            "\njaxnav.sensitivity: interrupted; finished chunks are kept: run the same "
            "command again (or with resume=DIR) to finish",
            file=sys.stderr,
        )
        sys.exit(130)
    if res is None:  # a flag (--help, --cfg job, --info) answered
        return
    out, table = res
    if table is not None:
        main_cols = [
            c
            for c in (
                "output",
                "parameter",
                "S1",
                "S1_lo",
                "S1_hi",
                "ST",
                "ST_lo",
                "ST_hi",
                "mu_star",
                "mu_star_lo",
                "mu_star_hi",
                "sigma",
                "noise_share",
            )
            if c in table
        ]
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            print(table[main_cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(out / "indices.csv")


if __name__ == "__main__":
    main()
