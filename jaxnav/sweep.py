"""The main job: ``python -m jaxnav.sweep [overrides]``.

Every override is Hydra's syntax; a comma list (``cluster_size=0.5,0.7,0.8``), a range
(``noise.latency_s=range(0,0.5,0.1)``) or a group choice list (``scenario=exp1,exp4``) makes a
sweep axis, and all axes together form a Cartesian grid. ``sweep=NAME`` adds the overrides of
``sweeps/NAME.yaml``. The whole grid times ``trials`` runs as one compiled program: grid points
and trials flattened into one batch axis, in fixed-size chunks (the last one padded).

Trial k's key is ``fold_in(key(seed), k)`` at every grid point (common random numbers).
"""

from __future__ import annotations

import datetime
import itertools
import logging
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
LANES = 32
RUNNER_KEYS = {"trials": 1000, "chunk_size": 2048, "record": 0, "sweep": None}
log = logging.getLogger("jaxnav.sweep")


def _named_sweep(name: str) -> list[str]:
    path = SWEEPS_DIR / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml"))
        raise SystemExit(f"sweep={name!r}: no such sweep; known sweeps: {', '.join(known)}")
    return list(yaml.safe_load(path.read_text())["overrides"])


def parse(argv: list[str]) -> tuple[dict, list[str], list[tuple[str, list[str]]], str | None]:
    """Split command-line overrides into runner options, fixed overrides and sweep axes.

    Returns:
        runner: trials, chunk_size, record, sweep; fixed: overrides for every grid point;
        axes: (key, values) per swept key, in command-line order; run_dir: hydra.run.dir.
    """
    runner = dict(RUNNER_KEYS)
    argv = list(argv)
    for a in argv:
        if a.startswith("sweep="):
            runner["sweep"] = a.split("=", 1)[1]
            argv = _named_sweep(runner["sweep"]) + [x for x in argv if x != a]
    fixed, axes, run_dir = [], [], None
    for ov in OverridesParser.create().parse_overrides(argv):
        key = ov.key_or_group
        values = (list(ov.sweep_string_iterator()) if ov.is_sweep_override()
                  else [ov.get_value_element_as_str()])
        if key in ("hydra.run.dir", "hydra.sweep.dir"):
            run_dir = values[0]
        elif key in RUNNER_KEYS and key != "sweep":
            runner[key] = int(values[0])
        elif len(values) > 1:
            axes.append((key, values))
        else:
            fixed.append(f"{key}={values[0]}")
    return runner, fixed, axes, run_dir


def grid(axes: list[tuple[str, list[str]]]) -> list[dict[str, str]]:
    """Cartesian product of the sweep axes, one dict of key -> value string per grid point."""
    keys = [k for k, _ in axes]
    return [dict(zip(keys, combo, strict=True)) for combo in
            itertools.product(*(v for _, v in axes))]


def _column_value(v: str):
    try:
        return float(v)
    except ValueError:
        return v


