"""The oracle's parameters and state: the engine's pytrees read into float64 NumPy."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

NEVER = np.iinfo(np.int32).max  # arrival step of a lost packet (the engine's value)
N_ROBOTS = 5


def _f(x: Any) -> float:
    return float(np.asarray(x, np.float64))


def _a(x: Any) -> np.ndarray:
    return np.array(np.asarray(x), np.float64)


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi] [rad].

    Args:
        a: angles [rad], any shape.

    Returns:
        ``a`` wrapped, same shape.
    """
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# ---------------------------------------------------------------------------------------------
# Parameters and state.


class NPParams(NamedTuple):
    """One trial's parameters as Python floats and float64 arrays (see ``params_from``).

    In groups: field (Appendix B; field units = metres / ``scale_m``), ``h`` to
    ``stat_deg``; noise, ``sensor_sigma`` to ``slip_sigma``; robot, ``wheel_radius_m`` to
    ``wheel_matrix_inv``; navigation, ``v_x`` to ``s_off``; cluster, ``gains`` and
    ``cluster_size``; goal, ``goal_xy`` to ``duration_s``; timing, ``dt`` to ``link_slots``.

    Attributes:
        h: the field's height at the origin [scalar units].
        x_s: the field's slope in x [1 / field unit].
        y_s: the field's slope in y [1 / field unit].
        d_hv: the field's half-value distance from the centerline [field units].
        coeffs: (4,) centerline ``u = a0 + a1 v + a2 v^2 + a3 v^3`` [field units].
        nl_amp: amplitude of the x nonlinearity ``nl_amp (u + nl_shift)^2 for u < nl_cut``.
        nl_shift: shift of the x nonlinearity [field units].
        nl_cut: the x nonlinearity is zero from ``u = nl_cut`` on [field units].
        scale_m: [m per field unit].
        half_size_m: half side of the printed mat [m].
        grey_min: grey of ``z_lo``.
        grey_max: grey of ``z_hi``.
        grey_res: the colormap's grey resolution (the print's step when ``quantize``).
        z_lo: field value mapped onto ``grey_min`` [scalar units].
        z_hi: field value mapped onto ``grey_max`` [scalar units].
        stat_base: (6,) coefficients (ascending powers of v) of the stationarity polynomial
            ``base + X stat_x + Y stat_y``, its part that does not depend on the position.
        stat_x: (6,) its coefficients of X.
        stat_y: (6,) its coefficients of Y.
        stat_deg: its degree (5, 3 or 1).
        sensor_sigma: std of the reading noise [scalar units].
        banding_sigma: std of the print banding [scalar units].
        quantize: 1 to print at ``grey_res``, 0 for a continuous print (0/1).
        tracking_sigma: (3,) std of the tracked pose noise [m, m, rad].
        dropout_prob: probability that a command packet is lost.
        latency_s: delay of every command packet [s].
        latency_jitter_s: extra delay, uniform in [0, latency_jitter_s], per packet [s].
        footprint_m: std of the sensor's Gaussian spot on the print [m].
        tracking_delay_s: age of the tracked poses [s].
        slip_sigma: std of the wheel slip factors (relative).
        wheel_radius_m: wheel radius r [m].
        base_radius_m: wheel distance from the robot's centre L [m].
        motor_tau_s: first-order motor time constant [s].
        wheel_speed_max: wheel speed at full voltage [rad/s].
        kp: wheel PID proportional gain [voltage fraction per rad/s].
        ki: wheel PID integral gain [voltage fraction per rad].
        kd: wheel PID derivative gain [voltage fraction per rad/s^2].
        counts_per_rev: encoder counts per wheel revolution (0: exact speed).
        v_max: the robot's speed limit [m/s].
        omega_max: the robot's rotation rate limit [rad/s].
        saturation: ``per_robot`` (each robot's command scaled to the limits on its own)
            or ``formation`` (every robot's by the smallest factor).
        wheel_matrix: (3, 3) body velocity -> wheel speeds [rad/s].
        wheel_matrix_inv: (3, 3) its inverse, wheel speeds -> body velocity.
        v_x: longitudinal speed setpoint [m/s].
        v_y: lateral speed setpoint [m/s].
        omega_z: rotation rate setpoint [rad/s].
        direction: d, +1 ridge, -1 trench.
        margin: straddle criterion margin [scalar units].
        s_off: s when the criterion fails (-1 paper, or 0).
        gains: (15,) shape servo gains K [1/s] in C order (zero for the pose x_c, y_c,
            theta_c).
        cluster_size: the size setpoint of every distance [m].
        goal_xy: (2,) goal point [m].
        goal_v: centerline parameter of the goal [field units].
        goal_is_point: 1 for a point goal, 0 for a finish line.
        goal_radius_m: radius of a point goal [m].
        travel_sign: +1 if travel goes towards increasing centerline parameter, else -1.
        hold_steps: servo steps the goal must be held.
        metric_poses: ``truth`` or ``tracked``: the poses the tracking error is measured
            from (tracked: the true poses plus the tracking noise, without its delay).
        uplink: ``none``, ``readings`` or ``readings_and_poses``: what reaches the
            workstation over the link, late or lost like the commands (the reading of each
            robot, and its tracked pose in the same packet).
        stop_at_goal: whether the trial stops at its goal, or runs on past a point goal to
            ``duration_s`` (a finish line ends it either way).
        duration_s: the trial's duration [s].
        dt: servo period [s].
        substeps: robot steps per servo step.
        link_slots: longest command delay the link holds, in steps, plus one.
    """

    h: float
    x_s: float
    y_s: float
    d_hv: float
    coeffs: np.ndarray
    nl_amp: float
    nl_shift: float
    nl_cut: float
    scale_m: float
    half_size_m: float
    grey_min: float
    grey_max: float
    grey_res: float
    z_lo: float
    z_hi: float
    stat_base: np.ndarray
    stat_x: np.ndarray
    stat_y: np.ndarray
    stat_deg: int
    sensor_sigma: float
    banding_sigma: float
    quantize: float
    tracking_sigma: np.ndarray
    dropout_prob: float
    latency_s: float
    latency_jitter_s: float
    footprint_m: float
    tracking_delay_s: float
    slip_sigma: float
    wheel_radius_m: float
    base_radius_m: float
    motor_tau_s: float
    wheel_speed_max: float
    kp: float
    ki: float
    kd: float
    counts_per_rev: float
    v_max: float
    omega_max: float
    saturation: str
    wheel_matrix: np.ndarray
    wheel_matrix_inv: np.ndarray
    v_x: float
    v_y: float
    omega_z: float
    direction: float
    margin: float
    s_off: float
    gains: np.ndarray
    cluster_size: float
    goal_xy: np.ndarray
    goal_v: float
    goal_is_point: float
    goal_radius_m: float
    travel_sign: float
    hold_steps: int
    metric_poses: str
    uplink: str
    stop_at_goal: bool
    duration_s: float
    dt: float
    substeps: int
    link_slots: int


