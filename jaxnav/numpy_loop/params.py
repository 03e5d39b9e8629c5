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
    """Angles wrapped to (-pi, pi] [rad]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# ---------------------------------------------------------------------------------------------
# Parameters and state.


class NPParams(NamedTuple):
    """One trial's parameters as Python floats and float64 arrays (see ``params_from``).

    Field (Appendix B; field units = metres / ``scale_m``): ``h, x_s, y_s, d_hv``,
    ``coeffs`` (4,) centerline ``u = a0 + a1 v + a2 v^2 + a3 v^3``, ``nl_amp, nl_shift,
    nl_cut``, ``scale_m`` [m per field unit], ``half_size_m`` [m], ``grey_min, grey_max,
    grey_res``, ``z_lo, z_hi`` [scalar units]; ``stat_base`` (6,), ``stat_x`` (6,),
    ``stat_y`` (6,): coefficients (ascending powers of v) of the stationarity polynomial
    ``base + X stat_x + Y stat_y``; ``stat_deg``: its degree (5, 3 or 1).
    Noise: ``sensor_sigma, banding_sigma`` [scalar units], ``quantize`` (0/1),
    ``tracking_sigma`` (3,) [m, m, rad], ``dropout_prob``, ``latency_s, latency_jitter_s`` [s],
    ``footprint_m`` [m], ``tracking_delay_s`` [s], ``slip_sigma`` (relative).
    Robot: ``wheel_radius_m, base_radius_m, motor_tau_s`` [m, m, s], ``wheel_speed_max``
    [rad/s], ``kp, ki, kd``, ``counts_per_rev``, ``v_max`` [m/s], ``omega_max`` [rad/s],
    ``wheel_matrix`` (3, 3) body velocity -> wheel speeds, ``wheel_matrix_inv`` (3, 3).
    Navigation: ``v_x, v_y`` [m/s], ``omega_z`` [rad/s], ``direction`` (+1 ridge, -1 trench),
    ``margin`` [scalar units], ``s_off``. Cluster: ``gains`` (15,) [1/s] in C order,
    ``cluster_size`` [m]. Goal: ``goal_xy`` (2,) [m], ``goal_v`` [field units],
    ``goal_is_point``, ``goal_radius_m`` [m], ``travel_sign``, ``hold_steps``,
    ``duration_s`` [s]. Timing: ``dt`` servo period [s], ``substeps``, ``link_slots``.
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
    duration_s: float
    dt: float
    substeps: int
    link_slots: int


def params_from(params: Any, static: Any) -> NPParams:
    """Convert the engine's ``rollout.Params`` and ``rollout.Static`` of ONE trial (unbatched;
    leaves may be NumPy or JAX arrays) into ``NPParams``."""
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
        speed, angle, integral, prev_err: (5, 3) per wheel: speed [rad/s], angle [rad],
            PID integrator [rad], last speed error [rad/s].
        w_est: (5, 3) encoder wheel-speed estimates [rad/s].
        link_cmd: (L, 5, 3) commands sent at steps t-1, t-2, ... (newest first) [m/s, rad/s];
        link_arrive: (L, 5) int64 step each arrives (NEVER if lost);
        applied: (5, 3) command each robot executes; applied_sent: (5,) int64 its send step.
        band_k, band_phase: (K,) print banding wavenumbers [rad/m] and phases [rad].
        wheel_scale, motor_scale: (5, 3) each wheel's radius and motor gain over nominal
            (drawn by the engine at the trial's start; ones without its testbed effects).
        sensor_gain, sensor_offset: (5,) each robot's sensor: it reads ``gain * grey +
            offset`` (drawn by the engine; ones and zeros without its testbed effects).
        history: (H, 5, 3) true poses of the last steps, newest first (the tracking delay).
        in_goal_steps (int), goal_reached, out_of_bounds, diverged (bool): termination.
        s, z (5,), v_cluster (3,), cmd (5, 3), tracking_err_m: the last step's controller
            state, readings [scalar units], AN command, robot commands and robot 1's
            centerline distance [m] (nan before the first step).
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


def state_from(engine_state: Any) -> NPState:
    """``NPState`` from an engine ``rollout.State`` of one trial (e.g. ``rollout.init``)."""
    st, w, lk, m = engine_state, engine_state.wheels, engine_state.link, engine_state.metrics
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
