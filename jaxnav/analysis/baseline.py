"""A bit-for-bit baseline of the shipped sweeps, for changes that must not move results.

``python -m analysis.baseline save DIR`` runs every named sweep of ``sweeps/`` (and the main
job, and both noise presets alone and together) with few trials and short designs, and keeps
each run's ``results.parquet`` and ``trajectories.parquet`` under ``DIR``; ``python -m
analysis.baseline check DIR`` runs them again with the current code and names every run whose
rows differ in any bit (same columns, same values, NaNs in the same places). ``--only NAME``
runs a subset. Run ``save`` before a change to the step and ``check`` after it.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import pandas as pd

from jaxnav import sweep
from jaxnav.engine import plan

SMALL = ["trials=16", "record=2", "figures=false"]
# The designs' factors as shipped, with a few points: the same program, far fewer rows.
SHORT_DESIGN = ["points=8", "trials=2", "record=0"]
TABLES = ("results.parquet", "trajectories.parquet")


def runs() -> dict[str, list[str]]:
    """Each baseline run's name and its overrides."""
    out = {
        "default": [],
        "paper_alone": ["sweep=paper", "noise=paper"],
        "calibrated_alone": ["sweep=paper", "noise=calibrated"],
        "paper_and_calibrated": ["sweep=paper", "noise=paper,calibrated"],
    }
    for name in plan.sweep_names():
        design = "sensitivity_exp" in name
        out[f"sweep_{name}"] = [f"sweep={name}", *(SHORT_DESIGN if design else [])]
    return {
        k: [*v, *SMALL] if "points=8" not in v else [*v, "figures=false"] for k, v in out.items()
    }


def _run(overrides: list[str], out: Path) -> None:
    sweep.run_sweep([*overrides, f"hydra.run.dir={out}"], out_dir=out)


def differences(a: pd.DataFrame, b: pd.DataFrame) -> str | None:
    """None when ``a`` and ``b`` hold the same columns and values bit for bit, else what
    differs first.

    Args:
        a: one table (the baseline's, as ``main`` calls it).
        b: the other (the current code's).

    Returns:
        None when they are the same (same columns in the same order, as many rows, every
        column ``equals``, NaNs in the same places), else one line: the columns that only one
        of them has, the two row counts, or the first column that differs and the first row
        where it does.
    """
    if list(a.columns) != list(b.columns):
        return f"columns differ: {sorted(set(a.columns) ^ set(b.columns))}"
    if len(a) != len(b):
        return f"{len(a)} rows against {len(b)}"
    for col in a.columns:
        x, y = a[col], b[col]
        if not x.equals(y):
            return f"column {col} differs (first at row {int((x != y).to_numpy().argmax())})"
    return None


def main(argv: list[str] | None = None) -> int:
    """``python -m analysis.baseline {save,check} DIR [--only NAME ...] [--list]``: run each
    baseline run (``runs()``) in a temporary directory and keep its tables under ``DIR/NAME/``
    (``save``) or compare them with the kept ones (``check``), printing one ``DIFFERS`` line
    per table that is missing from the baseline or differs.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).

    Returns:
        The exit status: 0 when every table was saved or matched bit for bit (and after
        ``--list``), 1 when one is missing from the baseline or differs.
    """
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__)
    parser.add_argument("action", choices=("save", "check"))
    parser.add_argument("dir", type=Path, help="where the baseline is kept")
    parser.add_argument("--only", nargs="*", help="run only these (see --list)")
    parser.add_argument("--list", action="store_true", help="name the runs and stop")
    args = parser.parse_args(argv)
    todo = runs()
    if args.list:
        print("\n".join(f"{k}: {' '.join(v)}" for k, v in todo.items()))
        return 0
    if args.only:
        todo = {k: v for k, v in todo.items() if k in args.only}
    failed = []
    for name, overrides in todo.items():
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            _run(overrides, out)
            kept = args.dir / name
            for table in TABLES:
                if not (out / table).is_file():
                    continue
                if args.action == "save":
                    kept.mkdir(parents=True, exist_ok=True)
                    shutil.copy(out / table, kept / table)
                    continue
                if not (kept / table).is_file():
                    failed.append(f"{name}/{table}: not in the baseline")
                    continue
                why = differences(pd.read_parquet(kept / table), pd.read_parquet(out / table))
                if why:
                    failed.append(f"{name}/{table}: {why}")
        print(f"{name}: {'saved' if args.action == 'save' else 'checked'}", flush=True)
    for line in failed:
        print(f"DIFFERS {line}")
    if args.action == "check":
        print("bit for bit" if not failed else f"{len(failed)} tables differ")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
