"""The main job: ``python -m jaxnav.sweep [overrides]``.

Every override is Hydra's syntax; a comma list (``cluster_size=0.5,0.7,0.8``), a range
(``noise.latency_s=range(0,0.5,0.1)``) or a list of group choices (``scenario=exp1,exp4``)
makes a sweep axis, and all axes together form a Cartesian grid. ``sweep=NAME`` adds the
overrides of ``sweeps/NAME.yaml`` (the command line's own come after them and win).

The whole grid times ``trials`` runs as one compiled program: grid points and trials
flattened into one batch axis, in fixed-size chunks (the last one padded), each chunk split
evenly across all local JAX devices. Trial k's key is ``fold_in(key(seed), k)`` at every grid
point (common random numbers), so its result does not depend on the chunk, the devices or the
rest of the grid. Values are validated before anything compiles; chunks are written as they
finish, and ``resume=DIR`` finishes an interrupted sweep.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import datetime
import itertools
import logging
import os
import platform
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import yaml
from jax.sharding import SingleDeviceSharding
from omegaconf import OmegaConf

from jaxnav import cli
from jaxnav.engine import batch, config, design, stats
from jaxnav.engine.config import ConfigError
from jaxnav.model import cluster, rollout

SWEEPS_DIR = config.SWEEPS_DIR
# Trials per device in a chunk come in whole multiples of LANES: XLA's CPU code for other
# batch widths may round differently, and a trial must not depend on the chunk it ran in.
LANES = 32
NOT_SWEPT = ("trials", "chunk_size", "record", "record_every", "seed", "sweep", "figures",
             "resume", "shards", "shard")
# Keys that change how a sweep runs but none of its rows: a directory's rows may be finished
# with other values of them.
ROW_NEUTRAL = ("chunk_size", "figures", "shards", "shard")
# libyaml's safe loader and dumper where PyYAML has them: a design's sweep.yaml lists
# thousands of points, which the pure-Python ones take tens of seconds to read.
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
log = logging.getLogger("jaxnav.sweep")
log.setLevel(logging.INFO)


@dataclasses.dataclass
class Plan:
    """A parsed command line: overrides for every grid point, the sweep axes, and the Hydra
    overrides that say how shards are launched (``hydra/launcher=...``, ``hydra.launcher.*``)."""

    fixed: list[str]
    axes: list[tuple[str, list[str]]]
    run_dir: str | None = None
    resume: str | None = None
    hydra: list[str] = dataclasses.field(default_factory=list)
    # A design (jaxnav.design) instead of a grid: its points are the grid points, and its
    # factors the swept keys (``axes`` then holds each factor's description).
    design: design.Design | None = None
    design_points: list[dict[str, str]] | None = None

    @property
    def launcher(self) -> bool:
        """Whether the command line chose a Hydra launcher."""
        return any(o.startswith("hydra/launcher=") for o in self.hydra)

    @property
    def swept(self) -> list[str]:
        return [k for k, _ in self.axes]

    def points(self) -> list[dict[str, str]]:
        """Cartesian product of the axes, or the design's points: one dict of key -> value
        string per grid point."""
        if self.design_points is not None:
            return self.design_points
        return [dict(zip(self.swept, combo, strict=True))
                for combo in itertools.product(*(v for _, v in self.axes))]


def sweeps_dirs(dirs: list[Path] | tuple[Path, ...] = ()) -> list[Path]:
    """Where named sweeps are looked for, first wins: ``DIR/sweeps/`` of each of the user's
    config directories ``dirs`` (``--config-dir``), then the shipped ``sweeps/``."""
    return [*(Path(d) / "sweeps" for d in dirs), SWEEPS_DIR]


def sweep_names(dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The names ``sweep=NAME`` takes, the user's (in ``dirs``) and the shipped ones."""
    return sorted({p.stem for d in sweeps_dirs(dirs) for p in d.glob("*.yaml")})


