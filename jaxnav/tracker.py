"""Runs logged to MLflow (``tracker=mlflow``; ``pip install "jaxnav[mlflow]"``).

A command that finished logs its run directory, read back (``jaxnav.engine.catalog``): one
parent run per command run, with its overrides and sweep axes as parameters, its commit,
versions and directory as tags, its files (``config.yaml``, the summary, the tool's
outputs, ``figures/``) as artifacts and a tool's ``history.csv`` as metric steps (one step
per iteration or generation); and one child run per row of its summary (a sweep's grid
point, a tuner's candidate, a learner's scenario and law), with the row's keys as
parameters and its numbers as metrics. The tracker only reads what the command wrote, so it
never changes a result; a store that cannot be written is one line on stderr, and the
command finishes. A run directory is one parent run however often it is logged (a resumed
sweep, a command run again in its directory): the parent is found by its directory's tag.

The default store is a SQLite database in ``outputs/mlflow/`` with the artifacts beside
it (no server); ``tracker.uri=...`` names another (``http://HOST:5000``,
``sqlite:///PATH.db``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from jaxnav.engine import catalog, config, rundir
from jaxnav.engine.plan import override_key

# Files logged as artifacts where a run directory has them (figures/ as a folder).
ARTIFACTS = (
    "config.yaml",
    "provenance.yaml",
    "sweep.yaml",
    "summary.csv",
    "summary.md",
    "indices.csv",
    "indices.md",
    "history.csv",
    "validation.csv",
    "validation.md",
    "tuned.yaml",
    "calibrated.yaml",
    "outcome.yaml",
    "timing.yaml",
)
PARAM_CHARS = 6000  # MLflow's longest parameter value
TAG = "run_dir"  # the parent run's tag: the run directory it logs


def default_uri() -> str:
    """The default store: a SQLite database ``outputs/mlflow/mlflow.db`` under the working
    directory (its artifacts beside it: ``artifact_root``)."""
    return f"sqlite:///{(Path.cwd() / rundir.OUTPUTS / 'mlflow' / 'mlflow.db').resolve()}"


def artifact_root(uri: str) -> str | None:
    """Where a new experiment of the store ``uri`` keeps its artifacts: beside a SQLite
    database (``DIR/artifacts`` for ``sqlite:///DIR/NAME.db``), not in the working
    directory, where MLflow would put them; None (the server's choice) for any other store.

    Args:
        uri: MLflow's tracking URI.
    """
    if not uri.startswith("sqlite:///"):
        return None
    return (Path(uri.removeprefix("sqlite:///")).resolve().parent / "artifacts").as_uri()


def check(overrides: list[str]) -> None:
    """Refuse ``tracker=mlflow`` before anything runs where MLflow is not installed; the
    command line's ``tracker=`` and ``tracker.KEY=`` overrides (with its
    ``hydra.searchpath``) are composed alone.

    Args:
        overrides: the command line's overrides.

    Raises:
        ConfigError: for a bad tracker value, or ``tracker=mlflow`` without MLflow (naming
            the extra to install).
    """
    mine = [
        o
        for o in overrides
        if override_key(o).lstrip("+~").split(".")[0] == "tracker"
        or override_key(o) == "hydra.searchpath"
    ]
    if not mine or config.compose(mine).tracker.kind != "mlflow":
        return
    try:
        import mlflow  # noqa: F401
    except ImportError as err:
        raise config.ConfigError(
            'tracker=mlflow: MLflow is not installed; pip install "jaxnav[mlflow]", or tracker=none'
        ) from err


def log_run(out: str | Path) -> str | None:
    """Log the run directory ``out`` to the tracker its ``config.yaml`` names
    (``tracker.kind``, ``tracker.uri``, ``tracker.experiment``; nothing for ``none``).
    Never raises: a store that cannot be written is one line on stderr.

    Args:
        out: a command's run directory (``jaxnav.engine.catalog.read``).

    Returns:
        The parent run's id, or None where nothing was logged.
    """
    tc = rundir.load_yaml(Path(out) / "config.yaml").get("tracker") or {}
    if tc.get("kind") != "mlflow":
        return None
    uri = tc.get("uri")
    try:
        return log_to_mlflow(out, uri, str(tc.get("experiment", "jaxnav")))
    except Exception as err:  # the tracker never stops a command: say why, in one line
        line = (str(err).strip().splitlines() or [type(err).__name__])[0][:300]
        print(
            f"jaxnav.tracker: {out} not logged to {uri or default_uri()} "
            f"({type(err).__name__}: {line}); "
            "the run directory holds all of it",
            file=sys.stderr,
        )
        return None


# MLflow's HTTP client retries an unreachable server 7 times with backoff, for minutes; a
# command waits this long at most before it says so (a user's own settings win).
HTTP_LIMITS = {
    "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2",
    "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
    "MLFLOW_HTTP_REQUEST_TIMEOUT": "15",
}


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """While logging: MLflow's and Alembic's INFO lines (a new database's migrations) off,
    and MLflow's HTTP retries bounded (``HTTP_LIMITS``, where the environment sets none);
    both restored afterwards."""
    loggers = [logging.getLogger(n) for n in ("mlflow", "alembic")]
    levels = [lg.level for lg in loggers]
    added = [k for k in HTTP_LIMITS if k not in os.environ]
    for lg in loggers:
        lg.setLevel(logging.WARNING)
    os.environ.update({k: HTTP_LIMITS[k] for k in added})
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels, strict=True):
            lg.setLevel(lv)
        for k in added:
            os.environ.pop(k, None)


def _clean(name: str) -> str:
    """A column name as MLflow takes a metric's or parameter's key (letters, digits and
    ``_-. /``)."""
    return re.sub(r"[^\w\-. /]", "_", name)


def _numbers(row: pd.Series) -> dict[str, float]:
    """The row's finite numbers, by cleaned column name (booleans as 0 or 1)."""
    found = {}
    for k, v in row.items():
        if isinstance(v, bool | int | float | np.number | np.bool_):
            x = float(v)
            if math.isfinite(x):
                found[_clean(str(k))] = x
    return found


def _param(value: Any) -> str:
    return str(value)[:PARAM_CHARS]


def log_to_mlflow(out: str | Path, uri: str | None = None, experiment: str = "jaxnav") -> str:
    """Log the run directory ``out`` to the MLflow store at ``uri`` (what ``log_run`` does
    for ``tracker=mlflow``, here raising what the store raises): the parent run, found
    again by the directory's tag if it was logged before, its child runs, parameters,
    metrics and artifacts.

    Args:
        out: a command's run directory (``jaxnav.engine.catalog.read``).
        uri: MLflow's tracking URI; None: the default store (``default_uri``, its directory
            made if it is not there).
        experiment: the experiment's name (made if it is not there).

    Returns:
        The parent run's id.
    """
    with _quiet():
        return _log_mlflow(catalog.read(out), uri, experiment)


def _log_mlflow(run: catalog.Run, uri: str | None, experiment: str) -> str:
    from mlflow.entities import Metric, Param, RunTag
    from mlflow.tracking import MlflowClient

    if uri is None:
        uri = default_uri()
        Path(uri.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    exp_id = (
        exp.experiment_id
        if exp is not None
        else client.create_experiment(experiment, artifact_location=artifact_root(uri))
    )
    where = str(run.path.resolve())
    now = int(time.time() * 1000)
    held = client.search_runs([exp_id], filter_string=f"tags.`{TAG}` = '{where}'", max_results=1)
    prov = rundir.load_yaml(run.path / "provenance.yaml")
    tags = {
        TAG: where,
        "command": run.command,
        "finished": str(run.finished),
        "date": str(run.date),
        "jaxnav_version": str(prov.get("jaxnav")),
        "mlflow.source.git.commit": str(prov.get("git_commit")),
        "git_dirty": str(prov.get("git_dirty")),
        "host": str(prov.get("host")),
        **{f"versions.{k}": str(v) for k, v in (prov.get("versions") or {}).items()},
        **{f"headline.{k}": _param(v) for k, v in run.headline.items()},
    }
    params = {
        "command": run.command,
        "overrides": _param(" ".join(run.overrides)),
        **{_clean(f"axis.{k}"): _param(",".join(v)) for k, v in run.axes.items()},
        **({"trials": str(run.trials)} if run.trials is not None else {}),
        **({"seed": str(run.seed)} if run.seed is not None else {}),
        **{
            _clean(override_key(o).lstrip("+~")): _param(o.split("=", 1)[1])
            for o in run.overrides
            if "=" in o
        },
    }
    if held:
        parent = held[0].info.run_id
        params = {k: v for k, v in params.items() if k not in held[0].data.params}
    else:
        name = f"{run.command} {run.path.name}"
        parent = client.create_run(exp_id, run_name=name).info.run_id
    _batch(
        client,
        parent,
        params=[Param(k, v) for k, v in params.items()],
        tags=[RunTag(k, v) for k, v in tags.items()],
    )
    _history_steps(client, parent, run.path, Metric)
    for name in ARTIFACTS:
        if (run.path / name).is_file():
            client.log_artifact(parent, str(run.path / name))
    if (run.path / "figures").is_dir():
        client.log_artifacts(parent, str(run.path / "figures"), "figures")
    _children(client, exp_id, parent, run, now, Metric, Param, RunTag)
    client.set_terminated(parent, "FINISHED" if run.finished else "KILLED")
    return parent


def _batch(client, run_id: str, metrics=(), params=(), tags=()) -> None:
    """``log_batch`` within MLflow's limits (1000 metrics, 100 parameters, 100 tags a
    call)."""
    for i in range(0, len(params), 100):
        client.log_batch(run_id, params=list(params[i : i + 100]))
    for i in range(0, len(tags), 100):
        client.log_batch(run_id, tags=list(tags[i : i + 100]))
    for i in range(0, len(metrics), 1000):
        client.log_batch(run_id, metrics=list(metrics[i : i + 1000]))


def _history_steps(client, run_id: str, path: Path, Metric) -> None:
    """Every row of a tool's ``history.csv`` as one step of each of its numeric columns
    (``history/COLUMN``; the step: the row's ``iteration`` or ``generation``, else its
    index)."""
    if not (path / "history.csv").is_file():
        return
    history = pd.read_csv(path / "history.csv")
    stamp = int(time.time() * 1000)
    metrics = []
    for i, row in history.iterrows():
        step = int(row.get("iteration", row.get("generation", i)))
        metrics += [
            Metric(f"history/{k}", v, stamp, step)
            for k, v in _numbers(row).items()
            if k not in ("iteration", "generation")
        ]
    _batch(client, run_id, metrics=metrics)


def _children(client, exp_id, parent, run: catalog.Run, now, Metric, Param, RunTag) -> None:
    """One child run per row of the run's summary: a sweep's grid point (its axes' values
    as parameters), a tool's table row (the columns that name it as parameters, its other
    text as tags); the row's numbers as metrics. A child logged before (the same row of
    the same directory) is reused."""
    table = run.summary()
    if table is None:
        return
    held = {
        r.data.tags.get("row"): r.info.run_id
        for r in client.search_runs(
            [exp_id], filter_string=f"tags.`mlflow.parentRunId` = '{parent}'", max_results=50000
        )
    }
    keys = run.summary_keys(table)
    text = [
        c for c in table.columns if c not in keys and not pd.api.types.is_numeric_dtype(table[c])
    ]
    for i, row in table.reset_index(drop=True).iterrows():
        point = run.points[i] if run.command == "sweep" and i < len(run.points) else {}
        params = {_clean(k): _param(v) for k, v in point.items()}
        params.update({_clean(k): _param(row[k]) for k in keys})
        row_name = f"grid point {i}" if run.command == "sweep" else f"row {i}"
        name = ", ".join(f"{k}={v}" for k, v in params.items()) or row_name
        child = held.get(str(i))
        if child is None:
            child = client.create_run(
                exp_id, run_name=name[:250], tags={"mlflow.parentRunId": parent}
            ).info.run_id
        else:
            logged = client.get_run(child).data.params
            params = {k: v for k, v in params.items() if k not in logged}
        _batch(
            client,
            child,
            metrics=[Metric(k, v, now, 0) for k, v in _numbers(row).items()],
            params=[Param(k, v) for k, v in params.items()],
            tags=[
                RunTag("row", str(i)),
                *(RunTag(_clean(c), _param(row[c])) for c in text if pd.notna(row[c])),
            ],
        )
        client.set_terminated(child, "FINISHED")
