"""Three-wheel omnidrive robots (Section II-A): kinematics against an independent wheel matrix,
closed-loop driving, motor saturation and the encoder."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.engine import config
from jaxnav.model import omnidrive


@functools.cache
def default_robot():
    """The default robot config (conf/robot/omnidrive.yaml) through compose + build.

    The robot group does not depend on the scenario; exp 1 is chosen only because building its
    scenario is quick (exp 4's runs the critical-point finder).
    """
    params, static = config.build(config.compose(["scenario=exp1"]))
    return params.robot, static


def wheel_matrix(r, L, alpha0):
    """M (3, 3): wheel speeds = M @ (v_x, v_y, omega); wheel j at alpha0 + 2 pi j / 3."""
    a = alpha0 + 2.0 * np.pi * np.arange(3) / 3.0
    return np.stack([-np.sin(a), np.cos(a), np.full(3, L)], -1) / r


def robot_like(p, **kw):
    return p._replace(**{k: np.float32(v) for k, v in kw.items()})


@pytest.mark.parametrize("geom", [None, (0.03, 0.11, 0.4), (0.02, 0.06, -2.0)])
def test_kinematics_against_the_wheel_matrix(geom):
    p, _ = default_robot()
    if geom is not None:
        p = robot_like(p, wheel_radius_m=geom[0], base_radius_m=geom[1], alpha0_rad=geom[2])
    M = wheel_matrix(float(p.wheel_radius_m), float(p.base_radius_m), float(p.alpha0_rad))
    rng = np.random.default_rng(0)
    v = rng.normal(size=(200, 5, 3)) * np.array([0.2, 0.2, 1.5])
    w = np.asarray(omnidrive.inverse_kinematics(p, jnp.asarray(v, jnp.float32)), np.float64)
    np.testing.assert_allclose(w, v @ M.T, rtol=1e-5, atol=1e-4)
    back = np.asarray(omnidrive.forward_kinematics(p, jnp.asarray(w, jnp.float32)), np.float64)
    np.testing.assert_allclose(back, v, rtol=1e-5, atol=1e-5)
    ws = rng.normal(size=(200, 5, 3)) * 10.0
    fk = np.asarray(omnidrive.forward_kinematics(p, jnp.asarray(ws, jnp.float32)), np.float64)
    np.testing.assert_allclose(fk, np.linalg.solve(M, ws[..., None])[..., 0], rtol=1e-5, atol=1e-5)


def _run(p, cmd, n_servo, static, pose0=None):
    """Hold body command ``cmd`` (5, 3) for n_servo servo steps; poses and wheels per step."""
    dt = np.float32(1.0 / static.servo_hz)
    pose0 = jnp.zeros((5, 3)) if pose0 is None else jnp.asarray(pose0, jnp.float32)

    @jax.jit
    def run(p, cmd, pose0):
        def body(carry, _):
            pose, wheels, w_est = omnidrive.drive(p, *carry, cmd, dt, static.substeps)
            return (pose, wheels, w_est), (pose, wheels.speed)

        init = (pose0, omnidrive.init_wheels((5,)), jnp.zeros((5, 3)))
        return jax.lax.scan(body, init, None, length=n_servo)[1]

    poses, speeds = run(p, jnp.asarray(cmd, jnp.float32), pose0)
    return np.asarray(poses, np.float64), np.asarray(speeds, np.float64), float(dt)


def test_drive_settles_to_the_commanded_velocity():
    p, static = default_robot()
    cmd = np.array(
        [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.07, -0.05, 0.0], [0.1, 0.0, 0.5], [0.0, 0.0, 1.0]]
    )
    pose0 = np.array(
        [[0.0, 0.0, 0.3], [1.0, 0.0, -2.0], [0.0, 1.0, 3.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 1.0]]
    )
    poses, _, dt = _run(p, cmd, 40, static, pose0)
    late = slice(30, 40)  # after 3 s
    # Body-frame velocity over each servo step in the last second (heading at mid-step).
    dpos = poses[late][:, :, :2] - poses[29:39][:, :, :2]
    dth = np.angle(np.exp(1j * (poses[late][:, :, 2] - poses[29:39][:, :, 2])))
    th_mid = poses[29:39][:, :, 2] + 0.5 * dth
    c, s = np.cos(th_mid), np.sin(th_mid)
    vb = (
        np.stack([c * dpos[..., 0] + s * dpos[..., 1], -s * dpos[..., 0] + c * dpos[..., 1]], -1)
        / dt
    )
    v_mean = vb.mean(0)
    speed = np.linalg.norm(cmd[:, :2], axis=1)
    err = np.linalg.norm(v_mean - cmd[:, :2], axis=1)
    assert np.all(err <= 0.03 * speed + 1e-3), (v_mean, cmd)
    np.testing.assert_allclose(dth.mean(0) / dt, cmd[:, 2], rtol=0.03, atol=3e-3)
    # Robots without a turn keep their heading and move in a straight line at the command.
    straight = cmd[:, 2] == 0
    np.testing.assert_allclose(poses[-1, straight, 2], pose0[straight, 2], atol=0.02)
    world = poses[39, straight, :2] - poses[29, straight, :2]
    th = pose0[straight, 2]
    want = np.stack(
        [
            np.cos(th) * cmd[straight, 0] - np.sin(th) * cmd[straight, 1],
            np.sin(th) * cmd[straight, 0] + np.cos(th) * cmd[straight, 1],
        ],
        -1,
    )
    assert np.all(np.linalg.norm(world / (10 * dt) - want, axis=1) <= 0.03 * speed[straight] + 1e-3)


def test_wheel_speeds_saturate_at_the_motor_limit():
    p, static = default_robot()
    w_max = float(p.wheel_speed_max_rad_s)
    cmd = np.array(
        [[1.0, 0.0, 0.0], [0.0, -1.2, 0.0], [0.5, 0.5, 4.0], [0.0, 0.0, -8.0], [0.05, 0.0, 0.0]]
    )
    demand = (
        cmd @ wheel_matrix(float(p.wheel_radius_m), float(p.base_radius_m), float(p.alpha0_rad)).T
    )
    assert np.abs(demand[:4]).max(axis=1).min() > 1.5 * w_max  # beyond the motors
    _, speeds, _ = _run(p, cmd, 20, static)
    assert np.all(np.abs(speeds) <= w_max * (1 + 1e-6)), np.abs(speeds).max()
    # The most loaded wheel of each overdriven robot runs at the limit, in the demanded sense.
    j = np.argmax(np.abs(demand), axis=1)
    top = speeds[-1, np.arange(5), j]
    np.testing.assert_allclose(top[:4], np.sign(demand[np.arange(4), j[:4]]) * w_max, rtol=0.01)
    # An easy command is not affected.
    np.testing.assert_allclose(speeds[-1, 4], demand[4], rtol=0.03, atol=0.05)


def _substeps(p, n, dt):
    """n robot steps of 5 robots from rest towards fixed wheel setpoints; the states."""
    w_ref = jnp.asarray(np.random.default_rng(1).uniform(-12, 12, (5, 3)), jnp.float32)

    @jax.jit
    def run(p):
        def body(carry, _):
            pose, wheels, w_est = carry
            new = omnidrive.robot_substep(p, pose, wheels, w_ref, w_est, dt)[:3]
            return new, (wheels, new[1], new[2])

        init = (jnp.zeros((5, 3)), omnidrive.init_wheels((5,)), jnp.zeros((5, 3)))
        return jax.lax.scan(body, init, None, length=n)[1]

    return jax.tree.map(lambda a: np.asarray(a, np.float64), run(p))


def test_encoder_is_exact_without_counts_and_quantized_with_them():
    p, static = default_robot()
    dt = np.float32(1.0 / (static.servo_hz * static.substeps))
    old, new, w_est = _substeps(robot_like(p, counts_per_rev=0.0), 60, dt)
    exact = (new.angle - old.angle) / float(dt)
    np.testing.assert_allclose(w_est, exact, rtol=1e-4, atol=1e-3)
    # ... which is the true mean wheel speed over the step (the angle integrates the speed).
    np.testing.assert_allclose(w_est, 0.5 * (old.speed + new.speed), rtol=1e-3, atol=2e-3)
    assert np.abs(w_est).max() > 5.0  # the wheels did turn
    # With an encoder the estimate is a whole number of counts per step, within one count.
    cpr = 2400.0
    old, new, w_est = _substeps(robot_like(p, counts_per_rev=cpr), 60, dt)
    per = 2 * np.pi / cpr / float(dt)
    np.testing.assert_allclose(w_est / per, np.round(w_est / per), atol=1e-2)
    assert np.all(np.abs(w_est - (new.angle - old.angle) / float(dt)) <= per * (1 + 1e-3))
    assert np.abs(w_est - (new.angle - old.angle) / float(dt)).max() > 0.1 * per
