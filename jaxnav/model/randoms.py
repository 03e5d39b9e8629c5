"""The step's random numbers: one hash per trial and step, in the lanes layout.

Every servo step needs a few dozen random numbers per trial (tracking noise on 15 pose
entries, 5 sensor readings, 10 link draws, 15 slip factors with the testbed's effects, 10
uplink draws with ``sim.uplink``).
Drawn one ``jax.random`` call at a time under ``vmap``, each call hashes, transposes and
converts its own few words. Here one Threefry-2x32 hash (the counter-based generator that
``jax.random`` uses) gives all the words a step needs, directly as (words, *batch), and
``uniform`` and ``normal`` turn them into numbers as ``jax.random.uniform`` and
``jax.random.normal`` do. Trial ``k``'s words at step ``t`` depend only on its own key and
``t``, never on the batch it runs in.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.random import threefry2x32_p


def words(key: jax.Array, n: int, first: int = 0) -> jax.Array:
    """(n, *key.shape) uint32 words under each key: Threefry-2x32 of the counters
    first..first+n-1, two words a block; with ``first=0`` this is
    ``jax.random.bits(key, (n,))`` of each key with ``jax_threefry_partitionable`` off (that
    setting's default hashes a block per word).

    The blocks pair counter i with i + n/2, so every word depends on n: words a caller may
    or may not need are drawn by a call of their own, at counters no other call uses
    (``first``), and leave the others as they are.

    Args:
        key: typed PRNG keys (``jax.random.key``), any shape (a trial's step key, or a batch
            of them).
        n: words under each key.
        first: the first counter; 0 gives ``jax.random.bits`` as above.

    Returns:
        (n, *key.shape) uint32 words.
    """
    data = jax.random.key_data(key)
    k1, k2 = data[..., 0], data[..., 1]
    half = -(-n // 2)
    count = (first + jnp.arange(2 * half, dtype=jnp.uint32)).at[n:].set(0)  # odd n: 0 pads
    count = count.reshape((2 * half,) + (1,) * key.ndim)
    shape = (half,) + key.shape
    hi, lo = threefry2x32_p.bind(
        *(jnp.broadcast_to(a, shape) for a in (k1, k2, count[:half], count[half:]))
    )
    return jnp.concatenate([hi, lo])[:n]


def uniform(bits: jax.Array, lo: float = 0.0, hi: float = 1.0) -> jax.Array:
    """Floats in [lo, hi) from uint32 words, as ``jax.random.uniform``: the top 23 bits as
    the mantissa of a float in [1, 2).

    Args:
        bits: uint32 words (``words``), any shape.
        lo: the interval's lower end (included).
        hi: the interval's upper end (excluded).

    Returns:
        float32 uniforms in [lo, hi), the shape of ``bits``.
    """
    one = jax.lax.bitcast_convert_type((bits >> 9) | np.uint32(0x3F800000), jnp.float32) - 1.0
    return jnp.maximum(lo, one * (hi - lo) + lo)


def normal(bits: jax.Array) -> jax.Array:
    """Standard normal floats from uint32 words, as ``jax.random.normal``: sqrt(2)
    erfinv(u) for u uniform in (-1, 1).

    Args:
        bits: uint32 words (``words``), any shape.

    Returns:
        float32 standard normals, the shape of ``bits``.
    """
    u = uniform(bits, float(np.nextafter(np.float32(-1.0), np.float32(0.0))), 1.0)
    return np.float32(np.sqrt(2.0)) * jax.lax.erf_inv(u)
