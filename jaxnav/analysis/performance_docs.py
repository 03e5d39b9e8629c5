"""Regenerate the benchmark's tables of ``docs/performance.md``.

``python -m analysis.performance_docs [--out DIR]``

Runs ``python -m jaxnav.bench`` (each run a process of its own, its figures written with
``--json`` into ``DIR``, default ``runs/performance_docs``; a run whose file is there is not
run again):

- ``--batches 1024 4096 16384 --numpy-trials 4``: the benchmark and the NumPy loop;
- ``--batches 1024 --steps 600`` with each field kind (the paper's exp 4, ``field=ridge``,
  ``field=image_trench``);
- ``--batches 1024 --layers 2048``: each layer's function alone;
- ``WARM`` with and without ``sim.centerline_search=warm``: the two centerline searches,

then ``python -m jaxnav.sweep`` itself (each in ``DIR/NAME``, timed, its figures in
``DIR/NAME.json``): the user's command (``USER``) at 512 and 16384 trials, each three times
with one compilation cache (the third run timed, every program from the cache), and the
large sweep (``LARGE``, the cache off); and rewrites the page's generated blocks
(``jaxnav.analysis.blocks``) ``benchmark``, ``fields``, ``layers``, ``warm``, ``marginal``
and ``large`` from them.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from jaxnav import cli
from jaxnav.analysis import blocks

SCRIPT = "performance_docs"
PAGE = blocks.DOCS / "performance.md"
BENCHMARK = ["--batches", "1024", "4096", "16384", "--numpy-trials", "4"]
LAYERS = ["--batches", "1024", "--layers", "2048"]
FIELDS = {  # the field table's rows: its overrides, and why it runs at that speed
    "the paper's (exp 4)": ([], "the paper's code path: the centerline search"),
    "`field=ridge`": (["field=ridge"], "a polyline centerline: no search"),
    "`field=image_trench`": (
        ["field=image_trench"],
        "bilinear gathers, one trial's image at a time",
    ),
}
FIELD_ARGS = ["--batches", "1024", "--steps", "600"]


def bench(out: Path, name: str, args: list[str]) -> dict:
    """The figures of ``python -m jaxnav.bench ARGS``, run unless ``out / name.json`` holds
    them.

    Args:
        out: the script's output directory.
        name: the run's name, its JSON file's stem.
        args: the benchmark's arguments.

    Returns:
        The benchmark's report (``jaxnav.bench.main``'s dict, as its ``--json`` writes it).

    Raises:
        RuntimeError: if the benchmark fails (its stderr's last lines in the message).
    """
    path = out / f"{name}.json"
    if not path.exists():
        out.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "jaxnav.bench", *args, "--json", str(path.resolve())]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            tail = "\n".join(done.stderr.splitlines()[-5:])
            raise RuntimeError(f"python -m jaxnav.bench {' '.join(args)} failed:\n{tail}")
    return json.loads(path.read_text())


def machine(report: dict) -> str:
    """The machine a report was measured on, e.g. "2-core x86-64 CPU" (the benchmark runs
    one JAX device per CPU core).

    Args:
        report: a benchmark's report.
    """
    devices = report["devices"]
    if not all(d.startswith("cpu") for d in devices):
        return f"{len(devices)} x {devices[0].split(':')[0].upper()}"
    arch = "x86-64" if platform.machine() == "x86_64" else platform.machine()
    return f"{len(devices)}-core {arch} CPU"


def sci(x: float) -> str:
    """A rate as the page writes it, three digits: ``4.83e5``.

    Args:
        x: the rate.
    """
    mantissa, exponent = f"{x:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def command(args: list[str]) -> str:
    """The benchmark's command line, as the page shows it.

    Args:
        args: the benchmark's arguments.
    """
    return " ".join(["python -m jaxnav.bench", *args])


def benchmark_block(report: dict) -> str:
    """The benchmark's table, then the NumPy loop's rate and the engine's speed-up over it.

    Args:
        report: the report of ``BENCHMARK``.
    """
    rows = [
        f"| {b} | {sci(rate)} | {report['compile_s_per_batch'][b]:.1f} | "
        f"{report['peak_rss_mb_after_batch'][b]:.0f} |"
        for b, rate in report["cluster_steps_per_s"].items()
    ]
    return (
        f"`{command(BENCHMARK)}` (exp 4, the paper's effects, 120 s trials at 10 Hz, robots "
        f"at 100 Hz, {machine(report)}, one JAX device per core; `--json FILE` writes the "
        "figures):\n\n| batch | cluster-steps/s | compile (s) | peak RSS (MB) |\n"
        "|---:|---:|---:|---:|\n" + "\n".join(rows) + "\n\n"
        "The same model as a plain NumPy loop over trials and steps (`jaxnav/numpy_loop/`, "
        f"also the tests' independent oracle): {report['numpy_loop_cluster_steps_per_s']:.0f} "
        f"cluster-steps/s, so the engine is {report['speedup_vs_numpy']:.0f} times faster "
        "(at its best batch)."
    )


def fields_block(reports: dict[str, dict]) -> str:
    """The field kinds' table.

    Args:
        reports: each field row's report, by the row names of ``FIELDS``.
    """
    rows = [
        f"| {name} | {sci(next(iter(reports[name]['cluster_steps_per_s'].values())))} | {why} |"
        for name, (_, why) in FIELDS.items()
    ]
    return (
        f"`{command(FIELD_ARGS)} [field=...]` per field kind "
        f"({machine(next(iter(reports.values())))}):\n\n"
        "| field | cluster-steps/s | why |\n|:--|--:|:--|\n" + "\n".join(rows)
    )


def layers_block(report: dict) -> str:
    """The layers' table, largest first after the whole step.

    Args:
        report: the report of ``LAYERS``.
    """
    ms = report["layers_ms_per_step"]
    whole = ms.pop("whole step")
    rows = [f"| whole step, alone | {whole:.2f} |"] + [
        f"| {name} | {t:.2f} |" for name, t in sorted(ms.items(), key=lambda kv: -kv[1])
    ]
    return (
        f"`{command(LAYERS)}` times each layer's function alone, on one CPU core at batch "
        f"2048 ({machine(report)}; ms per servo step; the warm-started search, "
        "`sim.centerline_search=warm`, at the trials' start poses):\n\n"
        "| part | ms per step |\n|:--|--:|\n" + "\n".join(rows)
    )


WARM = ["--batches", "1024", "4096", "--numpy-trials", "4", "--layers", "2048"]
WARM_OPTION = "sim.centerline_search=warm"
FULL_SEARCH = "field: value and full centerline search"
WARM_SEARCH = "field: value and the step's warm-started search"


def warm_block(full: dict, warm: dict) -> str:
    """The warm-started centerline search beside the full one: the benchmark of each.

    Args:
        full: the report of ``WARM`` (the default search).
        warm: the report of ``WARM`` with ``WARM_OPTION``.
    """
    batches = list(full["cluster_steps_per_s"])
    rows = [
        f"| cluster-steps/s, batch {b} | {sci(full['cluster_steps_per_s'][b])} | "
        f"{sci(warm['cluster_steps_per_s'][b])} |"
        for b in batches
    ]
    compile_s = [
        " / ".join(f"{r['compile_s_per_batch'][b]:.2f}" for b in batches) for r in (full, warm)
    ]
    rows.append(f"| compile, batch {' / '.join(batches)} (s) | {compile_s[0]} | {compile_s[1]} |")
    rows.append(
        "| the search alone, batch 2048, one core (ms per step, at the trials' start poses) | "
        f"{full['layers_ms_per_step'][FULL_SEARCH]:.2f} | "
        f"{warm['layers_ms_per_step'][WARM_SEARCH]:.2f} |"
    )
    gain = {
        b: 100 * (warm["cluster_steps_per_s"][b] / full["cluster_steps_per_s"][b] - 1)
        for b in batches
    }
    extra = sum(warm["compile_s_per_batch"][b] - full["compile_s_per_batch"][b] for b in batches)
    return (
        f"`{command(WARM)}` with and without `{WARM_OPTION}` ({machine(full)}, one run "
        "each):\n\n| | full (default) | warm |\n|:--|--:|--:|\n" + "\n".join(rows) + "\n\n"
        f"With it the benchmark runs {gain[batches[-1]]:+.0f} % at batch {batches[-1]} "
        f"({gain[batches[0]]:+.0f} % at {batches[0]}) and compiles "
        f"{extra / len(batches):+.1f} s a program."
    )


USER = [
    "scenario=exp4",
    "noise=paper",
    "cluster_size=0.5",
    "duration_s=120",
    "record=0",
    "figures=false",
]  # the user's command of the marginal throughput, before trials=N
MARGINAL_TRIALS = (512, 16384)
LARGE = ["trials=100000", "record=0", "figures=false"]
# Runs a command and prints its peak resident memory [kB]: a process of its own, so that
# RUSAGE_CHILDREN holds that command's alone.
_PEAK = (
    "import resource, subprocess, sys; code = subprocess.run(sys.argv[1:]).returncode; "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(code)"
)


def sweep_run(out: Path, name: str, overrides: list[str], cache: Path | None) -> dict:
    """``python -m jaxnav.sweep OVERRIDES`` into ``out / name``, timed, unless
    ``out / name.json`` holds its figures.

    Args:
        out: the script's output directory.
        name: the run's name: its directory and JSON file's stem.
        overrides: the sweep's overrides.
        cache: the compilation cache directory, or None for the cache off.

    Returns:
        ``wall_s`` (start to exit [s]), ``rows_s`` (the sweep's own log line: its rows,
        compilation included [s]), ``peak_rss_mb`` and ``success_rate``, ``success_lo``,
        ``success_hi`` of its summary's first row.

    Raises:
        RuntimeError: if the sweep fails (its stderr's last lines in the message).
    """
    path = out / f"{name}.json"
    if path.exists():
        return json.loads(path.read_text())
    run = (out / name).resolve()
    cmd = [sys.executable, "-c", _PEAK, sys.executable, "-m", "jaxnav.sweep", *overrides]
    env = {**os.environ, "JAXNAV_CACHE_DIR": str(cache.resolve()) if cache else ""}
    t0 = time.perf_counter()
    done = subprocess.run([*cmd, f"hydra.run.dir={run}"], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        tail = "\n".join(done.stderr.splitlines()[-5:])
        raise RuntimeError(f"python -m jaxnav.sweep {' '.join(overrides)} failed:\n{tail}")
    rows = re.search(r"rows done, .*?; ([0-9.]+) s,", (run / "sweep.log").read_text())
    summary = pd.read_csv(run / "summary.csv").iloc[0]
    figures = {
        "wall_s": wall,
        "rows_s": float(rows.group(1)) if rows else math.nan,
        "peak_rss_mb": int(done.stdout.split()[-1]) / 1024,
        **{k: float(summary[k]) for k in ("success_rate", "success_lo", "success_hi")},
    }
    path.write_text(json.dumps(figures))
    return figures


def marginal_block(runs: dict[int, dict], machine_name: str) -> str:
    """The user's command's marginal throughput, from its rows' times at two trial counts.

    Args:
        runs: each trial count's third run (every program from the cache), by count.
        machine_name: the machine, e.g. "2-core x86-64 CPU".
    """
    (n0, a), (n1, b) = sorted(runs.items())
    dt = b["rows_s"] - a["rows_s"]
    return (
        f"The user's command `python -m jaxnav.sweep {' '.join(USER)} trials=N`, with both "
        f"programs (chunks of {n0} and of 2048) in the compilation cache, runs its trials in "
        f"{a['rows_s']:.1f} s for N = {n0} and {b['rows_s']:.1f} s for N = {n1} (the sweep's "
        f"own log line; {machine_name}): a marginal throughput of {n1 - n0} x 1200 / "
        f"{dt:.1f} s = {sci((n1 - n0) * 1200 / dt)} cluster-steps/s."
    )


def large_block(run: dict, machine_name: str) -> str:
    """The large sweep's paragraph.

    Args:
        run: the large sweep's figures (``sweep_run``).
        machine_name: the machine, e.g. "2-core x86-64 CPU".
    """
    minutes, seconds = divmod(round(run["wall_s"]), 60)
    trials = int(LARGE[0].split("=")[1])
    return (
        f"`python -m jaxnav.sweep {' '.join(LARGE)}` (exp 4, the paper's effects, "
        f"{trials:,} trials of 120 s in chunks of 2048, {machine_name}, compilation cache "
        f"off) finished in {minutes} min {seconds} s wall time (its trials in "
        f"{run['rows_s']:.0f} s, {sci(trials * 1200 / run['rows_s'])} cluster-steps/s, "
        f"compilation included) with a peak resident memory of "
        f"{run['peak_rss_mb'] / 1024:.2f} GB. Its success rate: "
        f"{100 * run['success_rate']:.2f}% [{100 * run['success_lo']:.2f}, "
        f"{100 * run['success_hi']:.2f}]."
    )


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.performance_docs``: run the benchmarks, rewrite the blocks.

    Args:
        argv: the command line's arguments (default ``sys.argv[1:]``).
    """
    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--out", type=Path, default=blocks.ROOT / "runs" / SCRIPT, help="output directory"
    )
    args = ap.parse_args(argv)
    with cli.cli_errors(__spec__.name):
        blocks.replace_block(
            PAGE, SCRIPT, "benchmark", benchmark_block(bench(args.out, "benchmark", BENCHMARK))
        )
        reports = {
            name: bench(args.out, f"field_{i}", [*FIELD_ARGS, *overrides])
            for i, (name, (overrides, _)) in enumerate(FIELDS.items())
        }
        blocks.replace_block(PAGE, SCRIPT, "fields", fields_block(reports))
        layers = layers_block(bench(args.out, "layers", LAYERS))
        blocks.replace_block(PAGE, SCRIPT, "layers", layers)
        full, warm = bench(args.out, "full", WARM), bench(args.out, "warm", [*WARM, WARM_OPTION])
        blocks.replace_block(PAGE, SCRIPT, "warm", warm_block(full, warm))
        cache = args.out / "cache"
        where = machine(reports[next(iter(FIELDS))])
        runs = {}
        # The first run fills the cache for device 0, the second for the others (a program
        # loaded from the cache cannot be moved to another device); the third is timed.
        for n in MARGINAL_TRIALS:
            for k in (1, 2, 3):
                runs[n] = sweep_run(args.out, f"user_{n}_{k}", [*USER, f"trials={n}"], cache)
        blocks.replace_block(PAGE, SCRIPT, "marginal", marginal_block(runs, where))
        large = large_block(sweep_run(args.out, "large", LARGE, None), where)
        blocks.replace_block(PAGE, SCRIPT, "large", large)
    print(PAGE)


if __name__ == "__main__":
    main()
