"""Three-wheel omnidrive robots (Section II-A): kinematics, wheel-speed PID, motor dynamics.

Each robot turns its body-frame velocity command into wheel speeds (inverse kinematics),
closes a PID loop per wheel on an encoder estimate of the wheel speed, drives a first-order
motor with saturated voltage, and moves by the forward kinematics of the wheel speeds that
result. All of it runs at the robot rate, ``substeps`` times per 10 Hz servo step.

Two imperfections of real robots, each off at zero (see ``Hardware``): robots that differ
from one another, drawn once per trial (each wheel's effective radius and each motor's gain off
the nominal values the robot's own controller assumes, so that a robot drives a little faster
or slower than commanded), and wheel slip, a random relative error of each robot's body
velocity, drawn anew every servo period.

Wheel j sits at angle ``alpha_j = alpha_0 + 2 pi j / 3`` on a circle of radius L (the base
radius) and rolls tangentially, so its rim speed is
``r w_j = -sin(alpha_j) v_x + cos(alpha_j) v_y + L omega``.
"""

from __future__ import annotations

from typing import NamedTuple, cast

import jax
import jax.numpy as jnp

from jaxnav.model.angles import sincos, small_rotation, wrap
from jaxnav.model.lanes import Leaf


class RobotParams(NamedTuple):
    """Robot parameters (array leaves). Values in ``conf/robot/`` say where each comes from.

    Attributes:
        wheel_radius_m: r, the wheels' radius [m].
        base_radius_m: L, the radius of the circle the wheels sit on [m].
        body_radius_m: radius of the chassis [m] (two robots closer than twice it collide).
        alpha0_rad: angle of wheel 1 in the body frame [rad].
        motor_tau_s: first-order motor time constant [s].
        wheel_speed_max_rad_s: wheel speed at full voltage [rad/s].
        kp: wheel PID proportional gain [voltage fraction per rad/s].
        ki: wheel PID integral gain [voltage fraction per rad].
        kd: wheel PID derivative gain [voltage fraction per rad/s^2].
        counts_per_rev: encoder counts per wheel revolution (0: exact speed).
        v_max_m_s: limit on the commanded translational speed, enforced by the robot [m/s].
        omega_max_rad_s: limit on the commanded rotation rate, enforced by the robot
            [rad/s].
    """

    wheel_radius_m: Leaf
    base_radius_m: Leaf
    body_radius_m: Leaf
    alpha0_rad: Leaf
    motor_tau_s: Leaf
    wheel_speed_max_rad_s: Leaf
    kp: Leaf
    ki: Leaf
    kd: Leaf
    counts_per_rev: Leaf
    v_max_m_s: Leaf
    omega_max_rad_s: Leaf


class Hardware(NamedTuple):
    """One trial's robots as built, each (n, 3, ...): robots x wheels.

    Attributes:
        wheel_scale: effective wheel radius over the nominal ``wheel_radius_m`` (worn or
            compressed tyres, a wheel's contact point): rim speed is ``w r wheel_scale``.
        motor_scale: motor gain over the nominal (free speed at full voltage is
            ``wheel_speed_max_rad_s motor_scale``).
    """

    wheel_scale: Leaf
    motor_scale: Leaf


def nominal_hardware(shape: tuple[int, ...]) -> Hardware:
    """Robots exactly as designed: every scale 1.

    Args:
        shape: the robots' shape, as (n,) (each scale gets a trailing axis of 3 wheels).

    Returns:
        The hardware, each scale ones of ``shape + (3,)``.
    """
    one = jnp.ones(shape + (3,))
    return Hardware(one, one)


def draw_hardware(
    wheel_radius_sigma: jax.Array, motor_gain_sigma: jax.Array, key: jax.Array, n_robots: int
) -> Hardware:
    """Each wheel's radius and motor gain off nominal by relative Gaussian errors of the
    given stds, independently per robot and wheel (exactly nominal at zero).

    Args:
        wheel_radius_sigma: relative std of each wheel's effective radius.
        motor_gain_sigma: relative std of each motor's gain.
        key: the trial's hardware key.
        n_robots: n, robots in the cluster.

    Returns:
        The trial's robots as built, each scale (n, 3).
    """
    k_r, k_m = jax.random.split(key)
    shape = (n_robots, 3)
    return Hardware(
        1.0 + wheel_radius_sigma * jax.random.normal(k_r, shape),
        1.0 + motor_gain_sigma * jax.random.normal(k_m, shape),
    )


