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
from typing import TYPE_CHECKING, Any, TypeAlias

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from collections.abc import Callable

# A parameter pytree's leaf (``FieldParams.h``, ``NoiseParams.latency_s``, ...): a NumPy value
# where the configuration builds it on the host, a ``jax.Array`` inside the traced step. The
# model's operations on leaves are defined for both, so to a type checker a leaf is any array.
# The robots' substeps also carry their structures (``WheelState``, ``Hardware``) as columns,
# a tuple of one array per wheel in each field.
Leaf: TypeAlias = Any


def to_lanes(tree: Any, n_batch: int = 1) -> Any:
    """Move ``n_batch`` leading (batch) axes of every leaf to the end.

    Args:
        tree: a pytree of arrays, each with at least ``n_batch`` axes.
        n_batch: leading batch axes to move.

    Returns:
        ``tree`` with each leaf's ``n_batch`` leading axes last, in their order.
    """

    def move(x):
        return jnp.moveaxis(x, tuple(range(n_batch)), tuple(range(-n_batch, 0)))

    return jax.tree.map(move, tree)


def from_lanes(tree: Any, n_batch: int = 1) -> Any:
    """Inverse of ``to_lanes``: the last ``n_batch`` axes of every leaf to the front.

    Args:
        tree: a pytree of arrays in the lanes layout, each with at least ``n_batch`` axes.
        n_batch: trailing batch axes to move.

    Returns:
        ``tree`` with each leaf's ``n_batch`` last axes first, in their order.
    """

    def move(x):
        return jnp.moveaxis(x, tuple(range(-n_batch, 0)), tuple(range(n_batch)))

    return jax.tree.map(move, tree)


def view(
    *struct_ndims: int, out_ndim: int = 0
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: a function of the lanes layout as one of leading batch axes.

    An argument of exactly its own rank (one trial) is not moved at all.

    Args:
        *struct_ndims: the trial's own rank of each array argument, in order
            (``struct_ndims[i]`` for argument i: 2 for poses (n, 3)).
        out_ndim: the trial's own rank of the output (a single array).

    Returns:
        The decorator: it turns a function of the lanes layout, called with the arrays
            positionally, into one whose arguments and output carry any batch axes first.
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
    arrays of ``n_inner`` more structure axes (robots) before the batch.

    Args:
        a: (K, *batch) the structure vector.
        n_inner: unit axes to insert after the first.

    Returns:
        (K, 1 x n_inner, *batch) the same values, reshaped.
    """
    return a.reshape(a.shape[:1] + (1,) * n_inner + a.shape[1:])


def select(table: jax.Array, index: jax.Array) -> jax.Array:
    """``table[index]`` per lane: a select over the K rows (K is small: slots of a queue, legs
    of a mission) rather than a gather, which needs the batch axes' positions.

    Args:
        table: (K, *rest) the rows to choose from.
        index: (*rest') int, the row of each lane, broadcasting against ``rest``; an index
            outside [0, K) gives row 0.

    Returns:
        The chosen rows, ``table[0]`` and ``index`` broadcast together.
    """
    out = table[0]
    for k in range(1, table.shape[0]):
        out = jnp.where(index == k, table[k], out)
    return out


def keyed(fn: Callable[..., Any], key: jax.Array, *args: Any) -> Any:
    """``fn(key, *args)`` for each lane of a batch of keys: random draws need one key each.
    Outputs get the batch axes last.

    Args:
        fn: a function of one lane, ``fn(key, *args)``.
        key: PRNG keys of the batch's shape (one per lane).
        *args: ``fn``'s other arguments (pytrees of arrays), with the same trailing batch axes.

    Returns:
        ``fn``'s outputs of every lane, the batch axes last.
    """
    return per_lane(fn, key.ndim)(key, *args)


def reduce_trial(fn: Callable[..., jax.Array], x: jax.Array, n_batch: int) -> jax.Array:
    """``fn(x, axis=...)`` over a trial's own axes of ``x``, keeping its ``n_batch`` batch
    axes.

    Args:
        fn: a reduction taking ``axis`` (``jnp.all``, ``jnp.sum``, ...).
        x: (..., *batch) an array in the lanes layout.
        n_batch: trailing batch axes of ``x``.

    Returns:
        (*batch) the reduction, or ``x`` itself when it has no axes but the batch's.
    """
    return fn(x, axis=tuple(range(x.ndim - n_batch))) if x.ndim > n_batch else x


def per_lane(fn: Callable[..., Any], n_batch: int) -> Callable[..., Any]:
    """``fn`` of one lane mapped over ``n_batch`` trailing batch axes of every argument (for
    the rare operation that needs them apart, as a gather from each lane's own table).

    Args:
        fn: a function of one lane.
        n_batch: trailing batch axes to map over (one ``jax.vmap`` each; 0 returns ``fn``).

    Returns:
        The mapped function; its outputs get the batch axes last.
    """
    for _ in range(n_batch):
        fn = jax.vmap(fn, in_axes=-1, out_axes=-1)
    return fn
