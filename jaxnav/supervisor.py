"""State machine (Section II-D, eqs. 6-7): is the cluster straddling its feature?

Ridge criterion (d = +1): z1 > z2 and z1 > z3. Trench criterion (d = -1): z1 < z2 and
z1 < z3. Both read ``d (z1 - z_i) > margin`` for i = 2, 3, with the margin of footnote 2
against noise. ``s = 1`` when the criterion holds, else ``s_off`` (-1 in the paper: back up
the surface until the feature is re-acquired; 0: halt).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def criterion(z: jax.Array, direction: jax.Array, margin: jax.Array) -> jax.Array:
    """Eqs. 6-7 for readings ``z`` (..., 5) of robots 1..5; True when straddling."""
    a = direction * (z[..., 0] - z[..., 1])
    b = direction * (z[..., 0] - z[..., 2])
    return (a > margin) & (b > margin)


def next_state(z: jax.Array, direction: jax.Array, margin: jax.Array,
               s_off: jax.Array) -> jax.Array:
    """Controller state s (...,): 1 on the feature, ``s_off`` otherwise."""
    return jnp.where(criterion(z, direction, margin), 1.0, s_off)
