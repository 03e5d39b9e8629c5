"""Regenerate the results of ``docs/own-controller.md``: the example law beside the paper's.

``python -m analysis.own_controller_docs [--out DIR] [--trials N]``

Runs the page's example, ``python -m jaxnav.sweep --config-dir myconf
scenario=exp1,exp2,exp3,exp4 controller=pi,paper noise=paper trials=N`` (N = 200) from
``docs/examples/own-controller/`` into ``DIR/four`` (default ``runs/own_controller_docs``),
unless a finished run is already there, and rewrites the page's generated block
(``jaxnav.analysis.blocks``) ``four``: ``python -m analysis.compare``'s table of the run.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import yaml

from jaxnav import cli
from jaxnav.analysis import blocks, compare, docs_runs

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "own-controller.md"
EXAMPLE = ROOT / "docs" / "examples" / "own-controller"
SCRIPT = "own_controller_docs"
DEFAULT_TRIALS = 200


def overrides_of(trials: int) -> list[str]:
    """The sweep of the page's example on the paper's four experiments.

    Args:
        trials: trials per grid point.

    Returns:
        The overrides: the example's ``myconf`` on Hydra's search path, both laws
        (``pi``, ``paper``) under ``noise=paper``, no recorded trajectories.
    """
    return [
        f"hydra.searchpath=[file://{EXAMPLE / 'myconf'}]",
        "scenario=exp1,exp2,exp3,exp4",
        "controller=pi,paper",
        "noise=paper",
        f"trials={trials}",
        "record=0",
    ]


def four_block(out: Path) -> str:
    """The four experiments, the example law beside the paper's, with the command and the
    machine that made them.

    Args:
        out: the finished sweep (``jaxnav.analysis.docs_runs.sweep_once``): its
            ``summary.csv``, ``sweep.yaml`` and ``provenance.yaml``.

    Returns:
        The block's Markdown, ``python -m analysis.compare``'s table last.
    """
    prov = yaml.safe_load((out / "provenance.yaml").read_text())
    n = docs_runs.run_trials(out)
    table = compare.comparison(pd.read_csv(out / "summary.csv"))
    return (
        f"{n} trials per experiment and law, with the paper's effects (from "
        "`docs/examples/own-controller/`: `python -m jaxnav.sweep --config-dir myconf "
        f"scenario=exp1,exp2,exp3,exp4 controller=pi,paper noise=paper trials={n}`, then "
        f"`python -m analysis.compare RUN_DIR`; jaxnav commit "
        f"{str(prov['git_commit'])[:7]}, {docs_runs.machine(out)}):\n\n"
        + table.to_markdown(index=False)
    )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``, ``--trials N``
    (default ``DEFAULT_TRIALS``, at least 1); prints the page's path. Bad input, or a
    finished sweep in ``DIR/four`` of another number of trials, exits with status 2.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    args = docs_runs.arguments(__spec__.name, __doc__, SCRIPT, argv, DEFAULT_TRIALS)
    with cli.cli_errors(__spec__.name):
        overrides = [*overrides_of(args.trials), "figures=false"]
        out, _ = docs_runs.sweep_once(args.out / "four", overrides, args.trials, EXAMPLE)
        blocks.replace_block(PAGE, SCRIPT, "four", four_block(out))
    print(PAGE)


if __name__ == "__main__":
    main()
