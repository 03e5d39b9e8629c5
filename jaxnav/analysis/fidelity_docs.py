"""Regenerate the fidelity page's numbers (``docs/fidelity.md``).

``python -m analysis.fidelity_docs [--out DIR] [--trials N]``

Runs ``python -m jaxnav.sweep sweep=paper trials=N`` (N = 200) into ``DIR/paper``, unless a
finished run is already there (its ``results.parquet``), and writes its
``paper_comparison.md`` and ``.tex`` (``jaxnav.analysis.paper``). Then rewrites the page's
generated blocks (``jaxnav.analysis.blocks``) from that run: ``experiments``, the table of
``python -m analysis.compare``; ``ranks``, for each noise condition how many of the paper's
values lie inside the simulated distribution and every one that does not, with its rank
(``jaxnav.analysis.paper.where_values_fall``); ``exp4``, where exp 4's cluster holds.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import yaml

from jaxnav import cli
from jaxnav.analysis import blocks, compare, docs_runs, paper
from jaxnav.engine import config, stats

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "fidelity.md"
SCRIPT = "fidelity_docs"


def experiments_block(run: Path) -> str:
    """The experiments beside the paper's Tables 1-8: ``python -m analysis.compare``'s table,
    with the commands and machine that made it.

    Args:
        run: the finished ``sweep=paper`` run (its ``summary.csv``, ``sweep.yaml`` and
            ``provenance.yaml``).

    Returns:
        The block's Markdown.
    """
    n = docs_runs.run_trials(run)
    prov = yaml.safe_load((run / "provenance.yaml").read_text())
    table = compare.comparison(pd.read_csv(run / "summary.csv"))
    return (
        f"The paper's experiments, {n} trials each (`python -m jaxnav.sweep sweep=paper "
        f"trials={n}`, then `python -m analysis.compare RUN_DIR`; jaxnav commit "
        f"{str(prov['git_commit'])[:7]}, {docs_runs.machine(run)}), beside the paper's "
        "Tables 1-8 (five real trials each):\n\n" + table.to_markdown(index=False)
    )


def ranks_block(results: pd.DataFrame) -> str:
    """Where the paper's values fall in the simulated distributions, per noise condition.

    Args:
        results: the rows of a ``sweep=paper`` run (``jaxnav.analysis.paper.load``).

    Returns:
        The block's Markdown: what inside, above and below mean, then
        ``jaxnav.analysis.paper.where_values_fall``.
    """
    lo, hi = stats.INSIDE
    return (
        f"Inside: a percentile rank in [{lo:g}, {hi:g}] ([the "
        "definition](sweeps.md#percentile-ranks-and-inside)); above: a rank over "
        f"{hi:g}, the paper's value larger than nearly every simulated one; below: a rank "
        f"under {lo:g}. Each rank is like with like: the paper's tracking mean of five trials "
        "among simulated means of five, each formation error (one trial) among single "
        "trials.\n\n" + paper.where_values_fall(results)
    )


def exp4_block(results: pd.DataFrame) -> str:
    """Where exp 4's cluster holds: the median distance of robot 1 and of the centre of
    robots 2-5 to the saddle at the end, per noise condition, beside d/2.

    Diverged trials and those that left the mat are left out; d is ``scenario=exp4``'s
    ``cluster_size`` [m].

    Args:
        results: the rows of a ``sweep=paper`` run, with columns ``noise``, ``diverged``,
            ``out_of_bounds``, ``goal_dist_m`` and ``centre_goal_dist_m`` [m].

    Returns:
        The block's paragraph.
    """
    half = float(config.compose(["scenario=exp4"]).scenario.cluster_size) / 2
    bad = results.diverged.astype(bool) | results.out_of_bounds.astype(bool)
    rows = results[(results.scenario == "exp4") & ~bad]
    med = rows.groupby("noise", sort=False)[["goal_dist_m", "centre_goal_dist_m"]].median()
    one, centre = (
        ", ".join(f"{med.loc[k, c]:.2f} m (noise={k})" for k in med.index)
        for c in ("goal_dist_m", "centre_goal_dist_m")
    )
    return (
        f"In exp 4, robot 1 ends a median {one} from the saddle and the centre of robots 2-5 a "
        f"median {centre}. Eq. 3 balances the longitudinal pairs about that centre, which is "
        f"d/2 ahead of robot 1, so robot 1 itself holds about d/2 = {half:.2f} m from the "
        "saddle (the goal's definition: [the paper's "
        "layers](paper.md#how-we-read-what-the-paper-leaves-open))."
    )


def write_page(run: Path, results: pd.DataFrame, page: Path = PAGE) -> None:
    """Rewrite the page's generated blocks from the sweep in ``run`` (its rows ``results``).

    Args:
        run: the finished ``sweep=paper`` run.
        results: its rows (``jaxnav.analysis.paper.load``).
        page: the page to rewrite, its blocks ``experiments``, ``ranks`` and ``exp4``.
    """
    blocks.replace_block(page, SCRIPT, "experiments", experiments_block(run))
    blocks.replace_block(page, SCRIPT, "ranks", ranks_block(results))
    blocks.replace_block(page, SCRIPT, "exp4", exp4_block(results))


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR``, ``--trials N``
    (default ``jaxnav.analysis.paper.DEFAULT_TRIALS``, at least 1); writes the run's
    ``paper_comparison`` files, rewrites the page and prints its path.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.

    Raises:
        SystemExit: with status 2 when ``--trials`` is below 1, or when ``DIR/paper`` holds a
            finished sweep of another number of trials (the ``ConfigError`` below, reported
            on one line by ``jaxnav.cli.cli_errors``).
        ConfigError: if ``DIR/paper`` holds a finished sweep of another number of trials
            than ``--trials`` and ``HYDRA_FULL_ERROR=1`` is set.
    """
    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / SCRIPT, help="output directory")
    ap.add_argument(
        "--trials",
        type=int,
        default=paper.DEFAULT_TRIALS,
        help="trials per grid point of the sweep, if it runs (default %(default)s)",
    )
    args = ap.parse_args(argv)
    if args.trials < 1:
        ap.error(f"--trials {args.trials}: not allowed; --trials must be >= 1")
    run = args.out / "paper"
    with cli.cli_errors(__spec__.name):
        if (run / "results.parquet").exists():
            if docs_runs.run_trials(run) != args.trials:
                raise config.ConfigError(
                    f"{run} holds a sweep of {docs_runs.run_trials(run)} trials, not --trials "
                    f"{args.trials}; give its count or another --out"
                )
            results = paper.load(run)
        else:
            results, _ = paper.run_paper_sweep(args.trials, run)
        paper.write(results, run)
        write_page(run, results)
    print(PAGE)


if __name__ == "__main__":
    main()
