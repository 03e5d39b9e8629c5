"""The main job: ``python -m jaxnav.sweep [overrides]``.

Every override is Hydra's syntax; a comma list (``cluster_size=0.5,0.7,0.8``), a range
(``noise.latency_s=range(0,0.5,0.1)``) or a list of group choices (``scenario=exp1,exp4``)
makes a sweep axis, and all axes together form a Cartesian grid. ``sweep=NAME`` adds the
overrides of ``sweeps/NAME.yaml`` (the command line's own come after them and win).

The whole grid times ``trials`` runs as one compiled program: grid points and trials
flattened into one batch axis, in fixed-size chunks (the last one padded), each chunk sharded
across all local JAX devices. Trial k's key is ``fold_in(key(seed), k)`` at every grid point
(common random numbers), so its result does not depend on the chunk, the devices or the rest
of the grid.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import datetime
import itertools
import logging
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from jaxnav import batch, config, rollout, stats

SWEEPS_DIR = config.CONF_DIR.parent / "sweeps"
# Trials per device in a chunk come in whole multiples of LANES: XLA's CPU code for other
# batch widths may round differently, and a trial must not depend on the chunk it ran in.
LANES = 32
NOT_SWEPT = ("trials", "chunk_size", "record", "record_every", "seed", "sweep", "figures")
log = logging.getLogger("jaxnav.sweep")
log.setLevel(logging.INFO)


@dataclasses.dataclass
class Plan:
    """A parsed command line: overrides for every grid point, and the sweep axes."""

    fixed: list[str]
    axes: list[tuple[str, list[str]]]
    run_dir: str | None = None

    @property
    def swept(self) -> list[str]:
        return [k for k, _ in self.axes]

    def points(self) -> list[dict[str, str]]:
        """Cartesian product of the axes: one dict of key -> value string per grid point."""
        return [dict(zip(self.swept, combo, strict=True))
                for combo in itertools.product(*(v for _, v in self.axes))]


def named_sweep(name: str) -> list[str]:
    """The overrides of ``sweeps/NAME.yaml``."""
    path = SWEEPS_DIR / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml"))
        raise SystemExit(f"sweep={name!r}: no such sweep; known sweeps: {', '.join(known)}")
    return [str(o) for o in yaml.safe_load(path.read_text())["overrides"]]


def parse(argv: list[str]) -> Plan:
    """Parse Hydra overrides into a :class:`Plan`; ``sweep=NAME`` expands in place."""
    expanded: list[str] = []
    for a in argv:
        if a.startswith("sweep="):
            expanded += named_sweep(a.split("=", 1)[1])
        expanded.append(a)
    plan = Plan([], [])
    latest: dict[str, list[str]] = {}  # later overrides of a key win
    for ov in OverridesParser.create().parse_overrides(expanded):
        key = ov.key_or_group
        values = (list(ov.sweep_string_iterator()) if ov.is_sweep_override()
                  else [ov.get_value_element_as_str()])
        if key in ("hydra.run.dir", "hydra.sweep.dir"):
            plan.run_dir = values[0]
            continue
        if len(values) > 1 and key in NOT_SWEPT:
            raise SystemExit(f"{key}={','.join(values)}: {key} takes one value, not a list")
        latest.pop(key, None)
        latest[key] = values
    for key, values in latest.items():
        if len(values) > 1:
            plan.axes.append((key, values))
        else:
            plan.fixed.append(f"{key}={values[0]}")
    return plan


def column_value(v: str):
    try:
        return float(v)
    except ValueError:
        return v


def load_plan(run_dir: str | Path) -> Plan:
    """The :class:`Plan` a run directory's ``sweep.yaml`` records (axes in their order)."""
    meta = yaml.safe_load((Path(run_dir) / "sweep.yaml").read_text())
    return Plan(list(meta["fixed"]),
                [(k, [str(x) for x in v]) for ax in meta["axes"] for k, v in ax.items()])


def _out_dir(run_dir: str | Path | None) -> Path:
    return Path(run_dir or Path("outputs") / datetime.datetime.now().strftime(
        "%Y-%m-%d/%H-%M-%S"))


