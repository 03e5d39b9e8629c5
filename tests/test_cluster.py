"""Cluster-space kinematics and control (Section II-B, Appendix A) against NumPy references.

The reference forward kinematics below is Appendix A's eqs. 8-22 written out again with
``np.arctan2``; formations are built by placing the robots by hand.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.model import cluster

TWO_PI = 2.0 * np.pi
ANGLE_IDX = [2, 7, 8, 9, 10, 11, 12, 13, 14]  # theta_c, beta3..5, phi1..5 in C


def np_forward(R):
    """Eqs. 8-22 in float64. R (..., 5, 3) -> C (..., 15), angles not wrapped."""
    R = np.asarray(R, np.float64)
    x, y, th = R[..., 0], R[..., 1], R[..., 2]
    x1, x2, x3, x4, x5 = (x[..., i] for i in range(5))
    y1, y2, y3, y4, y5 = (y[..., i] for i in range(5))
    tc = np.arctan2(x1 - x2, y2 - y1)  # eq. 10
    C = [
        x1,
        y1,
        tc,  # eqs. 8-10
        np.sqrt((x2 - x1) ** 2 + (y2 - y1) ** 2),  # eq. 12
        np.sqrt((x3 - x1) ** 2 + (y3 - y1) ** 2),  # eq. 14
        np.sqrt((x4 - x2) ** 2 + (y4 - y2) ** 2),  # eq. 17
        np.sqrt((x5 - x3) ** 2 + (y5 - y3) ** 2),  # eq. 20
        np.arctan2(x3 - x1, y1 - y3) - tc,  # eq. 16
        np.arctan2(y4 - y2, x4 - x2) - tc,  # eq. 19
        np.arctan2(y5 - y3, x5 - x3) - tc,
    ]  # eq. 22
    C += [th[..., i] - tc for i in range(5)]  # eqs. 11, 13, 15, 18, 21
    return np.stack(C, -1)


def place(C):
    """Robots placed by hand for a cluster vector C (..., 15) (float64)."""
    C = np.asarray(C, np.float64)
    xc, yc, tc = C[..., 0], C[..., 1], C[..., 2]
    d2, d3, d4, d5, b3, b4, b5 = (C[..., 3 + i] for i in range(7))
    r1 = np.stack([xc, yc], -1)
    r2 = r1 + d2[..., None] * np.stack([-np.sin(tc), np.cos(tc)], -1)
    r3 = r1 + d3[..., None] * np.stack([np.sin(tc + b3), -np.cos(tc + b3)], -1)
    r4 = r2 + d4[..., None] * np.stack([np.cos(tc + b4), np.sin(tc + b4)], -1)
    r5 = r3 + d5[..., None] * np.stack([np.cos(tc + b5), np.sin(tc + b5)], -1)
    pos = np.stack([r1, r2, r3, r4, r5], -2)
    th = tc[..., None] + C[..., 10:15]
    return np.concatenate([pos, th[..., None]], -1)


def random_C(rng, k):
    return np.concatenate(
        [
            rng.uniform(-2.0, 2.0, (k, 2)),
            rng.uniform(-np.pi, np.pi, (k, 1)),
            rng.uniform(0.3, 1.0, (k, 4)),
            rng.uniform(-0.5, 0.5, (k, 3)),
            rng.uniform(-np.pi, np.pi, (k, 5)),
        ],
        -1,
    )


def random_R(rng, k, min_sep=0.1):
    """Fully random robot poses, no two robots closer than min_sep."""
    out = []
    while len(out) < k:
        R = np.concatenate([rng.uniform(-2.5, 2.5, (5, 2)), rng.uniform(-np.pi, np.pi, (5, 1))], 1)
        sep = np.linalg.norm(R[:, None, :2] - R[None, :, :2], axis=-1) + np.eye(5) * 1e9
        if sep.min() > min_sep:
            out.append(R)
    return np.stack(out)


def ang_diff(a, b):
    return np.angle(np.exp(1j * (np.asarray(a, np.float64) - np.asarray(b, np.float64))))


def assert_C_close(C, C_ref, atol=2e-5, angle_idx=ANGLE_IDX):
    """Cluster vectors equal: lengths plainly, the entries ``angle_idx`` modulo 2 pi."""
    C, C_ref = np.asarray(C, np.float64), np.asarray(C_ref, np.float64)
    lin = [i for i in range(C.shape[-1]) if i not in angle_idx]
    np.testing.assert_allclose(C[..., lin], C_ref[..., lin], atol=atol)
    np.testing.assert_allclose(ang_diff(C[..., angle_idx], C_ref[..., angle_idx]), 0.0, atol=atol)


def assert_R_close(R, R_ref, atol=2e-5):
    R, R_ref = np.asarray(R, np.float64), np.asarray(R_ref, np.float64)
    np.testing.assert_allclose(R[..., :2], R_ref[..., :2], atol=atol)
    np.testing.assert_allclose(ang_diff(R[..., 2], R_ref[..., 2]), 0.0, atol=atol)


def f32(a):
    return jnp.asarray(a, jnp.float32)


_forward = jax.jit(cluster.forward)
_inverse = jax.jit(cluster.inverse)


# ---------------------------------------------------------------------------------------------
# 1-2. Kinematics.


def test_forward_on_hand_built_formations():
    rng = np.random.default_rng(0)
    C = random_C(rng, 500)
    R = place(C)
    C_eng = _forward(f32(R))
    assert_C_close(C_eng, C)  # the formation's own parameters
    assert_C_close(C_eng, np_forward(R))


def test_forward_on_random_robot_positions():
    R = random_R(np.random.default_rng(1), 500)
    C = np.asarray(_forward(f32(R)))
    assert_C_close(C, np_forward(R), atol=5e-5)
    # Angles come out wrapped to (-pi, pi].
    assert np.all(np.abs(C[:, ANGLE_IDX]) <= np.pi + 1e-6)


def test_inverse_of_forward_and_forward_of_inverse():
    rng = np.random.default_rng(2)
    R = random_R(rng, 300)
    assert_R_close(_inverse(_forward(f32(R))), R, atol=5e-5)
    C = random_C(rng, 300)
    assert_R_close(_inverse(f32(C)), place(C))  # inverse is the hand placement
    assert_C_close(_forward(_inverse(f32(C))), C)


# ---------------------------------------------------------------------------------------------
# 3. Jacobians.


_J = jax.jit(jax.vmap(jax.jacfwd(lambda r: cluster.forward(r.reshape(5, 3)))))
_Jinv = jax.jit(jax.vmap(lambda c: jax.jacfwd(cluster.inverse)(c).reshape(15, 15)))
_apply = jax.jit(jax.vmap(cluster.inverse_jacobian_apply))


def np_jacobian(R, h=1e-6):
    """Central finite differences of the reference forward kinematics, (k, 15, 15)."""
    R = np.asarray(R, np.float64).reshape(-1, 15)
    cols = []
    for j in range(15):
        e = np.zeros(15)
        e[j] = h
        dC = ang_diff(np_forward((R + e).reshape(-1, 5, 3)), np_forward((R - e).reshape(-1, 5, 3)))
        cols.append(dC / (2 * h))
    return np.stack(cols, -1)


def test_jacobian_times_inverse_jacobian_is_identity():
    rng = np.random.default_rng(3)
    C = np.concatenate([random_C(rng, 40), np_forward(random_R(rng, 40))])
    R = place(C)
    J = np.asarray(_J(f32(R.reshape(-1, 15))), np.float64)
    Jinv = np.asarray(_Jinv(f32(C)), np.float64)
    eye = np.broadcast_to(np.eye(15), J.shape)
    np.testing.assert_allclose(J @ Jinv, eye, atol=2e-4)
    np.testing.assert_allclose(Jinv @ J, eye, atol=2e-4)
    # J is the derivative of eqs. 8-22 (finite differences of the reference).
    np.testing.assert_allclose(J, np_jacobian(R), atol=2e-4)
    # The J^-1 product: equals J^-1 C_dot, and J maps it back to C_dot; also the solution of
    # the 15 x 15 system J R_dot = C_dot (eq. 2), solved in float64.
    C_dot = rng.normal(size=(len(C), 15))
    Rd = np.asarray(_apply(f32(C), f32(C_dot)), np.float64).reshape(-1, 15)
    np.testing.assert_allclose(Rd, np.einsum("kij,kj->ki", Jinv, C_dot), atol=1e-4)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", J, Rd), C_dot, atol=5e-4)
    np.testing.assert_allclose(
        Rd, np.linalg.solve(np_jacobian(R), C_dot[..., None])[..., 0], atol=5e-4
    )


# ---------------------------------------------------------------------------------------------
# 4. Resolved-rate law.


GAINS = cluster.ClusterGains(np.float32(0.7), np.float32(1.3), np.float32(0.9))


def _resolved_rate(R, v, size, gains, f=cluster.FIVE):
    """``cluster.resolved_rate`` at the cluster vector of poses ``R``: (R_dot, C)."""
    C = f.forward(R)
    return cluster.resolved_rate(C, v, size, gains, f), C


_rr = jax.jit(jax.vmap(_resolved_rate, in_axes=(0, 0, None, None)))


def perfect(rng, k, size):
    C = random_C(rng, k)
    C[:, 3:7] = size
    C[:, 7:] = 0.0
    return C


def test_resolved_rate_is_zero_for_a_perfect_formation_at_rest():
    rng = np.random.default_rng(4)
    C = perfect(rng, 50, 0.6)
    R_dot, _ = _rr(f32(place(C)), f32(np.zeros((50, 3))), np.float32(0.6), GAINS)
    np.testing.assert_allclose(np.asarray(R_dot), 0.0, atol=2e-5)


def test_pure_an_commands_move_the_formation_rigidly():
    rng = np.random.default_rng(5)
    k = 50
    C = perfect(rng, k, 0.6)
    R = place(C)
    tc = C[:, 2]
    rot = np.stack(
        [np.stack([np.cos(tc), -np.sin(tc)], -1), np.stack([np.sin(tc), np.cos(tc)], -1)], -2
    )  # cluster frame -> world
    for cmd in ([0.1, 0.0, 0.0], [0.0, -0.07, 0.0]):
        v = np.tile(cmd, (k, 1))
        R_dot = np.asarray(_rr(f32(R), f32(v), np.float32(0.6), GAINS)[0], np.float64)
        want = np.einsum("kij,kj->ki", rot, v[:, :2])
        np.testing.assert_allclose(
            R_dot[..., :2], np.broadcast_to(want[:, None], (k, 5, 2)), atol=2e-5
        )
        np.testing.assert_allclose(R_dot[..., 2], 0.0, atol=2e-5)
    # A pure turn rotates every robot about robot 1 (the cluster's position) at omega.
    w = 0.3
    R_dot = np.asarray(
        _rr(f32(R), f32(np.tile([0.0, 0.0, w], (k, 1))), np.float32(0.6), GAINS)[0], np.float64
    )
    rel = R[..., :2] - R[:, :1, :2]
    np.testing.assert_allclose(R_dot[..., 0], -w * rel[..., 1], atol=2e-5)
    np.testing.assert_allclose(R_dot[..., 1], w * rel[..., 0], atol=2e-5)
    np.testing.assert_allclose(R_dot[..., 2], w, atol=2e-5)


@pytest.mark.parametrize(
    "entry, err, gain",
    [(3, 0.1, 0.7), (6, -0.15, 0.7), (4, 0.05, 0.7), (8, 0.2, 1.3), (12, -0.4, 0.9)],
)
def test_a_single_shape_error_is_corrected_in_that_entry_only(entry, err, gain):
    rng = np.random.default_rng(6 + entry)
    k, size = 30, 0.6
    C = perfect(rng, k, size)
    C[:, entry] += err
    R = place(C)
    R_dot, C_eng = _rr(f32(R), f32(np.zeros((k, 3))), np.float32(size), GAINS)
    assert_C_close(C_eng, C)
    # The cluster-space rate, by central differences of the reference forward kinematics.
    Rd = np.asarray(R_dot, np.float64)
    h = 1e-6
    C_rate = ang_diff(np_forward(R + h * Rd), np_forward(R - h * Rd)) / (2 * h)
    want = np.zeros((k, 15))
    want[:, entry] = -gain * err
    np.testing.assert_allclose(C_rate, want, atol=5e-5)


# ---------------------------------------------------------------------------------------------
# 5-6. Speed limits and angle wrapping.


def test_limit_speed():
    rng = np.random.default_rng(7)
    v_max, w_max = 0.3, 2.0
    cmd = rng.normal(size=(400, 5, 3)) * np.array([0.3, 0.3, 2.0])
    out = np.asarray(
        jax.vmap(cluster.limit_speed, in_axes=(0, None, None))(
            f32(cmd), np.float32(v_max), np.float32(w_max)
        ),
        np.float64,
    )
    ratio = np.maximum(np.hypot(cmd[..., 0], cmd[..., 1]) / v_max, np.abs(cmd[..., 2]) / w_max)
    under, over = ratio <= 1.0, ratio > 1.0
    assert under.sum() > 100 and over.sum() > 100
    np.testing.assert_allclose(out[under], cmd[under], rtol=1e-6, atol=1e-7)
    ratio_out = np.maximum(np.hypot(out[..., 0], out[..., 1]) / v_max, np.abs(out[..., 2]) / w_max)
    np.testing.assert_allclose(ratio_out[over], 1.0, rtol=1e-5)
    unit = cmd / np.linalg.norm(cmd, axis=-1, keepdims=True)
    unit_out = out / np.linalg.norm(out, axis=-1, keepdims=True)
    np.testing.assert_allclose(unit_out, unit, atol=1e-6)
    np.testing.assert_allclose(out[over], cmd[over] / ratio[over][:, None], rtol=1e-5, atol=1e-7)
    # Zero stays zero.
    np.testing.assert_array_equal(
        np.asarray(cluster.limit_speed(jnp.zeros((5, 3)), np.float32(v_max), np.float32(w_max))),
        0.0,
    )


def test_limit_speed_with_one_factor_keeps_the_commanded_formation():
    """``robot.saturation=formation``: every robot's command scaled by the smallest factor
    any robot needs (brute force: the largest c in [0, 1] with both limits holding for all
    robots), so the cluster-space rate the limited commands produce, J(R) R_dot, is c times
    the commanded one: the formation's commanded shape is kept. Each robot's own factor
    (``per_robot``) produces a rate that is no multiple of the command when only some robots
    are clipped: the formation bends."""
    rng = np.random.default_rng(11)
    v_max, w_max = 0.3, 2.0
    offsets = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]])
    for _ in range(20):
        R = np.concatenate([offsets + rng.normal(0, 0.05, (5, 2)), rng.uniform(-3, 3, (5, 1))], 1)
        C = cluster.forward(f32(R))
        C_dot = f32(rng.normal(0, 0.05, 15)).at[2].set(rng.uniform(0.5, 1.5))  # a turn
        R_dot = cluster.inverse_jacobian_apply(C, C_dot)
        cmd = cluster.world_to_body(f32(R), R_dot)
        speed = np.hypot(np.asarray(cmd)[:, 0], np.asarray(cmd)[:, 1])
        clipped = np.maximum(speed / v_max, np.abs(np.asarray(cmd)[:, 2]) / w_max) > 1
        assert clipped.any() and not clipped.all()  # the far robots only
        u = np.asarray(cmd, np.float64)
        grid = np.linspace(0, 1, 1001)
        holds = [
            np.all(np.hypot(c * u[:, 0], c * u[:, 1]) <= v_max)
            and np.all(np.abs(c * u[:, 2]) <= w_max)
            for c in grid
        ]
        c_brute = grid[np.flatnonzero(holds)[-1]]
        for common in (True, False):
            out = cluster.limit_speed(cmd, f32(v_max), f32(w_max), common=common)
            # Back to the world frame (world_to_body rotates each robot's velocity).
            th = f32(R)[:, 2]
            world = jnp.stack(
                [
                    jnp.cos(th) * out[:, 0] - jnp.sin(th) * out[:, 1],
                    jnp.sin(th) * out[:, 0] + jnp.cos(th) * out[:, 1],
                    out[:, 2],
                ],
                axis=1,
            )
            C_rate = np.asarray(jax.jvp(cluster.forward, (f32(R),), (world,))[1], np.float64)
            factor = float(np.dot(C_rate, C_dot) / np.dot(C_dot, C_dot))
            parallel = np.allclose(C_rate, factor * np.asarray(C_dot), atol=2e-5)
            if common:
                assert c_brute - 1e-5 <= factor <= c_brute + 1e-3  # the largest c that holds
                assert parallel, np.abs(C_rate - factor * np.asarray(C_dot)).max()
                ratio = np.maximum(
                    np.hypot(out[:, 0], out[:, 1]) / v_max, np.abs(out[:, 2]) / w_max
                )
                assert np.asarray(ratio).max() == pytest.approx(1.0, rel=1e-5)
            else:
                assert not parallel


def test_wrap():
    rng = np.random.default_rng(8)
    a = np.concatenate(
        [
            rng.uniform(-30.0, 30.0, 2000),
            np.pi * np.array([-3.0, -1.0, 0.0, 1.0, 3.0, 0.5, -0.5]),
            [0.0, 1e-7, -1e-7, 6.0, -6.0],
        ]
    ).astype(np.float32)
    w = np.asarray(cluster.wrap(jnp.asarray(a)), np.float64)
    # In (-pi, pi] up to float32 rounding (float32(3 pi) wraps to -pi + 2e-8, which rounds to
    # float32(-pi)).
    pi32 = float(np.float32(np.pi))
    assert np.all(w <= pi32) and np.all(w >= -pi32)
    assert np.all(w[np.abs(a) < 9.0] > -pi32)
    k = (a.astype(np.float64) - w) / TWO_PI
    np.testing.assert_allclose(k, np.round(k), atol=1e-5)
    # (-pi, pi]: an angle of -pi is returned as +pi; small angles are unchanged.
    np.testing.assert_allclose(np.asarray(cluster.wrap(jnp.float32(-np.pi))), np.pi, atol=1e-6)
    np.testing.assert_allclose(
        np.asarray(cluster.wrap(jnp.asarray([0.5, -2.0, 3.0]))), [0.5, -2.0, 3.0], atol=1e-6
    )
    # wrap_cluster wraps only the angle entries.
    d = np.full(15, 2.5 * np.pi, np.float32)
    out = np.asarray(cluster.wrap_cluster(jnp.asarray(d)))
    lin = [i for i in range(15) if i not in ANGLE_IDX]
    np.testing.assert_allclose(out[lin], 2.5 * np.pi, rtol=1e-6)
    np.testing.assert_allclose(out[ANGLE_IDX], 0.5 * np.pi, atol=1e-5)
