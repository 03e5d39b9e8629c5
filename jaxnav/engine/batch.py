"""Batches of trials: one compiled, ``vmap``-ped program over parameters and keys alike."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.engine.config import ConfigError
from jaxnav.model import field, lanes, rollout
from jaxnav.model.rollout import Params, Static


def stack(trees: list) -> Params:
    """Stack pytrees with equal structure along a new leading (batch) axis.

    Args:
        trees: the pytrees (``Params`` as a rule), all of one structure and leaf shapes.

    Returns:
        One pytree of that structure whose leaves are NumPy arrays (len(trees), ...).
    """
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def every_law(built: list[tuple[Params, Static]]) -> list[tuple[Params, Static]]:
    """The points with the parameters of every user's law of the grid in each point's
    ``Params.law`` (zeros at a point that runs another law, which never reads them), so
    that points of several laws stack.

    Args:
        built: each grid point's (Params, Static), as ``jaxnav.engine.config.build``
            builds them.

    Returns:
        ``built`` with every point's ``Params.law`` holding every law's parameters;
            ``built`` itself when no point runs a user's law.

    Raises:
        ConfigError: when two points of one law give its parameters different shapes.
    """
    laws: dict[str, dict] = {}
    for p, _ in built:
        for name, own in (p.law or {}).items():
            first = laws.setdefault(name, own)
            shapes = [jax.tree.map(np.shape, t) for t in (first, own)]
            if shapes[0] != shapes[1]:
                raise ConfigError(
                    f"sweep: the grid changes the shapes of controller.params of law {name} "
                    f"({shapes[0]} and {shapes[1]}); run those values as separate sweeps"
                )
    if not laws:
        return built
    return [
        (
            p._replace(
                law={
                    n: (p.law or {}).get(n, jax.tree.map(np.zeros_like, own))
                    for n, own in laws.items()
                }
            ),
            s,
        )
        for p, s in built
    ]


def stack_grid(built: list[tuple[Params, Static]]) -> tuple[Params, Static]:
    """One program for grid points built apart: their Params stacked along a grid axis
    (fields padded to common shapes, every user's law's parameters at every point) and the
    Static that serves them all (the longest trial, the plane laws, the testbed effects and
    the mixed starts if any point needs them; the points' law if they share one, else None,
    and the first point's speed-limit rule, metrics' poses, uplink and stop at the goal:
    then ``programs`` gives each point its own; ``PROGRAM_KINDS``).

    Args:
        built: each grid point's (Params, Static), as ``jaxnav.engine.config.build``
            builds them.

    Returns:
        The Params with JAX array leaves (n_points, ...), and the common Static.

    Raises:
        ConfigError: when the points differ in a shape-setting key: the number of a
            mission's legs (``scenario.then``), ``sim.*`` or ``scenario.formation``, or the
            shapes of a user's law's parameters (``every_law``).
    """
    if len({p.scenario.later_legs.primitive.shape for p, _ in built}) > 1:
        raise ConfigError(
            "sweep: the grid changes the number of a mission's legs "
            "(scenario.then); run those values as separate sweeps"
        )
    common: dict[str, Any] = dict(
        n_steps=max(s.n_steps for _, s in built),
        **{k: combine([getattr(s, k) for _, s in built]) for k, combine in PROGRAM_KINDS.items()},
    )
    built = every_law(built)
    shapes = {dataclasses.replace(s, **common) for _, s in built}
    if len(shapes) > 1:
        raise ConfigError(
            "sweep: the grid changes shape-setting keys (sim.*, "
            "scenario.formation); run those values as separate sweeps"
        )
    fields = field.pad_to_common([p.field for p, _ in built])
    params = jax.tree.map(
        jnp.asarray, stack([p._replace(field=f) for (p, _), f in zip(built, fields, strict=True)])
    )
    return params, shapes.pop()


def _first(values: list) -> Any:
    return values[0]


def _shared(values: list) -> Any:
    distinct = set(values)
    return distinct.pop() if len(distinct) == 1 else None


# The Static fields whose values trace different code in one grid's points: each distinct
# combination is a program of its own (``programs``), the law last. Each with how
# ``stack_grid`` makes the grid's common value of the points' values: the code if any point
# needs it, the first point's (``programs`` gives each point its own), or the points' law
# if they share one.
PROGRAM_KINDS: dict[str, Callable[[list], Any]] = {
    "plane_laws": any,
    "testbed": any,
    "mixed_starts": any,
    "saturation": _first,
    "metric_poses": _first,
    "uplink": _first,
    "stop_at_goal": _first,
    "law": _shared,
}


def programs(built: list[tuple[Params, Static]], static: Static) -> tuple[list[Static], np.ndarray]:
    """The programs that run a grid's points, and the program of each point: points that
    trace the same code (``PROGRAM_KINDS``: the plane laws, the testbed's effects, the mixed
    starts, the speed-limit rule, the metrics' poses, the uplink, whether a trial stops at
    its goal, the law) share one, with
    ``static``'s (the grid's common) number of steps. A point's rows then never depend on
    the rest of the grid: a point without the testbed's effects runs the program a sweep of
    it alone runs (XLA fuses a program that also traces the effects differently, and its
    last bits differ).

    Args:
        built: each grid point's (Params, Static), as ``jaxnav.engine.config.build``
            builds them.
        static: the grid's common Static (``stack_grid``'s).

    Returns:
        The distinct programs' Statics, in a fixed order, and (n_points,) int32 the index
            into them of each point's program.
    """
    kinds = [tuple(getattr(s, name) for name in PROGRAM_KINDS) for _, s in built]
    distinct = sorted(set(kinds), key=lambda k: (*k[:-1], k[-1].name if k[-1] else ""))
    statics = [
        dataclasses.replace(static, **dict(zip(PROGRAM_KINDS, k, strict=True))) for k in distinct
    ]
    return statics, np.array([distinct.index(k) for k in kinds], np.int32)


def broadcast(params: Params, n: int) -> Params:
    """Repeat one parameter set ``n`` times along a new leading axis.

    Args:
        params: one trial's parameters (no batch axis).
        n: the batch size.

    Returns:
        The parameters with NumPy leaves (n, ...), read-only broadcast views of one copy.
    """
    return jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)), params)


def trial_keys(seed: int | jax.Array, trials: np.ndarray | jax.Array) -> jax.Array:
    """Key of each trial index: ``fold_in(key(seed), trial)``, the same at every grid point
    (common random numbers), whatever the batch it runs in.

    Args:
        seed: the sweep's seed (a Python int or a () uint32 array: the same keys).
        trials: (B,) trial indices (as uint32).

    Returns:
        (B,) typed PRNG keys, one per trial index.
    """
    base = jax.random.key(seed)
    return jax.vmap(lambda t: jax.random.fold_in(base, t))(jnp.asarray(trials, jnp.uint32))


@functools.partial(jax.jit, static_argnames=("static", "record"))
def simulate(
    params: Params, keys: jax.Array, static: Static, record: bool = False
) -> tuple[dict[str, jax.Array], rollout.State, rollout.Record | None]:
    """Run a batch of trials: ``params`` and ``keys`` carry a leading batch axis.

    Each trial starts from its own ``jaxnav.rollout.init``; then the whole batch steps as
    one, in the lanes layout (``jaxnav.lanes``: the batch axis last, where XLA's CPU code
    vectorises it), and the outputs come back with the batch first.

    Args:
        params: the trials' parameters, every leaf with a leading batch axis (B, ...).
        keys: (B,) the trials' keys (``trial_keys``).
        static: the shape-setting configuration they share (static under ``jax.jit``: a
            new one compiles again).
        record: whether to record every step (static under ``jax.jit``).

    Returns:
        The per-trial results, a dict of (B,) metrics (``jaxnav.rollout.results``); the
            batched final State; and the batched per-step Record (B, n_steps, ...) if
            ``record``, else None.
    """
    start = jax.vmap(lambda p, k: rollout.init(p, k, static))(params, keys)
    noise_keys = jax.vmap(lambda k: rollout.split_key(k).noise)(keys)
    lane_params, lane_start = lanes.to_lanes((params, start))
    final, rec = rollout.rollout_from(lane_params, lane_start, noise_keys, static, record)
    res = rollout.results(lane_params, final, static)
    return lanes.from_lanes(res), lanes.from_lanes(final), lanes.from_lanes(rec)