def run_sweep(overrides: list[str], out_dir: str | Path | None = None, progress: bool = False
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a sweep as the command line does; returns (results, summary) DataFrames and writes
    them, with the resolved config, recorded trajectories and a log, to the output directory
    (``out_dir``, else ``hydra.run.dir=``, else ``outputs/DATE/TIME``)."""
    plan = parse(overrides)
    out = _out_dir(out_dir or plan.run_dir)
    out.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out / "sweep.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    log.addHandler(handler)
    try:
        return _run(plan, out, progress)
    finally:
        log.removeHandler(handler)
        handler.close()


def _build_grid(plan: Plan):
    points = plan.points()
    cfgs = [config.compose(plan.fixed + [f"{k}={v}" for k, v in pt.items()]) for pt in points]
    built = [config.build(c) for c in cfgs]
    n_steps = max(s.n_steps for _, s in built)
    shapes = {dataclasses.replace(s, n_steps=n_steps) for _, s in built}
    if len(shapes) > 1:
        raise SystemExit("sweep: the grid changes shape-setting keys (sim.*); run those values "
                         "as separate sweeps")
    params = jax.tree.map(jnp.asarray, batch.stack([p for p, _ in built]))
    return points, cfgs, params, shapes.pop()


class Runner:
    """One jitted program per (static, record) and chunk size, for a chunk of (grid index,
    trial index) pairs split evenly across the local devices. Counts its compilations.

    Each device runs the same single-device program on its share, compiled once per device,
    rather than one SPMD program partitioned across devices: XLA's CPU code for a partitioned
    program rounds some operations differently, and a trial's result must not depend on the
    device count.
    """

    def __init__(self, static: rollout.Static, seed: int, record: bool):
        self.traces = 0
        self.devices = jax.local_devices()
        self.n_devices = len(self.devices)

        def run(params_grid, grid_idx, trial_idx):
            self.traces += 1  # Python runs this line only while tracing
            params = jax.tree.map(lambda x: x[grid_idx], params_grid)
            res, _, rec = batch.simulate(params, batch.trial_keys(seed, trial_idx), static,
                                         record)
            return res, rec

        self._run = jax.jit(run)
        self._compiled: dict[int, list] = {}
        self._grids: dict[int, list] = {}

    def compile(self, params_grid, size: int) -> float:
        """Compile the program for chunks of ``size`` on every device; returns the seconds
        it took (the devices compile in parallel threads)."""
        t0 = time.perf_counter()
        per = size // self.n_devices
        grids = [jax.device_put(params_grid, d) for d in self.devices]

        def one(i):
            spec = jax.ShapeDtypeStruct((per,), np.int32,
                                        sharding=jax.sharding.SingleDeviceSharding(
                                            self.devices[i]))
            return self._run.lower(grids[i], spec, spec).compile()

        with concurrent.futures.ThreadPoolExecutor(self.n_devices) as pool:
            self._compiled[size] = list(pool.map(one, range(self.n_devices)))
        self._grids[size] = grids
        return time.perf_counter() - t0

    def chunk_size(self, requested: int, n_total: int) -> int:
        per = LANES * self.n_devices
        return per * max(1, -(-min(requested, n_total) // per))

    def __call__(self, params_grid, grid_idx: np.ndarray, trial_idx: np.ndarray, size: int):
        if size not in self._compiled:
            self.compile(params_grid, size)
        pad = size - len(grid_idx)
        gi, ti = (np.pad(a, (0, pad), mode="edge").astype(np.int32)
                  for a in (grid_idx, trial_idx))
        per = size // self.n_devices
        outs = []  # dispatch every device first (asynchronous), then collect
        for i, d in enumerate(self.devices):
            sl = slice(i * per, (i + 1) * per)
            outs.append(self._compiled[size][i](self._grids[size][i],
                                                jax.device_put(gi[sl], d),
                                                jax.device_put(ti[sl], d)))
        res, rec = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *outs)
        n = len(grid_idx)
        return ({k: v[:n] for k, v in res.items()},
                None if rec is None else jax.tree.map(lambda x: x[:n], rec))


def _progress(done: int, total: int, t0: float) -> None:
    eta = (time.perf_counter() - t0) / done * (total - done)
    bar = "#" * int(30 * done / total)
    print(f"\r[{bar:<30}] chunk {done}/{total}  ETA {eta:6.1f} s", end="", file=sys.stderr,
          flush=True)


def _run(plan: Plan, out: Path, progress: bool):
    points, cfgs, params_grid, static = _build_grid(plan)
    cfg0 = cfgs[0]
    trials, seed = int(cfg0.trials), int(cfg0.seed)
    n_total = len(points) * trials
    runner = Runner(static, seed, record=False)
    chunk = runner.chunk_size(int(cfg0.chunk_size), n_total)
    OmegaConf.save(cfg0, out / "config.yaml")
    (out / "sweep.yaml").write_text(yaml.safe_dump(
        {"fixed": plan.fixed, "axes": [{k: v} for k, v in plan.axes],
         "points": points, "n_steps": static.n_steps, "chunk_size": chunk,
         "devices": [str(d) for d in jax.local_devices()]}, sort_keys=False))
    log.info("sweep: %d grid point(s) x %d trials = %d trials of %d steps, %d chunk(s) of %d "
             "on %d device(s)", len(points), trials, n_total, static.n_steps,
             -(-n_total // chunk), chunk, runner.n_devices)

    flat_grid = np.repeat(np.arange(len(points)), trials)
    flat_trial = np.tile(np.arange(trials), len(points))
    parts, t0 = [], time.perf_counter()
    n_chunks = -(-n_total // chunk)
    for c in range(n_chunks):
        sl = slice(c * chunk, min((c + 1) * chunk, n_total))
        parts.append(runner(params_grid, flat_grid[sl], flat_trial[sl], chunk)[0])
        if progress:
            _progress(c + 1, n_chunks, t0)
    if progress:
        print(file=sys.stderr)
    elapsed = time.perf_counter() - t0
    log.info("sweep: batch done, %d compilation(s); %.1f s, %.3g cluster-steps/s "
             "(compilation included)", runner.traces, elapsed, n_total * static.n_steps / elapsed)

    swept = plan.swept
    columns = pd.DataFrame([{k: column_value(points[g][k]) for k in swept} for g in flat_grid])
    metrics = pd.DataFrame({k: np.concatenate([p[k] for p in parts]) for k in parts[0]})
    results = pd.concat([columns, pd.DataFrame({"grid_point": flat_grid, "trial": flat_trial,
                                                "seed": seed}), metrics], axis=1)
    summary = stats.summarize(results, ["grid_point", *swept])
    results.to_parquet(out / "results.parquet", index=False)
    summary.to_csv(out / "summary.csv", index=False)
    (out / "summary.md").write_text(summary.to_markdown(index=False, floatfmt=".4g") + "\n")
    n_rec = min(int(cfg0.record), trials)
    traces = runner.traces
    if n_rec > 0:
        traces += _record(plan, points, params_grid, static, seed, n_rec,
                          int(cfg0.record_every), out)
    log.info("sweep: %d compilation(s) in all; wrote %s", traces, out)
    if cfg0.figures:
        from analysis import figures  # the analysis package reads what a sweep writes

        written = figures.make_all(out)
        log.info("sweep: %d figure files in %s", len(written), out / "figures")
    return results, summary


def trajectories_frame(rec: rollout.Record, every: int = 1) -> pd.DataFrame:
    """Long table of recorded trials: one row per (trial, kept step), flat named columns."""
    sl = slice(None, None, every)
    n, t = rec.t_s[:, sl].shape
    cols = {"t_s": rec.t_s[:, sl].ravel(), "s": rec.s[:, sl].ravel(),
            "active": rec.active[:, sl].ravel(),
            "tracking_err_m": rec.tracking_err_m[:, sl].ravel()}
    for i in range(5):
        for j, name in enumerate(("x", "y", "theta")):
            unit = "rad" if name == "theta" else "m"
            cols[f"{name}{i + 1}_{unit}"] = rec.pose[:, sl, i, j].ravel()
        cols[f"z{i + 1}"] = rec.z[:, sl, i].ravel()
    for j, name in enumerate(("dz24", "dz35", "dz23", "dz45")):
        cols[name] = rec.diff[:, sl, j].ravel()
    names = ["x_c_m", "y_c_m", "theta_c_rad", "d2_m", "d3_m", "d4_m", "d5_m", "beta3_rad",
             "beta4_rad", "beta5_rad", "phi1_rad", "phi2_rad", "phi3_rad", "phi4_rad",
             "phi5_rad"]
    for j, name in enumerate(names):
        cols[name] = rec.C[:, sl, j].ravel()
    for j, name in enumerate(("v_long_m_s", "v_lat_m_s", "omega_rad_s")):
        cols[f"cmd_{name}"] = rec.v_cluster[:, sl, j].ravel()
    frame = pd.DataFrame(cols)
    frame.insert(0, "row", np.repeat(np.arange(n), t))
    return frame


def _record(plan, points, params_grid, static, seed, n_rec, every, out: Path) -> int:
    """Re-run the first ``n_rec`` trials of every grid point with per-step records; returns
    the number of compilations this took."""
    runner = Runner(static, seed, record=True)
    gi = np.repeat(np.arange(len(points)), n_rec)
    ti = np.tile(np.arange(n_rec), len(points))
    _, rec = runner(params_grid, gi, ti, runner.chunk_size(len(gi), len(gi)))
    frame = trajectories_frame(rec, every)
    keys = pd.DataFrame([{**{k: column_value(points[g][k]) for k in plan.swept},
                          "grid_point": g, "trial": t} for g, t in zip(gi, ti, strict=True)])
    frame = keys.iloc[frame.pop("row")].reset_index(drop=True).join(frame)
    frame.to_parquet(out / "trajectories.parquet", index=False)
    log.info("sweep: recorded %d trial(s) per grid point in trajectories.parquet", n_rec)
    return runner.traces


def use_all_cpu_cores() -> None:
    """On a CPU, give JAX one host device per core (so chunks shard across cores), unless
    XLA_FLAGS already says otherwise. Takes effect only before JAX starts its backend."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}").strip()


def main(argv: list[str] | None = None) -> None:
    use_all_cpu_cores()
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    argv = sys.argv[1:] if argv is None else argv
    plan = parse(argv)
    out = _out_dir(plan.run_dir)
    _, summary = run_sweep(argv, out_dir=out, progress=True)
    show = [*plan.swept, "n", "success_rate", "success_lo", "success_hi",
            "tracking_rms_mean_m", "tracking_rms_median_m", "tracking_rms_p95_m",
            "t_acquire_median_s", "n_excluded"]
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(summary[show].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(out / "summary.csv")


if __name__ == "__main__":
    main()