def params_from(params: Any, static: Any) -> NPParams:
    """Convert the engine's ``rollout.Params`` and ``rollout.Static`` of ONE trial into
    ``NPParams``.

    Args:
        params: the engine's ``rollout.Params`` of one trial (unbatched; leaves may be NumPy
            or JAX arrays; read with ``np.asarray`` only, hence ``Any``).
        static: the engine's ``rollout.Static`` (``servo_hz``, ``substeps``,
            ``link_slots``, ``saturation``, ``metric_poses``, ``uplink``, ``stop_at_goal``).

    Returns:
        the trial's parameters in float64.

    Raises:
        NotImplementedError: if the field is not the paper's (``field.kind`` other than 0).
    """
    fp, nz, rb, nv, g, sp = (
        params.field,
        params.noise,
        params.robot,
        params.nav,
        params.gains,
        params.scenario,
    )
    if int(np.asarray(fp.kind)) != 0:
        raise NotImplementedError(
            "numpy_loop: the reference loop has the paper's fields only "
            f"(kind 0), not kind {int(np.asarray(fp.kind))}"
        )
    a = _a(fp.coeffs)
    # Stationarity of f(v) = (u(v) - X)^2 + (v - Y)^2: f'/2 = u u' - X u' + v - Y.
    du = np.array([a[1], 2 * a[2], 3 * a[3]])
    base = np.convolve(a, du)  # (6,): u u'
    base[1] += 1.0
    sx = np.zeros(6)
    sx[:3] = -du
    sy = np.zeros(6)
    sy[0] = -1.0
    deg = int(np.max(np.nonzero(np.abs(base) > 1e-12 * np.abs(base).max())[0]))
    # Wheel j at alpha_j rolls tangentially: r w_j = -sin(a_j) v_x + cos(a_j) v_y + L omega.
    r, L = _f(rb.wheel_radius_m), _f(rb.base_radius_m)
    alpha = _f(rb.alpha0_rad) + 2.0 * np.pi * np.arange(3) / 3.0
    M = np.stack([-np.sin(alpha), np.cos(alpha), np.full(3, L)], axis=1) / r
    gains = np.concatenate(
        [np.zeros(3), np.full(4, _f(g.k_d)), np.full(3, _f(g.k_beta)), np.full(5, _f(g.k_phi))]
    )
    dt = 1.0 / float(static.servo_hz)
    return NPParams(
        h=_f(fp.h),
        x_s=_f(fp.x_s),
        y_s=_f(fp.y_s),
        d_hv=_f(fp.d_hv),
        coeffs=a,
        nl_amp=_f(fp.nl_amp),
        nl_shift=_f(fp.nl_shift),
        nl_cut=_f(fp.nl_cut),
        scale_m=_f(fp.scale_m),
        half_size_m=_f(fp.half_size_m),
        grey_min=_f(fp.grey_min),
        grey_max=_f(fp.grey_max),
        grey_res=_f(fp.grey_res),
        z_lo=_f(fp.z_lo),
        z_hi=_f(fp.z_hi),
        stat_base=base,
        stat_x=sx,
        stat_y=sy,
        stat_deg=deg,
        sensor_sigma=_f(nz.sensor_sigma),
        banding_sigma=_f(nz.banding_sigma),
        quantize=_f(nz.quantize),
        tracking_sigma=_a(nz.tracking_sigma),
        dropout_prob=_f(nz.dropout_prob),
        latency_s=_f(nz.latency_s),
        latency_jitter_s=_f(nz.latency_jitter_s),
        footprint_m=_f(nz.footprint_m),
        tracking_delay_s=_f(nz.tracking_delay_s),
        slip_sigma=_f(nz.slip_sigma),
        wheel_radius_m=r,
        base_radius_m=L,
        motor_tau_s=_f(rb.motor_tau_s),
        wheel_speed_max=_f(rb.wheel_speed_max_rad_s),
        kp=_f(rb.kp),
        ki=_f(rb.ki),
        kd=_f(rb.kd),
        counts_per_rev=_f(rb.counts_per_rev),
        v_max=_f(rb.v_max_m_s),
        omega_max=_f(rb.omega_max_rad_s),
        saturation=str(static.saturation),
        wheel_matrix=M,
        wheel_matrix_inv=np.linalg.inv(M),
        v_x=_f(nv.v_x),
        v_y=_f(nv.v_y),
        omega_z=_f(nv.omega_z),
        direction=_f(nv.direction),
        margin=_f(nv.margin),
        s_off=_f(nv.s_off),
        gains=gains,
        cluster_size=_f(params.cluster_size),
        goal_xy=_a(sp.goal_xy_m),
        goal_v=_f(sp.goal_v),
        goal_is_point=_f(sp.goal_is_point),
        goal_radius_m=_f(sp.goal_radius_m),
        travel_sign=_f(sp.travel_sign),
        hold_steps=int(np.round(_f(sp.hold_s) / dt)),
        metric_poses=str(static.metric_poses),
        uplink=str(static.uplink),
        stop_at_goal=bool(static.stop_at_goal),
        duration_s=_f(sp.duration_s),
        dt=dt,
        substeps=int(static.substeps),
        link_slots=int(static.link_slots),
    )