def slip_factors(slip_sigma: jax.Array, eps: jax.Array) -> jax.Array:
    """(n, 3, ...) factors on each robot's body velocity (v_x, v_y, omega) for one servo
    period: ``1 + slip_sigma eps`` from standard normal draws ``eps`` (exactly 1 at zero).

    Args:
        slip_sigma: (...) relative std of the slip.
        eps: (n, 3, ...) standard normal draws.

    Returns:
        (n, 3, ...) the factors.
    """
    return 1.0 + slip_sigma * eps


class WheelState(NamedTuple):
    """Per-wheel state, each (n, 3, ...): robots x wheels (any batch axes last).

    Attributes:
        speed: true wheel speed [rad/s].
        angle: wheel angle [rad] (drives the encoder).
        integral: PID integrator [rad].
        prev_err: last speed error [rad/s] (PID's D term).
    """

    speed: Leaf
    angle: Leaf
    integral: Leaf
    prev_err: Leaf


def wheel_angles(p: RobotParams) -> jax.Array:
    """(3, ...) wheel angles alpha_j [rad] in the body frame.

    Args:
        p: the robots' parameters (``alpha0_rad`` (...), the angle of wheel 1).

    Returns:
        (3, ...) ``alpha0_rad + 2 pi j / 3`` for wheels j = 0, 1, 2 [rad].
    """
    steps = jnp.array([0.0, 2.0, 4.0]).reshape((3,) + (1,) * jnp.ndim(p.alpha0_rad))
    return p.alpha0_rad + steps * (jnp.pi / 3.0)


class Constants(NamedTuple):
    """What a servo period's robot substeps share, computed once per period.

    Attributes:
        sin_a: (3,) sines of the wheel angles.
        cos_a: (3,) cosines of the wheel angles.
        decay: 1 - exp(-dt / motor_tau_s), the motor's exact one-step response.
        inv_dt: 1 / dt [1/s].
        kd_dt: the PID's kd / dt.
        encoder: whether the robot counts encoder ticks (``counts_per_rev`` > 0).
        per_count: wheel angle of one tick [rad] (2 pi without an encoder).

    Divisions cost a CPU several multiplies each, so the substeps multiply by these.
    """

    sin_a: jax.Array
    cos_a: jax.Array
    decay: jax.Array
    inv_dt: jax.Array | float
    kd_dt: jax.Array
    encoder: jax.Array
    per_count: jax.Array


def constants(p: RobotParams, dt: jax.Array | float) -> Constants:
    """The substeps' shared constants for robot step ``dt``.

    Args:
        p: the robots' parameters.
        dt: the robot step [s].

    Returns:
        The constants (``Constants``), with the shapes of ``p``'s leaves (and a leading
            (3,) wheel axis for the sines and cosines).
    """
    a = wheel_angles(p)
    encoder = p.counts_per_rev > 0
    per_count = 2.0 * jnp.pi / jnp.where(encoder, p.counts_per_rev, 1.0)
    return Constants(
        jnp.sin(a),
        jnp.cos(a),
        1.0 - jnp.exp(-dt / p.motor_tau_s),
        1.0 / dt,
        p.kd / dt,
        encoder,
        per_count,
    )


# The robot-rate loop works on columns: an (n, 3, ...) array as a tuple of three (n, ...)
# arrays (x, y, theta or wheels 1-3), so that it never slices or re-stacks the short axis
# of three at a substep. The public per-robot functions take (..., 3) and split the last axis.
Cols = tuple[jax.Array, jax.Array, jax.Array]
# Substeps unrolled in groups of this many: XLA then fuses across them (4.2 against 5.2 ms a
# servo step at batch 2048 on one CPU core); unrolled all ten, its fusion recomputes shared
# terms and runs a thousand times slower.
UNROLL_SUBSTEPS = 5


