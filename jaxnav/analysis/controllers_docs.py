"""Regenerate the measured tables of ``docs/controllers.md``: four controllers on the paper's
experiments, and the adaptive cluster size.

``python -m analysis.controllers_docs [--out DIR] [--trials N]``

Runs the page's sweeps, ``python -m jaxnav.sweep sweep=controllers trials=N`` and
``python -m jaxnav.sweep sweep=adaptive_size trials=N`` (N = 500, figures included, without
recorded trajectories, the compilation cache off) into ``DIR/controllers`` and
``DIR/adaptive_size`` (default ``runs/controllers_docs``), each unless a finished run is
already there (``jaxnav.analysis.docs_runs.sweep_once``), rewrites the page's generated
blocks (``jaxnav.analysis.blocks``) of the same names: one row per grid point, its success
with the Wilson 95 % interval, medians over its trials and its collapsed trials, and copies
the page's figures (``FIGURES``) from the runs into ``docs/figures/``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from jaxnav import cli
from jaxnav.analysis import blocks, docs_runs, tables

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "controllers.md"
SCRIPT = "controllers_docs"
DEFAULT_TRIALS = 500
TRACKING = {"tracking RMS median (mm)": ("tracking_rms_median_m", 1e3, 1)}
# block -> the table's medians: header -> (summary column, scale, decimals)
TABLES = {
    "controllers": {**TRACKING, "median switches of s": ("n_switches_median", 1, 1)},
    "adaptive_size": {**TRACKING, "median final size (m)": ("cluster_size_final_median_m", 1, 3)},
}
# The page's figures: each run's figure (its figures/ directory) -> its name in docs/figures/.
FIGURES = {
    "controllers": {
        "success_heatmap": "controllers_success",
        "tracking_rms_distribution": "controllers_tracking_rms",
    },
    "adaptive_size": {"success_vs_cluster_size": "adaptive_size_success"},
}


def summary(run: Path) -> pd.DataFrame:
    """The run's ``summary.csv``, with the medians per grid point of the trials' switches of
    s and final cluster size (``results.parquet``), which it does not summarize.

    Args:
        run: a finished sweep's output directory.

    Returns:
        ``summary.csv`` with the columns ``n_switches_median`` and
        ``cluster_size_final_median_m`` [m] added.
    """
    table = pd.read_csv(run / "summary.csv")
    results = pd.read_parquet(run / "results.parquet")
    medians = results.groupby("grid_point")[["n_switches", "cluster_size_final_m"]].median()
    table["n_switches_median"] = table.grid_point.map(medians.n_switches)
    table["cluster_size_final_median_m"] = table.grid_point.map(medians.cluster_size_final_m)
    return table


def grid_table(summary: pd.DataFrame, medians: dict[str, tuple[str, float, int]]) -> str:
    """One row per grid point: its swept values (the summary's columns before ``n``), its
    success, the ``medians`` (header -> (column, scale, decimals); blank where undefined)
    and its collapsed trials.

    Args:
        summary: one row per grid point (``summary``'s table).
        medians: the table's median columns: header -> (the summary's column, the factor
            that scales it to the header's unit, decimals to round to); a NaN median is a
            blank cell.

    Returns:
        The table as Markdown.
    """
    swept = [c for c in summary.columns[: summary.columns.get_loc("n")] if c != "grid_point"]
    table = summary[swept].copy()
    table["success (95% CI)"] = summary.apply(tables.success_cell, axis=1)
    for head, (column, scale, decimals) in medians.items():
        values = (scale * summary[column]).round(decimals)
        table[head] = values.astype(object).where(values.notna(), None)  # None: a blank cell
    table["collapsed"] = summary.n_collapsed
    return table.to_markdown(index=False)


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``, ``--trials N``
    (default ``DEFAULT_TRIALS``, at least 1); prints the page's path. Bad input, or a
    finished sweep in ``DIR`` of another number of trials, exits with status 2.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    args = docs_runs.arguments(__spec__.name, __doc__, SCRIPT, argv, DEFAULT_TRIALS)
    with cli.cli_errors(__spec__.name):
        for name, medians in TABLES.items():
            overrides = [f"sweep={name}", f"trials={args.trials}", "record=0"]
            run, _ = docs_runs.sweep_once(args.out / name, overrides, args.trials)
            blocks.replace_block(PAGE, SCRIPT, name, grid_table(summary(run), medians))
            for figure, target in FIGURES[name].items():
                docs_runs.copy_figure(run, figure, target)
    print(PAGE)


if __name__ == "__main__":
    main()
