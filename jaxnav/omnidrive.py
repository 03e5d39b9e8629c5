"""Three-wheel omnidrive robots (Section II-A): kinematics, wheel-speed PID, motor dynamics.

Each robot turns its body-frame velocity command into wheel speeds (inverse kinematics),
closes a PID loop per wheel on an encoder estimate of the wheel speed, drives a first-order
motor with saturated voltage, and moves by the forward kinematics of the wheel speeds that
result. All of it runs at the robot rate, ``substeps`` times per 10 Hz servo step.

Wheel j sits at angle ``alpha_j = alpha_0 + 2 pi j / 3`` on a circle of radius L (the base
radius) and rolls tangentially, so its rim speed is
``r w_j = -sin(alpha_j) v_x + cos(alpha_j) v_y + L omega``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class RobotParams(NamedTuple):
    """Robot parameters (array leaves). Values in ``conf/robot/`` say where each comes from.

    Attributes:
        wheel_radius_m, base_radius_m: r and L [m].
        alpha0_rad: angle of wheel 1 in the body frame [rad].
        motor_tau_s: first-order motor time constant [s].
        wheel_speed_max_rad_s: wheel speed at full voltage [rad/s].
        kp, ki, kd: wheel PID gains [voltage fraction per rad/s, per rad, per rad/s^2].
        counts_per_rev: encoder counts per wheel revolution (0: exact speed).
        v_max_m_s, omega_max_rad_s: command limits enforced by the robot.
    """

    wheel_radius_m: jax.Array
    base_radius_m: jax.Array
    alpha0_rad: jax.Array
    motor_tau_s: jax.Array
    wheel_speed_max_rad_s: jax.Array
    kp: jax.Array
    ki: jax.Array
    kd: jax.Array
    counts_per_rev: jax.Array
    v_max_m_s: jax.Array
    omega_max_rad_s: jax.Array


class WheelState(NamedTuple):
    """Per-wheel state, each (..., 5, 3): robots x wheels.

    Attributes:
        speed: true wheel speed [rad/s]; angle: wheel angle [rad] (drives the encoder);
        integral: PID integrator [rad]; prev_err: last speed error [rad/s] (PID's D term).
    """

    speed: jax.Array
    angle: jax.Array
    integral: jax.Array
    prev_err: jax.Array


def wheel_angles(p: RobotParams) -> jax.Array:
    """(3,) wheel angles alpha_j [rad] in the body frame."""
    return p.alpha0_rad + jnp.array([0.0, 2.0, 4.0]) * (jnp.pi / 3.0)


class Constants(NamedTuple):
    """What a servo period's robot substeps share, computed once per period.

    Attributes:
        sin_a, cos_a: (3,) sines and cosines of the wheel angles;
        decay: 1 - exp(-dt / motor_tau_s), the motor's exact one-step response.
    """

    sin_a: jax.Array
    cos_a: jax.Array
    decay: jax.Array


def constants(p: RobotParams, dt: jax.Array) -> Constants:
    a = wheel_angles(p)
    return Constants(jnp.sin(a), jnp.cos(a), 1.0 - jnp.exp(-dt / p.motor_tau_s))


def inverse_kinematics(p: RobotParams, v_body: jax.Array,
                       k: Constants | None = None) -> jax.Array:
    """Body velocity (..., 3) [v_x, v_y, omega] -> wheel speeds (..., 3) [rad/s]."""
    k = constants(p, 1.0) if k is None else k
    rim = (-k.sin_a * v_body[..., 0:1] + k.cos_a * v_body[..., 1:2]
           + p.base_radius_m * v_body[..., 2:3])
    return rim / p.wheel_radius_m


def forward_kinematics(p: RobotParams, w: jax.Array, k: Constants | None = None) -> jax.Array:
    """Wheel speeds (..., 3) [rad/s] -> body velocity (..., 3).

    Closed-form inverse of the 3 x 3 wheel matrix M: with wheels 120 degrees apart,
    M^T M = diag(3/2, 3/2, 3 L^2), so M^-1 = (M^T M)^-1 M^T and no solve is needed.
    """
    k = constants(p, 1.0) if k is None else k
    rim = w * p.wheel_radius_m
    vx = -(2.0 / 3.0) * jnp.sum(k.sin_a * rim, axis=-1)
    vy = (2.0 / 3.0) * jnp.sum(k.cos_a * rim, axis=-1)
    om = jnp.sum(rim, axis=-1) / (3.0 * p.base_radius_m)
    return jnp.stack([vx, vy, om], axis=-1)


def init_wheels(shape: tuple[int, ...]) -> WheelState:
    z = jnp.zeros(shape + (3,))
    return WheelState(z, z, z, z)


def _encoder_speed(p: RobotParams, angle_old: jax.Array, angle_new: jax.Array,
                   dt: jax.Array) -> jax.Array:
    """Wheel speed estimated from encoder counts over one robot step [rad/s]."""
    cpr = jnp.where(p.counts_per_rev > 0, p.counts_per_rev, 1.0)
    per_count = 2.0 * jnp.pi / cpr
    counts = jnp.floor(angle_new / per_count) - jnp.floor(angle_old / per_count)
    return jnp.where(p.counts_per_rev > 0, counts * per_count, angle_new - angle_old) / dt


def robot_substep(
    p: RobotParams, pose: jax.Array, wheels: WheelState, w_ref: jax.Array,
    w_est: jax.Array, dt: jax.Array, k: Constants | None = None
) -> tuple[jax.Array, WheelState, jax.Array]:
    """One robot-rate step for all robots.

    Arguments:
        pose: (..., 5, 3) true poses [m, m, rad] (heading not wrapped: see :func:`drive`);
        wheels: wheel state; w_ref: (..., 5, 3) wheel speed setpoints [rad/s];
        w_est: (..., 5, 3) encoder speed estimate from the previous step [rad/s];
        dt: robot step [s]; k: the period's constants (default ``constants(p, dt)``).

    Returns:
        new pose, new wheel state, new encoder estimate.
    """
    k = constants(p, dt) if k is None else k
    err = w_ref - w_est
    integral = wheels.integral + err * dt
    u_raw = p.kp * err + p.ki * integral + p.kd * (err - wheels.prev_err) / dt
    u = jnp.clip(u_raw, -1.0, 1.0)
    # Anti-windup: hold the integrator while the voltage is saturated in the error's direction.
    integral = jnp.where((u != u_raw) & (jnp.sign(err) == jnp.sign(u_raw)), wheels.integral,
                         integral)
    # Exact discretisation of tau dw/dt = w_max u - w (stable for any dt).
    speed = wheels.speed + k.decay * (p.wheel_speed_max_rad_s * u - wheels.speed)
    mean_speed = 0.5 * (wheels.speed + speed)
    angle = wheels.angle + mean_speed * dt
    v_body = forward_kinematics(p, mean_speed, k)
    th_mid = pose[..., 2] + 0.5 * v_body[..., 2] * dt
    c, s = jnp.cos(th_mid), jnp.sin(th_mid)
    dx = (c * v_body[..., 0] - s * v_body[..., 1]) * dt
    dy = (s * v_body[..., 0] + c * v_body[..., 1]) * dt
    new_pose = jnp.stack([pose[..., 0] + dx, pose[..., 1] + dy,
                          pose[..., 2] + v_body[..., 2] * dt], axis=-1)
    w_est_new = _encoder_speed(p, wheels.angle, angle, dt)
    return new_pose, WheelState(speed, angle, integral, err), w_est_new


def drive(
    p: RobotParams, pose: jax.Array, wheels: WheelState, w_est: jax.Array,
    v_body_cmd: jax.Array, dt_servo: jax.Array, substeps: int
) -> tuple[jax.Array, WheelState, jax.Array]:
    """Hold a body-frame command (..., 5, 3) for one servo period, ``substeps`` robot steps.

    The heading is wrapped once at the end of the period, not at every substep.
    """
    dt = dt_servo / substeps
    k = constants(p, dt)
    w_ref = inverse_kinematics(p, v_body_cmd, k)

    def body(carry, _):
        pose, wheels, w_est = carry
        return robot_substep(p, pose, wheels, w_ref, w_est, dt, k), None

    (pose, wheels, w_est), _ = jax.lax.scan(body, (pose, wheels, w_est), None, length=substeps,
                                            unroll=True)
    theta = jnp.arctan2(jnp.sin(pose[..., 2]), jnp.cos(pose[..., 2]))
    return pose.at[..., 2].set(theta), wheels, w_est
