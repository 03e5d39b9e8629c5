"""Adaptive navigation (Section II-C, eqs. 3-5): bang-bang laws on the differentials.

Longitudinal differentials (z2 - z4), (z3 - z5); lateral differentials (z2 - z3), (z4 - z5).
The command is in the cluster frame: x along the formation (robot 1 -> robot 4 direction),
y towards robot 2.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class NavParams(NamedTuple):
    """AN law parameters (array leaves).

    Attributes:
        v_x, v_y: longitudinal and lateral speed setpoints [m/s].
        omega_z: rotation rate setpoint [rad/s].
        direction: d, +1 ridge descent, -1 trench ascent.
        margin: straddle criterion margin (footnote 2) [scalar units].
        s_off: s when the criterion fails, -1 (paper) or 0.
    """

    v_x: jax.Array
    v_y: jax.Array
    omega_z: jax.Array
    direction: jax.Array
    margin: jax.Array
    s_off: jax.Array


def differentials(z: jax.Array) -> jax.Array:
    """(..., 4): longitudinal (z2-z4, z3-z5), then lateral (z2-z3, z4-z5), from z (..., 5)."""
    z1, z2, z3, z4, z5 = (z[..., i] for i in range(5))
    return jnp.stack([z2 - z4, z3 - z5, z2 - z3, z4 - z5], axis=-1)


def command(p: NavParams, z: jax.Array, s: jax.Array) -> jax.Array:
    """Eqs. 3-5: cluster-frame command (..., 3) (v_long [m/s], v_lat [m/s], omega [rad/s])."""
    dz = differentials(z)
    d = p.direction
    vx = s * d * p.v_x * jnp.sign(dz[..., 0] + dz[..., 1])  # eq. 3
    vy = d * p.v_y * jnp.sign(dz[..., 2] + dz[..., 3])  # eq. 4
    wz = d * p.omega_z * jnp.sign(dz[..., 3] - dz[..., 2])  # eq. 5
    return jnp.stack([vx, vy, wz], axis=-1)
