"""Batches of trials: one compiled, ``vmap``-ped program over parameters and keys alike."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import rollout
from jaxnav.rollout import Params, Static


def stack(trees: list) -> Params:
    """Stack pytrees with equal structure along a new leading (batch) axis."""
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def broadcast(params: Params, n: int) -> Params:
    """Repeat one parameter set ``n`` times along a new leading axis."""
    return jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)), params)


def trial_keys(seed: int, trials: np.ndarray | jax.Array) -> jax.Array:
    """Key of each trial index: ``fold_in(key(seed), trial)``, the same at every grid point
    (common random numbers), whatever the batch it runs in."""
    base = jax.random.key(seed)
    return jax.vmap(lambda t: jax.random.fold_in(base, t))(jnp.asarray(trials, jnp.uint32))


@functools.partial(jax.jit, static_argnames=("static", "record"))
def simulate(params: Params, keys: jax.Array, static: Static, record: bool = False):
    """Run a batch of trials: ``params`` and ``keys`` carry a leading batch axis.

    Returns:
        results: dict of (B,) per-trial metrics; final: batched final State;
        records: batched per-step Record (B, n_steps, ...) if ``record``, else None.
    """
    final, rec = jax.vmap(lambda p, k: rollout.rollout(p, k, static, record))(params, keys)
    return jax.vmap(lambda p, st: rollout.results(p, st, static))(params, final), final, rec