class NPState(NamedTuple):
    """One trial's state (float64 unless noted), plus the outputs of the last step.

    Attributes:
        t: servo step index (int).
        pose: (5, 3) true poses [m, m, rad], rows robots 1..5.
        speed: (5, 3) per wheel: speed [rad/s].
        angle: (5, 3) per wheel: angle [rad].
        integral: (5, 3) per wheel: PID integrator [rad].
        prev_err: (5, 3) per wheel: last speed error [rad/s].
        w_est: (5, 3) encoder wheel-speed estimates [rad/s].
        link_cmd: (L, 5, 3) commands sent at steps t-1, t-2, ... (newest first) [m/s, rad/s].
        link_arrive: (L, 5) int64 step each arrives (NEVER if lost).
        applied: (5, 3) command each robot executes.
        applied_sent: (5,) int64 the send step of ``applied``.
        up_ring: (L, 5, k) packets sent to the workstation at steps t-1, t-2, ... (newest
            first): each robot's reading, then its tracked pose with ``readings_and_poses``
            (k = 0 without an uplink).
        up_arrive: (L, 5) int64 step each arrives (NEVER if lost).
        up_held: (5, k) the newest packet of each robot's that has arrived.
        up_held_sent: (5,) int64 the send step of ``up_held``.
        band_k: (K,) print banding wavenumbers [rad/m].
        band_phase: (K,) print banding phases [rad].
        wheel_scale: (5, 3) each wheel's radius over nominal (drawn by the engine at the
            trial's start; ones without its testbed effects).
        motor_scale: (5, 3) each wheel's motor gain over nominal (drawn by the engine at the
            trial's start; ones without its testbed effects).
        sensor_gain: (5,) each robot's sensor gain: it reads ``gain * grey + offset`` (drawn
            by the engine; ones without its testbed effects).
        sensor_offset: (5,) each robot's sensor offset [grey] (drawn by the engine; zeros
            without its testbed effects).
        history: (H, 5, 3) true poses of the last steps, newest first (the tracking delay).
        in_goal_steps: (int) consecutive steps in the goal (termination).
        goal_reached: (bool) the goal was reached and held (termination).
        out_of_bounds: (bool) a robot left the mat (termination).
        diverged: (bool) the state became non-finite (termination).
        s: the last step's controller state (nan before the first step).
        z: (5,) the last step's readings [scalar units] (nan before the first step).
        v_cluster: (3,) the last step's AN command (nan before the first step).
        cmd: (5, 3) the last step's robot commands (nan before the first step).
        tracking_err_m: the last step's centerline distance of robot 1 [m] (nan before the
            first step).
    """

    t: int
    pose: np.ndarray
    speed: np.ndarray
    angle: np.ndarray
    integral: np.ndarray
    prev_err: np.ndarray
    w_est: np.ndarray
    link_cmd: np.ndarray
    link_arrive: np.ndarray
    applied: np.ndarray
    applied_sent: np.ndarray
    up_ring: np.ndarray
    up_arrive: np.ndarray
    up_held: np.ndarray
    up_held_sent: np.ndarray
    band_k: np.ndarray
    band_phase: np.ndarray
    wheel_scale: np.ndarray
    motor_scale: np.ndarray
    sensor_gain: np.ndarray
    sensor_offset: np.ndarray
    history: np.ndarray
    in_goal_steps: int
    goal_reached: bool
    out_of_bounds: bool
    diverged: bool
    s: float
    z: np.ndarray
    v_cluster: np.ndarray
    cmd: np.ndarray
    tracking_err_m: float


