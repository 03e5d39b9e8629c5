"""Cluster-space control (Section II-B, Appendix A): the paper's five-robot cluster and the
three-robot triangle of the authors' earlier primitives (Kitts, McDonald and Neumann 2018).

Both are a ``Formation``: forward and inverse kinematics plus the layout of the cluster
vector, which is always (cluster pose (x_c, y_c, theta_c), sizes, shape angles, robot headings
phi_i relative to theta_c). The resolved-rate law and its helpers take the formation as a
(static) argument and are one code path for both.

Five robots. Cluster vector ``C`` (..., 15), in the order of Section II-B:
``(x_c, y_c, theta_c, d2, d3, d4, d5, beta3, beta4, beta5, phi1, phi2, phi3, phi4, phi5)``.
Robot poses ``R`` (..., 5, 3), rows robots 1..5, columns ``(x, y, theta)``.

Formation at beta = phi = 0, in the cluster frame with robot 1 at the origin: robot 2 at
(0, +d2), robot 3 at (0, -d3), robot 4 at (d4, +d2), robot 5 at (d5, -d3). The cluster frame's
x axis is the longitudinal (travel) direction, its y axis the lateral one, towards robot 2.

Three robots (``TRIAD``). ``C`` (..., 9) = ``(x_c, y_c, theta_c, p, q, beta, phi1, phi2,
phi3)``: the centroid, the heading from the centroid to robot 1 (the nose), the distances
p = |r2 - r1| and q = |r3 - r1|, the angle beta at robot 1 from robot 2 to robot 3, and the
headings. Robot 2 is back-left of the nose, robot 3 back-right; the setpoint is the
equilateral triangle p = q = cluster_size, beta = pi/3.

The functions are written in the lanes layout of ``jaxnav.lanes`` (a trial's axes first,
any batch axes last: R (5, 3, ...), C (15, ...)); ``forward``, ``inverse`` and the
centres are also given with leading batch axes, as documented above.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import lanes
from jaxnav.model.angles import atan2, sincos, wrap
from jaxnav.model.lanes import Leaf

N_ROBOTS = 5
N_CLUSTER = 15
# Index slices into the five-robot C.
POS = slice(0, 3)
D = slice(3, 7)
BETA = slice(7, 10)
PHI = slice(10, 15)
ANGLES = np.array([2, 7, 8, 9, 10, 11, 12, 13, 14])  # entries of C that are angles


def _forward(R: jax.Array) -> jax.Array:
    """Eqs. 8-22 in the lanes layout (``jaxnav.lanes``): R (5, 3, ...) -> C (15, ...)."""
    x, y, th = R[:, 0], R[:, 1], R[:, 2]
    x1, x2, x3, x4, x5 = (x[i] for i in range(5))
    y1, y2, y3, y4, y5 = (y[i] for i in range(5))
    theta_c = atan2(x1 - x2, y2 - y1)  # eq. 10
    d2 = jnp.hypot(x2 - x1, y2 - y1)  # eq. 12
    d3 = jnp.hypot(x3 - x1, y3 - y1)  # eq. 14
    d4 = jnp.hypot(x4 - x2, y4 - y2)  # eq. 17
    d5 = jnp.hypot(x5 - x3, y5 - y3)  # eq. 20
    beta3 = wrap(atan2(x3 - x1, y1 - y3) - theta_c)  # eq. 16
    beta4 = wrap(atan2(y4 - y2, x4 - x2) - theta_c)  # eq. 19
    beta5 = wrap(atan2(y5 - y3, x5 - x3) - theta_c)  # eq. 22
    phi = wrap(th - theta_c)  # eqs. 11, 13, 15, 18, 21
    head = jnp.stack([x1, y1, theta_c, d2, d3, d4, d5, beta3, beta4, beta5])  # eqs. 8-9
    return jnp.concatenate([head, phi])


def _inverse(C: jax.Array) -> jax.Array:
    """The closed-form inverse in the lanes layout: C (15, ...) -> R (5, 3, ...).

    Two serial chains of the virtual mechanism, 1 -> 2 -> 4 and 1 -> 3 -> 5 (Fig. 2).
    """
    xc, yc, tc = C[0], C[1], C[2]
    d2, d3, d4, d5 = (C[3 + i] for i in range(4))
    b3, b4, b5 = (C[7 + i] for i in range(3))
    (s1, c1), (s3, c3), (s4, c4), (s5, c5) = (sincos(tc + b) for b in (0.0, b3, b4, b5))
    x2, y2 = xc - d2 * s1, yc + d2 * c1
    x3, y3 = xc + d3 * s3, yc - d3 * c3
    x4, y4 = x2 + d4 * c4, y2 + d4 * s4
    x5, y5 = x3 + d5 * c5, y3 + d5 * s5
    xs = jnp.stack([xc, x2, x3, x4, x5])
    ys = jnp.stack([yc, y2, y3, y4, y5])
    return jnp.stack([xs, ys, wrap(tc + C[PHI])], axis=1)


def _triad_forward(R: jax.Array) -> jax.Array:
    """Three robots, lanes layout: R (3, 3, ...) -> C (9, ...)."""
    x, y, th = R[:, 0], R[:, 1], R[:, 2]
    xc, yc = jnp.mean(x, axis=0), jnp.mean(y, axis=0)
    theta_c = atan2(y[0] - yc, x[0] - xc)
    dx2, dy2 = x[1] - x[0], y[1] - y[0]
    dx3, dy3 = x[2] - x[0], y[2] - y[0]
    beta = wrap(atan2(dy3, dx3) - atan2(dy2, dx2))
    head = jnp.stack([xc, yc, theta_c, jnp.hypot(dx2, dy2), jnp.hypot(dx3, dy3), beta])
    return jnp.concatenate([head, wrap(th - theta_c)])


def _triad_inverse(C: jax.Array) -> jax.Array:
    """Closed-form three-robot inverse kinematics, lanes layout: C (9, ...) -> R (3, 3, ...).

    With robot 1 at the origin of a frame rotated by ``rot``, robots 2 and 3 sit at
    ``-p (cos a, -sin a)`` and ``-q (cos a, sin a)``, a = beta / 2; the centroid is then at
    ``-g`` with ``g = ((p + q) cos a, (q - p) sin a) / 3``, so ``rot = theta_c - angle(g)``
    points the centroid-to-nose direction along theta_c.
    """
    xc, yc, tc, p, q, beta = (C[i] for i in range(6))
    a = 0.5 * beta
    gx, gy = (p + q) * jnp.cos(a) / 3.0, (q - p) * jnp.sin(a) / 3.0
    rot = tc - atan2(gy, gx)
    g = jnp.hypot(gx, gy)
    x1, y1 = xc + g * jnp.cos(tc), yc + g * jnp.sin(tc)
    x2, y2 = x1 - p * jnp.cos(rot - a), y1 - p * jnp.sin(rot - a)
    x3, y3 = x1 - q * jnp.cos(rot + a), y1 - q * jnp.sin(rot + a)
    xs, ys = jnp.stack([x1, x2, x3]), jnp.stack([y1, y2, y3])
    return jnp.stack([xs, ys, wrap(tc + C[6:9])], axis=1)


def _differential_centre(R: jax.Array) -> jax.Array:
    return jnp.mean(R[1:, :2], axis=0)


def _centroid(R: jax.Array) -> jax.Array:
    return jnp.mean(R[:, :2], axis=0)


# The public forms take leading batch axes: views of the lanes forms above (no work for one
# trial).


@lanes.view(2, out_ndim=1)
def forward(R: jax.Array) -> jax.Array:
    """Forward kinematics, eqs. 8-22: robot poses (..., 5, 3) -> cluster vector (..., 15).

    Args:
        R: (..., 5, 3) robot poses, rows robots 1..5, columns (x [m], y [m], theta [rad]),
            any batch axes first.

    Returns:
        (..., 15) cluster vector ``C`` in the order of Section II-B.
    """
    return _forward(R)


@lanes.view(1, out_ndim=2)
def inverse(C: jax.Array) -> jax.Array:
    """Closed-form inverse kinematics: cluster vector (..., 15) -> robot poses (..., 5, 3).

    Args:
        C: (..., 15) cluster vector in the order of Section II-B, any batch axes first.

    Returns:
        (..., 5, 3) robot poses, rows robots 1..5, columns (x [m], y [m], theta [rad]).
    """
    return _inverse(C)


@lanes.view(2, out_ndim=1)
def triad_forward(R: jax.Array) -> jax.Array:
    """Three-robot forward kinematics: poses (..., 3, 3) -> cluster vector (..., 9).

    Args:
        R: (..., 3, 3) robot poses, rows robots 1..3 (robot 1 the nose), columns
            (x [m], y [m], theta [rad]), any batch axes first.

    Returns:
        (..., 9) cluster vector ``(x_c, y_c, theta_c, p, q, beta, phi1, phi2, phi3)``.
    """
    return _triad_forward(R)


@lanes.view(1, out_ndim=2)
def triad_inverse(C: jax.Array) -> jax.Array:
    """Three-robot inverse kinematics: cluster vector (..., 9) -> poses (..., 3, 3).

    Args:
        C: (..., 9) cluster vector ``(x_c, y_c, theta_c, p, q, beta, phi1, phi2, phi3)``,
            any batch axes first.

    Returns:
        (..., 3, 3) robot poses, rows robots 1..3, columns (x [m], y [m], theta [rad]).
    """
    return _triad_inverse(C)


@lanes.view(2, out_ndim=1)
def differential_centre(R: jax.Array) -> jax.Array:
    """(..., 2) centre of robots 2-5 [m], from poses (..., 5, 3): where eq. 3 balances the
    longitudinal differentials.

    With robot 1 at the rear (Fig. 2), this point lies d/2 ahead of it, so at a saddle the
    law holds this point, not robot 1, on the saddle.

    Args:
        R: (..., 5, 3) robot poses [m, m, rad], rows robots 1..5, any batch axes first.

    Returns:
        (..., 2) mean (x, y) of robots 2-5 [m].
    """
    return _differential_centre(R)


@lanes.view(2, out_ndim=1)
def centroid(R: jax.Array) -> jax.Array:
    """(..., 2) centroid of all robots [m], from poses (..., n, 3).

    Args:
        R: (..., n, 3) robot poses [m, m, rad], any batch axes first.

    Returns:
        (..., 2) mean (x, y) of the n robots [m].
    """
    return _centroid(R)


@dataclasses.dataclass(frozen=True)
class Formation:
    """A cluster's kinematics and the layout of its cluster vector (static: sets shapes).

    ``C`` is ``(x_c, y_c, theta_c, sizes..., shape angles..., phi_1..phi_n)``.

    Attributes:
        name: config name.
        n_robots: robots in the cluster.
        forward: poses (n, 3, ...) -> C (n_cluster, ...) (the lanes layout of
            ``jaxnav.lanes``: a trial's axes first, any batch last).
        inverse: the closed-form inverse of ``forward``, C (n_cluster, ...) -> poses
            (n, 3, ...) (the lanes layout too).
        shape_angles_rad: setpoints of the shape angles (one per angle) [rad].
        n_sizes: distances in C, each with the setpoint ``cluster_size``.
        size_names: names of the sizes (result columns).
        angle_names: names of the shape angles (result columns).
        centre: poses (n, 3, ...) -> (2, ...), the point a point goal (saddle, extremum) is
            held at: where the cluster's readings are balanced.
    """

    name: str
    n_robots: int
    forward: Callable[[jax.Array], jax.Array]
    inverse: Callable[[jax.Array], jax.Array]
    shape_angles_rad: tuple[float, ...]
    size_names: tuple[str, ...]
    angle_names: tuple[str, ...]
    centre: Callable[[jax.Array], jax.Array]

    @property
    def n_sizes(self) -> int:
        return len(self.size_names)

    @property
    def n_cluster(self) -> int:
        return 3 + self.n_sizes + len(self.shape_angles_rad) + self.n_robots

    @property
    def sizes(self) -> slice:
        return slice(3, 3 + self.n_sizes)

    @property
    def shape_angles(self) -> slice:
        return slice(self.sizes.stop, self.sizes.stop + len(self.shape_angles_rad))

    @property
    def angles(self) -> np.ndarray:
        """Entries of C that are angles: theta_c, the shape angles, the headings."""
        return np.concatenate([[2], np.arange(self.shape_angles.start, self.n_cluster)])


FIVE = Formation(
    "five",
    5,
    _forward,
    _inverse,
    (0.0, 0.0, 0.0),
    ("d2", "d3", "d4", "d5"),
    ("beta3", "beta4", "beta5"),
    _differential_centre,
)
TRIAD = Formation(
    "triad", 3, _triad_forward, _triad_inverse, (np.pi / 3,), ("p", "q"), ("beta",), _centroid
)
FORMATIONS = {f.name: f for f in (FIVE, TRIAD)}


# From here on, the lanes layout: a trial's arrays with any batch axes last (C (n_cluster, ...),
# poses (n, 3, ...)); for one trial that is the documented shape.


def wrap_cluster(dC: jax.Array, f: Formation = FIVE) -> jax.Array:
    """Wrap the angle entries of a cluster-space difference (n_cluster, ...).

    Args:
        dC: (n_cluster, ...) a difference of two cluster vectors.
        f: the formation (its layout says which entries are angles).

    Returns:
        (n_cluster, ...) ``dC`` with theta_c, the shape angles and the headings wrapped to
            (-pi, pi] [rad], the rest as it is.
    """
    a = f.shape_angles.start
    return jnp.concatenate([dC[:2], wrap(dC[2:3]), dC[3:a], wrap(dC[a:])])


def inverse_jacobian_apply(C: jax.Array, C_dot: jax.Array, f: Formation = FIVE) -> jax.Array:
    """``J^-1(C) C_dot``: robot velocities (n, 3, ...) for cluster velocities (n_cluster, ...).

    The inverse Jacobian is the derivative of the inverse kinematics, so one forward-mode
    product replaces the solve of ``J(R) R_dot = C_dot`` (eq. 2).

    Args:
        C: (n_cluster, ...) cluster vector at which the Jacobian is taken.
        C_dot: (n_cluster, ...) cluster velocities (per second: [m/s] for positions and
            sizes, [rad/s] for angles).
        f: the formation.

    Returns:
        (n, 3, ...) world-frame robot velocities [m/s, m/s, rad/s].
    """
    return jax.jvp(f.inverse, (C,), (C_dot,))[1]


def _column(values, batch: tuple[int, ...], dtype) -> jax.Array:
    """Constants (k,) as (k, *batch)."""
    v = jnp.asarray(values, dtype)
    return jnp.broadcast_to(v.reshape(v.shape + (1,) * len(batch)), v.shape + batch)


def shape_setpoint(cluster_size: jax.Array, C: jax.Array, f: Formation = FIVE) -> jax.Array:
    """Desired cluster vector (n_cluster, ...): sizes = cluster_size (...), shape angles at
    their setpoints, phi_i = 0, pose as measured.

    Args:
        cluster_size: (...) size setpoint [m], broadcasting against the batch axes of ``C``.
        C: (n_cluster, ...) measured cluster vector; only its pose (the first three
            entries) is read.
        f: the formation.

    Returns:
        (n_cluster, ...) the desired cluster vector, in ``C``'s dtype.
    """
    batch = C.shape[1:]
    return jnp.concatenate(
        [
            C[POS],
            jnp.broadcast_to(cluster_size, (f.n_sizes,) + batch),
            _column(f.shape_angles_rad, batch, C.dtype),
            jnp.zeros((f.n_robots,) + batch, C.dtype),
        ]
    )


def shape_errors(
    C: jax.Array, cluster_size: jax.Array, f: Formation = FIVE
) -> tuple[jax.Array, jax.Array]:
    """(sizes - cluster_size [m] (n_sizes, ...), shape angles - setpoints [rad] (k, ...)), the
    formation errors of Tables 1, 3, 5 and 7, from C (n_cluster, ...).

    Args:
        C: (n_cluster, ...) cluster vector.
        cluster_size: (...) size setpoint [m].
        f: the formation.

    Returns:
        (n_sizes, ...) size errors [m] and (k, ...) shape-angle errors [rad].
    """
    return (
        C[f.sizes] - cluster_size,
        C[f.shape_angles] - _column(f.shape_angles_rad, C.shape[1:], C.dtype),
    )


class ClusterGains(NamedTuple):
    """Resolved-rate gains [1/s] on the shape errors (cluster pose is driven by AN alone).

    Attributes:
        k_d: gain on the size errors (d_i; p, q) [1/s].
        k_beta: gain on the shape-angle errors [1/s].
        k_phi: gain on the robot heading errors phi_i [1/s].
    """

    k_d: Leaf
    k_beta: Leaf
    k_phi: Leaf


def gain_vector(g: ClusterGains, f: Formation = FIVE) -> jax.Array:
    """Gains as an (n_cluster, ...) vector in C order, zero on the cluster pose.

    Args:
        g: the shape gains [1/s]; ``k_beta`` and ``k_phi`` broadcast against the shape of
            ``k_d``, which sets the batch axes.
        f: the formation (how many sizes, shape angles and headings).

    Returns:
        (n_cluster, ...) gains [1/s] in C order.
    """
    batch = jnp.shape(g.k_d)
    return jnp.concatenate(
        [
            jnp.zeros((3,) + batch),
            jnp.broadcast_to(g.k_d, (f.n_sizes,) + batch),
            jnp.broadcast_to(g.k_beta, (len(f.shape_angles_rad),) + batch),
            jnp.broadcast_to(g.k_phi, (f.n_robots,) + batch),
        ]
    )


def resolved_rate(
    C: jax.Array,
    v_cluster: jax.Array,
    cluster_size: jax.Array,
    gains: ClusterGains,
    f: Formation = FIVE,
) -> jax.Array:
    """Resolved-rate law: robot velocity commands from the AN command and the shape errors.

    ``R_dot = J^-1(C) (C_dot_AN + K * wrap(C_des - C))``, where ``C_dot_AN`` carries the AN
    command rotated from the cluster frame into the world frame.

    Args:
        C: (n_cluster, ...) measured cluster vector, ``f.forward`` of the measured poses.
        v_cluster: (3, ...) AN command (v_long [m/s], v_lat [m/s], omega [rad/s]) in the
            cluster frame.
        cluster_size: (...) size setpoint [m].
        gains: shape gains.
        f: the formation.

    Returns:
        (n, 3, ...) world-frame robot velocities R_dot [m/s, m/s, rad/s].
    """
    s, c = sincos(C[2])
    vx, vy, w = v_cluster[0], v_cluster[1], v_cluster[2]
    pose_dot = jnp.stack([c * vx - s * vy, s * vx + c * vy, w])
    C_dot = jnp.concatenate([pose_dot, jnp.zeros((f.n_cluster - 3,) + C.shape[1:], C.dtype)])
    C_dot = C_dot + gain_vector(gains, f) * wrap_cluster(shape_setpoint(cluster_size, C, f) - C, f)
    return inverse_jacobian_apply(C, C_dot, f)


def world_to_body(R: jax.Array, R_dot: jax.Array) -> jax.Array:
    """Rotate world-frame robot velocities (n, 3, ...) into each robot's body frame.

    Args:
        R: (n, 3, ...) robot poses [m, m, rad]; only the headings are read.
        R_dot: (n, 3, ...) world-frame robot velocities [m/s, m/s, rad/s].

    Returns:
        (n, 3, ...) body-frame velocities (v_x [m/s], v_y [m/s], omega [rad/s]).
    """
    s, c = sincos(R[:, 2])
    vx, vy = R_dot[:, 0], R_dot[:, 1]
    return jnp.stack([c * vx + s * vy, -s * vx + c * vy, R_dot[:, 2]], axis=1)


def limit_speed(
    cmd: jax.Array, v_max: jax.Array, omega_max: jax.Array, common: bool = False
) -> jax.Array:
    """Scale the robots' commands (n, 3, ...) down to the speed limits, keeping each one's
    direction.

    A factor at most 1 scales all three components of a robot's command, so that both
    limits hold. The paper does not say how its controller limited the commands, and two
    readings are in ``robot.saturation``: each robot its own factor (``common`` False,
    ``per_robot``), which bends the formation when the robots far from the cluster's
    origin are clipped and the others are not; or every robot the smallest of those factors
    (``common`` True, ``formation``), which scales the resolved rates, and with them the
    cluster-space command, by one factor: the commanded formation is kept and the whole
    cluster slows.

    Args:
        cmd: (n, 3, ...) body-frame commands (v_x [m/s], v_y [m/s], omega [rad/s]).
        v_max: (...) limit on each robot's translational speed hypot(v_x, v_y) [m/s].
        omega_max: (...) limit on each robot's |omega| [rad/s].
        common: one factor for every robot (a Python bool: each choice its own program).

    Returns:
        (n, 3, ...) the scaled commands.
    """
    v = jnp.hypot(cmd[:, 0], cmd[:, 1])
    scale = jnp.minimum(
        1.0,
        jnp.minimum(
            v_max / jnp.maximum(v, 1e-12), omega_max / jnp.maximum(jnp.abs(cmd[:, 2]), 1e-12)
        ),
    )
    if common:
        scale = jnp.broadcast_to(jnp.min(scale, axis=0), scale.shape)
    return cmd * scale[:, None]
