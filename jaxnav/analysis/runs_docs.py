"""Regenerate the examples of ``docs/runs.md``: ``jaxnav.runs list`` and ``compare`` on real
runs.

``python -m analysis.runs_docs [--out DIR] [--trials N]``

Runs two sweeps as ``python -m jaxnav.sweep`` runs them, into ``DIR/paper`` and
``DIR/calibrated`` (default ``runs/runs_docs``; a finished run there is not run again):
exps 1 and 3 with the paper's effects and with ``noise=calibrated``, on the same seed, so
their trials pair. Rewrites the page's generated blocks (``jaxnav.analysis.blocks``)
``about`` (the commands and the machine), ``list`` (``python -m jaxnav.runs list DIR``)
and ``compare`` (``python -m jaxnav.runs compare paper calibrated``, run in ``DIR``).
"""

from __future__ import annotations

import contextlib
import io

from jaxnav import cli, runs
from jaxnav.analysis import blocks, docs_runs

PAGE = blocks.DOCS / "runs.md"
SCRIPT = "runs_docs"
TRIALS = 200
SWEEPS = {
    "paper": ["scenario=exp1,exp3", "noise=paper"],
    "calibrated": ["scenario=exp1,exp3", "noise=calibrated"],
}


def _printed(argv: list[str]) -> str:
    """What ``python -m jaxnav.runs ARGV`` prints."""
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        runs.main(argv)
    return text.getvalue().rstrip("\n")


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring); prints the page's path.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    args = docs_runs.arguments(__spec__.name, __doc__, SCRIPT, argv, trials=TRIALS)
    with cli.cli_errors(__spec__.name):
        common = [f"trials={args.trials}", "record=0", "figures=false"]
        for name, overrides in SWEEPS.items():
            docs_runs.sweep_once(args.out / name, [*overrides, *common], args.trials)
        commands = "<br>".join(
            f"`python -m jaxnav.sweep {' '.join([*o, *common])} hydra.run.dir={args.out.name}/{n}`"
            for n, o in SWEEPS.items()
        )
        blocks.replace_block(
            PAGE,
            SCRIPT,
            "about",
            f"Two sweeps, run on a {docs_runs.machine(args.out / 'paper')} by "
            f"`python -m analysis.runs_docs`:<br>{commands}",
        )
        listed = _printed(["list", str(args.out)])
        blocks.replace_block(
            PAGE,
            SCRIPT,
            "list",
            f"```text\n$ python -m jaxnav.runs list {args.out.name}\n{listed}\n```",
        )
        with contextlib.chdir(args.out):
            compared = _printed(["compare", "paper", "calibrated"])
        blocks.replace_block(
            PAGE,
            SCRIPT,
            "compare",
            "`python -m jaxnav.runs compare paper calibrated` (in the directory of both):\n\n"
            + compared,
        )
    print(PAGE)


if __name__ == "__main__":
    main()