class _Ring(NamedTuple):
    cmd: np.ndarray
    arrive: np.ndarray
    applied: np.ndarray
    applied_sent: np.ndarray


_NO_UPLINK = _Ring(
    np.zeros((1, N_ROBOTS, 0)),
    np.full((1, N_ROBOTS), NEVER),
    np.zeros((N_ROBOTS, 0)),
    np.full(N_ROBOTS, -1),
)


def state_from(engine_state: Any) -> NPState:
    """``NPState`` from an engine ``rollout.State`` of one trial (e.g. ``rollout.init``).

    Args:
        engine_state: the engine's ``rollout.State`` of one trial (unbatched; read with
            ``np.asarray`` only, hence ``Any``).

    Returns:
        the trial's state in float64, the last step's outputs nan.
    """
    st, w, lk, m = engine_state, engine_state.wheels, engine_state.link, engine_state.metrics
    up = st.uplink if st.uplink is not None else _NO_UPLINK
    nan = np.full(N_ROBOTS, np.nan)
    return NPState(
        t=int(np.asarray(st.t)),
        pose=_a(st.pose),
        speed=_a(w.speed),
        angle=_a(w.angle),
        integral=_a(w.integral),
        prev_err=_a(w.prev_err),
        w_est=_a(st.w_est),
        link_cmd=_a(lk.cmd),
        link_arrive=np.array(np.asarray(lk.arrive), np.int64),
        applied=_a(lk.applied),
        applied_sent=np.array(np.asarray(lk.applied_sent), np.int64),
        up_ring=_a(up.cmd),
        up_arrive=np.array(np.asarray(up.arrive), np.int64),
        up_held=_a(up.applied),
        up_held_sent=np.array(np.asarray(up.applied_sent), np.int64),
        band_k=_a(st.band.wavenumber),
        band_phase=_a(st.band.phase),
        wheel_scale=np.ones((N_ROBOTS, 3)) if st.hw is None else _a(st.hw.wheel_scale),
        motor_scale=np.ones((N_ROBOTS, 3)) if st.hw is None else _a(st.hw.motor_scale),
        sensor_gain=np.ones(N_ROBOTS) if st.cal is None else _a(st.cal.gain),
        sensor_offset=np.zeros(N_ROBOTS) if st.cal is None else _a(st.cal.offset),
        history=_a(st.pose)[None] if st.pose_hist is None else _a(st.pose_hist),
        in_goal_steps=int(np.asarray(m.in_goal_steps)),
        goal_reached=bool(np.asarray(m.goal_reached)),
        out_of_bounds=bool(np.asarray(m.out_of_bounds)),
        diverged=bool(np.asarray(m.diverged)),
        s=float("nan"),
        z=nan,
        v_cluster=np.full(3, np.nan),
        cmd=np.full((N_ROBOTS, 3), np.nan),
        tracking_err_m=float("nan"),
    )
