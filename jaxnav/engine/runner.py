"""Running a sweep: the compiled program on this host's devices, and the entry points.

``run_sweep`` runs a sweep as ``python -m jaxnav.sweep`` does, without its figures: it
parses the overrides (``jaxnav.engine.plan``), validates and builds every grid point,
prepares the run directory (``jaxnav.engine.rundir``), runs the rows that are missing
(or launches them as shards, ``jaxnav.engine.launch``) and merges them. Each launched
shard's job is ``shard_job``.

The whole grid times ``trials`` runs as one compiled program (``Runner``): grid points
and trials flattened into one batch axis, in fixed-size chunks (the last one padded), each
chunk split evenly across all local JAX devices. Trial k's key is ``fold_in(key(seed), k)``
at every grid point (common random numbers), so its result does not depend on the chunk,
the devices or the rest of the grid. ``use_all_cpu_cores`` and
``use_compilation_cache`` set JAX up for that, before it starts.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import functools
import hashlib
import io
import logging
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np
import pandas as pd
from jax.sharding import SingleDeviceSharding
from omegaconf import DictConfig

from jaxnav.engine import batch, launch, records, rundir, shards
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import ROW_NEUTRAL, build_grid, column_value, override_key, parse
from jaxnav.model import rollout

if TYPE_CHECKING:
    from typing import Any, TextIO

# Trials per device in a chunk come in whole multiples of LANES: XLA's CPU code for other
# batch widths may round differently, and a trial must not depend on the chunk it ran in.
LANES = 32
# A program's grid holds a whole multiple of GRID_POINTS points (the last one repeated, never
# run), so that sweeps of up to that many points, the default job and
# ``cluster_size=0.5,0.7,0.8`` among them, run one compiled program.
GRID_POINTS = 8
log = rundir.log
# Programs loaded from JAX's persistent compilation cache, counted (see Runner.compile).
_CACHE_HITS = [0]


def _count_cache_hit(event: str, **_) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _CACHE_HITS[0] += 1


jax.monitoring.register_event_listener(_count_cache_hit)


@contextlib.contextmanager
def one_compiler(lowered: jax.stages.Lowered):
    """Hold the compilation cache's lock of ``lowered``'s program while compiling it: of
    processes that need one program at once (a sweep's shards, started together), one
    compiles it and the others, waiting, load it from JAX's persistent cache instead of
    compiling it too. No lock without the cache, or without POSIX file locks.

    Args:
        lowered: the program about to be compiled (its text names the lock).
    """
    where = getattr(jax.config, "jax_compilation_cache_dir", None)
    try:
        import fcntl
    except ImportError:  # not POSIX: every process compiles its own
        where = None
    if not where:
        yield
        return
    locks = Path(where) / "locks"
    locks.mkdir(parents=True, exist_ok=True)
    name = hashlib.sha256(lowered.as_text().encode()).hexdigest()[:32]
    with open(locks / f"{name}.lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)  # released when the file closes
        yield


def run_sweep(
    overrides: list[str], out_dir: str | Path | None = None, progress: bool = False
) -> tuple[pd.DataFrame, pd.DataFrame] | None:
    """Run a sweep as the command line does, less its figures; returns (results, summary)
    DataFrames and writes them, with the resolved config, recorded trajectories and a log, to
    the output directory.

    Every value is checked before anything compiles. Each chunk's rows are written to
    ``chunks/`` as it finishes; a directory that holds chunks of the same sweep is resumed
    (only the missing rows run), one that holds another sweep's refuses.

    ``shards=N`` (N > 1) or a ``hydra/launcher=`` runs the rows as N jobs through that Hydra
    launcher (``jaxnav.engine.launch``), only the shards with rows missing, then merges
    them (``jaxnav.engine.rundir.finish``). ``shard=I`` runs only shard I's rows in this
    process and returns None (merge them with ``python -m jaxnav.merge DIR``).

    Args:
        overrides: the command line's overrides (``key=value``, ``sweep=NAME``,
            ``resume=DIR``, ...), as ``python -m jaxnav.sweep`` takes them.
        out_dir: the output directory; default ``resume=``, else ``hydra.run.dir=``, else
            ``outputs/DATE/TIME``.
        progress: whether to show a progress bar of the chunks (``progress_bar``).

    Returns:
        The results (one row per grid point and trial) and the summary (one row per grid
            point); None for ``shard=I``.

    Raises:
        ConfigError: for a bad value (``jaxnav.engine.config.ConfigError``), before
            anything compiles; for ``resume=DIR`` where ``DIR`` holds no ``sweep.yaml``.
        IncompleteSweep: when a shard fails or rows are missing after the shards ran
            (``jaxnav.engine.rundir.IncompleteSweep``, naming the shards).
    """
    plan = parse(overrides)
    if plan.resume and not (Path(plan.resume) / "sweep.yaml").exists():
        raise ConfigError(f"resume={plan.resume}: no sweep to resume there (no sweep.yaml)")
    if (
        plan.resume
        and not plan.axes
        and plan.design is None
        and all(override_key(f).split(".")[0] in ROW_NEUTRAL for f in plan.fixed)
    ):
        held = rundir.load_plan(plan.resume)  # resume=DIR alone (or with how to run it)
        given = {override_key(f) for f in plan.fixed}
        plan = dataclasses.replace(
            held,
            fixed=[f for f in held.fixed if override_key(f) not in given] + plan.fixed,
            resume=plan.resume,
            hydra=plan.hydra or held.hydra,
        )
    grid = build_grid(plan)  # validates every grid point
    cfg0 = grid[1][0]
    shard = None if cfg0.shard is None else int(cfg0.shard)
    out = rundir.run_dir_of(plan, out_dir)
    launching = shard is None and (int(cfg0.shards) > 1 or plan.launcher)
    if launching:  # a bad launcher is bad input too
        launcher = launch.configure(plan.hydra, out, shard_job)
    with rundir.logging_to(out, shard):
        try:
            rundir.prepare(plan, grid, out)
            n_total = len(grid[0]) * int(cfg0.trials)
            if shard is not None:
                stamp = rundir.stamp_of(rundir.read_meta(out)["identity"])
                with shards.running(rundir.log_dir(out, shard), stamp):
                    _work(
                        grid,
                        out,
                        rundir.shard_rows(n_total, int(cfg0.shards), shard),
                        shard == 0,
                        progress,
                    )
                return None
            failures = {}
            if launching:
                failures = launcher.run(out, sorted(rundir.pending(out)), int(cfg0.shards))
            else:
                _work(grid, out, (0, n_total), True, progress)
            return rundir.finish(out, failures)
        except Exception:
            if shard is not None:  # into the shard's own log, where the error message points
                log.exception("sweep: shard %d of %s failed", shard, cfg0.shards)
            raise


def shard_job(cfg: DictConfig) -> int:
    """The task each launched job runs: shard ``cfg.shard`` of ``cfg.shards`` of the sweep in
    ``cfg.resume``.

    In a fresh process it first sets JAX up (``use_all_cpu_cores``,
    ``use_compilation_cache``) and, when its launcher runs on this host, stops with it
    (``jaxnav.engine.shards.stop_with_launcher``).

    Args:
        cfg: the job's config from the launcher, with ``resume``, ``shard`` and ``shards``.

    Returns:
        The shard index.
    """
    use_all_cpu_cores()  # a fresh process: JAX has not started yet
    use_compilation_cache()
    if (pid := shards.launcher_here()) is not None and pid != os.getpid():
        shards.stop_with_launcher(pid)
    jax_log = logging.getLogger("jax")
    level = jax_log.level
    jax_log.setLevel(logging.WARNING)  # Hydra's job logging shows INFO
    try:  # an error is logged to shards/I/shard.log and reaches the launcher
        run_sweep([f"resume='{cfg.resume}'", f"shard={cfg.shard}", f"shards={cfg.shards}"])
    finally:
        jax_log.setLevel(level)
    return int(cfg.shard)


def _work(grid, out: Path, rows: tuple[int, int], record: bool, progress: bool) -> None:
    """Run the rows of ``rows`` = [a, b) that ``chunks/`` lacks, chunk by chunk, each chunk's
    rows written as it finishes; with ``record``, also the recorded trials, unless
    ``trajectories.parquet`` is there."""
    points, cfgs, params_grid, static, programs = grid
    cfg0 = cfgs[0]
    trials, seed = int(cfg0.trials), int(cfg0.seed)
    n_total = len(points) * trials
    lo, hi = rows
    chunks_dir = out / "chunks"
    chunks_dir.mkdir(exist_ok=True)
    stamp = rundir.stamp_of(rundir.read_meta(out)["identity"])
    gaps = rundir.missing(rundir.chunks_done(out, n_total, stamp), n_total, rows)
    if gaps:
        runner = Runner(static, seed, record=False, params_grid=params_grid, programs=programs)
        chunk = runner.chunk_size(int(cfg0.chunk_size), hi - lo)
        todo = [(a, min(a + chunk, b)) for a, b in gaps for a in range(a, b, chunk)]
        log.info(
            "sweep: rows %d..%d of %d (%d grid point(s) x %d trials, %d steps each): "
            "%d chunk(s) of %d to run on %d device(s)%s",
            lo,
            hi - 1,
            n_total,
            len(points),
            trials,
            static.n_steps,
            len(todo),
            chunk,
            runner.n_devices,
            f", {hi - lo - sum(b - a for a, b in gaps)} rows already in {chunks_dir}"
            if len(gaps) > 1 or gaps[0] != (lo, hi)
            else "",
        )
        flat_grid, flat_trial = rundir.flat_rows(len(points), trials)
        t0 = time.perf_counter()
        with progress_bar(len(todo), disable=not progress) as bar:
            for a, b in todo:
                res, _ = runner(flat_grid[a:b], flat_trial[a:b], chunk)
                table = pd.DataFrame({"row": np.arange(a, b), **res})
                rundir.write_chunk(out, a, b, table, stamp)
                bar.update()
        elapsed = time.perf_counter() - t0
        n_run = sum(b - a for a, b in todo)
        log.info(
            "sweep: rows done, %d program(s) compiled (once per device); %.1f s, %.3g "
            "cluster-steps/s (compilation included)",
            runner.traces,
            elapsed,
            n_run * static.n_steps / max(elapsed, 1e-9),
        )
    n_rec = min(int(cfg0.record), trials)
    if record and n_rec > 0 and not rundir.trajectories_done(out, stamp):
        _record(grid, n_rec, int(cfg0.record_every), out, stamp)


def _record(grid, n_rec: int, every: int, out: Path, stamp: str) -> None:
    """Re-run the first ``n_rec`` trials of every grid point with per-step records and write
    them to ``trajectories.parquet``."""
    points, cfgs, params_grid, static, programs = grid
    swept = list(points[0])
    # A few trials: one device, so one compilation instead of one per device.
    runner = Runner(
        static,
        int(cfgs[0].seed),
        record=True,
        params_grid=params_grid,
        devices=jax.local_devices()[:1],
        programs=programs,
    )
    gi, ti = rundir.flat_rows(len(points), n_rec)
    _, rec = runner(gi, ti, runner.chunk_size(len(gi), len(gi)))
    frame = records.trajectories_frame(rec, every, static.cluster)
    keys = pd.DataFrame(
        [
            {**{k: column_value(points[g][k]) for k in swept}, "grid_point": g, "trial": t}
            for g, t in zip(gi, ti, strict=True)
        ]
    )
    frame = keys.iloc[frame.pop("row")].reset_index(drop=True).join(frame)
    rundir.write_stamped(out / "trajectories.parquet", frame, stamp)
    log.info(
        "sweep: recorded %d trial(s) per grid point in trajectories.parquet (%d "
        "program(s) compiled)",
        n_rec,
        runner.traces,
    )


class Runner:
    """Compiled programs for chunks of (grid index, trial index) pairs, split evenly across
    the local devices; one per (program, chunk size), compiled when first needed. Counts its
    compilations.

    ``programs`` (``jaxnav.engine.batch.programs``): the Statics of the programs and the
    program of each grid point; default, ``static`` for every point. A chunk whose rows
    belong to several programs runs each program on its own rows (padded to the chunk).

    Every device runs the same single-device program on its share, compiled for each device,
    rather than one SPMD program partitioned across devices: XLA's
    CPU code for a partitioned program rounds some operations differently, and a trial's
    result must not depend on the device count.

    Args:
        static: the programs' shape-setting configuration, when ``programs`` is None.
        seed: the sweep's seed (trial k's key is ``fold_in(key(seed), k)``); an argument of
            the programs, not a constant in them, so that another seed runs the same
            compiled program.
        record: whether the programs record every step.
        params_grid: the grid points' Params stacked along a grid axis (``Grid.params``),
            padded to a whole multiple of ``GRID_POINTS`` points and copied onto every
            device.
        devices: the devices to split chunks across (default every local device).
        programs: ``jaxnav.engine.batch.programs``: the Statics of the programs and the
            program of each grid point; default, ``static`` for every point.
    """

    def __init__(
        self,
        static: rollout.Static,
        seed: int,
        record: bool,
        params_grid: rollout.Params,
        devices: list | None = None,
        programs: tuple[list[rollout.Static], np.ndarray] | None = None,
    ):
        self.traces = 0
        self.devices = devices or jax.local_devices()
        self.n_devices = len(self.devices)
        self._seeds = [jax.device_put(np.uint32(seed), d) for d in self.devices]
        self.set_grid(params_grid)
        self._compiled: dict[tuple[int, int], list] = {}
        statics, program_of = programs or ([static], None)
        self._program_of: np.ndarray | None = program_of

        def run(params_grid, grid_idx, trial_idx, seed, static):
            self.traces += 1  # Python runs this line only while tracing
            params = jax.tree.map(lambda x: x[grid_idx], params_grid)
            res, _, rec = batch.simulate(params, batch.trial_keys(seed, trial_idx), static, record)
            return res, rec

        self._runs = [jax.jit(functools.partial(run, static=s)) for s in statics]

    def set_grid(self, params_grid: rollout.Params) -> None:
        """Run later chunks on another grid of the same shapes (no recompilation), as
        ``jaxnav.calibrate`` does for each generation of candidates.

        Args:
            params_grid: the new grid's Params stacked along a grid axis, with the shapes
                of the grid the programs were compiled for.
        """
        n_points = len(jax.tree.leaves(params_grid)[0])
        pad = -n_points % GRID_POINTS
        padded = jax.tree.map(
            lambda x: np.concatenate([x, np.repeat(np.asarray(x)[-1:], pad, axis=0)]),
            params_grid,
        )
        self._grids = [jax.device_put(padded, d) for d in self.devices]

    def lower(self, size: int, program: int = 0, device: int = 0) -> jax.stages.Lowered:
        """``program`` for chunks of ``size`` on the ``device``-th device, lowered (not yet
        compiled): its text is the program XLA compiles, the compilation cache's key.

        Args:
            size: the chunk size, rows (a whole multiple of the number of devices).
            program: the program's index in ``programs``' Statics.
            device: the device's index in ``devices``.

        Returns:
            The lowered program (``jax.stages.Lowered``).
        """
        on = SingleDeviceSharding(self.devices[device])
        spec = jax.ShapeDtypeStruct((size // self.n_devices,), np.int32, sharding=on)
        seed = jax.ShapeDtypeStruct((), np.uint32, sharding=on)
        return self._runs[program].lower(self._grids[device], spec, spec, seed)

    def compile(self, size: int, program: int = 0) -> float:
        """Compile ``program`` for chunks of ``size``, for every device.

        Device 0 compiles it; every other device loads that executable (``on_device``),
        or compiles its own where that fails, as when device 0's program came from the
        compilation cache (which cannot be serialized again).

        Args:
            size: the chunk size, rows (a whole multiple of the number of devices).
            program: the program's index in ``programs``' Statics.

        Returns:
            The seconds it took [s].

        """
        t0 = time.perf_counter()

        def compile_on(i):
            return self.lower(size, program, i).compile()

        # XLA fixes an executable's device when it compiles it: the first device's copy is
        # compiled, and loaded again onto each other device (the same machine code); where
        # that is not possible, each device compiles its own, in parallel threads (XLA
        # releases the GIL while it compiles).
        hits = _CACHE_HITS[0]
        lowered = self.lower(size, program, 0)
        with one_compiler(lowered):
            first = lowered.compile()
        try:
            if _CACHE_HITS[0] != hits:  # XLA cannot serialize an executable it deserialized
                raise RuntimeError("device 0's program came from the compilation cache")
            copies = [first] + [on_device(first, d) for d in self.devices[1:]]
        except Exception as err:  # noqa: BLE001 (a private API of JAX's; any failure: compile)
            log.debug("sweep: compiling for each device (%s)", err)
            with concurrent.futures.ThreadPoolExecutor(self.n_devices) as pool:
                copies = [first, *pool.map(compile_on, range(1, self.n_devices))]
        self._compiled[program, size] = copies
        return time.perf_counter() - t0

    def chunk_size(self, requested: int, n_total: int) -> int:
        """The chunk size to run: the smaller of ``requested`` and ``n_total``, rounded up to
        a whole multiple of ``LANES`` trials per device (at least one).

        Args:
            requested: the chunk size asked for, rows (``chunk_size=``).
            n_total: the rows to run.

        Returns:
            The chunk size, rows: a whole multiple of ``LANES`` times the number of devices.
        """
        per = LANES * self.n_devices
        return per * max(1, -(-min(requested, n_total) // per))

    def __call__(self, grid_idx: np.ndarray, trial_idx: np.ndarray, size: int):
        """Results (dict of (n,) arrays) and records (or None) of the ``n = len(grid_idx)``
        trials, run as one chunk of ``size`` (padded) of each program they need."""
        grid_idx, trial_idx = np.asarray(grid_idx), np.asarray(trial_idx)
        of = np.zeros(len(grid_idx), np.int32)
        if self._program_of is not None:
            of = self._program_of[grid_idx]
        parts = [(g, np.flatnonzero(of == g)) for g in np.unique(of)]
        if len(parts) == 1:
            return self._chunk(parts[0][0], grid_idx, trial_idx, size)
        outs = [self._chunk(g, grid_idx[rows], trial_idx[rows], size) for g, rows in parts]

        def scatter(*xs):
            full = np.empty((len(grid_idx), *xs[0].shape[1:]), xs[0].dtype)
            for (_, rows), x in zip(parts, xs, strict=True):
                full[rows] = x
            return full

        return jax.tree.map(scatter, *outs)

    def _chunk(self, program: int, grid_idx: np.ndarray, trial_idx: np.ndarray, size: int):
        if (program, size) not in self._compiled:
            self.compile(size, program)
        pad = size - len(grid_idx)
        gi, ti = (np.pad(a, (0, pad), mode="edge").astype(np.int32) for a in (grid_idx, trial_idx))
        per = size // self.n_devices
        outs = []  # dispatch to every device first (asynchronous), then collect
        for i, d in enumerate(self.devices):
            sl = slice(i * per, (i + 1) * per)
            outs.append(
                self._compiled[program, size][i](
                    self._grids[i],
                    jax.device_put(gi[sl], d),
                    jax.device_put(ti[sl], d),
                    self._seeds[i],
                )
            )
        n = len(grid_idx)
        res, rec = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n], *outs)
        return res, rec


def on_device(compiled: jax.stages.Compiled, device: jax.Device) -> jax.stages.Compiled:
    """The single-device executable ``compiled`` loaded onto ``device`` instead of its own.

    Compiling a sweep's program takes seconds, and XLA binds an executable to the device it
    was compiled for; its machine code does not depend on the device, so it is serialized and
    loaded again with ``device`` in its device assignment and its argument shardings. Uses
    ``jax.experimental.serialize_executable``'s pickler, a private part of it: raises
    where this JAX lacks it (the caller then compiles).

    Args:
        compiled: a single-device executable, compiled for another device.
        device: the device to load it onto.

    Returns:
        The executable, on ``device``.

    Raises:
        RuntimeError: if the loaded executable is not on ``device``.
    """
    from jax._src.lib import xla_client
    from jax.experimental import serialize_executable

    payload, in_tree, out_tree = serialize_executable.serialize(compiled)
    assignment = xla_client.CompileOptions()
    assignment.device_assignment = xla_client.DeviceAssignment.create(np.array([[device.id]]))

    class Onto(serialize_executable._JaxPjrtUnpickler):
        def persistent_load(self, pid):
            if pid[0] == "exec":
                return self.backend.deserialize_executable(
                    pid[1], executable_devices=self.execution_devices, compile_options=assignment
                )
            return device if pid[0] == "device" else super().persistent_load(pid)

    unloaded, args_info, no_kwargs = Onto(io.BytesIO(payload), device.client, [device]).load()
    moved = jax.stages.Compiled(
        unloaded.load(), [], in_tree.unflatten(args_info), out_tree, no_kwargs=no_kwargs
    )
    executable = moved.runtime_executable()
    if executable is None or executable.local_devices() != [device]:
        raise RuntimeError(f"on_device: the executable did not move to {device}")
    return moved


def use_all_cpu_cores(count: int | None = None) -> None:
    """On a CPU, give JAX one host device per core (so chunks shard across cores), unless
    XLA_FLAGS already says otherwise. Takes effect only before JAX starts its backend.

    Args:
        count: the number of host devices instead (the test suite's processes: 1); None:
            one per core.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_force_host_platform_device_count={count or os.cpu_count() or 1}"
        ).strip()


