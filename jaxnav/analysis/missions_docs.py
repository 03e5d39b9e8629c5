"""Regenerate the results of ``docs/missions.md``: the mission to the top, then down the crest.

``python -m analysis.missions_docs [--out DIR]``

Runs ``python -m jaxnav.sweep sweep=missions`` as the command line does (figures included,
the compilation cache off; its wall time kept in ``timing.json``) into ``DIR/missions`` (default
``runs/missions_docs``), unless a finished run is already there, and rewrites the page's
generated blocks (``jaxnav.analysis.blocks``): ``about``, the command, its wall time and the
machine; ``table``, per cluster size and noise, how far the trials got and the descent's
tracking; ``reading``, the paragraph on that table. Copies the robots' paths of its grid
point at 0.5 m with the paper's effects to ``docs/figures/missions_paths.png``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from jaxnav import cli
from jaxnav.analysis import blocks, docs_runs, tables
from jaxnav.engine import config

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "missions.md"
SCRIPT = "missions_docs"
COMMAND = ["sweep=missions"]
BY = ["cluster_size", "noise"]


def about_block(out: Path, wall: float) -> str:
    """The line above the table: the command, its trials, wall time and machine.

    Args:
        out: the finished ``sweep=missions`` run (its ``sweep.yaml`` and
            ``provenance.yaml``).
        wall: the sweep's wall time [s] (``run``).
    """
    return (
        "`python -m jaxnav.sweep sweep=missions` (three cluster sizes, without and with the "
        f"paper's effects, {docs_runs.run_trials(out)} trials each; {wall:.0f} s on a "
        f"{docs_runs.machine(out)}, compilation cache off, figures included):"
    )


def table(out: Path) -> pd.DataFrame:
    """Per grid point: success and the legs' median end times (summary.csv); the share of
    trials past each leg and the median tracking RMS of the leg they ended in, over all
    trials, those that left the mat included (results.parquet); the trials that left it.

    Args:
        out: the finished ``sweep=missions`` run.

    Returns:
        One row per cluster size and noise (``BY``); times in s, tracking RMS in mm.
    """
    summary = pd.read_csv(out / "summary.csv").set_index(BY)
    rows = pd.read_parquet(out / "results.parquet").groupby(BY, sort=False)
    legs = rows.legs_done
    return pd.DataFrame(
        {
            "success (95% CI)": summary.apply(tables.success_cell, axis=1),
            "leg 1 done": legs.apply(lambda d: f"{100 * (d >= 1).mean():.1f}%"),
            "both legs done": legs.apply(lambda d: f"{100 * (d >= 2).mean():.1f}%"),
            "leg 1 ends, median (s)": summary.t_leg1_median_s.round(1),
            "leg 2 ends, median (s)": summary.t_leg2_median_s.round(1),
            "descent tracking RMS, median (mm)": (1e3 * rows.tracking_rms_m.median()).round(1),
            "out of bounds": summary.n_out_of_bounds,
        }
    ).reset_index()


def reading_block(out: Path) -> str:
    """The paragraph on the table: the mission at 0.4 and 0.5 m, the first leg at 0.6 m.

    Args:
        out: the finished ``sweep=missions`` run.
    """
    t = table(out).set_index(BY).loc[[0.4, 0.5]]
    rms = t["descent tracking RMS, median (mm)"]
    paper, none = rms.xs("paper", level="noise"), rms.xs("none", level="noise")
    left = t["out of bounds"].xs("paper", level="noise")
    done = t["success (95% CI)"].xs("paper", level="noise").str.split().str[0]
    rows = pd.read_parquet(out / "results.parquet")
    stuck = rows[(rows.cluster_size == 0.6) & (rows.noise == "none") & (rows.legs_done == 0)]
    n = docs_runs.run_trials(out)
    radius = config.compose(["field=two_bumps_mission"]).scenario.goal_radius_m
    return (
        "The mission is completed by every noise-free trial at 0.4 and 0.5 m, and by "
        f"{' and '.join(done)} with the paper's effects (the descent's tracking RMS is "
        f"{paper.min():.0f}-{paper.max():.0f} mm against {none.min():.0f}-{none.max():.0f} mm "
        f"without them; {left.min()}-{left.max()} trials leave the mat). At 0.6 m the first "
        f"leg fails without noise in {100 * len(stuck) / n:.1f}% of trials: the five-robot "
        "plane fit is biased by the hill's curvature across the wide formation, and the "
        f"cluster settles about {stuck.extremum_dist_m.median():.2f} m from the top, at the "
        f"edge of the goal's {radius:.2f} m radius, so it never holds it (the noise moves it "
        "across, and more trials finish)."
    )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``; prints the page's
    path.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    args = docs_runs.arguments(__spec__.name, __doc__, SCRIPT, argv)
    with cli.cli_errors(__spec__.name):
        out, wall = docs_runs.sweep_once(args.out / "missions", COMMAND, timed=True)
        paths = docs_runs.grid_point(out, cluster_size=0.5, noise="paper")
        docs_runs.copy_figure(out, f"robot_paths_p{paths:02d}", "missions_paths")
        blocks.replace_block(PAGE, SCRIPT, "about", about_block(out, wall))
        blocks.replace_block(PAGE, SCRIPT, "table", table(out).to_markdown(index=False))
        blocks.replace_block(PAGE, SCRIPT, "reading", reading_block(out))
    print(PAGE)


if __name__ == "__main__":
    main()
