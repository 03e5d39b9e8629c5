"""Regenerate the results of ``docs/own-controller.md``: the example law beside the paper's.

``python -m analysis.own_controller_docs [--out DIR] [--trials N]``

Runs the page's example, ``python -m jaxnav.sweep --config-dir myconf
scenario=exp1,exp2,exp3,exp4 controller=pi,paper noise=paper trials=N`` (N = 200) from
``docs/examples/own-controller/`` into ``DIR/four`` (default ``runs/own_controller_docs``),
unless a finished run is already there, and rewrites the page's generated block
(``jaxnav.analysis.blocks``) ``four``: ``python -m analysis.compare``'s table of the run.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pandas as pd
import yaml

from jaxnav import cli
from jaxnav.analysis import blocks, compare, fidelity_docs
from jaxnav.engine import config, runner

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "own-controller.md"
EXAMPLE = ROOT / "docs" / "examples" / "own-controller"
SCRIPT = "own_controller_docs"
DEFAULT_TRIALS = 200


def overrides(trials: int) -> list[str]:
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


def run(out: Path, trials: int) -> Path:
    """The sweep in ``out``, run from the example's directory (where ``mylaws`` imports)
    unless it finished there before.

    While it runs, the example's directory is the working directory and first on
    ``sys.path``; both are restored afterwards.

    Args:
        out: the sweep's output directory; finished when it holds ``results.parquet``.
        trials: trials per grid point (``overrides``).

    Returns:
        ``out``.

    Raises:
        ConfigError: if ``out`` holds a finished sweep of another number of trials (its
            ``sweep.yaml``).
    """
    if (out / "results.parquet").exists():
        held = int(yaml.safe_load((out / "sweep.yaml").read_text())["identity"]["trials"])
        if held != trials:
            raise config.ConfigError(
                f"{out} holds a sweep of {held} trials, not --trials {trials}; give its count "
                f"or another --out"
            )
        return out
    here = Path.cwd()
    sys.path.insert(0, str(EXAMPLE))
    try:
        os.chdir(EXAMPLE)
        runner.run_sweep(overrides(trials), out.resolve())
    finally:
        os.chdir(here)
        sys.path.remove(str(EXAMPLE))
    return out


def four_block(out: Path) -> str:
    """The four experiments, the example law beside the paper's, with the command and the
    machine that made them.

    Args:
        out: the finished sweep (``run``): its ``summary.csv``, ``sweep.yaml`` and
            ``provenance.yaml``.

    Returns:
        The block's Markdown, ``python -m analysis.compare``'s table last.
    """
    prov = yaml.safe_load((out / "provenance.yaml").read_text())
    n = int(yaml.safe_load((out / "sweep.yaml").read_text())["identity"]["trials"])
    table = compare.comparison(pd.read_csv(out / "summary.csv"))
    return (
        f"{n} trials per experiment and law, with the paper's effects (from "
        "`docs/examples/own-controller/`: `python -m jaxnav.sweep --config-dir myconf "
        f"scenario=exp1,exp2,exp3,exp4 controller=pi,paper noise=paper trials={n}`, then "
        f"`python -m analysis.compare RUN_DIR`; jaxnav commit "
        f"{str(prov['git_commit'])[:7]}, {fidelity_docs.machine(out)}):\n\n"
        + table.to_markdown(index=False)
    )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``, ``--trials N``
    (default ``DEFAULT_TRIALS``, at least 1); prints the page's path. Bad input, or a
    finished sweep in ``DIR/four`` of another number of trials, exits with status 2.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / SCRIPT, help="output directory")
    ap.add_argument(
        "--trials",
        type=int,
        default=DEFAULT_TRIALS,
        help="trials per grid point of the sweep, if it runs (default %(default)s)",
    )
    args = ap.parse_args(argv)
    runner.use_all_cpu_cores()  # as python -m jaxnav.sweep does, before JAX starts
    if args.trials < 1:
        ap.error(f"--trials {args.trials}: not allowed; --trials must be >= 1")
    with cli.cli_errors(__spec__.name):
        out = run(args.out / "four", args.trials)
        blocks.replace_block(PAGE, SCRIPT, "four", four_block(out))
    print(PAGE)


if __name__ == "__main__":
    main()
