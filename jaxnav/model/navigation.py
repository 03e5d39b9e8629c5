"""Adaptive navigation (Section II-C, eqs. 3-5): the laws on the differentials.

Longitudinal differentials (z2 - z4), (z3 - z5); lateral differentials (z2 - z3), (z4 - z5).
The command is in the cluster frame: x along the formation (robot 1 -> robot 4 direction),
y towards robot 2.

The paper's laws are bang-bang (``band = 0``). Beyond the paper, and all of it sweepable with
the paper's behaviour at zero: a saturated proportional form of the same laws (``band``), an
exponential filter on the readings the laws and the state machine use (``filter_tau_s``,
Section IV-E's sensor noise), and a law for the cluster size (``size_rate_m_s``, the paper's
conclusion).

The other primitives of the authors' earlier work (Kitts, McDonald and Neumann 2018) steer by
the plane fitted through the cluster's readings (``plane_gradient``, exact through three):
extremum finding climbs (d = +1, to a maximum) or descends (d = -1, to a minimum) the
gradient, contour following moves along the level set of ``level`` with a correction across
it (``plane_command``). ``primitive`` selects the law, so primitives sweep, and switch
within a trial, like any parameter.

Smoothed for gradients (``jaxnav.smooth``, ``smooth_tau`` > 0, used by ``jaxnav.tune``
only): the sign of the bang-bang laws becomes tanh(x / tau), and the size law's "on the
feature" test s > 1/2 a sigmoid blend. At ``smooth_tau = 0`` (every sweep) nothing changes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.model import smooth
from jaxnav.model.lanes import Leaf


class NavParams(NamedTuple):
    """AN law parameters (array leaves).

    Attributes:
        v_x: longitudinal speed setpoint [m/s].
        v_y: lateral speed setpoint [m/s].
        omega_z: rotation rate setpoint [rad/s].
        direction: d, +1 ridge descent, -1 trench ascent.
        margin: straddle criterion margin (footnote 2) [scalar units].
        s_off: s when the criterion fails, -1 (paper) or 0.
        band: differential at which eqs. 3-5 reach their setpoints [scalar units]; 0 is the
            paper's bang-bang, above 0 the laws are proportional inside the band.
        filter_tau_s: time constant of the exponential filter on the readings [s]; 0: none.
        hysteresis: the criterion lets go of the feature only below ``margin - hysteresis``
            [scalar units]; 0: the paper's single threshold.
        dwell_s: the criterion must disagree with s this long before s switches [s]; 0: at
            once (the paper).
        size_rate_m_s: fastest change of the cluster size [m/s]; 0: a constant size.
        size_contrast: straddle contrast the size law holds [scalar units].
        size_min_m: the lower end of the size law's range [m].
        size_max_m: the upper end of the size law's range [m].
        primitive: ``FEATURE`` (eqs. 3-7), ``EXTREMUM`` or ``CONTOUR``.
        level: the contour's level z_des [scalar units].
        smooth_tau: temperature of the smoothed simulator (``jaxnav.smooth``) [scalar
            units for the laws and the criterion]; 0: the exact simulator. Not a config key:
            only ``jaxnav.tune`` sets it.
    """

    v_x: Leaf
    v_y: Leaf
    omega_z: Leaf
    direction: Leaf
    margin: Leaf
    s_off: Leaf
    band: Leaf
    filter_tau_s: Leaf
    hysteresis: Leaf
    dwell_s: Leaf
    size_rate_m_s: Leaf
    size_contrast: Leaf
    size_min_m: Leaf
    size_max_m: Leaf
    primitive: Leaf
    level: Leaf
    smooth_tau: Leaf


# NavParams.primitive: the paper's ridge/trench/saddle laws, extremum finding, contour following.
FEATURE, EXTREMUM, CONTOUR = 0, 1, 2
PRIMITIVES = {"feature": FEATURE, "extremum": EXTREMUM, "contour": CONTOUR}


def differentials(z: jax.Array) -> jax.Array:
    """(4, ...): longitudinal (z2-z4, z3-z5), then lateral (z2-z3, z4-z5), from z (5, ...).

    Args:
        z: (5, ...) readings of robots 1..5 [scalar units].

    Returns:
        (4, ...) the differentials [scalar units].
    """
    z1, z2, z3, z4, z5 = (z[i] for i in range(5))
    return jnp.stack([z2 - z4, z3 - z5, z2 - z3, z4 - z5])


def saturate(x: jax.Array, band: jax.Array, tau: jax.Array | float = 0.0) -> jax.Array:
    """sign(x) for ``band = 0`` (bang-bang; tanh(x / tau) when smoothed, ``tau`` > 0), else
    x / band clipped to [-1, 1] (already continuous, never smoothed).

    Args:
        x: differentials [scalar units], any shape.
        band: differential at which the law reaches +-1 [scalar units], broadcasting
            against ``x``; 0: bang-bang.
        tau: temperature of the smoothed simulator (``jaxnav.smooth``); 0: exact.

    Returns:
        The saturated law in [-1, 1], ``x``, ``band`` and ``tau`` broadcast together.
    """
    safe = jnp.where(band > 0, band, 1.0)
    return jnp.where(band > 0, jnp.clip(x / safe, -1.0, 1.0), smooth.sign(x, tau))


def command(p: NavParams, z: jax.Array, s: jax.Array) -> jax.Array:
    """Eqs. 3-5 on readings z (5, ...): cluster-frame command (3, ...) (v_long [m/s], v_lat
    [m/s], omega [rad/s]).

    Args:
        p: the law's parameters (setpoints, ``direction``, ``band``, ``smooth_tau``).
        z: (5, ...) readings of robots 1..5 [scalar units].
        s: (...) controller state (``jaxnav.supervisor``: 1 on the feature, ``s_off`` off
            it); it scales the longitudinal law (eq. 3) alone.

    Returns:
        (3, ...) cluster-frame command (v_long [m/s], v_lat [m/s], omega [rad/s]).
    """
    dz = differentials(z)
    d = p.direction
    vx = s * d * p.v_x * saturate(dz[0] + dz[1], p.band, p.smooth_tau)  # eq. 3
    vy = d * p.v_y * saturate(dz[2] + dz[3], p.band, p.smooth_tau)  # eq. 4
    wz = d * p.omega_z * saturate(dz[3] - dz[2], p.band, p.smooth_tau)  # eq. 5
    return jnp.stack([vx, vy, wz])


def filtered(
    p: NavParams, z_prev: jax.Array, z: jax.Array, dt_s: float | jax.Array, first: jax.Array
) -> jax.Array:
    """Exponential filter of the readings (n, ...): ``z`` itself at the first step or with
    ``filter_tau_s = 0``. Linear, so the differentials of the filtered readings are the
    filtered differentials.

    Args:
        p: the law's parameters (``filter_tau_s`` [s]).
        z_prev: (n, ...) filtered readings of the previous step [scalar units].
        z: (n, ...) this step's readings [scalar units].
        dt_s: servo period [s].
        first: (...) bool, the trial's first step.

    Returns:
        (n, ...) filtered readings [scalar units],
            ``z_prev + dt_s / (filter_tau_s + dt_s) (z - z_prev)``.
    """
    alpha = dt_s / (p.filter_tau_s + dt_s)
    return jnp.where(first | (p.filter_tau_s <= 0), z, z_prev + alpha * (z - z_prev))


def contrast(z: jax.Array, direction: jax.Array) -> jax.Array:
    """Straddle contrast d (z1 - (z2 + z3) / 2) [scalar units]: how far robots 2 and 3 sit
    down the feature's flanks from robot 1 (positive while the criterion holds).

    Args:
        z: (5, ...) readings of robots 1..5 [scalar units] (robots 1-3 are read).
        direction: (...) d, +1 ridge, -1 trench.

    Returns:
        (...) the contrast [scalar units].
    """
    return direction * (z[0] - 0.5 * (z[1] + z[2]))


def next_size(
    p: NavParams, size_m: jax.Array, z: jax.Array, s: jax.Array, dt_s: float | jax.Array
) -> jax.Array:
    """The cluster size one step later [m], from the size law.

    On the feature (s = 1) the size grows while the straddle contrast is below
    ``size_contrast`` (the flanks' difference is lost in the noise) and shrinks while it is
    above (the side robots slide down the flanks), at most ``size_rate_m_s``, within
    [size_min_m, size_max_m] (a size outside it moves into it at that rate); off the feature
    it holds (smoothed: the two blended by sigmoid((s - 1/2) / tau)). We size from the
    contrast rather than from the lateral differentials because
    those vanish whenever the cluster is centred on its feature, whatever its size.

    Args:
        p: the law's parameters (``size_rate_m_s``, ``size_contrast``, ``size_min_m``,
            ``size_max_m``, ``direction``, ``smooth_tau``).
        size_m: (...) this step's cluster size setpoint [m].
        z: (5, ...) readings of robots 1..5 [scalar units].
        s: (...) controller state (1 on the feature).
        dt_s: servo period [s].

    Returns:
        (...) the next step's size setpoint [m]; ``size_m`` itself with
            ``size_rate_m_s = 0``.
    """
    step_m = dt_s * p.size_rate_m_s
    err = (p.size_contrast - contrast(z, p.direction)) / p.size_contrast
    grown = size_m + step_m * jnp.clip(err, -1.0, 1.0)
    lo = jnp.minimum(p.size_min_m, size_m + step_m)
    hi = jnp.maximum(p.size_max_m, size_m - step_m)
    on = smooth.step(s - 0.5, p.smooth_tau)
    law = jnp.clip(grown, lo, hi)
    adapted = jnp.where(
        smooth.is_smooth(p.smooth_tau),
        size_m + on * (law - size_m),
        jnp.where(on > 0.5, law, size_m),
    )
    return jnp.where(p.size_rate_m_s > 0, adapted, size_m)


def plane_gradient(xy: jax.Array, z: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Least-squares plane through readings ``z`` (n, ...) taken at ``xy`` (n, 2, ...) [m].

    Three robots not on a line give the plane through them.

    Args:
        xy: (n, 2, ...) the robots' positions [m].
        z: (n, ...) their readings [scalar units].

    Returns:
        The plane's gradient (2, ...) [scalar units / m] and its value at the robots' mean
            position, the mean reading (...).
    """
    dxy = xy - jnp.mean(xy, axis=0)
    z_mean = jnp.mean(z, axis=0)
    dz = z - z_mean
    dx, dy = dxy[:, 0], dxy[:, 1]
    sxx, sxy, syy = (jnp.sum(a * b, axis=0) for a, b in ((dx, dx), (dx, dy), (dy, dy)))
    bx, by = jnp.sum(dx * dz, axis=0), jnp.sum(dy * dz, axis=0)
    det = sxx * syy - sxy * sxy  # > 0 unless the robots are collinear
    det = jnp.where(det > 0, det, 1.0)
    return jnp.stack([syy * bx - sxy * by, sxx * by - sxy * bx]) / det, z_mean


