"""Regenerate the tuning page's tables and figures: ``python -m analysis.tuning_docs``.

Runs each documented tuning command (``RUNS``) into ``runs/tuning_docs/NAME``, then
rewrites the blocks between ``<!-- tuning_docs:KEY -->`` and ``<!-- /tuning_docs:KEY -->``
in ``docs/tuning.md`` with tables made from the runs' own outputs, and
copies the history figures to ``docs/figures/``. A run that returned another candidate than
the start is checked on 500 fresh trials (``confirm``). ``--only NAME,...`` reruns some
runs and reuses the others' outputs; ``--tables`` reruns none.
"""

from __future__ import annotations

import json
import shutil
import time

import pandas as pd
import yaml

from jaxnav.analysis import blocks
from jaxnav.analysis.tables import success_cell

ROOT = blocks.ROOT
RUNS_DIR = ROOT / "runs" / "tuning_docs"
EXAMPLE = ["scenario=exp4", "params=[cluster_size,v_x,v_y,omega_z,margin]"]
# name -> (what it is, the command's overrides). Every run spends the same budget of
# simulated trial-steps: 60 x 32 x 600 = 30 x 64 x 600 = 30 generations x 8 x 8 x 600.
RUNS = {
    "gradient": ("gradient, defaults (the README's example)", EXAMPLE),
    "gradient_clip": (
        "gradient, per-trial clipping at the 90th percentile",
        [*EXAMPLE, "tune.clip_percentile=90"],
    ),
    "gradient_crn": (
        "gradient, common random numbers, batch 64 x 30 iterations",
        [*EXAMPLE, "tune.crn=true", "tune.batch=64", "tune.iterations=30"],
    ),
    "cmaes": (
        "CMA-ES, 30 generations of 8 candidates x 8 trials",
        [*EXAMPLE, "tune.method=cmaes", "tune.iterations=30", "tune.batch=8", "tune.popsize=8"],
    ),
    "cmaes_seed1": (
        "CMA-ES, as above, training seed 1",
        [
            *EXAMPLE,
            "tune.method=cmaes",
            "tune.iterations=30",
            "tune.batch=8",
            "tune.popsize=8",
            "tune.seed=1",
        ],
    ),
}


def run(name: str) -> None:
    """One documented run into ``RUNS_DIR/name`` (its wall time in ``timing.json``).

    Whatever ``RUNS_DIR/name`` held before is removed first; ``timing.json`` holds the
    wall time and the tuner's training time, ``wall_s`` and ``train_s`` [s].

    Args:
        name: a run of ``RUNS``.
    """
    from jaxnav import tune
    from jaxnav.engine import runner

    runner.use_compilation_cache()
    out = RUNS_DIR / name
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    done = tune.tune(RUNS[name][1], out_dir=out)
    (out / "timing.json").write_text(
        json.dumps({"wall_s": time.perf_counter() - t0, "train_s": done["train_s"]})
    )


CONFIRM = ["trials=500", "seed=2000", "record=0", "figures=false"]  # fresh held-out trials


def confirm(name: str) -> None:
    """The returned candidate and the start, each a sweep on 500 fresh trials (seed 2000,
    neither trained on nor selected on), when the run returned another candidate.

    The start's sweep goes to ``RUNS_DIR/confirm_start`` (unless it finished there), the
    candidate's to ``RUNS_DIR/name/confirm``.

    Args:
        name: a finished run of ``RUNS`` (its ``tuned.yaml``).
    """
    from jaxnav.engine import runner

    out = RUNS_DIR / name
    about = yaml.safe_load((out / "tuned.yaml").read_text())["tune"]
    if not about["beats_start"]:
        return
    start = RUNS_DIR / "confirm_start"
    if not (start / "results.parquet").exists():
        runner.run_sweep([*EXAMPLE[:1], *CONFIRM], out_dir=start)
    runner.run_sweep([f"sweep={out / 'tuned.yaml'}", *CONFIRM], out_dir=out / "confirm")


def confirm_table() -> str:
    """Start and each run's returned candidate on the fresh trials, with the paired verdict."""
    from jaxnav import tune

    start = pd.read_parquet(RUNS_DIR / "confirm_start" / "results.parquet").sort_values("trial")
    lines = [
        "| run | success [Wilson 95%] | tracking RMS mean [95%] (m) | median time to goal "
        "(s) | paired verdict vs start |",
        "|:--|:--|:--|--:|:--|",
    ]
    s = pd.read_csv(RUNS_DIR / "confirm_start" / "summary.csv").iloc[0]
    lines.append(f"| start | {success_cell(s)} | {_rms(s)} | {start['t_goal_s'].median():.1f} | |")
    for name, (what, _) in RUNS.items():
        res = RUNS_DIR / name / "confirm" / "results.parquet"
        if not res.exists():
            continue
        r = pd.read_parquet(res).sort_values("trial")
        s = pd.read_csv(RUNS_DIR / name / "confirm" / "summary.csv").iloc[0]
        v = tune.paired_verdict(start.reset_index(drop=True), r.reset_index(drop=True))
        lines.append(
            f"| {what} | {success_cell(s)}"
            f" | {_rms(s)} | {r['t_goal_s'].median():.1f} | {v['verdict']} "
            f"(McNemar p = {v['mcnemar_p']:.2g}, tracking difference "
            f"{1000 * v['tracking_diff_mean_m']:+.1f} mm "
            f"[{1000 * v['tracking_diff_lo_m']:+.1f}, "
            f"{1000 * v['tracking_diff_hi_m']:+.1f}]) |"
        )
    return "\n".join(lines)


