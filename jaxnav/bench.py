"""The benchmark: ``python -m jaxnav.bench [--json FILE] [--batches ...] [--steps N] [--ops]
[--layers BATCH]``.

Runs the engine on the default scenario (exp 4, the paper's effects, 120 s at 10 Hz, robots at
their normal rate) at several batch sizes, sharded across all local devices as a sweep runs,
and prints for each: cluster-steps per second after compilation (one cluster-step is one 10 Hz
step of one five-robot trial, everything included), compile time and peak memory. Then the
same model as a plain NumPy loop over trials and steps (``jaxnav.numpy_loop``) on a few
trials, and the ratio. ``--ops`` adds the per-element cost of the XLA functions the step
leans on, next to the forms in ``jaxnav.angles``; ``--layers BATCH`` the time of each
layer's function alone in a servo step (the profile of where the time goes).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from jaxnav.model.rollout import Params, Static


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB


def _device_peak_mb(jax) -> float | None:
    stats = [d.memory_stats() for d in jax.local_devices()]
    peaks = [s.get("peak_bytes_in_use") for s in stats if s]
    return sum(peaks) / 2**20 if peaks and all(p is not None for p in peaks) else None


def engine(batches: list[int], n_steps: int | None, overrides: list[str]) -> dict:
    """Cluster-steps/s, compile time and peak memory of the engine at each batch size.

    Each size runs as one chunk of the sweep's runner (no records), compiled, run once to
    warm up, then timed on a second run; one line per size is printed.

    Args:
        batches: the batch sizes [trials]; each is rounded up to a whole number of lanes
            (``LANES`` x the local devices), as a sweep's chunk is.
        n_steps: servo steps per trial; None: the scenario's (120 s at 10 Hz by default).
        overrides: Hydra overrides of the simulated configuration.

    Returns:
        ``rows`` (rounded batch size -> ``cluster_steps_per_s``, ``run_s`` [s],
        ``compile_s`` [s], ``peak_rss_mb`` [MB] the process's peak so far,
        ``device_peak_mb`` [MB] summed over the devices, None where they do not report it),
        ``n_steps``, and the ``params`` and ``static`` that ran.
    """
    import jax

    from jaxnav.engine import batch, config
    from jaxnav.engine.runner import Runner

    cfg = config.compose(overrides)
    params, static = config.build(cfg)
    if n_steps is not None:
        import dataclasses

        static = dataclasses.replace(static, n_steps=n_steps)
    grid = jax.tree.map(jax.numpy.asarray, batch.stack([params]))
    rows = {}
    for b in batches:
        runner = Runner(static, seed=0, record=False, params_grid=grid)
        size = runner.chunk_size(b, b)
        gi, ti = np.zeros(size, np.int32), np.arange(size)
        compile_s = runner.compile(size)
        runner(gi, ti, size)  # warm: first run after compilation
        t0 = time.perf_counter()
        runner(gi, ti, size)
        run_s = time.perf_counter() - t0
        rows[size] = dict(
            cluster_steps_per_s=size * static.n_steps / run_s,
            run_s=run_s,
            compile_s=compile_s,
            peak_rss_mb=_peak_rss_mb(),
            device_peak_mb=_device_peak_mb(jax),
        )
        print(
            f"  batch {size:6d}: {rows[size]['cluster_steps_per_s']:10.4g} cluster-steps/s  "
            f"({run_s:.2f} s run, {compile_s:.2f} s compile, peak RSS "
            f"{rows[size]['peak_rss_mb']:.0f} MB)",
            flush=True,
        )
    return dict(rows=rows, n_steps=static.n_steps, params=params, static=static)


def numpy_baseline(params: Params, static: Static, n_trials: int, n_steps: int) -> float:
    """Cluster-steps/s of the plain NumPy loop on ``n_trials`` trials of ``n_steps`` steps.

    The trials start where the engine's trials 0, 1, ... of seed 0 start; only the loop is
    timed, not the conversion of their parameters and start states.

    Args:
        params: the configuration's parameters (``jaxnav.config.build``; the paper's fields
            only, which the NumPy loop has).
        static: its static settings.
        n_trials: trials to run, one after another.
        n_steps: servo steps per trial.

    Returns:
        Cluster-steps per second [1/s].
    """
    import jax

    from jaxnav import numpy_loop
    from jaxnav.engine import batch
    from jaxnav.model import rollout

    keys = batch.trial_keys(0, np.arange(n_trials))
    np_params = numpy_loop.params_from(params, static)
    starts = [(np_params, numpy_loop.state_from(rollout.init(params, k, static))) for k in keys]
    jax.block_until_ready(keys)
    t0 = time.perf_counter()
    numpy_loop.run_trials(starts, n_steps, seed=0)
    return n_trials * n_steps / (time.perf_counter() - t0)


def ops(n: int = 1 << 16, reps: int = 200) -> dict[str, float]:
    """ns per element of single XLA operations on a length-n float32 vector, kept in cache
    (each repeated ``reps`` times inside one compiled loop), next to ``jaxnav.angles``'s
    forms; one line per operation is printed.

    Args:
        n: the vector's length [elements].
        reps: applications of the operation per timed call.

    Returns:
        Operation name -> ns per element, of one timed call after a warm-up.
    """
    import jax
    import jax.numpy as jnp

    from jaxnav.model import angles

    x = jax.random.uniform(jax.random.key(0), (n,), minval=0.1, maxval=0.9)
    cases = {
        "multiply-add": lambda v: v * 1.0001 + 1e-4,
        "exp": jnp.exp,
        "sin": jnp.sin,
        "cos": jnp.cos,
        "arctan2 (XLA)": lambda v: jnp.arctan2(v, 1.0 - v),
        "atan2 (jaxnav.angles)": lambda v: angles.atan2(v, 1.0 - v),
        "wrap via arctan2(sin, cos)": lambda v: jnp.arctan2(jnp.sin(v), jnp.cos(v)),
        "wrap (jaxnav.angles)": angles.wrap,
        "threefry uniform": lambda v: v + jax.random.uniform(jax.random.key(1), v.shape),
    }
    out = {}
    for name, f in cases.items():
        loop = jax.jit(lambda v, f=f: jax.lax.fori_loop(0, reps, lambda i, y: f(y) * 0.5 + 0.25, v))
        jax.block_until_ready(loop(x))
        t0 = time.perf_counter()
        jax.block_until_ready(loop(x))
        out[name] = (time.perf_counter() - t0) / (n * reps) * 1e9
        print(f"  {name:28s} {out[name]:7.3f} ns/element", flush=True)
    return out


def layers(
    params: Params, static: Static, batch_size: int = 2048, reps: int = 30
) -> dict[str, float]:
    """ms per servo step of each layer's function alone, compiled for the first device on a batch
    of ``batch_size`` trials in the lanes layout (``jaxnav.lanes``), at the trials' start
    states; beside them the whole step. Best of five rounds of ``reps`` calls; one line per
    function is printed.

    Args:
        params: the configuration's parameters, one trial's (broadcast to the batch).
        static: its static settings.
        batch_size: trials in the batch.
        reps: calls per timed round.

    Returns:
        Function name -> ms per call (one servo step of the whole batch).
    """
    import jax
    import jax.numpy as jnp

    from jaxnav.engine import batch
    from jaxnav.model import cluster, field, lanes, network, omnidrive, rollout, sensing

    grid = jax.tree.map(jnp.asarray, batch.broadcast(params, batch_size))
    keys = batch.trial_keys(0, np.arange(batch_size))
    start = jax.jit(jax.vmap(lambda p, k: rollout.init(p, k, static)))(grid, keys)
    p, st = lanes.to_lanes((grid, start))
    # The warm-started search's hint, with or without sim.centerline_search=warm: the nearest
    # points of the poses themselves (a robot moves a fraction of a grid cell per step).
    hint = jax.jit(field.value_and_projection_at)(p.field, st.pose[:, 0], st.pose[:, 1])[2]
    st = st._replace(v_near=hint)
    noise = jax.vmap(lambda k: rollout.split_key(k).noise)(keys)
    step_key = jax.jit(lambda k, t: lanes.keyed(jax.random.fold_in, k, t))(noise, st.t)
    draws = rollout.StepDraws.of(step_key, static.cluster.n_robots, static.testbed)
    v = jnp.zeros((3, batch_size))
    # Each case gets the arrays as arguments: closed over, they would be constants that XLA
    # folds away.
    cases = {
        "whole step": lambda p, st, d, k: rollout.step(
            p, st if static.warm_search else st._replace(v_near=None), k, static
        )[0],
        "field: value and full centerline search": lambda p, st, d, k: (
            field.value_and_projection_at(p.field, st.pose[:, 0], st.pose[:, 1])
        ),
        "field: value and the step's warm-started search": lambda p, st, d, k: (
            field.value_and_projection_at(p.field, st.pose[:, 0], st.pose[:, 1], st.v_near)
        ),
        "sensing: reading (banding, grey, noise)": lambda p, st, d, k: sensing.read(
            p.field, p.noise, st.band, st.pose[:, 0], st.pose[:, :2], d.sense
        ),
        "random numbers: step key": lambda p, st, d, k: lanes.keyed(
            jax.random.fold_in, noise, st.t
        ),
        "random numbers: the step's draws": lambda p, st, d, k: rollout.StepDraws.of(
            k, static.cluster.n_robots, static.testbed
        ),
        "cluster: forward kinematics and resolved rate": lambda p, st, d, k: cluster.resolved_rate(
            static.cluster.forward(st.pose), v + st.t, p.cluster_size, p.gains, static.cluster
        ),
        "link: send and deliver": lambda p, st, d, k: network.send(
            p.noise, st.link, st.pose, st.t, static.dt_s, d.drop, d.jitter
        ),
        "robots: the substeps of a servo step": lambda p, st, d, k: omnidrive.drive(
            p.robot,
            st.pose,
            st.wheels,
            st.w_est,
            0.1 * st.pose,
            jnp.float32(static.dt_s),
            static.substeps,
        ),
    }
    args = (p, st, draws, step_key)
    out = {}
    for name, fn in cases.items():
        f = jax.jit(fn)
        jax.block_until_ready(f(*args))
        best = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(reps):
                res = f(*args)
            jax.block_until_ready(res)
            best = min(best, (time.perf_counter() - t0) / reps)
        out[name] = best * 1e3
        print(f"  {name:40s} {out[name]:7.3f} ms", flush=True)
    return out


def _positive(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text}: must be a positive integer")
    return value


def main(argv: list[str] | None = None) -> dict:
    """``python -m jaxnav.bench``: the engine at each ``--batches`` size, the NumPy loop (for
    the paper's fields only) and their ratio, then ``--layers`` and ``--ops`` if asked; the
    report is printed as it goes and written with ``--json FILE``.

    Args:
        argv: the command line after the program's name; None: ``sys.argv[1:]``.

    Returns:
        The report: ``cluster_steps_per_s``, ``compile_s_per_batch``,
        ``peak_rss_mb_after_batch`` and ``device_peak_mb`` by batch size, the largest
        ``compile_s``, ``numpy_loop_cluster_steps_per_s`` and ``speedup_vs_numpy`` (best
        batch; None when the NumPy loop was skipped), ``peak_rss_mb``, ``n_steps``,
        ``devices``, and ``layers_ms_per_step`` / ``ops_ns_per_element`` when asked.

    Raises:
        SystemExit: with status 2 for a bad argument, and as ``jaxnav.cli.cli_errors`` says
            for bad overrides (2) or a refused write (3).
    """
    from jaxnav import cli

    parser = cli.ArgumentParser(prog="python -m jaxnav.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", metavar="FILE", help="write the figures to FILE as JSON")
    parser.add_argument("--batches", type=_positive, nargs="+", default=[256, 1024, 4096, 16384])
    parser.add_argument(
        "--steps",
        type=_positive,
        default=None,
        help="servo steps per trial (default: the scenario's 120 s)",
    )
    parser.add_argument("--numpy-trials", type=_positive, default=2)
    parser.add_argument("--numpy-steps", type=_positive, default=100)
    parser.add_argument("--ops", action="store_true", help="also time single XLA operations")
    parser.add_argument(
        "--layers",
        type=_positive,
        metavar="BATCH",
        default=None,
        help="also time each layer's function alone at this batch, one device",
    )
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the scenario")
    args = parser.parse_args(argv)

    from jaxnav.engine import runner

    runner.use_all_cpu_cores()
    import jax

    devices = [str(d) for d in jax.local_devices()]
    print(f"jaxnav.bench on {len(devices)} device(s): {', '.join(devices)}")
    print("engine (exp 4 and the paper's effects unless overridden):")
    with cli.cli_errors("jaxnav.bench"):
        eng = engine(args.batches, args.steps, args.overrides)
    best = max(r["cluster_steps_per_s"] for r in eng["rows"].values())
    if int(eng["params"].field.kind) == 0:
        print(f"NumPy loop ({args.numpy_trials} trials x {args.numpy_steps} steps):")
        np_rate = numpy_baseline(eng["params"], eng["static"], args.numpy_trials, args.numpy_steps)
        print(f"  {np_rate:10.4g} cluster-steps/s")
        print(f"engine / NumPy loop: {best / np_rate:.0f}x (best batch)")
    else:  # the NumPy loop has the paper's fields only
        np_rate = None
        print("NumPy loop: skipped (it has the paper's fields only)")
    report = {
        "cluster_steps_per_s": {str(b): r["cluster_steps_per_s"] for b, r in eng["rows"].items()},
        "numpy_loop_cluster_steps_per_s": np_rate,
        "compile_s": max(r["compile_s"] for r in eng["rows"].values()),
        "compile_s_per_batch": {str(b): r["compile_s"] for b, r in eng["rows"].items()},
        "peak_rss_mb": _peak_rss_mb(),
        "peak_rss_mb_after_batch": {str(b): r["peak_rss_mb"] for b, r in eng["rows"].items()},
        "device_peak_mb": {str(b): r["device_peak_mb"] for b, r in eng["rows"].items()},
        "n_steps": eng["n_steps"],
        "speedup_vs_numpy": best / np_rate if np_rate else None,
        "devices": devices,
    }
    if args.layers:
        print(f"each layer alone, one device, batch {args.layers} (ms per servo step):")
        report["layers_ms_per_step"] = layers(eng["params"], eng["static"], args.layers)
    if args.ops:
        print("single operations:")
        report["ops_ns_per_element"] = ops()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
        print(f"wrote {args.json}")
    return report


if __name__ == "__main__":
    main(sys.argv[1:])
