"""Cluster-space control of the five-robot cluster (Section II-B, Appendix A).

Cluster vector ``C`` (..., 15), in the order of Section II-B:
``(x_c, y_c, theta_c, d2, d3, d4, d5, beta3, beta4, beta5, phi1, phi2, phi3, phi4, phi5)``.
Robot poses ``R`` (..., 5, 3), rows robots 1..5, columns ``(x, y, theta)``.

Formation at beta = phi = 0, in the cluster frame with robot 1 at the origin: robot 2 at
(0, +d2), robot 3 at (0, -d3), robot 4 at (d4, +d2), robot 5 at (d5, -d3). The cluster frame's
x axis is the longitudinal (travel) direction, its y axis the lateral one, towards robot 2.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.angles import atan2, wrap

N_ROBOTS = 5
N_CLUSTER = 15
# Index slices into C.
POS = slice(0, 3)
D = slice(3, 7)
BETA = slice(7, 10)
PHI = slice(10, 15)
ANGLES = np.array([2, 7, 8, 9, 10, 11, 12, 13, 14])  # entries of C that are angles


def wrap_cluster(dC: jax.Array) -> jax.Array:
    """Wrap the angle entries of a cluster-space difference (..., 15)."""
    return dC.at[..., ANGLES].set(wrap(dC[..., ANGLES]))


def forward(R: jax.Array) -> jax.Array:
    """Forward kinematics, eqs. 8-22: robot poses (..., 5, 3) -> cluster vector (..., 15)."""
    x, y, th = R[..., 0], R[..., 1], R[..., 2]
    x1, x2, x3, x4, x5 = (x[..., i] for i in range(5))
    y1, y2, y3, y4, y5 = (y[..., i] for i in range(5))
    theta_c = atan2(x1 - x2, y2 - y1)  # eq. 10
    d2 = jnp.hypot(x2 - x1, y2 - y1)  # eq. 12
    d3 = jnp.hypot(x3 - x1, y3 - y1)  # eq. 14
    d4 = jnp.hypot(x4 - x2, y4 - y2)  # eq. 17
    d5 = jnp.hypot(x5 - x3, y5 - y3)  # eq. 20
    beta3 = wrap(atan2(x3 - x1, y1 - y3) - theta_c)  # eq. 16
    beta4 = wrap(atan2(y4 - y2, x4 - x2) - theta_c)  # eq. 19
    beta5 = wrap(atan2(y5 - y3, x5 - x3) - theta_c)  # eq. 22
    phi = wrap(th - theta_c[..., None])  # eqs. 11, 13, 15, 18, 21
    head = jnp.stack([x1, y1, theta_c, d2, d3, d4, d5, beta3, beta4, beta5], axis=-1)  # eqs. 8-9
    return jnp.concatenate([head, phi], axis=-1)


def inverse(C: jax.Array) -> jax.Array:
    """Closed-form inverse kinematics: cluster vector (..., 15) -> robot poses (..., 5, 3).

    Two serial chains of the virtual mechanism, 1 -> 2 -> 4 and 1 -> 3 -> 5 (Fig. 2).
    """
    xc, yc, tc = C[..., 0], C[..., 1], C[..., 2]
    d2, d3, d4, d5 = (C[..., 3 + i] for i in range(4))
    b3, b4, b5 = (C[..., 7 + i] for i in range(3))
    phi = C[..., PHI]
    x2, y2 = xc - d2 * jnp.sin(tc), yc + d2 * jnp.cos(tc)
    x3, y3 = xc + d3 * jnp.sin(tc + b3), yc - d3 * jnp.cos(tc + b3)
    x4, y4 = x2 + d4 * jnp.cos(tc + b4), y2 + d4 * jnp.sin(tc + b4)
    x5, y5 = x3 + d5 * jnp.cos(tc + b5), y3 + d5 * jnp.sin(tc + b5)
    xs = jnp.stack([xc, x2, x3, x4, x5], axis=-1)
    ys = jnp.stack([yc, y2, y3, y4, y5], axis=-1)
    th = wrap(tc[..., None] + phi)
    return jnp.stack([xs, ys, th], axis=-1)


def inverse_jacobian_apply(C: jax.Array, C_dot: jax.Array) -> jax.Array:
    """``J^-1(C) C_dot``: robot velocities (..., 5, 3) for cluster velocities (..., 15).

    The inverse Jacobian is the derivative of the inverse kinematics, so one forward-mode
    product replaces the 15 x 15 solve of ``J(R) R_dot = C_dot`` (eq. 2).
    """
    return jax.jvp(inverse, (C,), (C_dot,))[1]


def shape_setpoint(cluster_size: jax.Array, C: jax.Array) -> jax.Array:
    """Desired cluster vector: d_i = cluster_size, beta_i = phi_i = 0, pose as measured."""
    shape = jnp.concatenate([jnp.broadcast_to(cluster_size, C.shape[:-1] + (4,)),
                             jnp.zeros(C.shape[:-1] + (8,), C.dtype)], axis=-1)
    return jnp.concatenate([C[..., POS], shape], axis=-1)


class ClusterGains(NamedTuple):
    """Resolved-rate gains [1/s] on the shape errors (cluster pose is driven by AN alone)."""

    k_d: jax.Array
    k_beta: jax.Array
    k_phi: jax.Array


def gain_vector(g: ClusterGains) -> jax.Array:
    """Gains as a (15,) vector in C order, zero on the cluster pose."""
    z = jnp.zeros(3)
    return jnp.concatenate([z, jnp.full(4, g.k_d), jnp.full(3, g.k_beta), jnp.full(5, g.k_phi)])


def resolved_rate(
    R_meas: jax.Array, v_cluster: jax.Array, cluster_size: jax.Array, gains: ClusterGains
) -> tuple[jax.Array, jax.Array]:
    """Resolved-rate law: robot velocity commands from the AN command and the shape errors.

    ``R_dot = J^-1(C) (C_dot_AN + K * wrap(C_des - C))``, where ``C_dot_AN`` carries the AN
    command rotated from the cluster frame into the world frame.

    Arguments:
        R_meas: (..., 5, 3) measured robot poses [m, m, rad].
        v_cluster: (..., 3) AN command (v_long [m/s], v_lat [m/s], omega [rad/s]) in the
            cluster frame.
        cluster_size: (...,) d_i setpoint [m].
        gains: shape gains.

    Returns:
        R_dot: (..., 5, 3) world-frame robot velocities [m/s, m/s, rad/s]; C: (..., 15).
    """
    C = forward(R_meas)
    c, s = jnp.cos(C[..., 2]), jnp.sin(C[..., 2])
    vx, vy, w = v_cluster[..., 0], v_cluster[..., 1], v_cluster[..., 2]
    pose_dot = jnp.stack([c * vx - s * vy, s * vx + c * vy, w], axis=-1)
    C_dot = jnp.concatenate([pose_dot, jnp.zeros(C.shape[:-1] + (12,), C.dtype)], axis=-1)
    C_dot = C_dot + gain_vector(gains) * wrap_cluster(shape_setpoint(cluster_size, C) - C)
    return inverse_jacobian_apply(C, C_dot), C


def world_to_body(R: jax.Array, R_dot: jax.Array) -> jax.Array:
    """Rotate world-frame robot velocities (..., 5, 3) into each robot's body frame."""
    c, s = jnp.cos(R[..., 2]), jnp.sin(R[..., 2])
    vx, vy = R_dot[..., 0], R_dot[..., 1]
    return jnp.stack([c * vx + s * vy, -s * vx + c * vy, R_dot[..., 2]], axis=-1)


def limit_speed(cmd: jax.Array, v_max: jax.Array, omega_max: jax.Array) -> jax.Array:
    """Scale each robot's command (..., 5, 3) down to the speed limits, keeping its direction."""
    v = jnp.hypot(cmd[..., 0], cmd[..., 1])
    scale = jnp.minimum(1.0, jnp.minimum(v_max / jnp.maximum(v, 1e-12),
                                         omega_max / jnp.maximum(jnp.abs(cmd[..., 2]), 1e-12)))
    return cmd * scale[..., None]
