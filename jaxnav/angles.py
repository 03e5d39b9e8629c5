"""Angle arithmetic shared by the layers: wrapping, ``atan2`` and small rotations.

Every servo step evaluates dozens of angles (eqs. 10-22, heading wraps, robot rotations). On
a CPU, XLA's ``atan2`` costs about 35 multiply-adds per element and a wrap by
``atan2(sin, cos)`` about 50 (``python -m jaxnav.bench --ops``); these forms use only
multiplies, adds and selects, which XLA vectorises, and they stay within a few float32 ulps
of NumPy's float64 functions (tests/test_angles.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

TWO_PI = 2.0 * np.pi
_TAN_PI_8 = float(np.tan(np.pi / 8))
# Cephes' atanf minimax polynomial for atan(t)/t - 1 in t^2, on |t| <= tan(pi/8).
_ATAN_COEFFS = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)


def wrap(a: jax.Array) -> jax.Array:
    """Angle wrapped to (-pi, pi] [rad]."""
    r = a - TWO_PI * jnp.ceil(a / TWO_PI - 0.5)
    # The subtraction can round just past either end.
    r = jnp.where(r > np.pi, r - TWO_PI, r)
    return jnp.where(r <= -np.pi, r + TWO_PI, r)


def atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """Four-quadrant arctangent of ``y / x`` in [-pi, pi] [rad], as ``jnp.arctan2``.

    Octant reduction to t = min(|x|, |y|) / max(|x|, |y|) in [0, 1], then to
    |t'| <= tan(pi/8) by atan(t) = pi/4 + atan((t - 1) / (t + 1)), then Cephes' polynomial.
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    t = lo / jnp.where(hi > 0, hi, 1.0)
    big = t > _TAN_PI_8
    t = jnp.where(big, (t - 1.0) / (t + 1.0), t)
    t2 = t * t
    poly = _ATAN_COEFFS[0]
    for c in _ATAN_COEFFS[1:]:
        poly = poly * t2 + c
    r = t + t * t2 * poly + jnp.where(big, np.pi / 4, 0.0)
    r = jnp.where(ay > ax, np.pi / 2 - r, r)
    r = jnp.where(jnp.signbit(x), np.pi - r, r)
    return jnp.where(jnp.signbit(y), -r, r)


def small_rotation(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cos a, sin a) by their Taylor series, for |a| <= 0.5 rad (error below 3e-10).

    Used for the turn of one robot substep, which the robot's speed limits keep small.
    """
    a2 = a * a
    c = 1.0 + a2 * (-1 / 2 + a2 * (1 / 24 + a2 * (-1 / 720 + a2 * (1 / 40320))))
    s = a * (1.0 + a2 * (-1 / 6 + a2 * (1 / 120 + a2 * (-1 / 5040 + a2 * (1 / 362880)))))
    return c, s
