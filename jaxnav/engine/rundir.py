"""A sweep's run directory: what it holds, how it is written, read back and merged.

A run directory holds ``sweep.yaml`` (what the sweep is: its identity, the overrides, how it
was cut into shards), ``config.yaml`` (the first point's resolved config), ``provenance.yaml``
(versions, commit, host), ``sweep.log``, the rows as they finish in ``chunks/`` (one parquet
file per chunk, ``rows_A_B.parquet`` for rows [A, B)), each shard's log and provenance in
``shards/I/``, and, once merged, ``results.parquet``, ``summary.csv`` and ``summary.md``.
Rows are numbered grid point major, trial minor (:func:`flat_rows`).

The API the command lines, the launchers and :mod:`analysis` share:

- write: :func:`prepare` (refuse another sweep's directory, write what this sweep is),
  :func:`write_chunk`, :func:`write_atomic` (any file, all at once);
- what is missing: :func:`chunks_done`, :func:`missing`, :func:`pending` (per shard);
- read: :func:`read_meta`, :func:`load_plan`;
- merge: :func:`finish` (raises :class:`IncompleteSweep` while rows are missing).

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
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import yaml
from omegaconf import OmegaConf

from jaxnav._version import __version__
from jaxnav.engine import config, design, stats
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import ROW_NEUTRAL, Plan, column_value, override_key

# libyaml's safe loader and dumper where PyYAML has them: a design's sweep.yaml lists
# thousands of points, which the pure-Python ones take tens of seconds to read.
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
# A sweep's progress is logged at INFO: the command line shows it on stderr (its handlers
# pass everything), the run keeps it in sweep.log (:func:`logging_to`).
log = logging.getLogger("jaxnav.sweep")
log.setLevel(logging.INFO)


class IncompleteSweep(RuntimeError):
    """Some of a sweep's rows (or its recorded trials) are not in its directory yet; the
    message names the shards and what they lack."""


def read_meta(run_dir: str | Path) -> dict:
    """A run directory's ``sweep.yaml``: what the sweep is and how it was cut."""
    path = Path(run_dir) / "sweep.yaml"
    if not path.exists():
        raise ConfigError(f"{run_dir}: no sweep there (no sweep.yaml)")
    return yaml.load(path.read_text(), Loader=YAML_LOADER)


def load_plan(run_dir: str | Path) -> Plan:
    """The :class:`Plan` a run directory's ``sweep.yaml`` records (axes in their order)."""
    meta = read_meta(run_dir)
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
    """Where a run logs and keeps its provenance: ``out``, or ``out/shards/I`` for shard I."""
    return out if shard is None else out / "shards" / str(shard)


def require_shared_dir(plan: Plan, out_dir) -> None:
    """``shard=I`` writes into the directory every shard shares: it must be named."""
    shard = [f for f in plan.fixed if override_key(f) == "shard"]
    if shard and not (out_dir or plan.resume or plan.run_dir):
        raise ConfigError(
            f"{shard[-1]}: needs the directory every shard shares; name it with hydra.run.dir=DIR"
        )


def run_dir_of(plan: Plan, out_dir: str | Path | None = None) -> Path:
    """The directory a sweep of ``plan`` writes to: ``out_dir``, else ``resume=``, else
    ``hydra.run.dir=``, else ``outputs/DATE/TIME``; a shard's must be named
    (:func:`require_shared_dir`)."""
    require_shared_dir(plan, out_dir)
    return Path(
        out_dir
        or plan.resume
        or plan.run_dir
        or Path("outputs") / datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
    )


@contextlib.contextmanager
def logging_to(out: Path, shard: int | None = None):
    """While it lasts, the sweep's log lines also go to its log file: ``out/sweep.log``, or
    ``out/shards/I/shard.log`` for shard I (appended to)."""
    logs = log_dir(out, shard)
    logs.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(logs / ("sweep.log" if shard is None else "shard.log"))
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    log.addHandler(handler)
    try:
        yield
    finally:
        log.removeHandler(handler)
        handler.close()


def shard_rows(n_total: int, shards: int, shard: int) -> tuple[int, int]:
    """Rows [a, b) of shard ``shard`` of ``shards``: contiguous, sizes within one of each
    other."""
    return shard * n_total // shards, (shard + 1) * n_total // shards


def flat_rows(n_points: int, trials: int) -> tuple[np.ndarray, np.ndarray]:
    """(grid index, trial index) of every row: grid point major, trial minor."""
    return np.repeat(np.arange(n_points), trials), np.tile(np.arange(trials), n_points)