def named_sweep(name: str, dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The overrides of ``sweeps/NAME.yaml`` (the first found in the user's config
    directories ``dirs``, then the shipped ones), or of the file ``NAME`` itself when it
    ends in ``.yaml`` (such as the ``tuned.yaml`` that ``python -m jaxnav.tune`` writes)."""
    is_file = name.endswith((".yaml", ".yml"))
    found = [d / f"{name}.yaml" for d in sweeps_dirs(dirs) if (d / f"{name}.yaml").is_file()]
    path = Path(name) if is_file else (found or [SWEEPS_DIR / f"{name}.yaml"])[0]
    if not path.is_file():
        what = "no such file" if is_file else "no such sweep"
        raise ConfigError(f"sweep={name}: {what}; known: {', '.join(sweep_names(dirs))} (or "
                          f"a file PATH.yaml)")
    try:
        overrides = (yaml.safe_load(path.read_text()) or {}).get("overrides")
    except (yaml.YAMLError, AttributeError) as err:
        raise ConfigError(f"sweep={name}: not a sweep file ({type(err).__name__}); it must "
                          f"hold a list under the key overrides") from err
    if not isinstance(overrides, list):
        raise ConfigError(f"sweep={name}: no list under the key overrides; a sweep file holds "
                          f"overrides: [key=value, ...]")
    return [str(o) for o in overrides]


def parse(argv: list[str]) -> Plan:
    """Parse Hydra overrides into a :class:`Plan`; ``sweep=NAME`` expands in place."""
    expanded: list[str] = []
    dirs = config.search_dirs(argv)
    for a in argv:
        if a.startswith("sweep="):
            expanded += named_sweep(a.split("=", 1)[1], dirs)
        expanded.append(a)
    plan = Plan([], [])
    latest: dict[str, list[str] | tuple] = {}  # later overrides of a key win
    design_args = dict(design.DEFAULTS)
    parser, overrides = design.override_parser(), []
    for text in expanded:
        try:
            overrides += parser.parse_overrides([text])
        except Exception as err:
            raise ConfigError(f"{text}: cannot parse it; {config.OVERRIDE_FORMS}") from err
    for ov in overrides:
        key = ov.key_or_group
        if not key:
            raise ConfigError(f"{ov.input_line}: no key; {config.OVERRIDE_FORMS}")
        if key in design.KEYS:
            if ov.is_sweep_override():
                raise ConfigError(f"{ov.input_line}: {key} takes one value, not a list")
            design_args[key] = ov.get_value_element_as_str()
            continue
        if (interval := design.interval_of(ov)) is not None:
            latest.pop(key, None)
            latest[key] = interval  # a design's range
            continue
        try:
            values = (list(ov.sweep_string_iterator()) if ov.is_sweep_override()
                      else [ov.get_value_element_as_str()])
        except Exception as err:  # range(0,1,0), glob(): no list of values
            why = f" ({err})" if isinstance(err, ValueError) else ""
            raise ConfigError(f"{ov.input_line}: not a list of values{why}; a sweep axis is a "
                              f"comma list (a,b), range(start,stop,step) with step != 0, or "
                              f"choice(a,b); a design's factor is interval(lo,hi)") from err
        if not values:
            raise ConfigError(f"{ov.input_line}: the list of values is empty")
        if key in ("hydra.run.dir", "hydra.sweep.dir", "resume"):
            path = str(ov.value()) if not ov.is_sweep_override() else values[0]  # unquoted
            plan.run_dir, plan.resume = ((path, plan.resume) if key != "resume"
                                         else (plan.run_dir, path))
            continue
        if key.startswith(("hydra.", "hydra/")) and key != "hydra.searchpath":
            plan.hydra.append(ov.input_line)  # how to launch; the search path makes the rows
            continue
        if len(values) > 1 and key in NOT_SWEPT:
            raise ConfigError(f"{key}={','.join(values)}: {key} takes one value, not a list")
        latest.pop(key, None)
        latest[key] = values
    if design_args["design"] != "grid":
        return _design_plan(plan, latest, design_args)
    for key, values in latest.items():
        if isinstance(values, tuple):
            raise ConfigError(f"{key}=interval({values[0]:g},{values[1]:g}): a range needs a "
                              f"design; add design=lhs, sobol, saltelli or morris and points=N")
        if len(values) > 1:
            plan.axes.append((key, values))
        else:
            plan.fixed.append(f"{key}={values[0]}")
    if given := [k for k in design.KEYS if design_args[k] != design.DEFAULTS[k]]:
        raise ConfigError(f"{given[0]}={design_args[given[0]]}: only for a design; add "
                          f"design=lhs, sobol, saltelli or morris")
    return plan


def _design_plan(plan: Plan, latest: dict, args: dict) -> Plan:
    """The plan of a design: ranges and lists become its factors, its points the grid
    points; everything else is fixed. A design records no trajectories unless ``record=``
    says so (the first trials of every point would be thousands)."""
    factors = []
    for key, values in latest.items():
        if isinstance(values, tuple):
            factors.append(design.factor(key, values[:2], log=values[2]))
        elif len(values) > 1:
            factors.append(design.factor(key, values))
        else:
            plan.fixed.append(f"{key}={values[0]}")
    seed = int(latest["seed"][0]) if "seed" in latest else config.Config.seed
    plan.design = design.make(args["design"], args["points"], factors, seed,
                              args["second_order"], args["morris_levels"])
    plan.design_points = plan.design.points()
    plan.axes = [(f.key, [f.describe()]) for f in plan.design.factors]
    if "record" not in latest:
        plan.fixed.append("record=0")
    return plan


def column_value(v: str):
    try:
        return float(v)
    except ValueError:
        return v


def _key(override: str) -> str:
    return override.split("=", 1)[0]


def read_meta(run_dir: str | Path) -> dict:
    """A run directory's ``sweep.yaml``: what the sweep is and how it was cut."""
    path = Path(run_dir) / "sweep.yaml"
    if not path.exists():
        raise ConfigError(f"{run_dir}: no sweep there (no sweep.yaml)")
    return yaml.load(path.read_text(), Loader=YAML_LOADER)


def load_plan(run_dir: str | Path) -> Plan:
    """The :class:`Plan` a run directory's ``sweep.yaml`` records (axes in their order)."""
    meta = read_meta(run_dir)
    plan = Plan(list(meta["fixed"]), [(k, [str(x) for x in v]) for ax in
                                      meta["identity"]["axes"] for k, v in ax.items()],
                hydra=list(meta.get("hydra", [])))
    if "design" in meta["identity"]:  # the points as they ran, not sampled again
        plan.design = design.from_dict(meta["identity"]["design"])
        plan.design_points = [{k: str(v) for k, v in p.items()}
                              for p in meta["identity"]["points"]]
    return plan


def shard_rows(n_total: int, shards: int, shard: int) -> tuple[int, int]:
    """Rows [a, b) of shard ``shard`` of ``shards``: contiguous, sizes within one of each
    other."""
    return shard * n_total // shards, (shard + 1) * n_total // shards


class IncompleteSweep(RuntimeError):
    """Some of a sweep's rows (or its recorded trials) are not in its directory yet; the
    message names the shards and what they lack."""


def _out_dir(run_dir: str | Path | None) -> Path:
    return Path(run_dir or Path("outputs") / datetime.datetime.now().strftime(
        "%Y-%m-%d/%H-%M-%S"))


def _log_dir(out: Path, shard: int | None) -> Path:
    """Where a run logs and keeps its provenance: ``out``, or ``out/shards/I`` for shard I."""
    return out if shard is None else out / "shards" / str(shard)


def _require_shared_dir(plan: Plan, out_dir) -> None:
    """``shard=I`` writes into the directory every shard shares: it must be named."""
    shard = [f for f in plan.fixed if _key(f) == "shard"]
    if shard and not (out_dir or plan.resume or plan.run_dir):
        raise ConfigError(f"{shard[-1]}: needs the directory every shard shares; name it with "
                          f"hydra.run.dir=DIR")


def run_sweep(overrides: list[str], out_dir: str | Path | None = None, progress: bool = False
              ) -> tuple[pd.DataFrame, pd.DataFrame] | None:
    """Run a sweep as the command line does; returns (results, summary) DataFrames and writes
    them, with the resolved config, recorded trajectories and a log, to the output directory
    (``out_dir``, else ``resume=``, else ``hydra.run.dir=``, else ``outputs/DATE/TIME``).

    Every value is checked before anything compiles (a bad one raises
    :class:`~jaxnav.config.ConfigError`). Each chunk's rows are written to ``chunks/`` as it
    finishes; a directory that holds chunks of the same sweep is resumed (only the missing
    rows run), one that holds another sweep's refuses.

    ``shards=N`` (N > 1) or a ``hydra/launcher=`` runs the rows as N jobs through that Hydra
    launcher (:mod:`jaxnav.launch`), only the shards with rows missing, then merges them
    (:func:`finish`); a shard that fails raises :class:`IncompleteSweep` naming it.
    ``shard=I`` runs only shard I's rows in this process and returns None (merge them with
    ``python -m jaxnav.merge DIR``).
    """
    plan = parse(overrides)
    if plan.resume and not (Path(plan.resume) / "sweep.yaml").exists():
        raise ConfigError(f"resume={plan.resume}: no sweep to resume there (no sweep.yaml)")
    if plan.resume and not plan.axes and plan.design is None and all(
            _key(f) in ROW_NEUTRAL for f in plan.fixed):
        held = load_plan(plan.resume)  # resume=DIR alone (or with how to run it)
        given = {_key(f) for f in plan.fixed}
        plan = dataclasses.replace(
            held, fixed=[f for f in held.fixed if _key(f) not in given] + plan.fixed,
            resume=plan.resume, hydra=plan.hydra or held.hydra)
    grid = _build_grid(plan)  # validates every grid point
    cfg0 = grid[1][0]
    shard = None if cfg0.shard is None else int(cfg0.shard)
    _require_shared_dir(plan, out_dir)
    out = _out_dir(out_dir or plan.resume or plan.run_dir)
    launching = shard is None and (int(cfg0.shards) > 1 or plan.launcher)
    if launching:
        from jaxnav.engine import launch

        launcher = launch.configure(plan.hydra, out)  # a bad launcher is bad input too
    logs = _log_dir(out, shard)
    logs.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(logs / ("sweep.log" if shard is None else "shard.log"))
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    log.addHandler(handler)
    try:
        _prepare(plan, grid, out)
        n_total = len(grid[0]) * int(cfg0.trials)
        if shard is not None:
            with _running(logs):
                _work(grid, out, shard_rows(n_total, int(cfg0.shards), shard), shard == 0,
                      progress)
            return None
        failures = {}
        if launching:
            failures = launcher.run(out, sorted(pending(out)), int(cfg0.shards))
        else:
            _work(grid, out, (0, n_total), True, progress)
        return finish(out, failures)
    except Exception:
        if shard is not None:  # into the shard's own log, where the error message points
            log.exception("sweep: shard %d of %s failed", shard, cfg0.shards)
        raise
    finally:
        log.removeHandler(handler)
        handler.close()


def provenance() -> dict:
    """Versions of jaxnav (and its git commit) and of the libraries its numbers depend on."""
    from importlib import metadata

    root = Path(__file__).resolve().parent.parent
    commit = dirty = None
    # Installed from a wheel, root is site-packages: a git repository around it is not ours.
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        if config.IN_SOURCE_TREE:
            commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                                    capture_output=True, text=True, timeout=10).stdout.strip()
            dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                         "--untracked-files=no"], capture_output=True,
                                        text=True, timeout=10).stdout.strip())
    versions = {}
    for dist in ("jax", "jaxlib", "numpy", "hydra-core", "omegaconf", "pandas", "pyarrow",
                 "scipy", "statsmodels"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    from jaxnav import __version__

    return {"jaxnav": __version__, "git_commit": commit, "git_dirty": dirty,
            "python": platform.python_version(), "platform": platform.platform(),
            "versions": versions, "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.local_devices()]}


def _identity(plan: Plan, points, static: rollout.Static, trials: int, seed: int,
              prov: dict) -> dict:
    """What makes a sweep's rows (``prov``: :func:`provenance`): equal identities give equal
    rows, whatever the chunking, the shards or the number of devices, so their chunks may be
    combined. Another backend (CPU, GPU) or XLA version rounds differently: another sweep."""
    identity = {"fixed": [f for f in plan.fixed if _key(f) not in ROW_NEUTRAL],
                "axes": [{k: v} for k, v in plan.axes], "points": points,
                "n_steps": static.n_steps, "trials": trials, "seed": seed,
                "jaxnav": prov["jaxnav"], "git_commit": prov["git_commit"],
                "jax": prov["versions"]["jax"], "jaxlib": prov["versions"]["jaxlib"],
                "backend": prov["backend"]}
    if plan.design is not None:
        identity["design"] = plan.design.to_dict()
    return identity


def _build_grid(plan: Plan):
    """Compose, validate and build every grid point: (points, configs, Params stacked along a
    grid axis, Static). A design keeps the config of its first point only."""
    points = plan.points()
    if plan.design is not None:
        cfgs, built = _design_configs(plan.fixed, points)
    else:
        cfgs = [config.compose(plan.fixed + [f"{k}={v}" for k, v in pt.items()])
                for pt in points]
        built = [config.build(c) for c in cfgs]
    params, static = batch.stack_grid(built)
    return points, cfgs, params, static


def _design_configs(fixed: list[str], points: list[dict[str, str]]):
    """([config of the first point], (Params, Static) of every point) of a design.

    Composing thousands of points with Hydra takes a tenth of a second each, so only the
    first is composed; every other point sets its factors' values on a copy of it (numeric
    leaves of the schema, which converts them as Hydra does) and is validated as a composed
    config is. Only the first config is kept: the others differ from it only in the factors.
    """
    from omegaconf import OmegaConf

    def named(g: int, err: ConfigError) -> ConfigError:
        where = ", ".join(f"{k}={v}" for k, v in points[g].items())
        return ConfigError(f"design point {g} ({where}): {err}")

    try:
        first = config.compose(fixed + [f"{k}={v}" for k, v in points[0].items()])
    except ConfigError as err:
        raise named(0, err) from None
    work = first.copy()

    def each_point(fn):
        for g, pt in enumerate(points):
            for k, v in pt.items():
                OmegaConf.update(work, k, v, merge=False)
            try:
                yield fn(work)
            except ConfigError as err:
                raise named(g, err) from None

    # Every point checked before any is built; the factors' ranges were checked at their
    # ends (jaxnav.design.factor), the rules between keys are checked here.
    for _ in each_point(lambda cfg: config.validate(cfg, ranges=False)):
        pass
    return [first], list(each_point(config.build))


class Runner:
    """One compiled program per (static, record, chunk size) for chunks of (grid index, trial
    index) pairs, split evenly across the local devices. Counts its compilations.

    Every device runs the same single-device program on its share, compiled for each device,
    rather than one SPMD program partitioned across devices: XLA's
    CPU code for a partitioned program rounds some operations differently, and a trial's
    result must not depend on the device count.
    """

    def __init__(self, static: rollout.Static, seed: int, record: bool, params_grid,
                 devices: list | None = None):
        self.traces = 0
        self.devices = devices or jax.local_devices()
        self.n_devices = len(self.devices)
        self.set_grid(params_grid)
        self._compiled: dict[int, list] = {}

        def run(params_grid, grid_idx, trial_idx):
            self.traces += 1  # Python runs this line only while tracing
            params = jax.tree.map(lambda x: x[grid_idx], params_grid)
            res, _, rec = batch.simulate(params, batch.trial_keys(seed, trial_idx), static,
                                         record)
            return res, rec

        self._run = jax.jit(run)

    def set_grid(self, params_grid) -> None:
        """Run later chunks on another grid of the same shapes (no recompilation), as
        :mod:`jaxnav.calibrate` does for each generation of candidates."""
        self._grids = [jax.device_put(params_grid, d) for d in self.devices]

    def compile(self, size: int) -> float:
        """Compile the program for chunks of ``size``; returns the seconds it took."""
        t0 = time.perf_counter()

        def compile_on(i):
            spec = jax.ShapeDtypeStruct((size // self.n_devices,), np.int32,
                                        sharding=SingleDeviceSharding(self.devices[i]))
            return self._run.lower(self._grids[i], spec, spec).compile()

        # XLA fixes an executable's device when it compiles it, so each device compiles the
        # same program; in parallel threads (XLA releases the GIL while it compiles).
        with concurrent.futures.ThreadPoolExecutor(self.n_devices) as pool:
            copies = list(pool.map(compile_on, range(self.n_devices)))
        self._compiled[size] = copies
        return time.perf_counter() - t0

    def chunk_size(self, requested: int, n_total: int) -> int:
        per = LANES * self.n_devices
        return per * max(1, -(-min(requested, n_total) // per))

    def __call__(self, grid_idx: np.ndarray, trial_idx: np.ndarray, size: int):
        """Results (dict of (n,) arrays) and records (or None) of the ``n = len(grid_idx)``
        trials, run as one chunk of ``size`` (padded)."""
        if size not in self._compiled:
            self.compile(size)
        pad = size - len(grid_idx)
        gi, ti = (np.pad(a, (0, pad), mode="edge").astype(np.int32)
                  for a in (grid_idx, trial_idx))
        per = size // self.n_devices
        outs = []  # dispatch to every device first (asynchronous), then collect
        for i, d in enumerate(self.devices):
            sl = slice(i * per, (i + 1) * per)
            outs.append(self._compiled[size][i](self._grids[i], jax.device_put(gi[sl], d),
                                                jax.device_put(ti[sl], d)))
        n = len(grid_idx)
        res, rec = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n],
                                *outs)
        return res, rec


class _Lines:
    """A stream for tqdm that gets each refresh as a line of its own: a log file holds no
    carriage returns."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text: str) -> None:
        text = text.replace("\r", "").strip("\n")
        if text.strip():
            self.stream.write(text + "\n")

    def flush(self) -> None:
        self.stream.flush()


def progress_bar(total: int, file=None, **kwargs):
    """A tqdm bar over ``total`` chunks: a widget in a notebook, a bar redrawn in place in a
    terminal, one line per refresh (at most every 10 s) in a file or pipe; ``file`` default
    stderr."""
    from tqdm import autonotebook, notebook, std

    file = sys.stderr if file is None else file
    common = {"total": total, "unit": "chunk", "desc": "sweep", **kwargs}
    if issubclass(autonotebook.tqdm, notebook.tqdm):  # running in a notebook: a widget
        return autonotebook.tqdm(**common)
    if getattr(file, "isatty", lambda: False)():
        return std.tqdm(file=file, **common)
    return std.tqdm(**{"file": _Lines(file), "mininterval": 10.0, "ascii": True, "ncols": 80,
                       **common})


def _write_atomic(path: Path, data, exclusive: bool = False) -> None:
    """Write text or a DataFrame (parquet, or CSV for .csv) to ``path`` all at once: a
    temporary file in the same directory, then a rename, so a killed process leaves the old
    file or the new one, never half of one. ``exclusive``: a link instead of the rename,
    which raises FileExistsError if ``path`` is there (another process made it first)."""
    # Unique across processes and hosts: shards on other nodes may write the same file.
    tmp = path.with_name(f".{path.name}.{platform.node()}.{os.getpid()}."
                         f"{uuid.uuid4().hex[:8]}.tmp")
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


def _chunks_done(chunks_dir: Path, n_total: int) -> list[tuple[int, int]]:
    """Row ranges [a, b) of the chunk files present, in order (non-overlapping)."""
    ranges = []
    for f in sorted(p for p in chunks_dir.glob("rows_*_*.parquet") if p.is_file()):
        a, b = (int(x) for x in f.stem.split("_")[1:])
        if b <= n_total and (not ranges or a >= ranges[-1][1]):
            ranges.append((a, b))
    return ranges


def _missing(done: list[tuple[int, int]], n_total: int, rows: tuple[int, int] | None = None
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


def _refuse_other(out: Path, identity: dict) -> None:
    held = read_meta(out).get("identity") or {}
    if held != identity:
        diff = sorted(k for k in set(identity) | set(held) if held.get(k) != identity.get(k))
        raise ConfigError(f"{out}: holds another sweep's results (it differs in "
                          f"{', '.join(diff)}); choose another hydra.run.dir")


def _prepare(plan: Plan, grid, out: Path) -> None:
    """Refuse a directory that holds another sweep's rows; write what this sweep is
    (``config.yaml``, ``sweep.yaml``, ``provenance.yaml``).

    A shard (``shard=I``) writes its provenance to ``shards/I/``, and ``sweep.yaml`` only if
    none is there, created exclusively: of shards that start together one writes it and
    every other checks its identity against it.
    """
    points, cfgs, _, static = grid
    cfg0 = cfgs[0]
    prov = provenance()
    identity = _identity(plan, points, static, int(cfg0.trials), int(cfg0.seed), prov)
    meta_path = out / "sweep.yaml"
    if meta_path.exists():
        _refuse_other(out, identity)
    meta = yaml.dump(
        {"identity": identity, "fixed": [f for f in plan.fixed if _key(f) != "shard"],
         "hydra": plan.hydra, "record": min(int(cfg0.record), int(cfg0.trials)),
         "record_every": int(cfg0.record_every), "figures": bool(cfg0.figures),
         "chunk_size": int(cfg0.chunk_size), "shards": int(cfg0.shards),
         "devices": [str(d) for d in jax.local_devices()]}, sort_keys=False, Dumper=YAML_DUMPER)
    shard = cfg0.shard
    if shard is None:
        _write_atomic(out / "config.yaml", OmegaConf.to_yaml(cfg0))
        _write_atomic(meta_path, meta)
    else:
        try:
            _write_atomic(meta_path, meta, exclusive=True)
        except FileExistsError:  # another shard made it first
            _refuse_other(out, identity)
        if (held := read_meta(out)["shards"]) != int(cfg0.shards):
            raise ConfigError(f"shards={cfg0.shards}: {out} is cut into shards={held}; run "
                              f"shard=I with shards={held}")
    _write_atomic(_log_dir(out, shard) / "provenance.yaml", yaml.safe_dump(
        {**prov, "host": platform.node(), "pid": os.getpid(), "argv": sys.argv,
         "date": datetime.datetime.now().isoformat()}, sort_keys=False))


@contextlib.contextmanager
def _running(shard_dir: Path):
    """While a shard runs, ``shards/I/running.yaml`` names its host and process, so that a
    launcher that stopped early can wait for the shards still running on this host."""
    marker = shard_dir / "running.yaml"
    _write_atomic(marker, yaml.safe_dump({"host": platform.node(), "pid": os.getpid()}))
    try:
        yield
    finally:
        marker.unlink(missing_ok=True)


def running_elsewhere(out: Path, shards: list[int], poll_s: float = 0.5) -> list[int]:
    """Wait while any of ``shards`` still runs on this host; return those that may still run
    on other hosts (their marker names another host, whose processes we cannot see). A
    marker left by a killed process (its pid is gone) counts as not running."""
    while True:
        here, elsewhere = [], []
        for i in shards:
            marker = _log_dir(out, i) / "running.yaml"
            try:
                who = yaml.safe_load(marker.read_text())
            except (FileNotFoundError, yaml.YAMLError):
                continue
            if who["host"] != platform.node():
                elsewhere.append(i)
            elif _alive(int(who["pid"])):
                here.append(i)
        if not here:
            return elsewhere
        time.sleep(poll_s)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # no signal: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, as another user's
    return True


def _work(grid, out: Path, rows: tuple[int, int], record: bool, progress: bool) -> None:
    """Run the rows of ``rows`` = [a, b) that ``chunks/`` lacks, chunk by chunk, each chunk's
    rows written as it finishes; with ``record``, also the recorded trials, unless
    ``trajectories.parquet`` is there."""
    points, cfgs, params_grid, static = grid
    cfg0 = cfgs[0]
    trials, seed = int(cfg0.trials), int(cfg0.seed)
    n_total = len(points) * trials
    lo, hi = rows
    chunks_dir = out / "chunks"
    chunks_dir.mkdir(exist_ok=True)
    done = _chunks_done(chunks_dir, n_total)
    gaps = _missing(done, n_total, rows)
    if gaps:
        runner = Runner(static, seed, record=False, params_grid=params_grid)
        chunk = runner.chunk_size(int(cfg0.chunk_size), hi - lo)
        todo = [(a, min(a + chunk, b)) for a, b in gaps for a in range(a, b, chunk)]
        log.info("sweep: rows %d..%d of %d (%d grid point(s) x %d trials, %d steps each): "
                 "%d chunk(s) of %d to run on %d device(s)%s", lo, hi - 1, n_total,
                 len(points), trials, static.n_steps, len(todo), chunk, runner.n_devices,
                 f", {hi - lo - sum(b - a for a, b in gaps)} rows already in {chunks_dir}"
                 if len(gaps) > 1 or gaps[0] != (lo, hi) else "")
        flat_grid, flat_trial = _flat(len(points), trials)
        t0 = time.perf_counter()
        with progress_bar(len(todo), disable=not progress) as bar:
            for a, b in todo:
                res, _ = runner(flat_grid[a:b], flat_trial[a:b], chunk)
                table = pd.DataFrame({"row": np.arange(a, b), **res})
                _write_atomic(chunks_dir / f"rows_{a:09d}_{b:09d}.parquet", table)
                bar.update()
        elapsed = time.perf_counter() - t0
        n_run = sum(b - a for a, b in todo)
        log.info("sweep: rows done, %d program(s) compiled (once per device); %.1f s, %.3g "
                 "cluster-steps/s (compilation included)", runner.traces, elapsed,
                 n_run * static.n_steps / max(elapsed, 1e-9))
    n_rec = min(int(cfg0.record), trials)
    if record and n_rec > 0 and not (out / "trajectories.parquet").exists():
        _record(grid, n_rec, int(cfg0.record_every), out)


def _flat(n_points: int, trials: int) -> tuple[np.ndarray, np.ndarray]:
    """(grid index, trial index) of every row: grid point major, trial minor."""
    return np.repeat(np.arange(n_points), trials), np.tile(np.arange(trials), n_points)


def pending(out: Path) -> dict[int, str]:
    """What each unfinished shard of the sweep in ``out`` lacks: shard -> its missing rows
    (and, for shard 0, the recorded trials). Empty when the sweep can be merged."""
    meta = read_meta(out)
    n_total = len(meta["identity"]["points"]) * meta["identity"]["trials"]
    done = _chunks_done(out / "chunks", n_total)
    todo = {}
    for i in range(meta["shards"]):
        rows = shard_rows(n_total, meta["shards"], i)
        parts = [f"rows {a}..{b - 1}" for a, b in _missing(done, n_total, rows)]
        if i == 0 and meta["record"] > 0 and not (out / "trajectories.parquet").exists():
            parts.append("the recorded trials")
        if parts:
            todo[i] = ", ".join(parts)
    return todo


def finish(out: str | Path, failures: dict[int, str] | None = None
           ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Merge the chunks of the sweep in ``out`` into ``results.parquet``, ``summary.csv`` and
    ``summary.md``, and draw its figures (unless it said ``figures=false``); returns (results,
    summary). Rows are in the order of one uninterrupted run in one process, whatever the
    chunks, shards or devices that made them. Raises :class:`IncompleteSweep`, naming the
    shards that have not finished (with their ``failures``: shard -> error), while rows are
    missing."""
    out = Path(out)
    meta = read_meta(out)
    todo = pending(out)
    if todo:
        shards, failures = meta["shards"], failures or {}

        def why(i):
            said = f"failed: {failures[i]}; " if i in failures else ""
            return f" ({said}log: {_log_dir(out, i) / 'shard.log'})" if shards > 1 else ""

        which = "; ".join(f"shard {i} lacks {what}{why(i)}" for i, what in todo.items())
        raise IncompleteSweep(
            f"{out}: {len(todo)} of {shards} shard(s) not finished: {which}; "
            f"`python -m jaxnav.sweep resume={out}` runs only those, then merges")
    points, trials, seed = (meta["identity"][k] for k in ("points", "trials", "seed"))
    n_total = len(points) * trials
    chunks_dir = out / "chunks"
    metrics = pd.concat([pd.read_parquet(chunks_dir / f"rows_{a:09d}_{b:09d}.parquet")
                         for a, b in _chunks_done(chunks_dir, n_total)], ignore_index=True)
    assert (metrics.pop("row").to_numpy() == np.arange(n_total)).all()
    swept = [k for ax in meta["identity"]["axes"] for k in ax]
    flat_grid, flat_trial = _flat(len(points), trials)
    columns = pd.DataFrame([{k: column_value(points[g][k]) for k in swept} for g in flat_grid])
    results = pd.concat([columns, pd.DataFrame({"grid_point": flat_grid, "trial": flat_trial,
                                                "seed": seed}), metrics], axis=1)
    summary = stats.summarize(results, ["grid_point", *swept])
    _write_atomic(out / "results.parquet", results)
    _write_atomic(out / "summary.csv", summary)
    _write_atomic(out / "summary.md", summary.to_markdown(index=False, floatfmt=".4g") + "\n")
    log.info("sweep: merged %d rows into %s", n_total, out / "results.parquet")
    if meta["figures"]:
        from analysis import figures  # the analysis package reads what a sweep writes

        written = figures.make_all(out)
        log.info("sweep: %d figure files in %s", len(written), out / "figures")
    return results, summary


def trajectories_frame(rec: rollout.Record, every: int = 1,
                       formation: cluster.Formation = cluster.FIVE) -> pd.DataFrame:
    """Long table of recorded trials: one row per (trial, kept step), flat named columns."""
    sl = slice(None, None, every)
    n, t = rec.t_s[:, sl].shape
    cols = {"t_s": rec.t_s[:, sl].ravel(), "s": rec.s[:, sl].ravel(),
            "active": rec.active[:, sl].ravel(),
            "tracking_err_m": rec.tracking_err_m[:, sl].ravel(),
            "cluster_size_m": rec.size_m[:, sl].ravel(), "leg": rec.leg[:, sl].ravel()}
    f = formation
    for i in range(f.n_robots):
        for j, name in enumerate(("x", "y", "theta")):
            unit = "rad" if name == "theta" else "m"
            cols[f"{name}{i + 1}_{unit}"] = rec.pose[:, sl, i, j].ravel()
        cols[f"z{i + 1}"] = rec.z[:, sl, i].ravel()
    for j, name in enumerate(("dz24", "dz35", "dz23", "dz45")[:rec.diff.shape[2]]):
        cols[name] = rec.diff[:, sl, j].ravel()
    for j, name in enumerate(("grad_x_per_m", "grad_y_per_m")):
        cols[name] = rec.grad[:, sl, j].ravel()
    names = (["x_c_m", "y_c_m", "theta_c_rad"] + [f"{n}_m" for n in f.size_names]
             + [f"{n}_rad" for n in f.angle_names]
             + [f"phi{i + 1}_rad" for i in range(f.n_robots)])
    for j, name in enumerate(names):
        cols[name] = rec.C[:, sl, j].ravel()
    for j, name in enumerate(("v_long_m_s", "v_lat_m_s", "omega_rad_s")):
        cols[f"cmd_{name}"] = rec.v_cluster[:, sl, j].ravel()
    frame = pd.DataFrame(cols)
    frame.insert(0, "row", np.repeat(np.arange(n), t))
    return frame


def _record(grid, n_rec: int, every: int, out: Path) -> None:
    """Re-run the first ``n_rec`` trials of every grid point with per-step records and write
    them to ``trajectories.parquet``."""
    points, cfgs, params_grid, static = grid
    swept = list(points[0])
    # A few trials: one device, so one compilation instead of one per device.
    runner = Runner(static, int(cfgs[0].seed), record=True, params_grid=params_grid,
                    devices=jax.local_devices()[:1])
    gi, ti = _flat(len(points), n_rec)
    _, rec = runner(gi, ti, runner.chunk_size(len(gi), len(gi)))
    frame = trajectories_frame(rec, every, static.cluster)
    keys = pd.DataFrame([{**{k: column_value(points[g][k]) for k in swept},
                          "grid_point": g, "trial": t} for g, t in zip(gi, ti, strict=True)])
    frame = keys.iloc[frame.pop("row")].reset_index(drop=True).join(frame)
    _write_atomic(out / "trajectories.parquet", frame)
    log.info("sweep: recorded %d trial(s) per grid point in trajectories.parquet (%d "
             "program(s) compiled)", n_rec, runner.traces)


def use_all_cpu_cores() -> None:
    """On a CPU, give JAX one host device per core (so chunks shard across cores), unless
    XLA_FLAGS already says otherwise. Takes effect only before JAX starts its backend."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}").strip()


def _interrupt(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends the sweep as Ctrl-C does: finished chunks are kept


def use_compilation_cache() -> None:
    """Keep compiled programs in JAX's persistent cache (``JAXNAV_CACHE_DIR``, default
    ``~/.cache/jaxnav/xla``; ``JAXNAV_CACHE_DIR=`` turns it off), so that running a sweep's
    program again, with any grid values, loads it instead of compiling it."""
    path = os.environ.get("JAXNAV_CACHE_DIR", str(Path.home() / ".cache" / "jaxnav" / "xla"))
    if path:
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@contextlib.contextmanager
def cli_errors(prog: str):
    """A command line's errors as one line on stderr: bad input exits with status 2, a sweep
    with rows missing with status 1 (``HYDRA_FULL_ERROR=1`` shows the traceback)."""
    try:
        yield
    except (ConfigError, IncompleteSweep) as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"{prog}: error: {err}", file=sys.stderr)
        sys.exit(2 if isinstance(err, ConfigError) else 1)


def main(argv: list[str] | None = None) -> None:
    use_all_cpu_cores()
    use_compilation_cache()
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    signal.signal(signal.SIGTERM, _interrupt)
    argv = sys.argv[1:] if argv is None else argv
    out = None
    try:
        with cli_errors("jaxnav.sweep"):
            flags, argv = cli.hydra_flags(argv)
            if flags.help or flags.info or flags.cfg:
                print(cli.sweep_help("python -m jaxnav.sweep", __doc__, argv) if flags.help
                      else cli.info_text(argv) if flags.info else composed_configs(argv))
                return
            plan = parse(argv)
            _require_shared_dir(plan, None)
            out = _out_dir(plan.resume or plan.run_dir)
            done = run_sweep(argv, out_dir=out, progress=True)
    except KeyboardInterrupt:
        where = f"; finished chunks are in {out / 'chunks'}" if out else ""
        print(f"\njaxnav.sweep: interrupted{where}; to finish the sweep run: "
              f"python -m jaxnav.sweep resume={out}", file=sys.stderr)
        sys.exit(130)
    if done is None:
        print(f"jaxnav.sweep: this shard's rows are in {out / 'chunks'}; when every shard has "
              f"finished: python -m jaxnav.merge {out}", file=sys.stderr)
        return
    print_summary(done[1], out)


def composed_configs(overrides: list[str]) -> str:
    """``--cfg job``: the composed config of each grid point, as YAML, each under a comment
    that names its point."""
    plan = parse(overrides)
    parts = []
    for g, point in enumerate(plan.points()):
        cfg = config.compose(plan.fixed + [f"{k}={v}" for k, v in point.items()])
        name = ", ".join(f"{k}={v}" for k, v in point.items()) or "the only one"
        parts.append(f"# grid point {g}: {name}\n{OmegaConf.to_yaml(cfg)}")
    return "\n".join(parts)


def print_summary(summary: pd.DataFrame, out: Path) -> None:
    """The command line's report: the summary's main columns, then the path of summary.csv."""
    swept = list(summary.columns[1:summary.columns.get_loc("n")])  # after grid_point
    errors = [[f"{stem}_{q}{unit}" for q in ("mean", "median", "p95")]
              for _, stem, unit in stats.PRIMITIVE_ERRORS
              if f"{stem}_mean{unit}" in summary and summary[f"{stem}_mean{unit}"].notna().any()]
    show = [*swept, "n", "success_rate", "success_lo", "success_hi",
            *(sum(errors, []) or ["tracking_rms_mean_m", "tracking_rms_median_m",
                                  "tracking_rms_p95_m"]),
            "t_acquire_median_s", "n_excluded"]
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(summary[show].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(out / "summary.csv")


if __name__ == "__main__":
    main()
