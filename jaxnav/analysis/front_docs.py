"""Regenerate the main command's numbers: what ``python -m jaxnav.sweep`` prints, in
``README.md`` and ``docs/getting-started.md``, the main commands' wall times in
``docs/performance.md`` and the output of ``docs/usage.md``'s example.

``python -m analysis.front_docs [--out DIR]``

Runs, each in a directory of its own under ``DIR`` (default ``runs/front_docs``) as its
working directory, as a user types them:

- ``python -m jaxnav.sweep`` three times with one compilation cache, new and empty for the
  first (``JAXNAV_CACHE_DIR=DIR/cache``): on an empty cache, again, and a third time;
- ``python -m jaxnav.sweep cluster_size=0.5,0.7,0.8`` with the compilation cache off;
- ``docs/usage.md``'s example (``USAGE_COMMAND``), its ``myconf/`` files written from the
  page's own YAML blocks, the cache off.

A run whose output and wall time are already in ``DIR`` is not run again. Then rewrites the
generated blocks (``jaxnav.analysis.blocks``) ``main`` of the README and the getting-started
page (the first run's output, and a sentence that reads it), ``wall_times`` of the
performance page and ``usage`` of the usage page.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from jaxnav import cli
from jaxnav.analysis import blocks, docs_runs
from jaxnav.engine import config

SCRIPT = "front_docs"
MAIN_PAGES = (blocks.ROOT / "README.md", blocks.DOCS / "getting-started.md")
PERFORMANCE = blocks.DOCS / "performance.md"
MAIN = "python -m jaxnav.sweep"
GRID = "cluster_size=0.5,0.7,0.8"
# (step, overrides, whether the cache is on, the wall-time table's command and conditions)
RUNS = [
    ("first", [], True, "`python -m jaxnav.sweep` (1000 trials of exp 4, figures included)",
     "empty compilation cache (`JAXNAV_CACHE_DIR` a new directory)"),
    ("again", [], True, "the same, run again",
     "the first device's program from the cache, the second device compiles its own"),
    ("third", [], True, "the same, a third time", "every program from the cache"),
    ("grid", [GRID], False, f"`python -m jaxnav.sweep {GRID}`",
     "compilation cache off (`JAXNAV_CACHE_DIR=`)"),
]  # fmt: skip


def run(out: Path, step: str, overrides: list[str], cache: Path | None) -> dict:
    """One command run in ``out / step`` as its working directory, unless it finished there.

    Args:
        out: the script's output directory.
        step: the run's name, its directory under ``out``.
        overrides: the command's overrides after ``python -m jaxnav.sweep``.
        cache: the compilation cache directory, or None for the cache off.

    Returns:
        ``{"wall_s": ..., "stdout": ...}``: the command's wall time [s], start-up and
        compilation included, and what it printed on stdout.

    Raises:
        RuntimeError: if the command fails (its stderr's last lines in the message).
    """
    where = out / step
    record = where / "run.json"
    if record.exists():
        return json.loads(record.read_text())
    where.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "JAXNAV_CACHE_DIR": str(cache.resolve()) if cache else ""}
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "jaxnav.sweep", *overrides],
        cwd=where,
        env=env,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        tail = "\n".join(done.stderr.splitlines()[-5:])
        raise RuntimeError(f"{MAIN} {' '.join(overrides)} failed in {where}:\n{tail}")
    result = {"wall_s": wall, "stdout": done.stdout}
    record.write_text(json.dumps(result))
    return result


def main_block(stdout: str, where: Path) -> str:
    """The main command's output as the user sees it, and a sentence that reads it.

    Args:
        stdout: what the command printed; its last line is the path of ``summary.csv``,
            relative to the directory it ran in.
        where: the directory it ran in.

    Returns:
        The block's Markdown: the output in a ``text`` fence, then the sentence.
    """
    summary = pd.read_csv(where / stdout.strip().splitlines()[-1]).iloc[0]
    return (
        f"```text\n{stdout.rstrip()}\n```\n\n"
        f"{100 * summary.success_rate:.1f}% of the trials reach the saddle and hold it "
        f"(Wilson 95% interval [{100 * summary.success_lo:.1f}, "
        f"{100 * summary.success_hi:.1f}]); robot 1's tracking error, RMS over a trial, is "
        f"{1e3 * summary.tracking_rms_median_m:.0f} mm at the median."
    )


def wall_times_block(walls: dict[str, float], machine: str) -> str:
    """The table of the main commands' wall times.

    Args:
        walls: each step's wall time [s], by the step names of ``RUNS``.
        machine: the machine they ran on, e.g. "2-core x86-64 CPU".

    Returns:
        The block's Markdown: the machine and how the times were taken, then the table.
    """
    rows = [
        f"| {command} | {walls[step]:.1f} s | {conditions} |"
        for step, _, _, command, conditions in RUNS
    ]
    return (
        f"On a {machine}, each command timed from start to exit as a user runs it "
        f"(`python -m analysis.{SCRIPT}`):\n\n"
        "| command | wall time | conditions |\n|:--|--:|:--|\n" + "\n".join(rows)
    )


USAGE = blocks.DOCS / "usage.md"
# usage.md's example: its files (their YAML is the page's own, below each file's name) and
# the command whose output it shows, run in a directory that holds them.
USAGE_FILES = ("field/my_ridge.yaml", "sweeps/my_sizes.yaml")
USAGE_COMMAND = [
    "--config-dir",
    "myconf",
    "sweep=my_sizes",
    "-m",
    "trials=4",
    "duration_s=3",
    "record=1",
    "hydra.run.dir=runs/my_sizes",
]


def usage_files(page: str) -> dict[str, str]:
    """The example's files as the page shows them: each ``myconf/NAME`` and the YAML block
    that follows its name.

    Args:
        page: the page's text.

    Raises:
        ConfigError: if the page lacks one of ``USAGE_FILES`` or its YAML block.
    """
    files = {}
    for name in USAGE_FILES:
        found = re.search(rf"`myconf/{re.escape(name)}`.*?\n```yaml\n(.*?)```", page, re.S)
        if found is None:
            raise config.ConfigError(f"{USAGE}: no YAML block after `myconf/{name}`")
        files[name] = found.group(1)
    return files


def usage_block(out: Path) -> str:
    """usage.md's example run: the files written from the page into ``out / "usage"``, the
    command run there (``run``), and what it printed.

    Args:
        out: the script's output directory.
    """
    where = out / "usage"
    for name, text in usage_files(USAGE.read_text()).items():
        (where / "myconf" / name).parent.mkdir(parents=True, exist_ok=True)
        (where / "myconf" / name).write_text(text)
    done = run(out, "usage", USAGE_COMMAND, None)
    machine = docs_runs.machine(where / "runs" / "my_sizes")
    return (
        f"The second command prints ({machine}, {done['wall_s']:.0f} s with the "
        f"compilation):\n\n```text\n{done['stdout'].rstrip()}\n```"
    )


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.front_docs``: run the commands, rewrite the blocks.

    Args:
        argv: the command line's arguments (default ``sys.argv[1:]``).

    Raises:
        SystemExit: with status 2 for a bad argument, or when ``DIR`` holds the cache of an
            unfinished first run (its timing would not be of an empty cache).
    """
    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--out", type=Path, default=blocks.ROOT / "runs" / SCRIPT, help="output directory"
    )
    args = ap.parse_args(argv)
    with cli.cli_errors(__spec__.name):
        cache = args.out / "cache"
        if not (args.out / "first" / "run.json").exists() and cache.exists():
            raise SystemExit(f"{cache}: a cache from an unfinished run; remove it to start anew")
        done = {
            step: run(args.out, step, overrides, cache if cached else None)
            for step, overrides, cached, _, _ in RUNS
        }
        first = args.out / "first"
        run_dir = (first / done["first"]["stdout"].strip().splitlines()[-1]).parent
        for page in MAIN_PAGES:
            blocks.replace_block(page, SCRIPT, "main", main_block(done["first"]["stdout"], first))
        walls = {step: d["wall_s"] for step, d in done.items()}
        table = wall_times_block(walls, docs_runs.machine(run_dir))
        blocks.replace_block(PERFORMANCE, SCRIPT, "wall_times", table)
        blocks.replace_block(USAGE, SCRIPT, "usage", usage_block(args.out))
    for page in (*MAIN_PAGES, PERFORMANCE, USAGE):
        print(page)


if __name__ == "__main__":
    main()
