"""Every command's run directory, read back: which command wrote it, when, on what config,
whether it finished, and its summary (``python -m jaxnav.runs``, ``jaxnav.tracker``).

Every command writes what its run is before it runs: a sweep (and ``jaxnav.sensitivity``,
whose run directory is a sweep's) its ``sweep.yaml``, ``config.yaml`` and
``provenance.yaml`` (``jaxnav.engine.rundir.prepare``); the tuner, the calibration and the
learner their ``config.yaml`` (the simulated model's resolved config, the tool's own
settings under its name) and ``provenance.yaml`` with the command and its overrides
(``rundir.write_record``). A sweep has finished when its ``results.parquet`` is there, a
tool when its ``outcome.yaml`` is (``rundir.write_outcome``, its last file, with its
headline).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import pandas as pd

from jaxnav.engine import config, rundir
from jaxnav.engine.plan import override_key

# Each command's table of results, compared row by row (``jaxnav.runs compare``), and the
# columns that name a row of it (a sweep's: its swept columns, ``Run.summary_keys``).
SUMMARY_FILE = {
    "sweep": "summary.csv",
    "sensitivity": "indices.csv",
    "tune": "validation.csv",
    "calibrate": "validation.csv",
    "learn": "validation.csv",
}
ROW_KEYS = {
    "sensitivity": ("output", "parameter"),
    "tune": ("candidate",),
    "calibrate": ("scenario", "metric"),
    "learn": ("scenario", "controller"),
}
# What the commands never write into: an MLflow store beside the run directories.
NOT_RUNS = ("mlflow", "mlruns", "mlartifacts")


@dataclasses.dataclass
class Run:
    """One run directory, read back.

    Attributes:
        path: the directory.
        command: ``sweep``, ``sensitivity``, ``tune``, ``calibrate`` or ``learn``.
        date: when it started (ISO 8601, ``provenance.yaml``), or None if not recorded.
        finished: whether it finished (a sweep merged, a tool wrote ``outcome.yaml``).
        config: its resolved config (``config.yaml``) as dotted keys
            (``jaxnav.engine.config.flat``); empty if there is none.
        overrides: the command line's overrides that made it.
        axes: a sweep's axes, key -> its values as spelled (a design: its factors, each
            with a description); empty for a tool.
        points: a sweep's grid points (key -> value string); ``[{}]`` for one point or a
            tool.
        trials: trials per grid point, or None where the run does not say.
        seed: the trials' seed (trial k's key is ``fold_in(key(seed), k)``), or None.
        headline: the tool's ``outcome.yaml`` (its verdict, its summary lines); a
            sweep's: ``success_rate`` and ``tracking_rms_median_m`` (the grid points'
            range) once it finished.
    """

    path: Path
    command: str
    date: str | None
    finished: bool
    config: dict[str, Any]
    overrides: list[str]
    axes: dict[str, list[str]]
    points: list[dict[str, str]]
    trials: int | None
    seed: int | None
    headline: dict[str, Any]

    @property
    def n_trials(self) -> int | None:
        """Trials in all (grid points x trials), or None where the run does not say."""
        return None if self.trials is None else self.trials * len(self.points)

    def summary(self) -> pd.DataFrame | None:
        """The command's table of results (``SUMMARY_FILE``): a sweep's ``summary.csv``
        (one row per grid point), the sensitivity's ``indices.csv``, a tool's
        ``validation.csv``; None where it is not written (yet)."""
        path = self.path / SUMMARY_FILE[self.command]
        return pd.read_csv(path) if path.is_file() else None

    def summary_keys(self, table: pd.DataFrame) -> list[str]:
        """The columns of this run's summary that name a row: a sweep's swept columns
        (those before ``n``, ``grid_point`` left out), a tool's ``ROW_KEYS``.

        Args:
            table: the run's summary (``summary``).
        """
        if self.command == "sweep":
            first = list(table.columns).index("n") if "n" in table else 0
            return [c for c in table.columns[:first] if c != "grid_point"]
        return [c for c in ROW_KEYS[self.command] if c in table]

    def values(self, key: str) -> list[str]:
        """What ``key`` is at each grid point, as the run spelled it: the point's own value
        (a sweep axis), else the last override of the key, else, for a config group
        (``scenario``, ``noise``, ...), its default choice, else the resolved config's value
        (the first grid point's); ``command`` is the command's name. Empty if the run has
        no such key.

        Args:
            key: a config key (``noise.latency_s``), a group (``noise``), or ``command``.
        """
        if key == "command":
            return [self.command]
        given = [o.split("=", 1)[1] for o in self.overrides if override_key(o).lstrip("+~") == key]
        if given:
            fallback: str | None = given[-1]
        elif key in (*config.GROUPS, *config.RUN_GROUPS):
            fallback = config.default_choice(key)
        elif key in self.config:
            fallback = text(self.config[key])
        else:
            fallback = None
        found = [p.get(key, fallback) for p in self.points]
        return [v for v in found if v is not None]


def text(value: Any) -> str:
    """A config value as an override spells it (``None`` as ``null``).

    Args:
        value: a leaf of a resolved config.
    """
    return "null" if value is None else str(value)


def same_value(a: str, b: str) -> bool:
    """Whether two spellings are one value: equal strings, or equal numbers (``0.5`` and
    ``.50``, ``1`` and ``1.0``).

    Args:
        a: a value as spelled (a run's, a filter's).
        b: another.
    """
    if a == b:
        return True
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    except ValueError:
        return False


def matches(run: Run, filters: list[str]) -> bool:
    """Whether ``run`` has every filter's value at one grid point at least.

    Args:
        run: the run.
        filters: ``key=value`` each (``scenario=exp3``, ``noise.latency_s=0.1``,
            ``command=tune``); every one must hold.

    Raises:
        ConfigError: for a filter that is not ``key=value``.
    """
    for f in filters:
        key, eq, want = f.partition("=")
        if not eq or not key:
            raise config.ConfigError(
                f"{f}: a filter is key=value (scenario=exp3, noise=calibrated, command=tune)"
            )
        if not any(same_value(v, want) for v in run.values(key)):
            return False
    return True


def is_run(path: Path) -> bool:
    """Whether ``path`` is a run directory: a sweep's (its ``sweep.yaml`` has an
    ``identity``) or a tool's (its ``provenance.yaml`` names a ``command``).

    Args:
        path: a directory.
    """
    if "command" in rundir.load_yaml(path / "provenance.yaml"):
        return True  # a tool's (a calibration's sweep.yaml is a named sweep's file)
    return "identity" in rundir.load_yaml(path / "sweep.yaml")


def find(root: str | Path) -> list[Path]:
    """The run directories under ``root`` (``root`` itself if it is one), sorted by path.
    A run directory's own subdirectories (a learner's validation sweep, a sweep's shards)
    are parts of it, not runs of their own; an MLflow store (``NOT_RUNS``) is skipped.

    Args:
        root: where to look (``outputs``, where the commands write by default).

    Raises:
        ConfigError: if ``root`` is not a directory.
    """
    root = Path(root)
    if not root.is_dir():
        raise config.ConfigError(
            f"{root}: not a directory; name the directory the runs are under (default: outputs)"
        )
    found = []
    for here, dirs, _files in os.walk(root):
        path = Path(here)
        if is_run(path):
            found.append(path)
            dirs[:] = []
        else:
            dirs[:] = sorted(d for d in dirs if d not in NOT_RUNS and not d.startswith("."))
    return sorted(found)


def read(path: str | Path) -> Run:
    """The run directory ``path``, read back (``Run``).

    Args:
        path: a command's run directory.

    Raises:
        ConfigError: if ``path`` is no run directory (``is_run``).
    """
    path = Path(path)
    if not is_run(path):
        raise config.ConfigError(
            f"{path}: not a run directory (no sweep.yaml of a sweep, no provenance.yaml of a tool)"
        )
    prov = rundir.load_yaml(path / "provenance.yaml")
    if not prov and (path / "shards" / "0" / "provenance.yaml").is_file():
        prov = rundir.load_yaml(path / "shards" / "0" / "provenance.yaml")  # shards only
    outcome = rundir.load_yaml(path / "outcome.yaml")
    cfg = config.flat(rundir.load_yaml(path / "config.yaml"))
    if "command" in prov:  # a tool's
        return Run(
            path,
            str(prov["command"]),
            prov.get("date"),
            bool(outcome),
            cfg,
            [str(o) for o in prov.get("overrides", [])],
            {},
            [{}],
            None,
            None,
            {k: v for k, v in outcome.items() if k not in ("command", "finished")},
        )
    meta = rundir.read_meta(path)
    grid = meta["grid"]
    axes = {k: [str(x) for x in v] for ax in grid["axes"] for k, v in ax.items()}
    command = str(outcome.get("command", "sweep"))
    finished = (path / "results.parquet").is_file() and (command == "sweep" or bool(outcome))
    run = Run(
        path,
        command,
        prov.get("date"),
        finished,
        cfg,
        [*meta.get("fixed", []), *meta.get("hydra", [])],
        axes,
        [{k: str(v) for k, v in p.items()} for p in grid["points"]] or [{}],
        int(meta["identity"]["trials"]),
        int(meta["identity"]["seed"]),
        {k: v for k, v in outcome.items() if k not in ("command", "finished")},
    )
    summary = run.summary() if command == "sweep" else _read_csv(path / "summary.csv")
    if finished and summary is not None:
        for col in ("success_rate", "tracking_rms_median_m"):
            if col in summary and summary[col].notna().any():
                lo, hi = summary[col].min(), summary[col].max()
                run.headline.setdefault(col, float(lo) if lo == hi else [float(lo), float(hi)])
    return run


def _read_csv(path: Path) -> pd.DataFrame | None:
    return pd.read_csv(path) if path.is_file() else None