def use_compilation_cache() -> None:
    """Keep compiled programs in JAX's persistent cache (``JAXNAV_CACHE_DIR``, default
    ``~/.cache/jaxnav/xla``; ``JAXNAV_CACHE_DIR=`` turns it off), so that running a sweep's
    program again, with any grid values, loads it instead of compiling it."""
    path = os.environ.get("JAXNAV_CACHE_DIR", str(Path.home() / ".cache" / "jaxnav" / "xla"))
    if path:
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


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


def progress_bar(total: int, file: TextIO | None = None, **kwargs: Any):
    """A tqdm bar over ``total`` chunks: a widget in a notebook, a bar redrawn in place in a
    terminal, one line per refresh (at most every 10 s) in a file or pipe.

    Args:
        total: the bar's total, in chunks (in ``unit``s where ``kwargs`` names another,
            as ``jaxnav.learn`` does for generations).
        file: the stream it writes to (default stderr); in a notebook it is a widget
            instead.
        **kwargs: more of ``tqdm``'s arguments, over the defaults (``unit="chunk"``,
            ``desc="sweep"``; in a file or pipe ``mininterval=10.0``, ``ascii=True``,
            ``ncols=80``).
    """
    from tqdm import autonotebook, notebook, std

    file = sys.stderr if file is None else file
    common = {"total": total, "unit": "chunk", "desc": "sweep", **kwargs}
    if issubclass(autonotebook.tqdm, notebook.tqdm):  # running in a notebook: a widget
        return autonotebook.tqdm(**common)
    if getattr(file, "isatty", lambda: False)():
        return std.tqdm(file=file, **common)
    return std.tqdm(
        **{"file": _Lines(file), "mininterval": 10.0, "ascii": True, "ncols": 80, **common}
    )