def _cols(a: jax.Array) -> Cols:
    """(n, 3, ...) -> three (n, ...) columns (the lanes layout of ``jaxnav.lanes``)."""
    return a[:, 0], a[:, 1], a[:, 2]


def _stack(c: Cols) -> jax.Array:
    return jnp.stack(c, axis=1)


def _last_cols(a: jax.Array) -> Cols:
    """(..., 3) -> three (...) columns."""
    return a[..., 0], a[..., 1], a[..., 2]


def _inverse_cols(p: RobotParams, v: Cols, k: Constants) -> Cols:
    return tuple(
        (-k.sin_a[j] * v[0] + k.cos_a[j] * v[1] + p.base_radius_m * v[2]) / p.wheel_radius_m
        for j in range(3)
    )


def _forward_cols(p: RobotParams, w: Cols, k: Constants, rim_scale: Cols | None = None) -> Cols:
    """Body velocity from wheel speeds; ``rim_scale``: each wheel's radius over nominal."""
    rim = [wj * p.wheel_radius_m for wj in w]
    if rim_scale is not None:
        rim = [r * c for r, c in zip(rim, rim_scale, strict=True)]
    vx = -(2.0 / 3.0) * cast(jax.Array, sum(k.sin_a[j] * rim[j] for j in range(3)))
    vy = (2.0 / 3.0) * cast(jax.Array, sum(k.cos_a[j] * rim[j] for j in range(3)))
    return vx, vy, cast(jax.Array, sum(rim)) / (3.0 * p.base_radius_m)


def inverse_kinematics(p: RobotParams, v_body: jax.Array, k: Constants | None = None) -> jax.Array:
    """Body velocity (..., 3) [v_x, v_y, omega] -> wheel speeds (..., 3) [rad/s].

    Args:
        p: the robots' parameters (r, L and the wheel angles).
        v_body: (..., 3) body-frame velocity (v_x [m/s], v_y [m/s], omega [rad/s]).
        k: precomputed constants (only the wheel angles are used; default:
            ``constants(p, 1.0)``).

    Returns:
        (..., 3) wheel speeds w_j [rad/s].
    """
    k = constants(p, 1.0) if k is None else k
    return jnp.stack(_inverse_cols(p, _last_cols(v_body), k), axis=-1)


def forward_kinematics(p: RobotParams, w: jax.Array, k: Constants | None = None) -> jax.Array:
    """Wheel speeds (..., 3) [rad/s] -> body velocity (..., 3).

    Closed-form inverse of the 3 x 3 wheel matrix M: with wheels 120 degrees apart,
    M^T M = diag(3/2, 3/2, 3 L^2), so M^-1 = (M^T M)^-1 M^T and no solve is needed.

    Args:
        p: the robots' parameters (r, L and the wheel angles).
        w: (..., 3) wheel speeds w_j [rad/s].
        k: precomputed constants (only the wheel angles are used; default:
            ``constants(p, 1.0)``).

    Returns:
        (..., 3) body-frame velocity (v_x [m/s], v_y [m/s], omega [rad/s]).
    """
    k = constants(p, 1.0) if k is None else k
    return jnp.stack(_forward_cols(p, _last_cols(w), k), axis=-1)


def init_wheels(shape: tuple[int, ...]) -> WheelState:
    """Wheels at rest: every field zero.

    Args:
        shape: the robots' shape, as (n,) (each field gets a trailing axis of 3 wheels).

    Returns:
        The wheel state, each field zeros of ``shape + (3,)``.
    """
    z = jnp.zeros(shape + (3,))
    return WheelState(z, z, z, z)


def _ticks(k: Constants, angle: jax.Array) -> jax.Array:
    """Encoder ticks counted at wheel angle ``angle`` [rad] (a float count)."""
    return jnp.floor(angle / k.per_count)


