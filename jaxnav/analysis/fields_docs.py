"""Regenerate the results of ``docs/fields.md``: five fields of all three kinds.

``python -m analysis.fields_docs [--out DIR]``

Runs, as ``python -m jaxnav.sweep`` does (figures included, the compilation cache off, each
wall time kept in ``timing.json``), unless a finished run is already there:
``sweep=fields trials=500`` into ``DIR/fields`` (default ``runs/fields_docs``) and the printed
exp-4 field with the noise scaled to grey, ``GREY``, into ``DIR/grey``. Then rewrites
the page's generated blocks (``jaxnav.analysis.blocks``): ``about``, the command, its wall time
and the machine; ``table``, per field its success, tracking, time to goal and failures;
``reading``, the paragraph on the printed exp-4 field (the trench's failures below it are
written by hand).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from jaxnav import cli
from jaxnav.analysis import blocks, docs_runs, tables
from jaxnav.engine import config

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "fields.md"
SCRIPT = "fields_docs"
COMMAND = ["sweep=fields", "trials=500"]
# The printed exp-4 field with the paper's noise figures scaled to its grey.
GREY = [
    "field=image_exp4",
    "noise.banding_sigma=0.0272",
    "noise.sensor_sigma=0.00163",
    "trials=500",
]


def kind(field: str) -> tuple[str, str]:
    """The field's kind (a paper field's with its preset) and its scenario's goal.

    Args:
        field: a field preset's name (``conf/field/NAME.yaml``, e.g. ``"image_exp4"``).

    Returns:
        (kind, goal): ``"gaussians"``, ``"image"`` or ``"paper (exp N)"`` (the field's preset,
        else its scenario's ``field_preset``), and the scenario's ``goal`` (e.g.
        ``"saddle"``).
    """
    cfg = config.compose([f"field={field}"])
    if cfg.field.kind != "paper":
        return cfg.field.kind, cfg.scenario.goal
    preset = cfg.field.preset if cfg.field.preset is not None else cfg.scenario.field_preset
    return f"paper (exp {preset})", cfg.scenario.goal


def table(out: Path) -> pd.DataFrame:
    """Per field: summary.csv's success and tracking, results.parquet's median time to
    goal and its counts of trials out of bounds and collapsed.

    Args:
        out: the finished ``sweep=fields`` run.

    Returns:
        One row per field, with its kind and goal (``kind``); tracking RMS median and p95
        in mm, the median time to goal in s.
    """
    summary = pd.read_csv(out / "summary.csv").set_index("field")
    rows = pd.read_parquet(out / "results.parquet").groupby("field", sort=False)
    kinds = summary.index.map(kind)
    return pd.DataFrame(
        {
            "kind": [k for k, _ in kinds],
            "goal": [g for _, g in kinds],
            "success (95% CI)": summary.apply(tables.success_cell, axis=1),
            "tracking RMS median (mm)": (1e3 * summary.tracking_rms_median_m).round(1),
            "tracking RMS p95 (mm)": (1e3 * summary.tracking_rms_p95_m).round(1),
            "median time to goal (s)": rows.t_goal_s.median().round(1),
            "out of bounds": rows.out_of_bounds.sum(),
            "collapsed": rows.collapsed.sum(),
        },
        index=summary.index,
    ).reset_index()


def about_block(out: Path, wall: float) -> str:
    """The line above the table: the command, its wall time and the machine.

    Args:
        out: the finished ``sweep=fields`` run (the machine from its ``provenance.yaml``).
        wall: the sweep's wall time [s] (``jaxnav.analysis.docs_runs.sweep_once``).
    """
    return (
        f"`python -m jaxnav.sweep {' '.join(COMMAND)}` (five fields of all three kinds in one "
        f"compiled program, the paper's effects, 120 s trials; {wall:.0f} s wall time on a "
        f"{docs_runs.machine(out)}, no GPU, compilation cache off (`JAXNAV_CACHE_DIR=`), "
        "figures included):"
    )


def reading_block(out: Path, grey: Path, grey_wall: float) -> str:
    """The paragraph on the printed exp-4 field: beside its formula, and with grey noise.

    Args:
        out: the finished ``sweep=fields`` run.
        grey: the finished run of ``GREY`` (the printed field, its noise scaled to grey).
        grey_wall: that run's wall time [s].
    """
    t = table(out).set_index("field")
    s = pd.read_csv(grey / "summary.csv").iloc[0]
    return (
        "The printed exp-4 field succeeds less often than its formula "
        f"({t.loc['image_exp4', 'success (95% CI)'].split()[0]} against "
        f"{t.loc['paper', 'success (95% CI)'].split()[0]}) because the paper's noise figures "
        "are in scalar units and the print's are in grey: against the print's contrast the "
        "same banding and sensor noise are 1.84 times as strong. With them scaled to grey "
        f"(`{' '.join(GREY)}`, {grey_wall:.0f} s) the print gives "
        f"{tables.success_cell(s)} and a median tracking RMS of "
        f"{1e3 * s.tracking_rms_median_m:.1f} mm: the formula's results, to their confidence "
        "intervals."
    )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``; prints the page's
    path.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    args = docs_runs.arguments(__spec__.name, __doc__, SCRIPT, argv)
    with cli.cli_errors(__spec__.name):
        out, wall = docs_runs.sweep_once(args.out / "fields", COMMAND, timed=True)
        grey, grey_wall = docs_runs.sweep_once(args.out / "grey", GREY, timed=True)
        blocks.replace_block(PAGE, SCRIPT, "about", about_block(out, wall))
        blocks.replace_block(PAGE, SCRIPT, "table", table(out).to_markdown(index=False))
        blocks.replace_block(PAGE, SCRIPT, "reading", reading_block(out, grey, grey_wall))
    print(PAGE)


if __name__ == "__main__":
    main()
