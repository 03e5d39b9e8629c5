"""Regenerate the measured table of ``docs/primitives.md``: extremum finding and contour
following with three robots.

``python -m analysis.primitives_docs [--out DIR]``

Runs the page's sweep, ``python -m jaxnav.sweep sweep=primitives`` (its 500 trials, figures
included, without recorded trajectories), into ``DIR/primitives`` (default
``runs/primitives_docs``), and the path figures' sweep (``PATHS``, with recorded trials) into
``DIR/paths``, each unless a finished run is already there
(``jaxnav.analysis.docs_runs.sweep_once``); rewrites the page's generated block
(``jaxnav.analysis.blocks``) ``primitives``: one row per grid point, its success with the
Wilson 95 % interval, its median distance to the extremum or level RMS, and its collapsed
trials; and copies the figures: the errors' distributions and the two fields' centroid
paths.
"""

from __future__ import annotations

import yaml

from jaxnav import cli
from jaxnav.analysis import blocks, controllers_docs, docs_runs
from jaxnav.engine import config

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "primitives.md"
SCRIPT = "primitives_docs"
COMMAND = ["sweep=primitives"]
# The path figures' sweep (recorded trials): the paper's law at 0.5 m on two of the fields.
PATHS = [*COMMAND, "field=hill_top,hill_contour", "cluster_size=0.5", "controller=paper"]
PATH_FIGURES = {"hill_top": "primitives_hill_top_paths", "hill_contour": "primitives_contour_paths"}
MEDIANS = {  # header -> (summary column, scale, decimals)
    "distance to extremum, median (mm)": ("extremum_dist_median_m", 1e3, 1),
    "level RMS, median (units)": ("level_rms_median", 1, 4),
}


def trials() -> int:
    """The trials of ``sweep=primitives`` (its file sets them)."""
    overrides = yaml.safe_load((config.SWEEPS_DIR / "primitives.yaml").read_text())["overrides"]
    return int(next(o for o in overrides if o.startswith("trials=")).split("=")[1])


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``; prints the page's
    path. A finished sweep in ``DIR/primitives`` of another number of trials than
    ``sweep=primitives`` sets exits with status 2.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    args = docs_runs.arguments(__spec__.name, __doc__, SCRIPT, argv)
    with cli.cli_errors(__spec__.name):
        run, _ = docs_runs.sweep_once(args.out / "primitives", [*COMMAND, "record=0"], trials())
        docs_runs.copy_figure(run, "tracking_rms_distribution", "primitives_errors")
        paths, _ = docs_runs.sweep_once(args.out / "paths", PATHS, trials())
        for field, name in PATH_FIGURES.items():
            g = docs_runs.grid_point(paths, field=field)
            docs_runs.copy_figure(paths, f"cluster_paths_p{g:02d}", name)
        table = controllers_docs.grid_table(controllers_docs.summary(run), MEDIANS)
        blocks.replace_block(PAGE, SCRIPT, "primitives", table)
    print(PAGE)


if __name__ == "__main__":
    main()
