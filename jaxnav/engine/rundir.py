"""A sweep's run directory: what it holds, how it is written, read back and merged.

A run directory holds ``sweep.yaml`` (what the sweep is: its identity, the overrides, how it
was cut into shards), ``config.yaml`` (the first point's resolved config), ``provenance.yaml``
(versions, commit, host), ``sweep.log``, the rows as they finish in ``chunks/`` (one parquet
file per chunk, ``rows_A_B.parquet`` for rows [A, B)), each shard's log and provenance in
``shards/I/``, and, once merged, ``results.parquet``, ``summary.csv`` and ``summary.md``.
Rows are numbered grid point major, trial minor (``flat_rows``).

The API the command lines, the launchers and ``analysis`` share:

- write: ``prepare`` (refuse another sweep's directory, write what this sweep is),
  ``write_chunk``, ``write_atomic`` (any file, all at once);
- what is missing: ``chunks_done``, ``missing``, ``pending`` (per shard);
- read: ``read_meta``, ``load_plan``;
- merge: ``finish`` (raises ``IncompleteSweep`` while rows are missing).

Every file is written atomically, so a killed process, or shards on several hosts writing
into one shared directory, never leave half a file.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import logging
import os
import platform
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jax
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from omegaconf import OmegaConf

from jaxnav._version import __version__
from jaxnav.engine import config, design, stats
from jaxnav.engine.config import ConfigError, laws
from jaxnav.engine.plan import ROW_NEUTRAL, Grid, Plan, column_value, override_key

# libyaml's safe loader and dumper where PyYAML has them: a design's sweep.yaml lists
# thousands of points, which the pure-Python ones take tens of seconds to read.
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
# A sweep's progress is logged at INFO: the command line shows it on stderr (its handlers
# pass everything), the run keeps it in sweep.log (``logging_to``).
log = logging.getLogger("jaxnav.sweep")
log.setLevel(logging.INFO)


class IncompleteSweep(RuntimeError):
    """Some of a sweep's rows (or its recorded trials) are not in its directory yet; the
    message names the shards and what they lack."""


def load_yaml(path: Path) -> dict:
    """A YAML file's mapping (libyaml's loader where there is one); empty if the file is not
    there or holds nothing.

    Args:
        path: the file.
    """
    return (yaml.load(path.read_text(), Loader=YAML_LOADER) or {}) if path.is_file() else {}


def read_meta(run_dir: str | Path) -> dict:
    """A run directory's ``sweep.yaml``: what the sweep is and how it was cut.

    Args:
        run_dir: the sweep's run directory.

    Returns:
        The parsed ``sweep.yaml``: the sweep's ``identity``, its ``grid`` (axes or design,
        and points), ``overrides``, ``fixed``, ``shards``, ``record``, ``chunk_size`` and the
        rest that ``prepare`` writes.

    Raises:
        ConfigError: if the directory holds no ``sweep.yaml`` (no sweep there).
    """
    path = Path(run_dir) / "sweep.yaml"
    if not path.exists():
        raise ConfigError(f"{run_dir}: no sweep there (no sweep.yaml)")
    return load_yaml(path)


def load_plan(run_dir: str | Path) -> Plan:
    """The ``Plan`` a run directory's ``sweep.yaml`` records (axes in their order); the
    directories its users' laws import from go on the import path.

    A design's points are the ones it ran, read back, not sampled again.

    Args:
        run_dir: the sweep's run directory (``read_meta``: ``ConfigError`` if it holds no
            ``sweep.yaml``).

    Returns:
        The sweep's plan: its fixed overrides, axes, Hydra overrides, the overrides that
        make it again and, for a design, the design and its points.
    """
    meta = read_meta(run_dir)
    laws.on_import_path(meta.get("law_dirs", []))  # a user's law imports from anywhere
    plan = Plan(
        list(meta["fixed"]),
        [(k, [str(x) for x in v]) for ax in meta["grid"]["axes"] for k, v in ax.items()],
        hydra=list(meta.get("hydra", [])),
        overrides=list(meta.get("overrides", [])),
    )
    if "design" in meta["grid"]:  # the points as they ran, not sampled again
        plan.design = design.from_dict(meta["grid"]["design"])
        plan.design_points = [{k: str(v) for k, v in p.items()} for p in meta["grid"]["points"]]
    return plan


def log_dir(out: Path, shard: int | None) -> Path:
    """Where a run logs and keeps its provenance: ``out``, or ``out/shards/I`` for shard I.

    Args:
        out: the sweep's run directory.
        shard: the shard I, or None for a run that is not a shard.

    Returns:
        ``out``, or ``out/shards/I``.
    """
    return out if shard is None else out / "shards" / str(shard)


def require_shared_dir(plan: Plan, out_dir: str | Path | None) -> None:
    """``shard=I`` writes into the directory every shard shares: it must be named.

    Args:
        plan: the sweep's plan; its fixed overrides may hold ``shard=I``, its ``resume=`` or
            ``hydra.run.dir=`` may name the directory.
        out_dir: the directory the caller names, or None.

    Raises:
        ConfigError: if ``plan`` runs one shard (``shard=I``) and none of ``out_dir``,
            ``resume=`` and ``hydra.run.dir=`` names the directory.
    """
    shard = [f for f in plan.fixed if override_key(f) == "shard"]
    if shard and not (out_dir or plan.resume or plan.run_dir):
        raise ConfigError(
            f"{shard[-1]}: needs the directory every shard shares; name it with hydra.run.dir=DIR"
        )


OUTPUTS = Path("outputs")  # where runs go by default, relative to the working directory


def timestamped(root: Path) -> Path:
    """``root/DATE/TIME`` of now (``outputs/2026-12-16/17-53-13``): a run's default
    directory, for a sweep (``root`` ``outputs``) or a tool (``outputs/tune``).

    Args:
        root: the directory the dated directories go under.
    """
    return root / datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")


def run_dir_of(plan: Plan, out_dir: str | Path | None = None) -> Path:
    """The directory a sweep of ``plan`` writes to: ``out_dir``, else ``resume=``, else
    ``hydra.run.dir=``, else ``outputs/DATE/TIME``; a shard's must be named
    (``require_shared_dir``, whose ``ConfigError`` passes through).

    Args:
        plan: the sweep's plan (its ``resume=``, ``hydra.run.dir=`` and ``shard=``).
        out_dir: the directory the caller names, or None to take the plan's.

    Returns:
        The run directory (``outputs/DATE/TIME`` relative to the working directory when
        nothing names one).
    """
    require_shared_dir(plan, out_dir)
    return Path(out_dir or plan.resume or plan.run_dir or timestamped(OUTPUTS))


@contextlib.contextmanager
def logging_to(out: Path, shard: int | None = None) -> Iterator[None]:
    """While it lasts, the sweep's log lines also go to its log file: ``out/sweep.log``, or
    ``out/shards/I/shard.log`` for shard I (appended to).

    The log's directory is made if it is not there.

    Args:
        out: the sweep's run directory.
        shard: the shard I, or None for a run that is not a shard.
    """
    logs = log_dir(out, shard)
    logs.mkdir(parents=True, exist_ok=True)
    with log_file(logs / ("sweep.log" if shard is None else "shard.log"), log):
        yield


@contextlib.contextmanager
def log_file(path: Path, logger: logging.Logger) -> Iterator[None]:
    """While it lasts, ``logger``'s lines (and its children's) also go to the file
    ``path``, appended to, each stamped with its time: a sweep's, a tuning's, a learning's
    log.

    Args:
        path: the log file.
        logger: the logger whose lines it takes (``jaxnav.sweep``, ``jaxnav.tune``, ...).
    """
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        handler.close()


def shard_rows(n_total: int, shards: int, shard: int) -> tuple[int, int]:
    """Rows [a, b) of shard ``shard`` of ``shards``: contiguous, sizes within one of each
    other.

    Args:
        n_total: the sweep's rows, grid points x trials.
        shards: how many shards the rows are cut into.
        shard: which of them, 0 to ``shards - 1``.

    Returns:
        (a, b): the shard's first row and one past its last.
    """
    return shard * n_total // shards, (shard + 1) * n_total // shards


def flat_rows(n_points: int, trials: int) -> tuple[np.ndarray, np.ndarray]:
    """(grid index, trial index) of every row: grid point major, trial minor.

    Args:
        n_points: the sweep's grid points.
        trials: trials per grid point.

    Returns:
        Two (n_points * trials,) integer arrays: each row's grid point and its trial.
    """
    return np.repeat(np.arange(n_points), trials), np.tile(np.arange(trials), n_points)


def write_atomic(
    path: Path, data: str | bytes | pd.DataFrame | pa.Table, exclusive: bool = False
) -> None:
    """Write text, bytes, a DataFrame (parquet, or CSV for .csv) or an Arrow table (parquet)
    to ``path`` all at once: a temporary file in the same directory, then a rename, so a
    killed process leaves the old file or the new one, never half of one (its temporary is
    removed by the next run: ``remove_stale_temporaries``).

    Args:
        path: the file to write; its directory must exist.
        data: text, bytes, a DataFrame (CSV without its index if ``path`` ends in ``.csv``,
            else parquet) or an Arrow table (parquet, whatever the suffix).
        exclusive: a link instead of the rename, so that the write fails if ``path`` is
            there (another process made it first).

    Raises:
        FileExistsError: with ``exclusive``, if ``path`` is there already (from ``os.link``;
            the temporary is removed).
    """
    # Unique across processes and hosts: shards on other nodes may write the same file.
    tmp = path.with_name(f".{path.name}.{platform.node()}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        if isinstance(data, pd.DataFrame) and path.suffix == ".csv":
            data.to_csv(tmp, index=False)
        elif isinstance(data, pd.DataFrame):
            data.to_parquet(tmp, index=False)
        elif isinstance(data, pa.Table):
            pq.write_table(data, tmp)
        elif isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data)
        (os.link if exclusive else os.replace)(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Remove the temporaries of ``write_atomic`` under ``out`` whose process, on this
    host, is gone (a kill during a write); those of other hosts' or live processes stay.

    Args:
        out: the directory searched, recursively (nothing is removed if it is not there).

    Returns:
        The removed files.
    """
    removed = []
    for tmp in out.rglob(".*.tmp") if out.is_dir() else []:
        parts = tmp.name.rsplit(".", 4)  # .NAME, host, pid, uuid, tmp
        mine = len(parts) == 5 and parts[1] == platform.node() and parts[2].isdigit()
        if mine and not process_alive(int(parts[2])):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie, exited but not yet reaped, does
    not).

    Args:
        pid: the process id, on this host.

    Returns:
        True if the process exists (another user's too) and is not a zombie; where
        ``/proc`` cannot tell, True if it exists.
    """
    try:
        os.kill(pid, 0)  # no signal: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, as another user's
    with contextlib.suppress(OSError, IndexError):
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    return True


def stamp_of(identity: dict) -> str:
    """A sweep identity's short hash, stamped into every chunk and trajectories file.

    Args:
        identity: the sweep's identity (``sweep_identity``), JSON-serializable.

    Returns:
        The first 32 hex digits of the sha256 of ``identity`` as JSON, keys sorted.
    """
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:32]


def _checksum(rows: pd.DataFrame) -> str:
    return hashlib.sha256(pd.util.hash_pandas_object(rows, index=False).to_numpy()).hexdigest()


def write_stamped(path: Path, frame: pd.DataFrame, stamp: str, **about: Any) -> None:
    """Write ``frame`` as parquet with, in its metadata, the sweep's ``stamp``, a checksum of
    its rows and ``about`` (a chunk's row range, ``span``), all at once (``write_atomic``).

    Args:
        path: the parquet file to write.
        frame: the rows (written without the index).
        stamp: the sweep's stamp (``stamp_of``).
        **about: further facts to keep in the metadata, JSON-serializable (a chunk's
            ``span=[a, b]``); ``read_stamped`` checks them.
    """
    table = pa.Table.from_pandas(frame, preserve_index=False)
    info = json.dumps({"stamp": stamp, "checksum": _checksum(frame), **about}).encode()
    write_atomic(path, table.replace_schema_metadata({**table.schema.metadata, STAMP: info}))


def read_stamped(path: Path, stamp: str, **about: Any) -> tuple[pd.DataFrame | None, str]:
    """(rows, "") of a file ``write_stamped`` wrote with this ``stamp`` and ``about``,
    whose rows match their checksum; else (None, why not).

    Args:
        path: the parquet file to read.
        stamp: the sweep's stamp (``stamp_of``) the file must carry.
        **about: the facts its metadata must hold, each equal (a chunk's ``span=[a, b]``).

    Returns:
        (rows, "") if the file is readable, this sweep's and intact; else (None, why not:
        unreadable, no stamp, another sweep's, other ``about``, or rows that do not match
        their checksum).
    """
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        return None, f"unreadable ({str(err).splitlines()[0]})"
    raw = (table.schema.metadata or {}).get(STAMP)
    info = json.loads(raw) if raw else {}
    if not info:
        return None, "no stamp (not written by this sweep)"
    if info.get("stamp") != stamp:
        return None, "another sweep's (its stamp differs)"
    if any(info.get(k) != v for k, v in about.items()):
        return None, f"its stamp says {', '.join(f'{k}={info.get(k)}' for k in about)}"
    rows = table.to_pandas()
    if _checksum(rows) != info.get("checksum"):
        return None, "its rows do not match their checksum"
    return rows, ""


STAMP = b"jaxnav"
SET_ASIDE = "set_aside"


def set_aside(out: Path, path: Path, why: str) -> Path:
    """Move ``path`` into ``out/set_aside/`` (never deleted), saying why in one log line.

    A file of that name already set aside stays: the new one gets a random suffix.

    Args:
        out: the sweep's run directory.
        path: the file to move, inside ``out`` (it keeps its place relative to ``out``).
        why: why it is set aside, for the log line (a warning).

    Returns:
        Where the file is now.
    """
    to = out / SET_ASIDE / path.relative_to(out)
    to.parent.mkdir(parents=True, exist_ok=True)
    while to.exists():
        to = to.with_name(f"{to.stem}.{uuid.uuid4().hex[:6]}{to.suffix}")
    os.replace(path, to)
    log.warning("sweep: set aside %s (%s): its rows run again", path.relative_to(out), why)
    return to


def chunk_path(out: Path, a: int, b: int) -> Path:
    """The chunk file of rows [a, b) of the sweep in ``out``.

    Args:
        out: the sweep's run directory.
        a: the chunk's first row.
        b: one past its last row.

    Returns:
        ``out/chunks/rows_A_B.parquet``, A and B zero-padded to nine digits.
    """
    return out / "chunks" / f"rows_{a:09d}_{b:09d}.parquet"


def write_chunk(out: Path, a: int, b: int, rows: pd.DataFrame, stamp: str) -> None:
    """Write rows [a, b) (a ``row`` column, then the metrics) as one chunk file, stamped with
    the sweep's ``stamp`` and its rows.

    Args:
        out: the sweep's run directory (its ``chunks/`` must exist).
        a: the chunk's first row.
        b: one past its last row.
        rows: the b - a rows: a ``row`` column, then the metrics.
        stamp: the sweep's stamp (``stamp_of``).
    """
    write_stamped(chunk_path(out, a, b), rows, stamp, span=[a, b])


def chunks_done(out: Path, n_total: int, stamp: str) -> list[tuple[int, int]]:
    """Row ranges [a, b) of the valid chunk files in ``out/chunks/`` (``valid_chunks``).

    Args:
        out: the sweep's run directory.
        n_total: the sweep's rows, grid points x trials.
        stamp: the sweep's stamp (``stamp_of``); a chunk without it is set aside.

    Returns:
        The ranges (a, b) in order, not overlapping.
    """
    return [(a, b) for a, b, _ in valid_chunks(out, n_total, stamp)]


def valid_chunks(out: Path, n_total: int, stamp: str) -> list[tuple[int, int, pd.DataFrame]]:
    """(a, b, rows) of the valid chunk files in ``out/chunks/``, rows [a, b) in order and not
    overlapping (the longest first where two start at one row). A chunk whose stamp, rows
    or checksum is not this sweep's (``stamp``), or that cannot be read, is set aside
    (``set_aside``): its rows run again. A chunk beyond ``n_total``, empty, or overlapping
    one taken before is passed over and left where it is.

    Args:
        out: the sweep's run directory.
        n_total: the sweep's rows, grid points x trials.
        stamp: the sweep's stamp (``stamp_of``).

    Returns:
        (a, b, rows) of each valid chunk, by its first row.
    """
    found = []
    for f in (out / "chunks").glob("rows_*_*.parquet"):
        if not f.is_file():
            continue
        try:
            a, b = (int(x) for x in f.stem.split("_")[1:])
        except ValueError:
            continue
        found.append((a, b, f))
    chunks: list[tuple[int, int, Path]] = []
    for a, b, f in sorted(found, key=lambda c: (c[0], -c[1])):
        if b > n_total or a >= b or (chunks and a < chunks[-1][1]):
            continue
        rows, why = read_stamped(f, stamp, span=[a, b])
        if rows is None:
            set_aside(out, f, why)
        else:
            chunks.append((a, b, rows))
    return chunks


def trajectories_done(out: Path, stamp: str) -> bool:
    """Whether ``out/trajectories.parquet`` is this sweep's and intact; one that is not is
    set aside, to be recorded again.

    Args:
        out: the sweep's run directory.
        stamp: the sweep's stamp (``stamp_of``).

    Returns:
        True if the file is there, this sweep's and intact.
    """
    path = out / "trajectories.parquet"
    if not path.exists():
        return False
    rows, why = read_stamped(path, stamp)
    if rows is None:
        set_aside(out, path, why)
    return rows is not None


def missing(
    done: list[tuple[int, int]], n_total: int, rows: tuple[int, int] | None = None
) -> list[tuple[int, int]]:
    """Row ranges of [0, n_total) not covered by ``done``, clipped to ``rows`` = [lo, hi).

    Args:
        done: the ranges [a, b) done, in order of a (``chunks_done``).
        n_total: the sweep's rows, grid points x trials.
        rows: (lo, hi), the rows asked about (a shard's: ``shard_rows``), or None for all.

    Returns:
        The missing ranges [a, b) within [lo, hi), in order.
    """
    gaps, at = [], 0
    for a, b in done:
        if a > at:
            gaps.append((at, a))
        at = max(at, b)
    gaps += [(at, n_total)] if at < n_total else []
    lo, hi = rows or (0, n_total)
    return [(max(a, lo), min(b, hi)) for a, b in gaps if min(b, hi) > max(a, lo)]


# The paths of a clone whose uncommitted changes can change a sweep's rows.
ROW_MAKING = ("jaxnav", "conf", "sweeps")


def provenance() -> dict:
    """Versions of jaxnav (and its git commit) and of the libraries its numbers depend on."""
    from importlib import metadata

    root = Path(__file__).resolve().parents[2]
    commit = dirty = changes = None
    # Installed from a wheel, root is site-packages: a git repository around it is not ours.
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        if config.IN_SOURCE_TREE:
            commit = subprocess.run(
                ["git", "-C", str(root), "rev-parse", "HEAD"],
                check=True,
                capture_output=True,
                text=True,
                timeout=10,
            ).stdout.strip()

            def diff(*paths):
                return subprocess.run(
                    ["git", "-C", str(root), "diff", "HEAD", "--binary", "--", *paths],
                    check=True,
                    capture_output=True,
                    timeout=10,
                ).stdout

            dirty = bool(diff())
            # What makes rows: the package and its configs (not the docs, not the tests).
            made = diff(*ROW_MAKING)
            changes = hashlib.sha256(made).hexdigest() if made else None
    versions: dict[str, str | None] = {}
    for dist in (
        "jax",
        "jaxlib",
        "numpy",
        "hydra-core",
        "omegaconf",
        "pandas",
        "pyarrow",
        "scipy",
        "statsmodels",
    ):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    return {
        "jaxnav": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "git_changes": changes,  # sha256 of `git diff HEAD -- jaxnav conf sweeps`
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.local_devices()],
    }


def provenance_text(prov: dict, **about: Any) -> str:
    """``provenance.yaml``: ``prov`` (``provenance``), the host, the process, its command
    line and the date, then ``about``.

    Args:
        prov: the versions, commit and backend (``provenance``).
        **about: more keys (a tool's ``command`` and ``overrides``).

    Returns:
        The YAML text.
    """
    return yaml.safe_dump(
        {
            **prov,
            "host": platform.node(),
            "pid": os.getpid(),
            "argv": sys.argv,
            "date": datetime.datetime.now().isoformat(),
            **about,
        },
        sort_keys=False,
    )


def write_record(out: Path, command: str, overrides: list[str], cfg: Any, settings: Any) -> None:
    """What a tool's run is, written into its run directory as a sweep's is: ``config.yaml``
    (``cfg`` resolved, and ``settings``) and ``provenance.yaml`` (``provenance_text``, with
    ``command`` and ``overrides``), and removes the ``outcome.yaml`` of an earlier run
    (``write_outcome`` writes it when this one finishes). ``jaxnav.engine.catalog`` reads
    them back.

    Args:
        out: the run directory (made if it is not there).
        command: the command's name (``tune``, ``calibrate``, ``learn``).
        overrides: the command line's arguments, as the command took them.
        cfg: the simulated model's composed config.
        settings: the tool's own settings (its dataclass or config), written under the
            command's name (``tune:``) beside the model's keys.
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "outcome.yaml").unlink(missing_ok=True)  # running (again): not finished
    tree = {
        **config.plain(cfg, resolve=True),
        command: config.plain(OmegaConf.structured(settings)),
    }
    write_atomic(out / "config.yaml", yaml.safe_dump(tree, sort_keys=False))
    write_atomic(
        out / "provenance.yaml",
        provenance_text(provenance(), command=command, overrides=list(overrides)),
    )


def write_outcome(out: Path, command: str, **headline: Any) -> None:
    """``outcome.yaml``, a tool's last file: that it finished, when, and its headline
    (a tuner's verdict, a calibration's summary lines), which ``python -m jaxnav.runs list``
    shows.

    Args:
        out: the run directory.
        command: the command's name.
        **headline: plain values (numbers, strings, lists and dicts of them).
    """
    body = {"command": command, "finished": datetime.datetime.now().isoformat(), **headline}
    write_atomic(out / "outcome.yaml", yaml.safe_dump(body, sort_keys=False))


# Config keys that say how a sweep runs or what it keeps besides its rows: not what it is.
NOT_IDENTITY = (*ROW_NEUTRAL, "record", "record_every", "sweep", "resume")


def content_hash(cfgs: list, points: list[dict[str, str]], is_design: bool) -> str:
    """sha256 of what a sweep computes: every grid point's resolved config (a design's first,
    and its points' values), keys of ``NOT_IDENTITY`` left out, and the bytes of every
    image a field reads, of a user's law's module and of its array files. However the
    command line spelled it (``duration_s=2`` or ``2.0``, overrides in any order, a named
    sweep or its overrides), equal values hash equal; an edited config file, image or law
    of the user's does not.

    Args:
        cfgs: the composed configs (``DictConfig``) of the grid points, or a design's first
            point's only (``Grid.cfgs``).
        points: the grid points, key -> value as spelled (``Grid.points``).
        is_design: whether the sweep is a design: its points' values are hashed too.

    Returns:
        The sha256 as 64 hex digits.
    """
    h = hashlib.sha256()
    for cfg in cfgs:
        values = config.plain(cfg, resolve=True)
        for k in NOT_IDENTITY:
            values.pop(k, None)
        h.update(json.dumps(values, sort_keys=True).encode())
        for leg in [
            values["field"],
            *(leg.get("field") or {} for leg in values["scenario"]["then"]),
        ]:
            if leg.get("image"):
                h.update(config.resolve_image(leg["image"]).read_bytes())
        ct = values["controller"]
        if ct.get("law"):  # a law of the user's: its module's source and array files
            h.update(laws.source_bytes(ct["law"]))
            for v in ct["params"].values():
                if isinstance(v, str):
                    h.update(Path(v).read_bytes())
    if is_design:
        numbers = [{k: column_value(v) for k, v in pt.items()} for pt in points]
        h.update(json.dumps(numbers, sort_keys=True).encode())
    return h.hexdigest()


def sweep_identity(plan: Plan, grid: Grid, prov: dict) -> dict:
    """What makes a sweep's rows: equal identities give equal rows, whatever the chunking,
    the shards or the number of devices, so their chunks may be combined. The resolved
    content of every grid point (``content_hash``), the trials and seed, and the code: its
    version, commit and uncommitted changes, and JAX's (another backend or XLA version
    rounds differently).

    Args:
        plan: the sweep's plan (whether it is a design).
        grid: its grid points, built (``jaxnav.engine.plan.build_grid``).
        prov: the versions, commit and backend (``provenance``).

    Returns:
        The identity: ``content``, ``n_points``, ``n_steps``, ``trials``, ``seed``,
        ``jaxnav``, ``git_commit``, ``git_changes``, ``jax``, ``jaxlib`` and ``backend``.
    """
    points, cfgs, static = grid.points, grid.cfgs, grid.static
    return {
        "content": content_hash(cfgs, points, plan.design is not None),
        "n_points": len(points),
        "n_steps": static.n_steps,
        "trials": int(cfgs[0].trials),
        "seed": int(cfgs[0].seed),
        "jaxnav": prov["jaxnav"],
        "git_commit": prov["git_commit"],
        "git_changes": prov["git_changes"],
        "jax": prov["versions"]["jax"],
        "jaxlib": prov["versions"]["jaxlib"],
        "backend": prov["backend"],
    }


def grid_layout(plan: Plan, points: list[dict[str, str]]) -> dict:
    """How a sweep's rows are laid out: its axes (or design) and points, as spelled.

    Args:
        plan: the sweep's plan (its axes, and its design if any).
        points: the grid points, key -> value as spelled (``Grid.points``).

    Returns:
        ``{"axes": [{key: values}, ...], "points": points}``, and ``"design"`` (the design as
        a dict) for a design.
    """
    layout = {"axes": [{k: v} for k, v in plan.axes], "points": points}
    if plan.design is not None:
        layout["design"] = plan.design.to_dict()
    return layout


def _refuse_other(out: Path, identity: dict, cfg0, layout: dict) -> None:
    meta = read_meta(out)
    held = meta.get("identity") or {}
    if held != identity:
        diff = sorted(k for k in set(identity) | set(held) if held.get(k) != identity.get(k))
        keys = _differing_keys(out / "config.yaml", cfg0) if "content" in diff else []
        said = f"; first grid point: {', '.join(keys[:4])}" if keys else ""
        axes = (meta.get("grid") or {}).get("axes")
        if "content" in diff and not keys and axes != layout["axes"]:
            said = f"; grid axes {axes} -> {layout['axes']}"
        raise ConfigError(
            f"{out}: holds another sweep's results (it differs in "
            f"{', '.join(diff)}{said}); choose another hydra.run.dir"
        )


def _differing_keys(held_yaml: Path, cfg0) -> list[str]:
    """The keys whose values differ between a run directory's ``config.yaml`` and ``cfg0``,
    as ``key: held -> now``."""
    if not held_yaml.is_file():
        return []
    a, b = config.flat(OmegaConf.load(held_yaml)), config.flat(cfg0)
    return [f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in config.differing(a, b, NOT_IDENTITY)]


def _law_dirs(cfgs: list) -> list[str]:
    """Where the users' laws of a sweep's configs import from (``laws.import_root``)."""
    roots = {laws.import_root(c.controller.law) for c in cfgs if c.controller.law}
    return sorted(r for r in roots if r)


def prepare(plan: Plan, grid: Grid, out: Path) -> None:
    """Refuse a directory that holds another sweep's rows; write what this sweep is
    (``config.yaml``, ``sweep.yaml``, ``provenance.yaml``).

    A shard (``shard=I``) writes its provenance to ``shards/I/``, no ``config.yaml``, and
    ``sweep.yaml`` only if none is there, created exclusively: of shards that start together
    one writes it and every other checks its identity against it. A run that is not a shard
    rewrites a held ``sweep.yaml`` of its own sweep (how it runs now: ``record=``,
    ``chunk_size=``, ...) and sets aside trajectories recorded with other ``record=`` or
    ``record_every=``. Stale temporaries of killed writes are removed first
    (``remove_stale_temporaries``).

    Args:
        plan: the sweep's plan.
        grid: its grid points, built (``jaxnav.engine.plan.build_grid``).
        out: the run directory (made if it is not there).

    Raises:
        ConfigError: if ``out`` holds chunks but no ``sweep.yaml``, holds another sweep's
            results (its identity differs), or, for a shard, is cut into another number of
            ``shards=``.
    """
    points, cfg0 = grid.points, grid.cfgs[0]
    prov = provenance()
    identity = sweep_identity(plan, grid, prov)
    meta_path = out / "sweep.yaml"
    layout = grid_layout(plan, points)
    remove_stale_temporaries(out)
    if not meta_path.exists() and any(p.is_file() for p in (out / "chunks").glob("rows_*")):
        raise ConfigError(
            f"{out}: holds chunks/ but no sweep.yaml, so nothing says which sweep made them; "
            f"choose another hydra.run.dir (or move {out / 'chunks'} away)"
        )
    meta = yaml.dump(
        {
            "identity": identity,
            "grid": layout,
            "overrides": plan.overrides,
            "fixed": [f for f in plan.fixed if override_key(f) != "shard"],
            "hydra": plan.hydra,
            "record": min(int(cfg0.record), int(cfg0.trials)),
            "record_every": int(cfg0.record_every),
            "figures": bool(cfg0.figures),
            "chunk_size": int(cfg0.chunk_size),
            "shards": int(cfg0.shards),
            "devices": [str(d) for d in jax.local_devices()],
            **({"law_dirs": law_dirs} if (law_dirs := _law_dirs(grid.cfgs)) else {}),
        },
        sort_keys=False,
        Dumper=YAML_DUMPER,
    )
    shard = cfg0.shard
    # sweep.yaml is created exclusively: of two sweeps started in one directory at once,
    # one makes it and the other checks its identity against it.
    out.mkdir(parents=True, exist_ok=True)
    try:
        write_atomic(meta_path, meta, exclusive=True)
    except FileExistsError:  # this sweep's earlier run, or another process made it first
        _refuse_other(out, identity, cfg0, layout)
        if shard is None:
            _drop_other_recording(out, cfg0)
            write_atomic(meta_path, meta)  # how it runs now (record=, chunk_size=, ...)
    if shard is None:
        write_atomic(out / "config.yaml", OmegaConf.to_yaml(cfg0))
    else:
        if (held := read_meta(out)["shards"]) != int(cfg0.shards):
            raise ConfigError(
                f"shards={cfg0.shards}: {out} is cut into shards={held}; run "
                f"shard=I with shards={held}"
            )
    write_atomic(log_dir(out, shard) / "provenance.yaml", provenance_text(prov))


def running_shard(out: Path, shard: int) -> str | None:
    """Where shard ``shard`` of the sweep in ``out`` runs now (``host pid N``), from its
    ``shards/I/running.yaml``; None if it does not (no marker, or its process on this host
    is gone).

    A marker that cannot be read, lacks its host or pid, or carries another sweep's stamp
    counts as none; a process on another host is taken to run.

    Args:
        out: the sweep's run directory (with its ``sweep.yaml``).
        shard: the shard I.

    Returns:
        ``HOST pid PID``, or None.
    """
    try:
        who = yaml.safe_load((log_dir(out, shard) / "running.yaml").read_text())
    except (FileNotFoundError, yaml.YAMLError):
        return None
    if not isinstance(who, dict) or "host" not in who or "pid" not in who:
        return None
    if who.get("stamp") != stamp_of(read_meta(out)["identity"]):
        return None  # a marker of another sweep's shard
    if who["host"] == platform.node() and not process_alive(int(who["pid"])):
        return None
    return f"{who['host']} pid {who['pid']}"


def _drop_other_recording(out: Path, cfg0) -> None:
    """A resume that keeps other trials' trajectories (``record=``, ``record_every=``) than
    the held ``trajectories.parquet``: set it aside, so that it is recorded again."""
    held, traj = read_meta(out), out / "trajectories.parquet"
    now = (min(int(cfg0.record), int(cfg0.trials)), int(cfg0.record_every))
    if traj.exists() and (held.get("record"), held.get("record_every")) != now:
        set_aside(out, traj, f"it holds record={held.get('record')}")


def pending(out: Path) -> dict[int, str]:
    """What each unfinished shard of the sweep in ``out`` lacks: shard -> its missing rows
    (and, for shard 0, the recorded trials). Empty when the sweep can be merged.

    Invalid chunks, and a trajectories file that is not this sweep's, are set aside on the
    way (``valid_chunks``, ``trajectories_done``).

    Args:
        out: the sweep's run directory (with its ``sweep.yaml``).

    Returns:
        Shard -> what it lacks, as one line (``rows 0..99, the recorded trials``).
    """
    meta = read_meta(out)
    stamp = stamp_of(meta["identity"])
    n_total = meta["identity"]["n_points"] * meta["identity"]["trials"]
    done = chunks_done(out, n_total, stamp)
    todo = {}
    for i in range(meta["shards"]):
        rows = shard_rows(n_total, meta["shards"], i)
        parts = [f"rows {a}..{b - 1}" for a, b in missing(done, n_total, rows)]
        if i == 0 and meta["record"] > 0 and not trajectories_done(out, stamp):
            parts.append("the recorded trials")
        if parts:
            todo[i] = ", ".join(parts)
    return todo


def finish(
    out: str | Path, failures: dict[int, str] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Merge the chunks of the sweep in ``out`` into ``results.parquet``, ``summary.csv`` and
    ``summary.md``. Rows are in the order of one uninterrupted run in one process, whatever
    the chunks, shards or devices that made them. Drawing the figures is the command line's
    step after this one (``jaxnav.analysis.figures.after_run``).

    Args:
        out: the sweep's run directory.
        failures: shard -> the error it failed with, named in the message of
            ``IncompleteSweep``; None for none.

    Returns:
        (results, summary): every row (the swept keys' values, ``grid_point``, ``trial``,
        ``seed``, then the metrics), and its summary by grid point.

    Raises:
        IncompleteSweep: while rows (or shard 0's recorded trials) are missing, naming the
            shards that have not finished (with their ``failures``, where they still run,
            their logs) and what to run; or if the chunks' rows are not rows 0 to
            n_total - 1.
    """
    out = Path(out)
    meta = read_meta(out)
    remove_stale_temporaries(out)
    todo = pending(out)
    if todo:
        shards, failures = meta["shards"], failures or {}
        runs = {i: who for i in todo if (who := running_shard(out, i))}

        def why(i):
            said = [f"failed: {failures[i]}"] if i in failures else []
            said += [f"still running on {runs[i]}"] if i in runs else []
            said += [f"log: {log_dir(out, i) / 'shard.log'}"] if shards > 1 else []
            return f" ({'; '.join(said)})" if said else ""

        which = "; ".join(f"shard {i} lacks {what}{why(i)}" for i, what in todo.items())
        rest = sorted(set(todo) - set(runs))
        advice = (
            f"wait for shard(s) {', '.join(map(str, sorted(runs)))}, then run "
            f"`python -m jaxnav.merge {out}`"
            if not rest
            else f"`python -m jaxnav.sweep resume={out}` runs only those, then merges"
            + (f" (shard(s) {', '.join(map(str, sorted(runs)))} still running)" if runs else "")
        )
        raise IncompleteSweep(
            f"{out}: {len(todo)} of {shards} shard(s) not finished: {which}; {advice}"
        )
    points = meta["grid"]["points"]
    trials, seed = meta["identity"]["trials"], meta["identity"]["seed"]
    n_total = len(points) * trials
    stamp = stamp_of(meta["identity"])
    metrics = pd.concat(
        [rows for _, _, rows in valid_chunks(out, n_total, stamp)], ignore_index=True
    )
    if not (metrics.pop("row").to_numpy() == np.arange(n_total)).all():
        raise IncompleteSweep(f"{out}: the chunks' rows are not rows 0..{n_total - 1}; resume it")
    swept = [k for ax in meta["grid"]["axes"] for k in ax]
    flat_grid, flat_trial = flat_rows(len(points), trials)
    columns = pd.DataFrame([{k: column_value(points[g][k]) for k in swept} for g in flat_grid])
    results = pd.concat(
        [
            columns,
            pd.DataFrame({"grid_point": flat_grid, "trial": flat_trial, "seed": seed}),
            metrics,
        ],
        axis=1,
    )
    summary = stats.summarize(results, ["grid_point", *swept])
    # results.parquet last: a kill during the merge never leaves it without its summaries.
    write_atomic(out / "summary.csv", summary)
    write_atomic(out / "summary.md", summary.to_markdown(index=False, floatfmt=".4g") + "\n")
    write_atomic(out / "results.parquet", results)
    log.info("sweep: merged %d rows into %s", n_total, out / "results.parquet")
    return results, summary
