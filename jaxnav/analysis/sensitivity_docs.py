"""Regenerate the sensitivity page's tables and figures: ``python -m analysis.sensitivity_docs``.

Runs each documented study (``STUDIES``) into ``runs/sensitivity_docs/NAME`` unless its
run directory is already finished there, analyses it with the current estimators
(``jaxnav.analysis.sensitivity.analyze_run``), then rewrites the blocks between
``<!-- sensitivity_docs:KEY -->`` and ``<!-- /sensitivity_docs:KEY -->`` in
``docs/sensitivity.md`` with tables made from the studies' ``indices.csv``, and copies their
figures to ``docs/figures/``. ``--out DIR`` puts the runs elsewhere.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from jaxnav.analysis import blocks

if TYPE_CHECKING:
    from collections.abc import Sequence

ROOT = blocks.ROOT
PAGE = ROOT / "docs" / "sensitivity.md"
RUNS_DIR = ROOT / "runs" / "sensitivity_docs"
# name -> the command's overrides (python -m jaxnav.sensitivity ...)
STUDIES = {
    "exp4": ["sweep=sensitivity_exp4"],
    "exp4_256x16": ["sweep=sensitivity_exp4", "points=256", "trials=16"],
    "exp3_morris": [
        "sweep=sensitivity_exp3",
        "design=morris",
        "points=40",
        "trials=16",
        "controller.size_contrast=interval(0.1,0.2)",  # a dummy: not read with the size law off
    ],
}
# (study, figure in its run directory, name under docs/figures/)
FIGURES = [
    ("exp4_256x16", "sobol_indices", "sensitivity_exp4_sobol"),
    ("exp4_256x16", "response_tracking_rms_m", "sensitivity_exp4_tracking_response"),
    ("exp3_morris", "morris", "sensitivity_exp3_morris"),
]
SHORT = {  # the tables' column heads
    "success": "success",
    "tracking_rms_m": "tracking RMS",
    "t_goal_s": "time to goal",
    "formation_rms_m": "formation RMS",
    "out_of_bounds": "out of bounds",
}


def run(name: str, out_dir: Path) -> Path:
    """The study ``name`` into ``out_dir/name`` (its wall time in ``timing.json``), unless
    it is finished there; analysed again either way. Returns its run directory.

    Finished means ``results.parquet`` is there; the analysis is
    ``jaxnav.analysis.sensitivity.analyze_run`` (indices, response curves, figures).

    Args:
        name: a study of ``STUDIES``.
        out_dir: the directory of the studies' run directories.

    Returns:
        ``out_dir/name``.
    """
    from jaxnav import sensitivity
    from jaxnav.analysis.sensitivity import analyze_run

    d = out_dir / name
    if not (d / "results.parquet").exists():
        t0 = time.perf_counter()
        sensitivity.run([*STUDIES[name], f"hydra.run.dir={d}"])
        wall = time.perf_counter() - t0
        (d / "timing.json").write_text(json.dumps({"wall_s": round(wall, 1)}) + "\n")
    analyze_run(d)
    return d


def cell(value: float, lo: float, hi: float, fmt: str = ".2f") -> str:
    """``0.42 [0.30, 0.55]``: an unbounded end as -∞ or ∞, a value that is not finite
    (undefined or infinite) as n/a, an undefined interval left out.

    Args:
        value: the statistic.
        lo: its interval's lower end (NaN: no interval; -inf: unbounded).
        hi: its interval's upper end (NaN: no interval; inf: unbounded).
        fmt: the format spec of all three numbers.
    """
    if not np.isfinite(value):
        return "n/a"
    if np.isnan(lo) or np.isnan(hi):
        return format(value, fmt)
    return f"{value:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]".replace("inf", "∞")


def index_table(table: pd.DataFrame, stat: str) -> str:
    """Markdown: one row per parameter (sorted by the first output's ``stat``, largest
    first), one column per output, each cell ``stat [lo, hi]``; a first row with each
    output's noise share. Sobol' indices to two decimals; Morris' statistics, in the
    outputs' units, to three significant digits.

    Args:
        table: a study's ``indices.csv``: per output and parameter ``stat``, ``stat_lo``,
            ``stat_hi`` and the output's ``noise_share``.
        stat: ``"S1"`` or ``"ST"`` (Sobol'), ``"mu_star"`` or ``"sigma"`` (Morris).
    """
    from jaxnav.engine import indices

    sobol = stat in ("S1", "ST")
    fmt = ".2f" if sobol else ".3g"
    outputs = list(dict.fromkeys(table.output))
    wide = {o: table[table.output == o].set_index("parameter") for o in outputs}
    params = list(wide[outputs[0]].sort_values(stat, ascending=False).index)
    heads = [SHORT[o] if sobol else indices.OUTPUTS[o].label for o in outputs]
    lines = ["| parameter | " + " | ".join(heads) + " |", "|:--" + "|:--" * len(outputs) + "|"]
    shares = [f"{wide[o].noise_share.iloc[0]:.2f}" for o in outputs]
    lines.append("| *noise share* | " + " | ".join(shares) + " |")
    for p in params:
        cells = [
            cell(*wide[o].loc[p, [stat, f"{stat}_lo", f"{stat}_hi"]], fmt=fmt) for o in outputs
        ]
        lines.append(f"| `{p}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def about(name: str, d: Path) -> str:
    """One line: the command, the design's size and, if this script ran it, its wall time.

    The wall time (from ``timing.json``) is in minutes and always said to be on a 2-core
    x86-64 CPU, whatever machine ran it.

    Args:
        name: a study of ``STUDIES``.
        d: its run directory (its ``sweep.yaml``, and ``timing.json`` if ``run`` ran it).
    """
    import yaml

    sweep = yaml.safe_load((d / "sweep.yaml").read_text())
    n_points, trials = sweep["identity"]["n_points"], sweep["identity"]["trials"]
    timing = d / "timing.json"
    wall = json.loads(timing.read_text())["wall_s"] if timing.exists() else None
    took = f", {wall / 60:.1f} min wall time on a 2-core x86-64 CPU" if wall else ""
    return (
        f"`python -m jaxnav.sensitivity {' '.join(STUDIES[name])}`: {n_points:,} points x "
        f"{trials} trials{took}."
    )


def _values(d: Path, outputs) -> tuple:
    """(design, output -> (P, T) values) of the study in ``d``."""
    from jaxnav.analysis.sensitivity import output_values
    from jaxnav.engine import rundir

    return rundir.load_plan(d).design, output_values(d, list(outputs))


def leverage_table(dirs: dict[str, Path]) -> str:
    """Markdown: per Saltelli study and output, the variance of the conditional mean with
    one trial left out over its value from all trials (least, most, and the trial that
    moves it most), and the trials that leave the mat at more than 5 % of the points.

    Args:
        dirs: study name -> its run directory, Saltelli designs only.
    """
    from jaxnav.engine import indices

    lines = [
        "| study | output | variance, one trial left out / all | trial moving it most |",
        "|:--|:--|:--|--:|",
    ]
    for name, d in dirs.items():
        dsg, values = _values(d, indices.DEFAULT_OUTPUTS)
        for output, v in values.items():
            h, h_out = indices.sobol_terms(dsg, v)["V"]
            ratio = np.nanmean(h_out, axis=1) / np.nanmean(h)
            worst = int(np.argmax(np.abs(np.log(np.maximum(ratio, 1e-12)))))
            lines.append(
                f"| {name} | {SHORT[output]} | {ratio.min():.2f}-{ratio.max():.2f} | "
                f"{worst} ({ratio[worst]:.2f}) |"
            )
    for name, d in dirs.items():
        oob = _values(d, ["out_of_bounds"])[1]["out_of_bounds"]
        rate = oob.mean(axis=0)
        bad = [f"{t} ({100 * rate[t]:.1f} %)" for t in np.flatnonzero(rate > 0.05)]
        rest = np.delete(rate, np.flatnonzero(rate > 0.05))
        lines.append("")
        lines.append(
            f"{name}: trials that leave the mat at more than 5 % of the points: "
            f"{', '.join(bad) or 'none'}; the other {len(rest)} at most "
            f"{100 * rest.max(initial=0):.1f} %."
        )
    return "\n".join(lines)


def noise_left_in_table(d: Path, outputs: Sequence[str] = ("success", "tracking_rms_m")) -> str:
    """Markdown: the total indices of ``outputs`` from SALib's estimator on the points'
    means (the noise left in; SALib's bootstrap seeded) beside this project's.

    A point whose mean is not finite gets the NaN-ignoring mean of all points' means
    (``np.nanmean``) before SALib's estimator.

    Args:
        d: a Saltelli study's run directory (its ``indices.csv``, plan and results).
        outputs: the outputs, keys of ``SHORT``; two columns each.
    """
    from SALib.analyze import sobol

    from jaxnav.engine import indices

    ours = pd.read_csv(d / "indices.csv")
    head = "| parameter | " + " | ".join(
        f"{SHORT[o]}, noise left in | {SHORT[o]}, noise out" for o in outputs
    )
    lines = [head + " |", "|:--" + "|:--" * (2 * len(outputs)) + "|"]
    cols = []
    dsg, values = _values(d, outputs)
    for o, v in values.items():
        y = indices.point_means(v)
        y = np.where(np.isfinite(y), y, np.nanmean(y))
        si = sobol.analyze(dsg.problem(), y, calc_second_order=dsg.second_order, seed=1)
        mine = ours[ours.output == o].set_index("parameter")
        cols.append(
            [
                (
                    cell(
                        si["ST"][j], si["ST"][j] - si["ST_conf"][j], si["ST"][j] + si["ST_conf"][j]
                    ),
                    cell(*mine.loc[key, ["ST", "ST_lo", "ST_hi"]]),
                )
                for j, key in enumerate(dsg.names)
            ]
        )
    for j, key in enumerate(dsg.names):
        cells = [c for col in cols for c in col[j]]
        lines.append(f"| `{key}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tables(out_dir: Path) -> None:
    """Rewrite the page's blocks and copy the figures from the studies' run directories.

    Args:
        out_dir: the directory of the studies' run directories, each analysed (``run``).
    """
    for name in STUDIES:
        d = out_dir / name
        table = pd.read_csv(d / "indices.csv")
        blocks.replace_block(PAGE, "sensitivity_docs", f"{name}_about", about(name, d))
        if "ST" in table:
            for stat in ("ST", "S1"):
                blocks.replace_block(
                    PAGE, "sensitivity_docs", f"{name}_{stat}", index_table(table, stat)
                )
        else:
            for stat in ("mu_star", "sigma"):
                blocks.replace_block(
                    PAGE, "sensitivity_docs", f"{name}_{stat}", index_table(table, stat)
                )
    saltelli = {n: out_dir / n for n in STUDIES if "morris" not in n}
    blocks.replace_block(PAGE, "sensitivity_docs", "leverage", leverage_table(saltelli))
    blocks.replace_block(
        PAGE, "sensitivity_docs", "noise_left_in", noise_left_in_table(out_dir / "exp4")
    )
    for name, figure, target in FIGURES:
        shutil.copy(
            out_dir / name / "figures" / f"{figure}.png",
            ROOT / "docs" / "figures" / f"{target}.png",
        )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--out DIR`` (default ``RUNS_DIR``),
    ``--tables`` (run and analyse nothing, rewrite the tables); prints the page's path.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    from jaxnav import cli

    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=RUNS_DIR, help="where the studies run")
    ap.add_argument("--tables", action="store_true", help="analyse nothing, rewrite the tables")
    args = ap.parse_args(argv)
    with cli.cli_errors(__spec__.name):
        if not args.tables:
            for name in STUDIES:
                print(f"sensitivity_docs: {name}: {' '.join(STUDIES[name])}", flush=True)
                run(name, args.out)
        tables(args.out)
    print(PAGE)


if __name__ == "__main__":
    main()
