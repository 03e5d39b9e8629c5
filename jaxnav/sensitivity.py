"""Global sensitivity analysis of a sweep's outputs to its parameters:
``python -m jaxnav.sensitivity [overrides] [outputs=a,b] [replicates=R] [analyze=DIR]``.

The overrides are a sweep's (:mod:`jaxnav.sweep`) with a design (:mod:`jaxnav.design`):
``design=saltelli`` for Sobol' first-order and total indices (second-order too, unless
``second_order=false``), ``design=morris`` for Morris' mu*, mu and sigma, the cheap screening
step. The sweep runs as any sweep does (chunked, sharded, resumable) into its directory; the
indices of each output are then computed with SALib (``SALib.analyze.sobol``,
``SALib.analyze.morris``) from each point's estimate, the mean over its trials.
``analyze=DIR`` computes them again from a finished run without running anything.

**Monte Carlo noise.** A point's estimate from T trials carries noise: the trials' dice.
Every point runs the same trial keys (common random numbers), so noise that does not depend on
the parameters cancels from the differences the estimators take. What remains is accounted
for by resampling trials: R replicates (``replicates=``, default 50) each draw T trial indices
with replacement, the same ones at every point (which keeps the common random numbers), and
recompute every index with SALib's own estimators. An index's interval combines SALib's
bootstrap over the design's points (``*_conf_points``, half-width) and the spread over trial
replicates (``*_sd_trials``) as independent errors: half-width z sqrt((conf/z)^2 + sd^2).
``noise_share`` is the share of the variance of the points' estimates that the trial noise
explains, as far as the common random numbers leave it (the points x trials interaction of
a two-way analysis of variance, over T, over the variance across points): trial noise acts
as an extra input that no parameter owns, so indices shrink by about that share.

Writes into the run directory ``indices.csv`` and ``indices.md`` (one row per output and
parameter), ``indices.tex`` (:mod:`analysis.tables`), ``indices_s2.csv`` (second-order
Sobol' indices), ``response.csv`` (each output against each parameter, the others averaged)
and figures (:mod:`analysis.sensitivity`). The last line printed is the path of indices.csv.
"""

from __future__ import annotations

import logging
import signal
import sys
from pathlib import Path

import pandas as pd

from analysis.sensitivity import analyze_run
from jaxnav import cli, sweep
from jaxnav.engine import indices, rundir
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import parse

KEYS = ("outputs", "replicates", "analyze")  # this command's own keys


def split_args(argv: list[str]) -> tuple[list[str], dict]:
    """(the sweep's overrides, this command's own keys: outputs, replicates, analyze)."""
    own, rest = {}, []
    for a in argv:
        key, sep, value = a.partition("=")
        if sep and key in KEYS:
            own[key] = value
        else:
            rest.append(a)
    if "outputs" in own:
        own["outputs"] = indices.check_outputs([o for o in own["outputs"].split(",") if o])
    if "replicates" in own:
        given = own["replicates"]
        try:
            own["replicates"] = int(given)
        except ValueError:
            own["replicates"] = -1
        if own["replicates"] < 0:
            raise ConfigError(
                f"replicates={given}: not allowed; replicates must be a whole number >= 0"
            )
    return rest, own


def run(argv: list[str], progress: bool = False) -> tuple[Path, pd.DataFrame]:
    """Run the design's sweep (unless ``analyze=DIR``), then its analysis; returns (run
    directory, indices)."""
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
        out = rundir.run_dir_of(plan)
        figures = [o for o in overrides if o.startswith("figures=")]
        sweep.run_sweep(
            overrides + ([] if figures else ["figures=false"]), out_dir=out, progress=progress
        )
    table = analyze_run(out, own.get("outputs"), own.get("replicates", indices.DEFAULT_REPLICATES))
    return out, table


def help_text(argv: list[str]) -> str:
    """``--help``: usage, what the command does, its own keys and the outputs."""
    outputs = "\n".join(f"  {name:18s} {o.label}" for name, o in indices.OUTPUTS.items())
    return "\n".join(
        [
            "usage: python -m jaxnav.sensitivity [overrides] [outputs=a,b] [replicates=R] "
            "[analyze=DIR]",
            "",
            __doc__.split("\n\n")[1].strip(),
            "",
            "the command's own keys:",
            "  outputs=a,b       the outputs to analyse (default: all of them)",
            f"  replicates=R      trial-resampling replicates for the intervals (default "
            f"{indices.DEFAULT_REPLICATES}; 0: none)",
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
