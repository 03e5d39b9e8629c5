"""The runs of the scripts that regenerate the docs pages' numbers: a sweep run once into
its directory, as ``python -m jaxnav.sweep`` runs it, and found finished there the next
time; what a run directory says about its trials and its machine; its figures copied into
``docs/figures/``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shutil
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from jaxnav import cli, sweep
from jaxnav.analysis import blocks
from jaxnav.engine import config, runner


def run_trials(run: Path) -> int:
    """Trials per grid point of the sweep in ``run`` (its ``sweep.yaml``).

    Args:
        run: a sweep's output directory.
    """
    return int(yaml.safe_load((run / "sweep.yaml").read_text())["identity"]["trials"])


def machine(run: Path) -> str:
    """The machine the run says it ran on (its ``provenance.yaml``), e.g. "2-core x86-64
    CPU": on a CPU the sweep makes one JAX device per core.

    Args:
        run: a sweep's output directory.
    """
    prov = yaml.safe_load((run / "provenance.yaml").read_text())
    devices = prov["devices"]
    if prov["backend"] != "cpu":
        return f"{len(devices)} x {prov['backend'].upper()} ({', '.join(devices)})"
    arch = "x86-64" if "x86_64" in prov["platform"] else platform.machine()
    return f"{len(devices)}-core {arch} CPU"


@contextlib.contextmanager
def _working_in(where: Path | None) -> Iterator[None]:
    """While it lasts, ``where`` is the working directory and first on ``sys.path`` (a
    user's law imports from there); both restored afterwards."""
    if where is None:
        yield
        return
    here = Path.cwd()
    sys.path.insert(0, str(where))
    try:
        os.chdir(where)
        yield
    finally:
        os.chdir(here)
        sys.path.remove(str(where))


def sweep_once(
    out: Path,
    overrides: list[str],
    trials: int | None = None,
    where: Path | None = None,
    timed: bool = False,
) -> tuple[Path, float | None]:
    """The sweep ``overrides`` in ``out``, run as ``python -m jaxnav.sweep`` runs it
    (``jaxnav.sweep.run_sweep``: figures unless ``figures=false``), with the compilation
    cache off so that its wall time includes compiling, unless it finished there before.

    Finished means ``out`` holds ``results.parquet``; a run keeps its wall time in
    ``timing.json``. A run sets ``JAXNAV_CACHE_DIR`` to empty in this process's environment
    (left so afterwards).

    Args:
        out: the sweep's output directory.
        overrides: the sweep's overrides, as on the command line.
        trials: the trials per grid point the overrides ask for, checked against a finished
            run's; None: not checked.
        where: the working directory to run it in (a user's law imports from there);
            None: this one.
        timed: whether the caller shows the wall time: then a finished run must have kept
            it.

    Returns:
        (``out``, the run's wall time [s], compilation included; None for a finished run
        that did not keep it).

    Raises:
        ConfigError: if ``out`` holds a finished sweep of other than ``trials`` trials, or,
            ``timed``, one without its wall time.
    """
    timing = out / "timing.json"
    if (out / "results.parquet").exists():
        if trials is not None and (held := run_trials(out)) != trials:
            raise config.ConfigError(
                f"{out} holds a sweep of {held} trials, not {trials}; remove it or give "
                "another --out"
            )
        if timing.exists():
            return out, json.loads(timing.read_text())["wall_s"]
        if timed:
            raise config.ConfigError(
                f"{out} holds a finished sweep without its wall time (timing.json); remove "
                "it to run it again"
            )
        return out, None
    os.environ["JAXNAV_CACHE_DIR"] = ""  # read when the sweep starts JAX's cache
    with _working_in(where):
        t0 = time.perf_counter()
        sweep.run_sweep(overrides, out.resolve())
        wall = time.perf_counter() - t0
    timing.write_text(json.dumps({"wall_s": wall}))
    return out, wall


def grid_point(run: Path, **values: object) -> int:
    """The grid point of ``run`` whose swept keys take ``values`` (its ``summary.csv``).

    Args:
        run: a sweep's output directory.
        **values: the point's values by key, e.g. ``cluster_size=0.5, noise="paper"``.

    Raises:
        KeyError: if not exactly one grid point has them.
    """
    summary = pd.read_csv(run / "summary.csv")
    match = summary[np.logical_and.reduce([summary[k] == v for k, v in values.items()])]
    if len(match) != 1:
        raise KeyError(f"{run}: {len(match)} grid points with {values}, not one")
    return int(match.grid_point.iloc[0])


def copy_figure(run: Path, figure: str, name: str) -> Path:
    """A run's figure (its ``figures/FIGURE.png``) as the docs' ``docs/figures/NAME.png``.

    Args:
        run: a sweep's output directory, its figures drawn.
        figure: the figure's name in the run (``success_heatmap``, ``robot_paths_p03``).
        name: its name under ``docs/figures/``.

    Returns:
        The docs' copy.

    Raises:
        ConfigError: if the run has no such figure (drawn with ``figures=false``, or
            without the recorded trials it needs).
    """
    source = run / "figures" / f"{figure}.png"
    if not source.is_file():
        raise config.ConfigError(
            f"{source}: no such figure (a run without figures or recorded trials); remove "
            f"{run} to run it again"
        )
    target = blocks.DOCS / "figures" / f"{name}.png"
    shutil.copy(source, target)
    return target


def arguments(
    module: str, doc: str, script: str, argv: list[str] | None, trials: int | None = None
) -> argparse.Namespace:
    """A docs script's command line: ``--out DIR`` (default ``runs/SCRIPT``) and, with a
    default ``trials``, ``--trials N`` (at least 1); JAX given every CPU core, as
    ``python -m jaxnav.sweep`` does before JAX starts.

    Args:
        module: the script's module name, as called (its ``__spec__.name``).
        doc: the script's docstring; its first paragraph is the help's description.
        script: the script's name, for the default output directory.
        argv: the arguments after the program's name; None: ``sys.argv[1:]``.
        trials: the default trials per grid point; None: no ``--trials``.

    Returns:
        The parsed arguments.

    Raises:
        SystemExit: with status 2 for a bad argument.
    """
    ap = cli.ArgumentParser(prog=f"python -m {module}", description=doc.split("\n\n")[0])
    ap.add_argument(
        "--out", type=Path, default=blocks.ROOT / "runs" / script, help="output directory"
    )
    if trials is not None:
        ap.add_argument(
            "--trials",
            type=int,
            default=trials,
            help="trials per grid point of the sweeps, if they run (default %(default)s)",
        )
    args = ap.parse_args(argv)
    runner.use_all_cpu_cores()
    if trials is not None and args.trials < 1:
        ap.error(f"--trials {args.trials}: not allowed; --trials must be >= 1")
    return args
