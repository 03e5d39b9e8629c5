"""The engine's array layout: each trial's arrays with the batch axes last.

A trial's quantities keep their documented shapes (poses (n, 3), a cluster vector (15,), a
field's coefficients (4,)); a batch of trials appends its axes at the end, so poses are
(n, 3, B) and a per-trial scalar is (B,). Every operation of the step then runs along a
long, contiguous last axis, which XLA's CPU code vectorises; with the batch first, the short
trailing axes ((..., 5, 3), (..., 15), (..., 5, 64)) made it close to scalar code.

The model's functions are written for this layout: they index a trial's structure from the
front (``R[:, 0]``, ``z[1]``, reductions over ``axis=0``) and let per-trial values broadcast
against per-robot ones by NumPy's trailing alignment ((B,) against (n, B)). Written so, one
function serves a single trial (no batch axes) and any batch alike. The few public
functions documented with leading batch axes ((..., 5, 3)) move those axes to the end and
back (``view``); for a single trial that is no work at all.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def to_lanes(tree, n_batch: int = 1):
    """Move ``n_batch`` leading (batch) axes of every leaf to the end."""

    def move(x):
        return jnp.moveaxis(x, tuple(range(n_batch)), tuple(range(-n_batch, 0)))

    return jax.tree.map(move, tree)


def from_lanes(tree, n_batch: int = 1):
    """Inverse of ``to_lanes``: the last ``n_batch`` axes of every leaf to the front."""

    def move(x):
        return jnp.moveaxis(x, tuple(range(-n_batch, 0)), tuple(range(n_batch)))

    return jax.tree.map(move, tree)


def view(*struct_ndims: int, out_ndim: int = 0):
    """Decorator: a function of the lanes layout as one of leading batch axes.

    ``struct_ndims[i]`` is the trial's own rank of array argument i (2 for poses (n, 3)),
    ``out_ndim`` that of the output. An argument of exactly its own rank (one trial) is not
    moved at all.
    """

    def wrap(fn):
        @functools.wraps(fn)
        def viewed(*arrays):
            arrays = [jnp.asarray(a) for a in arrays]
            out = fn(*(to_lanes(a, a.ndim - k) for a, k in zip(arrays, struct_ndims, strict=True)))
            return from_lanes(out, out.ndim - out_ndim)

        return viewed

    return wrap


def spread(a: jax.Array, n_inner: int) -> jax.Array:
    """A structure vector (K, *batch) as (K, 1 x n_inner, *batch): it then broadcasts against
    arrays of ``n_inner`` more structure axes (robots) before the batch."""
    return a.reshape(a.shape[:1] + (1,) * n_inner + a.shape[1:])


def select(table: jax.Array, index: jax.Array) -> jax.Array:
    """``table[index]`` per lane: ``table`` (K, *rest), ``index`` int (*rest') broadcasting
    against ``rest``. A select over the K rows (K is small: slots of a queue, legs of a
    mission) rather than a gather, which needs the batch axes' positions."""
    out = table[0]
    for k in range(1, table.shape[0]):
        out = jnp.where(index == k, table[k], out)
    return out


def keyed(fn, key: jax.Array, *args):
    """``fn(key, *args)`` for each lane of a batch of keys (``key`` of the batch's shape,
    ``args`` with the same trailing batch axes): random draws need one key each. Outputs
    get the batch axes last."""
    return per_lane(fn, key.ndim)(key, *args)


def reduce_trial(fn, x: jax.Array, n_batch: int) -> jax.Array:
    """``fn(x, axis=...)`` over a trial's own axes of ``x``, keeping its ``n_batch`` batch
    axes."""
    return fn(x, axis=tuple(range(x.ndim - n_batch))) if x.ndim > n_batch else x


def per_lane(fn, n_batch: int):
    """``fn`` of one lane mapped over ``n_batch`` trailing batch axes of every argument (for
    the rare operation that needs them apart, as a gather from each lane's own table)."""
    for _ in range(n_batch):
        fn = jax.vmap(fn, in_axes=-1, out_axes=-1)
    return fn
