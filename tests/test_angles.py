"""The vectorisable angle forms against NumPy's float64 functions."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import angles


def _points():
    rng = np.random.default_rng(3)
    scale = rng.choice([1e-6, 1e-2, 1.0, 1e3, 1e6], size=(2, 100_000))
    y, x = rng.normal(size=(2, 100_000)) * scale
    axes = np.array(
        [
            [0.0, 1.0],
            [-0.0, 1.0],
            [0.0, -1.0],
            [-0.0, -1.0],
            [1.0, 0.0],
            [-1.0, 0.0],
            [1.0, -0.0],
            [-1.0, -0.0],
            [3.0, 3.0],
            [-3.0, 3.0],
            [3.0, -3.0],
            [-3.0, -3.0],
            [0.0, 0.0],
            [-0.0, -0.0],
        ]
    )
    return (
        np.concatenate([y, axes[:, 0]]).astype(np.float32),
        np.concatenate([x, axes[:, 1]]).astype(np.float32),
    )


def test_atan2_matches_numpy_to_a_few_ulps_in_every_quadrant_and_on_the_axes():
    y, x = _points()
    got = np.asarray(angles.atan2(jnp.asarray(y), jnp.asarray(x)), np.float64)
    ref = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert np.abs(got - ref).max() < 4e-7  # 1 ulp of pi is 2.4e-7
    # Signs of zero pick the half-plane exactly as arctan2 does.
    np.testing.assert_array_equal(np.signbit(got[-14:]), np.signbit(ref[-14:]))
    np.testing.assert_allclose(got[-14:], ref[-14:], atol=3e-7)


def test_atan2_gradient_matches_the_analytic_one():
    y, x = jnp.float32(0.3), jnp.float32(-0.7)
    gy, gx = jax.grad(angles.atan2, argnums=(0, 1))(y, x)
    r2 = float(x * x + y * y)
    np.testing.assert_allclose([gy, gx], [float(x) / r2, -float(y) / r2], rtol=1e-5)


def test_wrap_lands_in_the_half_open_interval_and_keeps_the_angle():
    a = np.concatenate(
        [
            np.random.default_rng(4).uniform(-40, 40, 100_000),
            np.pi * np.array([-5, -3, -1, 1, 3, 5, 0.5, -0.5]),
            [0.0],
        ]
    )
    a = a.astype(np.float32)
    w = np.asarray(angles.wrap(jnp.asarray(a)), np.float64)
    pi32 = float(np.float32(np.pi))
    assert np.all(w <= pi32) and np.all(w > -pi32)
    turns = (a.astype(np.float64) - w) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=2e-6)
    assert float(angles.wrap(jnp.float32(-np.pi))) == pi32  # -pi maps to +pi


def test_small_rotation_matches_cos_and_sin_where_it_is_used():
    a = np.linspace(-0.5, 0.5, 20001)
    c, s = angles.small_rotation(jnp.asarray(a, jnp.float32))
    np.testing.assert_allclose(np.asarray(c, np.float64), np.cos(a), atol=1.2e-7)
    np.testing.assert_allclose(np.asarray(s, np.float64), np.sin(a), atol=1.2e-7)