def _wheel_step(
    k: Constants,
    p: RobotParams,
    dt: jax.Array,
    speed,
    angle,
    integral,
    prev_err,
    ticks,
    w_ref,
    w_est,
    w_max,
):
    """PID, motor and encoder of one wheel column (each argument (n, ...); ``ticks``: the
    encoder's count at ``angle``; ``w_max`` the motors' free speed [rad/s])."""
    err = w_ref - w_est
    new_integral = integral + err * dt
    u_raw = p.kp * err + p.ki * new_integral + k.kd_dt * (err - prev_err)
    u = jnp.clip(u_raw, -1.0, 1.0)
    # Anti-windup: hold the integrator while the voltage is saturated in the error's direction
    # (saturated, u_raw is not zero).
    new_integral = jnp.where(
        (u != u_raw) & jnp.where(u_raw > 0, err > 0, err < 0), integral, new_integral
    )
    # Exact discretisation of tau dw/dt = w_max u - w (stable for any dt).
    new_speed = speed + k.decay * (w_max * u - speed)
    mean_speed = 0.5 * (speed + new_speed)
    new_angle = angle + mean_speed * dt
    # The encoder's estimate: ticks counted over the step (the exact angle without one).
    new_ticks = _ticks(k, new_angle)
    w_est = jnp.where(k.encoder, (new_ticks - ticks) * k.per_count, new_angle - angle) * k.inv_dt
    return (new_speed, new_angle, new_integral, err), mean_speed, w_est, new_ticks


def _substep_cols(
    p: RobotParams,
    k: Constants,
    dt: jax.Array,
    pose: Cols,
    wheels: WheelState,
    ticks: tuple[jax.Array, ...],
    w_ref: Cols,
    w_est: tuple[jax.Array, ...],
    heading_cs: tuple[jax.Array, jax.Array],
    hw: Hardware | None = None,
    slip: Cols | None = None,
) -> tuple[
    Cols, WheelState, tuple[jax.Array, ...], tuple[jax.Array, ...], tuple[jax.Array, jax.Array]
]:
    """``robot_substep`` on columns (``wheels`` holds a Cols per field; ``ticks`` each
    wheel's encoder count; ``hw`` a Cols per field, ``slip`` the body-velocity factors)."""
    w_max = (
        [p.wheel_speed_max_rad_s] * 3
        if hw is None
        else [p.wheel_speed_max_rad_s * c for c in hw.motor_scale]
    )
    out = [
        _wheel_step(
            k,
            p,
            dt,
            wheels.speed[j],
            wheels.angle[j],
            wheels.integral[j],
            wheels.prev_err[j],
            ticks[j],
            w_ref[j],
            w_est[j],
            w_max[j],
        )
        for j in range(3)
    ]
    new_wheels = WheelState(*zip(*(o[0] for o in out), strict=True))
    vx, vy, om = _forward_cols(
        p, tuple(o[1] for o in out), k, None if hw is None else hw.wheel_scale
    )
    if slip is not None:
        vx, vy, om = vx * slip[0], vy * slip[1], om * slip[2]
    # Midpoint rule in the heading: turn half the substep's angle, move, turn the other half.
    # The turn is small, so its rotation comes from a series rather than sin and cos.
    half_c, half_s = small_rotation(0.5 * om * dt)
    c, s = _rotate(heading_cs, half_c, half_s)
    new_pose = (
        pose[0] + (c * vx - s * vy) * dt,
        pose[1] + (s * vx + c * vy) * dt,
        pose[2] + om * dt,
    )
    return (
        new_pose,
        new_wheels,
        tuple(o[3] for o in out),
        tuple(o[2] for o in out),
        _rotate((c, s), half_c, half_s),
    )


