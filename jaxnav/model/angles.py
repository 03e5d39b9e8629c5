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
    """Angle wrapped to (-pi, pi] [rad].

    Args:
        a: angles [rad], any shape.

    Returns:
        ``a`` wrapped to (-pi, pi] [rad], the shape of ``a``.
    """
    r = a - TWO_PI * jnp.ceil(a / TWO_PI - 0.5)
    # The subtraction can round just past either end.
    r = jnp.where(r > np.pi, r - TWO_PI, r)
    return jnp.where(r <= -np.pi, r + TWO_PI, r)


def atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """Four-quadrant arctangent of ``y / x`` in [-pi, pi] [rad], as ``jnp.arctan2``.

    Octant reduction to t = min(|x|, |y|) / max(|x|, |y|) in [0, 1], then to
    |t'| <= tan(pi/8) by atan(t) = pi/4 + atan((t - 1) / (t + 1)), then Cephes' polynomial.

    Args:
        y: ordinates, any shape.
        x: abscissae, broadcasting against ``y``.

    Returns:
        The angle of the point (x, y) in [-pi, pi] [rad], the shape of ``y`` and ``x``
            broadcast together.
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    t = lo / jnp.where(hi > 0, hi, 1.0)
    big = t > _TAN_PI_8
    t = jnp.where(big, (t - 1.0) / (t + 1.0), t)
    t2 = t * t
    poly: jax.Array | float = _ATAN_COEFFS[0]
    for c in _ATAN_COEFFS[1:]:
        poly = poly * t2 + c
    r = t + t * t2 * poly + jnp.where(big, np.pi / 4, 0.0)
    r = jnp.where(ay > ax, np.pi / 2 - r, r)
    r = jnp.where(jnp.signbit(x), np.pi - r, r)
    return jnp.where(jnp.signbit(y), -r, r)


def small_rotation(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cos a, sin a) by their Taylor series, for |a| <= 0.5 rad (error below 3e-10).

    Used for the turn of one robot substep, which the robot's speed limits keep small.

    Args:
        a: angles [rad], any shape, |a| <= 0.5.

    Returns:
        (cos a, sin a), each the shape of ``a``.
    """
    a2 = a * a
    c = 1.0 + a2 * (-1 / 2 + a2 * (1 / 24 + a2 * (-1 / 720 + a2 * (1 / 40320))))
    s = a * (1.0 + a2 * (-1 / 6 + a2 * (1 / 120 + a2 * (-1 / 5040 + a2 * (1 / 362880)))))
    return c, s


# Cody-Waite split of pi/2: the first part has 8 significant bits, so q * part is exact for
# |q| < 2^16 and the reduction loses nothing for the arguments the step sees (|a| < 1e3).
_PIO2 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)


@jax.custom_jvp
def sincos(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sin a, cos a) [rad], as ``jnp.sin`` and ``jnp.cos``: reduction by multiples of pi/2
    to [-pi/4, pi/4], then Cephes' single-precision polynomials (multiplies, adds and
    selects, which XLA vectorises; its own sin and cos cost about 8 ns an element on a CPU).

    Args:
        a: angles [rad], any shape (the reduction by pi/2 loses nothing for |a| < 1e3, the
            arguments the step sees).

    Returns:
        (sin a, cos a), each the shape of ``a``.
    """
    q = jnp.round(a * (2.0 / np.pi))
    r = ((a - q * _PIO2[0]) - q * _PIO2[1]) - q * _PIO2[2]
    r2 = r * r
    s = r + r * r2 * (-1.6666654611e-1 + r2 * (8.3321608736e-3 + r2 * -1.9515295891e-4))
    c = (
        1.0
        - 0.5 * r2
        + r2
        * r2
        * (4.166664568298827e-2 + r2 * (-1.388731625493765e-3 + r2 * 2.443315711809948e-5))
    )
    quadrant = q.astype(jnp.int32) & 3
    sin = jnp.where(quadrant == 0, s, jnp.where(quadrant == 1, c, jnp.where(quadrant == 2, -s, -c)))
    cos = jnp.where(quadrant == 0, c, jnp.where(quadrant == 1, -s, jnp.where(quadrant == 2, -c, s)))
    return sin, cos


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    sin, cos = sincos(a)
    return (sin, cos), (cos * da, -sin * da)
