"""``python -m jaxnav.merge DIR``: merge a sweep's shards into one results.parquet and
summary.csv.

For shards that ran apart from the launcher (``shard=I`` jobs of a scheduler array, or shards
rerun after a failure). The merged files equal those of the same sweep run in one process, row
for row. Then it draws the sweep's figures, unless the sweep said ``figures=false``. While rows
are missing it names the shards that lack them and exits with status 1.
"""

from __future__ import annotations

import logging
from pathlib import Path

from jaxnav import cli, sweep, tracker
from jaxnav.analysis import figures
from jaxnav.engine import rundir


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.merge DIR``: merge the shards' chunks (``jaxnav.engine.rundir.finish``),
    draw the figures (``jaxnav.analysis.figures.after_run``), log the sweep with
    ``tracker=mlflow`` (``jaxnav.tracker.log_run``) and print the summary
    (``jaxnav.sweep.print_summary``).

    Args:
        argv: the command line after the program's name (the run directory); None:
            ``sys.argv[1:]``.

    Raises:
        SystemExit: with status 1 while rows are missing (the message names the shards that
            lack them), 2 for bad arguments or input, 3 for a refused write
            (``jaxnav.cli.cli_errors``).
    """
    parser = cli.ArgumentParser(prog="python -m jaxnav.merge", description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="the sweep's output directory")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    with cli.cli_errors("jaxnav.merge"):
        _, summary = rundir.finish(args.run_dir)
        figures.after_run(args.run_dir)
    tracker.log_run(args.run_dir)
    sweep.print_summary(summary, args.run_dir)


if __name__ == "__main__":
    main()