def _rotate(
    cs: tuple[jax.Array, jax.Array], c: jax.Array, s: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """(cos, sin) of the sum of two angles from the (cos, sin) of each."""
    return cs[0] * c - cs[1] * s, cs[1] * c + cs[0] * s


def robot_substep(
    p: RobotParams,
    pose: jax.Array,
    wheels: WheelState,
    w_ref: jax.Array,
    w_est: jax.Array,
    dt: jax.Array,
    k: Constants | None = None,
    heading_cs: tuple[jax.Array, jax.Array] | None = None,
) -> tuple[jax.Array, WheelState, jax.Array, tuple[jax.Array, jax.Array]]:
    """One robot-rate step for all robots.

    Args:
        p: the robots' parameters.
        pose: (..., 5, 3) true poses [m, m, rad] (heading not wrapped: see ``drive``).
        wheels: wheel state, each field (..., 5, 3).
        w_ref: (..., 5, 3) wheel speed setpoints [rad/s].
        w_est: (..., 5, 3) encoder speed estimate from the previous step [rad/s].
        dt: robot step [s].
        k: the period's constants (default ``constants(p, dt)``).
        heading_cs: (cos, sin) of the heading, each (..., 5) (default: from ``pose``).

    Returns:
        New pose, new wheel state, new encoder estimate, (cos, sin) of the new heading.
    """
    k = constants(p, dt) if k is None else k
    if heading_cs is None:
        heading_cs = (jnp.cos(pose[..., 2]), jnp.sin(pose[..., 2]))
    wheel_cols = WheelState(*map(_last_cols, wheels))
    pose_cols, new_wheels, _, w_est_cols, cs = _substep_cols(
        p,
        k,
        dt,
        _last_cols(pose),
        wheel_cols,
        tuple(_ticks(k, a) for a in wheel_cols.angle),
        _last_cols(w_ref),
        _last_cols(w_est),
        heading_cs,
    )
    out = [jnp.stack(c, axis=-1) for c in (pose_cols, *new_wheels, w_est_cols)]
    return out[0], WheelState(*out[1:5]), out[5], cs


def drive(
    p: RobotParams,
    pose: jax.Array,
    wheels: WheelState,
    w_est: jax.Array,
    v_body_cmd: jax.Array,
    dt_servo: jax.Array,
    substeps: int,
    hw: Hardware | None = None,
    slip: jax.Array | None = None,
) -> tuple[jax.Array, WheelState, jax.Array]:
    """Hold a body-frame command (n, 3, ...) for one servo period, ``substeps`` robot steps.

    Poses, wheel states and ``hw`` are (n, 3, ...) too (the lanes layout of
    ``jaxnav.lanes``: any batch axes last). The robots' own controllers (the inverse
    kinematics, the PID) assume the nominal values.

    The heading is wrapped once at the end of the period, not at every substep, and its sine
    and cosine are taken once at the start: substeps turn them by small rotations.

    Args:
        p: the robots' parameters.
        pose: (n, 3, ...) true poses [m, m, rad].
        wheels: wheel state, each field (n, 3, ...).
        w_est: (n, 3, ...) encoder wheel-speed estimates of the last robot step [rad/s].
        v_body_cmd: (n, 3, ...) body-frame commands (v_x [m/s], v_y [m/s], omega [rad/s]).
        dt_servo: servo period [s].
        substeps: robot steps per servo period.
        hw: the trial's robots as built, each (n, 3, ...) (default: nominal).
        slip: (n, 3, ...) factors on each robot's body velocity during this period
            (default: none).

    Returns:
        The poses one servo period later (n, 3, ...) [m, m, rad] (headings wrapped), the
            wheel state and the encoder estimates (n, 3, ...) [rad/s].
    """
    dt = dt_servo / substeps
    k = constants(p, dt)
    w_ref = _inverse_cols(p, _cols(v_body_cmd), k)
    hw_cols = None if hw is None else Hardware(*map(_cols, hw))
    slip_cols = None if slip is None else _cols(slip)

    def body(carry, _):
        return _substep_cols(p, k, dt, *carry[:3], w_ref, *carry[3:], hw_cols, slip_cols), None

    x, y, theta = _cols(pose)
    sin, cos = sincos(theta)
    wheel_cols = WheelState(*map(_cols, wheels))
    carry = (
        (x, y, theta),
        wheel_cols,
        tuple(_ticks(k, a) for a in wheel_cols.angle),
        _cols(w_est),
        (cos, sin),
    )
    (pose_cols, new_wheels, _, w_est_cols, _), _ = jax.lax.scan(
        body, carry, None, length=substeps, unroll=min(UNROLL_SUBSTEPS, substeps)
    )
    return (
        _stack((pose_cols[0], pose_cols[1], wrap(pose_cols[2]))),
        WheelState(*map(_stack, new_wheels)),
        _stack(w_est_cols),
    )
