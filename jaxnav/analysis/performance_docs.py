"""Regenerate the benchmark's tables of ``docs/performance.md``.

``python -m analysis.performance_docs [--out DIR]``

Runs ``python -m jaxnav.bench`` (each run a process of its own, its figures written with
``--json`` into ``DIR``, default ``runs/performance_docs``; a run whose file is there is not
run again):

- ``--batches 1024 4096 16384 --numpy-trials 4``: the benchmark and the NumPy loop;
- ``--batches 1024 --steps 600`` with each field kind (the paper's exp 4, ``field=ridge``,
  ``field=image_trench``);
- ``--batches 1024 --layers 2048``: each layer's function alone,

and rewrites the page's generated blocks (``jaxnav.analysis.blocks``) ``benchmark``,
``fields`` and ``layers`` from them.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path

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
        f"| {b} | {rate:.3g} | {report['compile_s_per_batch'][b]:.1f} | "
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
        f"| {name} | {next(iter(reports[name]['cluster_steps_per_s'].values())):.3g} | {why} |"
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
        blocks.replace_block(
            PAGE, SCRIPT, "layers", layers_block(bench(args.out, "layers", LAYERS))
        )
    print(PAGE)


if __name__ == "__main__":
    main()