def _rms(row) -> str:
    return (
        f"{row['tracking_rms_mean_m']:.4f} [{row['tracking_rms_mean_lo_m']:.4f}, "
        f"{row['tracking_rms_mean_hi_m']:.4f}]"
    )


def validation_table(name: str) -> str:
    """Every candidate of one run beside the start (``validation.csv``).

    Args:
        name: a finished run of ``RUNS``.

    Returns:
        The table as Markdown, the returned candidate marked.
    """
    v = pd.read_csv(RUNS_DIR / name / "validation.csv")
    lines = [
        "| candidate | success [Wilson 95%] | tracking RMS mean [95%] (m) | "
        "median time to goal (s) | paired verdict vs start | returned |",
        "|:--|:--|:--|--:|:--|:--|",
    ]
    for _, r in v.iterrows():
        rate = success_cell(r)
        lines.append(
            f"| {r['candidate']} | {rate} | {_rms(r)} | "
            f"{r['t_goal_median_s']:.1f} | {r['verdict']} | "
            f"{'**yes**' if r['chosen'] else ''} |"
        )
    return "\n".join(lines)


def methods_table() -> str:
    """One row per run: its command, budget, time, what it returned and how that validated."""
    lines = [
        "| run | command (after `python -m jaxnav.tune " + " ".join(EXAMPLE) + "`) | "
        "trial-steps | wall time (s) | returned | success | tracking RMS mean (m) | "
        "median time to goal (s) | parameters returned |",
        "|:--|:--|--:|--:|:--|:--|:--|--:|:--|",
    ]
    for name, (what, argv) in RUNS.items():
        out = RUNS_DIR / name
        if not (out / "validation.csv").exists():
            continue
        v = pd.read_csv(out / "validation.csv")
        h = pd.read_csv(out / "history.csv")
        t = json.loads((out / "timing.json").read_text())
        r = v[v["chosen"]].iloc[0]
        params = [c for c in ("cluster_size", "v_x", "v_y", "omega_z", "margin") if c in v]
        values = ", ".join(f"{p} {r[p]:.3g}" for p in params)
        extra = " ".join(f"`{a}`" for a in argv[len(EXAMPLE) :]) or "(defaults)"
        cells = [
            what,
            extra,
            f"{int(h['sim_steps'].iloc[-1]):,}",
            f"{t['wall_s']:.0f}",
            r["candidate"],
            success_cell(r),
            _rms(r),
            f"{r['t_goal_median_s']:.1f}",
            values,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tables() -> None:
    """Rewrite the documented tables and copy the figures from the runs' outputs."""
    from jaxnav import tune

    page = ROOT / "docs" / "tuning.md"
    blocks.replace_block(page, "tuning_docs", "methods", methods_table())
    confirmed = any((RUNS_DIR / n / "confirm" / "results.parquet").exists() for n in RUNS)
    blocks.replace_block(
        page,
        "tuning_docs",
        "confirm",
        confirm_table()
        if confirmed
        else "*No run returned another candidate than the start: nothing to check.*",
    )
    for name in RUNS:
        if (RUNS_DIR / name / "validation.csv").exists():
            blocks.replace_block(page, "tuning_docs", f"validation_{name}", validation_table(name))
            # Drawn again from history.csv, so the figures follow the plotting code.
            stem = RUNS_DIR / name / "figures" / "tune_history"
            history = pd.read_csv(RUNS_DIR / name / "history.csv")
            tune.plot_history(history, [n for n in tune.TUNABLE if n in history], stem)
            shutil.copy(
                stem.with_suffix(".png"), ROOT / "docs" / "figures" / f"tune_history_{name}.png"
            )


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module's docstring): ``--only NAME,...``, ``--tables``,
    ``--confirm`` (no tuning; every run's ``confirm`` again); a name not in ``RUNS`` exits
    with status 2.

    Args:
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
    """
    from jaxnav import cli

    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated runs to redo, among " + ", ".join(RUNS))
    ap.add_argument("--tables", action="store_true", help="rerun nothing, rewrite the tables")
    ap.add_argument(
        "--confirm",
        action="store_true",
        help="rerun no tuning; check every run's result on fresh trials again",
    )
    args = ap.parse_args(argv)
    names = args.only.split(",") if args.only else list(RUNS)
    names = [] if args.tables or args.confirm else names
    for n in names:
        if n not in RUNS:
            ap.error(f"--only {n}: not a documented run; one of {', '.join(RUNS)}")
        print(f"tuning_docs: {n}: python -m jaxnav.tune {' '.join(RUNS[n][1])}", flush=True)
        run(n)
    if names and not args.only:  # everything again: the start's fresh trials too
        shutil.rmtree(RUNS_DIR / "confirm_start", ignore_errors=True)
    for n in list(RUNS) if args.confirm else names:
        confirm(n)
    tables()


if __name__ == "__main__":
    main()