def write_atomic(path: Path, data, exclusive: bool = False) -> None:
    """Write text or a DataFrame (parquet, or CSV for .csv) to ``path`` all at once: a
    temporary file in the same directory, then a rename, so a killed process leaves the old
    file or the new one, never half of one. ``exclusive``: a link instead of the rename,
    which raises FileExistsError if ``path`` is there (another process made it first)."""
    # Unique across processes and hosts: shards on other nodes may write the same file.
    tmp = path.with_name(f".{path.name}.{platform.node()}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        if isinstance(data, pd.DataFrame):
            if path.suffix == ".csv":
                data.to_csv(tmp, index=False)
            else:
                data.to_parquet(tmp, index=False)
        else:
            tmp.write_text(data)
        (os.link if exclusive else os.replace)(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def chunk_path(out: Path, a: int, b: int) -> Path:
    """The chunk file of rows [a, b) of the sweep in ``out``."""
    return out / "chunks" / f"rows_{a:09d}_{b:09d}.parquet"


def write_chunk(out: Path, a: int, b: int, rows: pd.DataFrame) -> None:
    """Write rows [a, b) (a ``row`` column, then the metrics) as one chunk file."""
    write_atomic(chunk_path(out, a, b), rows)


def chunks_done(out: Path, n_total: int) -> list[tuple[int, int]]:
    """Row ranges [a, b) of the chunk files present in ``out/chunks/``, in order
    (non-overlapping)."""
    ranges = []
    for f in sorted(p for p in (out / "chunks").glob("rows_*_*.parquet") if p.is_file()):
        a, b = (int(x) for x in f.stem.split("_")[1:])
        if b <= n_total and (not ranges or a >= ranges[-1][1]):
            ranges.append((a, b))
    return ranges


def missing(
    done: list[tuple[int, int]], n_total: int, rows: tuple[int, int] | None = None
) -> list[tuple[int, int]]:
    """Row ranges of [0, n_total) not covered by ``done``, clipped to ``rows`` = [lo, hi)."""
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
    versions = {}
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


# Config keys that say how a sweep runs or what it keeps besides its rows: not what it is.
NOT_IDENTITY = (*ROW_NEUTRAL, "record", "record_every", "sweep", "resume")


def content_hash(cfgs: list, points: list[dict[str, str]], is_design: bool) -> str:
    """sha256 of what a sweep computes: every grid point's resolved config (a design's first,
    and its points' values), keys of :data:`NOT_IDENTITY` left out, and the bytes of every
    image a field reads. However the command line spelled it (``duration_s=2`` or ``2.0``,
    overrides in any order, a named sweep or its overrides), equal values hash equal; an
    edited config file or image of the user's does not."""
    h = hashlib.sha256()
    for cfg in cfgs:
        values = OmegaConf.to_container(cfg, resolve=True)
        for k in NOT_IDENTITY:
            values.pop(k, None)
        h.update(json.dumps(values, sort_keys=True).encode())
        for leg in [
            values["field"],
            *(leg.get("field") or {} for leg in values["scenario"]["then"]),
        ]:
            if leg.get("image"):
                h.update(config.resolve_image(leg["image"]).read_bytes())
    if is_design:
        numbers = [{k: column_value(v) for k, v in pt.items()} for pt in points]
        h.update(json.dumps(numbers, sort_keys=True).encode())
    return h.hexdigest()


def sweep_identity(plan: Plan, grid, prov: dict) -> dict:
    """What makes a sweep's rows (``grid``: :func:`jaxnav.engine.plan.build_grid`; ``prov``:
    :func:`provenance`): equal identities give equal rows, whatever the chunking, the shards
    or the number of devices, so their chunks may be combined. The resolved content of every
    grid point (:func:`content_hash`), the trials and seed, and the code: its version, commit
    and uncommitted changes, and JAX's (another backend or XLA version rounds differently)."""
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


def grid_layout(plan: Plan, points) -> dict:
    """How a sweep's rows are laid out: its axes (or design) and points, as spelled."""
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
    held = OmegaConf.to_container(OmegaConf.load(held_yaml), resolve=True)
    now = OmegaConf.to_container(cfg0, resolve=True)

    def flat(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    a, b = dict(flat(held)), dict(flat(now))
    return [
        f"{k}: {a.get(k)!r} -> {b.get(k)!r}"
        for k in sorted(set(a) | set(b))
        if a.get(k) != b.get(k) and k not in NOT_IDENTITY
    ]


def prepare(plan: Plan, grid, out: Path) -> None:
    """Refuse a directory that holds another sweep's rows; write what this sweep is
    (``config.yaml``, ``sweep.yaml``, ``provenance.yaml``).

    A shard (``shard=I``) writes its provenance to ``shards/I/``, and ``sweep.yaml`` only if
    none is there, created exclusively: of shards that start together one writes it and
    every other checks its identity against it.
    """
    points, cfg0 = grid.points, grid.cfgs[0]
    prov = provenance()
    identity = sweep_identity(plan, grid, prov)
    meta_path = out / "sweep.yaml"
    layout = grid_layout(plan, points)
    if meta_path.exists():
        _refuse_other(out, identity, cfg0, layout)
        _drop_other_recording(out, cfg0)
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
        },
        sort_keys=False,
        Dumper=YAML_DUMPER,
    )
    shard = cfg0.shard
    if shard is None:
        write_atomic(out / "config.yaml", OmegaConf.to_yaml(cfg0))
        write_atomic(meta_path, meta)
    else:
        try:
            write_atomic(meta_path, meta, exclusive=True)
        except FileExistsError:  # another shard made it first
            _refuse_other(out, identity, cfg0, layout)
        if (held := read_meta(out)["shards"]) != int(cfg0.shards):
            raise ConfigError(
                f"shards={cfg0.shards}: {out} is cut into shards={held}; run "
                f"shard=I with shards={held}"
            )
    write_atomic(
        log_dir(out, shard) / "provenance.yaml",
        yaml.safe_dump(
            {
                **prov,
                "host": platform.node(),
                "pid": os.getpid(),
                "argv": sys.argv,
                "date": datetime.datetime.now().isoformat(),
            },
            sort_keys=False,
        ),
    )


def _drop_other_recording(out: Path, cfg0) -> None:
    """A resume that keeps other trials' trajectories (``record=``, ``record_every=``) than
    the held ``trajectories.parquet``: remove it, so that it is recorded again."""
    held, traj = read_meta(out), out / "trajectories.parquet"
    now = (min(int(cfg0.record), int(cfg0.trials)), int(cfg0.record_every))
    if traj.exists() and (held.get("record"), held.get("record_every")) != now:
        log.info("sweep: record=%d record_every=%d: trajectories recorded again", *now)
        traj.unlink()


def pending(out: Path) -> dict[int, str]:
    """What each unfinished shard of the sweep in ``out`` lacks: shard -> its missing rows
    (and, for shard 0, the recorded trials). Empty when the sweep can be merged."""
    meta = read_meta(out)
    n_total = meta["identity"]["n_points"] * meta["identity"]["trials"]
    done = chunks_done(out, n_total)
    todo = {}
    for i in range(meta["shards"]):
        rows = shard_rows(n_total, meta["shards"], i)
        parts = [f"rows {a}..{b - 1}" for a, b in missing(done, n_total, rows)]
        if i == 0 and meta["record"] > 0 and not (out / "trajectories.parquet").exists():
            parts.append("the recorded trials")
        if parts:
            todo[i] = ", ".join(parts)
    return todo


def finish(
    out: str | Path, failures: dict[int, str] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Merge the chunks of the sweep in ``out`` into ``results.parquet``, ``summary.csv`` and
    ``summary.md``; returns (results, summary). Rows are in the order of one uninterrupted
    run in one process, whatever the chunks, shards or devices that made them. Raises
    :class:`IncompleteSweep`, naming the shards that have not finished (with their
    ``failures``: shard -> error), while rows are missing. Drawing the figures is the command
    line's step after this one (:func:`analysis.figures.after_run`)."""
    out = Path(out)
    meta = read_meta(out)
    todo = pending(out)
    if todo:
        shards, failures = meta["shards"], failures or {}

        def why(i):
            said = f"failed: {failures[i]}; " if i in failures else ""
            return f" ({said}log: {log_dir(out, i) / 'shard.log'})" if shards > 1 else ""

        which = "; ".join(f"shard {i} lacks {what}{why(i)}" for i, what in todo.items())
        raise IncompleteSweep(
            f"{out}: {len(todo)} of {shards} shard(s) not finished: {which}; "
            f"`python -m jaxnav.sweep resume={out}` runs only those, then merges"
        )
    points = meta["grid"]["points"]
    trials, seed = meta["identity"]["trials"], meta["identity"]["seed"]
    n_total = len(points) * trials
    metrics = pd.concat(
        [pd.read_parquet(chunk_path(out, a, b)) for a, b in chunks_done(out, n_total)],
        ignore_index=True,
    )
    assert (metrics.pop("row").to_numpy() == np.arange(n_total)).all()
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
    write_atomic(out / "results.parquet", results)
    write_atomic(out / "summary.csv", summary)
    write_atomic(out / "summary.md", summary.to_markdown(index=False, floatfmt=".4g") + "\n")
    log.info("sweep: merged %d rows into %s", n_total, out / "results.parquet")
    return results, summary