def saturate_vector(x: jax.Array, band: jax.Array) -> jax.Array:
    """The vector form of ``saturate`` on (2, ...): the unit vector of x for ``band = 0``
    (zero at zero), else x / band shortened to length at most 1.

    Args:
        x: (2, ...) vectors.
        band: (...) length at which the vector form saturates, in the units of ``x``;
            0: the unit vector.

    Returns:
        (2, ...) vectors of length at most 1.
    """
    norm = jnp.hypot(x[0], x[1])
    limit = jnp.where(band > 0, jnp.maximum(norm, band), norm)
    return jnp.where(limit > 0, x / jnp.where(limit > 0, limit, 1.0), 0.0)


def plane_command(
    p: NavParams, g: jax.Array, z_mean: jax.Array, theta_c: jax.Array, size_m: jax.Array
) -> jax.Array:
    """Extremum finding or contour following from the plane through the readings.

    Extremum: ``v = d v_x sat(g size, band)``, up the gradient g to a maximum (d = +1) or
    down it to a minimum (d = -1); scaling g by the cluster size makes ``band`` a difference
    of readings across the cluster, as in eqs. 3-5. Contour: ``v = v_x t + v_y
    sat(level - z_mean, band) g_hat`` with ``t = d (-g_hat_y, g_hat_x)``: along the level set
    (d = +1 keeps the higher side on the right), and across it towards the level. The cluster
    does not turn (omega = 0): omnidrive robots need no heading, nor does the plane fit.

    The plane is the field's first-order model: where the field's curvature across the
    cluster outweighs its slope (the top of a narrow ridge, as exp 4's maximum), the fitted
    gradient is biased, and the cluster can stop short of the extremum or pass it.

    Args:
        p: the law's parameters (``primitive``, ``direction``, ``v_x``, ``v_y``, ``band``,
            ``level``, ``smooth_tau``).
        g: (2, ...) gradient of the plane through the readings, ``plane_gradient``'s
            [scalar units / m].
        z_mean: (...) the plane's mean reading, ``plane_gradient``'s [scalar units].
        theta_c: (...) measured cluster heading [rad].
        size_m: (...) cluster size setpoint [m].

    Returns:
        (3, ...) cluster-frame command (v_long [m/s], v_lat [m/s], omega [rad/s]).
    """
    d = p.direction
    climb = d * p.v_x * saturate_vector(g * size_m, p.band)
    g_hat = saturate_vector(g, jnp.zeros_like(p.band))
    along = d * jnp.stack([-g_hat[1], g_hat[0]])
    across = p.v_y * saturate(p.level - z_mean, p.band, p.smooth_tau)
    follow = p.v_x * along + across * g_hat
    v = jnp.where(p.primitive == CONTOUR, follow, climb)
    c, s = jnp.cos(theta_c), jnp.sin(theta_c)  # world -> cluster frame
    return jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1], jnp.zeros_like(c)])