def run_sweep(overrides: list[str], out_dir: str | Path | None = None, progress: bool = False
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a sweep as the command line does; returns (results, summary) DataFrames."""
    runner, fixed, axes, run_dir = parse(overrides)
    out = Path(out_dir or run_dir or Path("outputs") / datetime.datetime.now().strftime(
        "%Y-%m-%d/%H-%M-%S"))
    out.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out / "sweep.log")
    log.addHandler(handler)
    try:
        return _run(runner, fixed, axes, out, progress)
    finally:
        log.removeHandler(handler)


def _run(runner, fixed, axes, out: Path, progress: bool):
    points = grid(axes)
    cfgs = [config.compose(fixed + [f"{k}={v}" for k, v in pt.items()]) for pt in points]
    built = [config.build(c) for c in cfgs]
    statics = {s for _, s in built}
    n_steps = max(s.n_steps for s in statics)
    static = rollout.Static(**{**built[0][1].__dict__, "n_steps": n_steps})
    if {s.__class__(**{**s.__dict__, "n_steps": n_steps}) for s in statics} != {static}:
        raise SystemExit("sweep: the grid changes shape-setting keys (sim.*); sweep them in "
                         "separate runs")
    params_grid = jax.tree.map(jnp.asarray, batch.stack([p for p, _ in built]))
    trials, chunk, seed = runner["trials"], runner["chunk_size"], int(cfgs[0].seed)
    n_total = len(points) * trials
    # Chunks are whole multiples of LANES trials: XLA's CPU code for other batch widths can
    # round differently, and a trial's result must not depend on the chunk it ran in.
    chunk = LANES * max(1, -(-min(chunk, n_total) // LANES))
    OmegaConf.save(cfgs[0], out / "config.yaml")
    (out / "sweep.yaml").write_text(yaml.safe_dump(
        {"fixed": fixed, "axes": {k: v for k, v in axes}, **runner, "seed": seed,
         "n_steps": n_steps}))
    log.info("sweep: %d grid points x %d trials = %d trials, chunks of %d", len(points),
             trials, n_total, chunk)

    traces = []

    @jax.jit
    def run_chunk(params_grid, grid_idx, trial_idx):
        traces.append(1)  # runs only while tracing: counts compilations
        params = jax.tree.map(lambda x: x[grid_idx], params_grid)
        res, _, _ = batch.simulate(params, batch.trial_keys(seed, trial_idx), static)
        return res

    flat_grid = np.repeat(np.arange(len(points)), trials)
    flat_trial = np.tile(np.arange(trials), len(points))
    parts, t0 = [], time.perf_counter()
    n_chunks = -(-n_total // chunk)
    for c in range(n_chunks):
        sl = slice(c * chunk, min((c + 1) * chunk, n_total))
        gi, ti = flat_grid[sl], flat_trial[sl]
        pad = chunk - len(gi)
        res = run_chunk(params_grid, np.pad(gi, (0, pad), mode="edge"),
                        np.pad(ti, (0, pad), mode="edge"))
        parts.append({k: np.asarray(v)[: len(gi)] for k, v in res.items()})
        if progress:
            done = c + 1
            eta = (time.perf_counter() - t0) / done * (n_chunks - done)
            bar = "#" * int(30 * done / n_chunks)
            print(f"\r[{bar:<30}] chunk {done}/{n_chunks}  ETA {eta:5.1f} s", end="",
                  file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    elapsed = time.perf_counter() - t0
    log.info("sweep: %d compilation(s), %.1f s, %.0f cluster-steps/s", len(traces), elapsed,
             n_total * n_steps / elapsed)

    results = pd.DataFrame({k: np.concatenate([p[k] for p in parts]) for k in parts[0]})
    swept = [k for k, _ in axes]
    cols = pd.DataFrame([{k: _column_value(points[g][k]) for k in swept} for g in flat_grid])
    results = pd.concat([cols, pd.DataFrame({"trial": flat_trial, "seed": seed}), results],
                        axis=1)
    summary = stats.summarize(results, swept)
    results.to_parquet(out / "results.parquet", index=False)
    summary.to_csv(out / "summary.csv", index=False)
    (out / "summary.md").write_text(summary.to_markdown(index=False, floatfmt=".4g"))
    return results, summary


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(message)s")
    argv = sys.argv[1:] if argv is None else argv
    runner, fixed, axes, run_dir = parse(argv)
    out = Path(run_dir or Path("outputs") / datetime.datetime.now().strftime(
        "%Y-%m-%d/%H-%M-%S"))
    _, summary = run_sweep(argv, out_dir=out, progress=True)
    show = [c for c in summary.columns if c in {k for k, _ in axes}] + [
        "n", "success_rate", "success_lo", "success_hi", "tracking_rms_mean_m",
        "tracking_rms_median_m", "tracking_rms_p95_m", "t_acquire_median_s", "n_excluded"]
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(summary[show].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(out / "summary.csv")


if __name__ == "__main__":
    main()
