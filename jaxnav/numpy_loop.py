"""The engine's model as a plain NumPy loop: an independent test oracle and a speed baseline.

This is the servo step of :mod:`jaxnav.rollout` written the way a straightforward port of the
paper's MATLAB would look: float64 NumPy arrays within a step, Python loops over the robot
substeps, the servo steps and the trials. It imports no JAX (not even through other
``jaxnav`` modules); the engine's ``Params`` / ``Static`` / ``State`` are read with
``np.asarray`` only. (Importing it as ``jaxnav.numpy_loop`` runs the package's
``__init__``, which does import JAX; the module itself needs none of it.)

Each servo step (10 Hz) does what the engine's step does for the dynamics:

    sense (field value and centerline distance under each robot, print banding seen through
    the sensor's footprint, grey map, quantization and saturation, sensor noise; tracking
    delay and noise on the poses)
    -> s (eqs. 6-7) -> AN command (eqs. 3-5) -> resolved rate (eq. 2, Appendix A)
    -> world to body frame -> speed limits -> servo link (dropout, latency, jitter)
    -> robots (wheel PID, motor with its own gain, encoders, kinematics with each wheel's own
    radius, slip on the body velocity), ``substeps`` times.

and keeps the few termination flags that decide whether a trial still moves (goal reached
and held, a robot off the mat, a non-finite state, the trial's duration); the engine's other
metric accumulators are not replicated.

Where it computes the same quantity as the engine, it does so by another route, so that it
checks the engine rather than repeating it:

- centerline distance: the exact real roots of the quintic stationarity condition
  ``(u(v) - X) u'(v) + (v - Y) = 0`` (eigenvalues of its companion matrix) instead of the
  engine's sampled grid plus clipped Newton steps;
- robot velocities: the 15 x 15 analytic Jacobian ``J(R) = dC/dR`` of the forward kinematics
  (eqs. 8-22) and ``np.linalg.solve(J, C_dot)`` (eq. 2 as the paper writes it), instead of the
  engine's forward-mode derivative of the closed-form inverse kinematics;
- wheel kinematics: the 3 x 3 wheel matrix inverted numerically once, instead of the engine's
  closed form; the midpoint heading of each substep by ``cos``/``sin`` of the angle itself,
  instead of the engine's recurrence of small rotations; angle wrapping by ``np.mod``.

Random numbers come from a ``numpy.random.Generator``; they do not reproduce the engine's
streams, but with the ``noise=none`` preset every effect is multiplied by zero and a step
agrees with the engine's to float32 rounding.

API: :func:`params_from`, :func:`state_from`, :func:`step`, :func:`run`, :func:`run_trials`.
"""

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
    """One trial's parameters as Python floats and float64 arrays (see :func:`params_from`).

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
    leaves may be NumPy or JAX arrays) into :class:`NPParams`."""
    fp, nz, rb, nv, g, sp = (params.field, params.noise, params.robot, params.nav,
                             params.gains, params.scenario)
    if int(np.asarray(fp.kind)) != 0:
        raise NotImplementedError("numpy_loop: the reference loop has the paper's fields only "
                                  f"(kind 0), not kind {int(np.asarray(fp.kind))}")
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
    gains = np.concatenate([np.zeros(3), np.full(4, _f(g.k_d)), np.full(3, _f(g.k_beta)),
                            np.full(5, _f(g.k_phi))])
    dt = 1.0 / float(static.servo_hz)
    return NPParams(
        h=_f(fp.h), x_s=_f(fp.x_s), y_s=_f(fp.y_s), d_hv=_f(fp.d_hv), coeffs=a,
        nl_amp=_f(fp.nl_amp), nl_shift=_f(fp.nl_shift), nl_cut=_f(fp.nl_cut),
        scale_m=_f(fp.scale_m), half_size_m=_f(fp.half_size_m), grey_min=_f(fp.grey_min),
        grey_max=_f(fp.grey_max), grey_res=_f(fp.grey_res), z_lo=_f(fp.z_lo), z_hi=_f(fp.z_hi),
        stat_base=base, stat_x=sx, stat_y=sy, stat_deg=deg,
        sensor_sigma=_f(nz.sensor_sigma), banding_sigma=_f(nz.banding_sigma),
        quantize=_f(nz.quantize), tracking_sigma=_a(nz.tracking_sigma),
        dropout_prob=_f(nz.dropout_prob), latency_s=_f(nz.latency_s),
        latency_jitter_s=_f(nz.latency_jitter_s), footprint_m=_f(nz.footprint_m),
        tracking_delay_s=_f(nz.tracking_delay_s), slip_sigma=_f(nz.slip_sigma),
        wheel_radius_m=r, base_radius_m=L, motor_tau_s=_f(rb.motor_tau_s),
        wheel_speed_max=_f(rb.wheel_speed_max_rad_s), kp=_f(rb.kp), ki=_f(rb.ki), kd=_f(rb.kd),
        counts_per_rev=_f(rb.counts_per_rev), v_max=_f(rb.v_max_m_s),
        omega_max=_f(rb.omega_max_rad_s), wheel_matrix=M, wheel_matrix_inv=np.linalg.inv(M),
        v_x=_f(nv.v_x), v_y=_f(nv.v_y), omega_z=_f(nv.omega_z), direction=_f(nv.direction),
        margin=_f(nv.margin), s_off=_f(nv.s_off), gains=gains,
        cluster_size=_f(params.cluster_size), goal_xy=_a(sp.goal_xy_m), goal_v=_f(sp.goal_v),
        goal_is_point=_f(sp.goal_is_point), goal_radius_m=_f(sp.goal_radius_m),
        travel_sign=_f(sp.travel_sign), hold_steps=int(np.round(_f(sp.hold_s) / dt)),
        duration_s=_f(sp.duration_s), dt=dt, substeps=int(static.substeps),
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
    """:class:`NPState` from an engine ``rollout.State`` of one trial (e.g. ``rollout.init``)."""
    st, w, lk, m = engine_state, engine_state.wheels, engine_state.link, engine_state.metrics
    nan = np.full(N_ROBOTS, np.nan)
    return NPState(
        t=int(np.asarray(st.t)), pose=_a(st.pose), speed=_a(w.speed), angle=_a(w.angle),
        integral=_a(w.integral), prev_err=_a(w.prev_err), w_est=_a(st.w_est),
        link_cmd=_a(lk.cmd), link_arrive=np.array(np.asarray(lk.arrive), np.int64),
        applied=_a(lk.applied), applied_sent=np.array(np.asarray(lk.applied_sent), np.int64),
        band_k=_a(st.band.wavenumber), band_phase=_a(st.band.phase),
        wheel_scale=np.ones((N_ROBOTS, 3)) if st.hw is None else _a(st.hw.wheel_scale),
        motor_scale=np.ones((N_ROBOTS, 3)) if st.hw is None else _a(st.hw.motor_scale),
        history=_a(st.pose)[None] if st.pose_hist is None else _a(st.pose_hist),
        in_goal_steps=int(np.asarray(m.in_goal_steps)),
        goal_reached=bool(np.asarray(m.goal_reached)),
        out_of_bounds=bool(np.asarray(m.out_of_bounds)), diverged=bool(np.asarray(m.diverged)),
        s=float("nan"), z=nan, v_cluster=np.full(3, np.nan), cmd=np.full((N_ROBOTS, 3), np.nan),
        tracking_err_m=float("nan"),
    )


# ---------------------------------------------------------------------------------------------
# Field (Appendix B).


def project(p: NPParams, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest centerline point of field-unit positions ``uv`` (n, 2).

    The minima of f(v) = (u(v) - X)^2 + (v - Y)^2 are among the real roots of f'(v) = 0, a
    polynomial of degree 5 (cubic centerline), 3 (quadratic) or 1 (line). All its roots come
    from the eigenvalues of its companion matrix; f is evaluated at their real parts (a complex
    root's real part cannot beat the real global minimum) and the smallest wins.

    Returns:
        d2: (n,) squared distance [field units^2]; v: (n,) parameter of the nearest point.
    """
    X, Y = uv[:, 0], uv[:, 1]
    c = p.stat_base + X[:, None] * p.stat_x + Y[:, None] * p.stat_y  # (n, 6), ascending
    n = p.stat_deg
    monic = c[:, :n] / c[:, n:n + 1]
    if n == 1:
        roots = -monic
    else:
        comp = np.zeros((len(X), n, n))
        comp[:, 1:, :-1] = np.eye(n - 1)
        comp[:, :, -1] = -monic
        roots = np.linalg.eigvals(comp).real  # (n_points, n)
    a = p.coeffs
    u = a[0] + roots * (a[1] + roots * (a[2] + roots * a[3]))
    f = (u - X[:, None]) ** 2 + (roots - Y[:, None]) ** 2
    best = np.argmin(f, axis=1)
    rows = np.arange(len(X))
    return f[rows, best], roots[rows, best]


def value_and_distance(p: NPParams, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Field at positions ``xy`` (n, 2) [m].

    Returns:
        z: (n,) [scalar units]; dist_m: (n,) centerline distance [m]; v: (n,) nearest-point
        parameter [field units].
    """
    uv = np.asarray(xy, np.float64) / p.scale_m
    d2, v = project(p, uv)
    u, w = uv[:, 0], uv[:, 1]
    x_nl = np.where(u < p.nl_cut, p.nl_amp * (u + p.nl_shift) ** 2, 0.0)
    z = p.h * (p.y_s * w + 1.0) * (p.x_s * u + 1.0 + x_nl) / (d2 / p.d_hv**2 + 1.0)
    return z, np.sqrt(d2) * p.scale_m, v


def read(p: NPParams, state: NPState, z_true: np.ndarray, xy: np.ndarray,
         eps: np.ndarray) -> np.ndarray:
    """Readings (5,) [scalar units]: print (z + banding, grey map, quantization, saturation),
    then sensor noise ``sensor_sigma * eps`` in grey, saturation, back to scalar units."""
    band = 0.0
    if len(state.band_k):
        # A Gaussian spot of std footprint_m averages cos(k y) to exp(-(k footprint_m)^2/2) of it.
        amp = p.banding_sigma * np.sqrt(2.0 / len(state.band_k)) * np.exp(
            -0.5 * (state.band_k * p.footprint_m) ** 2)
        band = (amp * np.cos(np.outer(xy[:, 1], state.band_k) + state.band_phase)).sum(axis=1)
    grey_per_unit = (p.grey_max - p.grey_min) / (p.z_hi - p.z_lo)
    grey = p.grey_min + (z_true + band - p.z_lo) * grey_per_unit
    res = p.grey_res * p.quantize
    if res > 0:
        grey = np.round(grey / res) * res
    grey = np.clip(np.clip(grey, 0.0, 1.0) + p.sensor_sigma * grey_per_unit * eps, 0.0, 1.0)
    return p.z_lo + (grey - p.grey_min) / grey_per_unit


# ---------------------------------------------------------------------------------------------
# Cluster space (Section II-B, Appendix A).


def forward(R: np.ndarray) -> np.ndarray:
    """Eqs. 8-22: poses (5, 3) -> cluster vector (15,), angles wrapped."""
    x, y, th = R[:, 0], R[:, 1], R[:, 2]
    tc = np.arctan2(x[0] - x[1], y[1] - y[0])
    return np.concatenate([
        [x[0], y[0], tc,
         np.hypot(x[1] - x[0], y[1] - y[0]), np.hypot(x[2] - x[0], y[2] - y[0]),
         np.hypot(x[3] - x[1], y[3] - y[1]), np.hypot(x[4] - x[2], y[4] - y[2])],
        wrap(np.array([np.arctan2(x[2] - x[0], y[0] - y[2]) - tc,
                       np.arctan2(y[3] - y[1], x[3] - x[1]) - tc,
                       np.arctan2(y[4] - y[2], x[4] - x[2]) - tc])),
        wrap(th - tc),
    ])


def _ix(robot: int, k: int) -> int:
    return 3 * robot + k


def jacobian(R: np.ndarray) -> np.ndarray:
    """Analytic Jacobian (15, 15) of eqs. 8-22, dC/dR with R flattened robot-major (x, y, th).

    Each entry of C is a coordinate, a distance ``hypot(dx, dy)`` (gradient: the unit vector)
    or an angle ``atan2(a, b)`` (gradient ``(b grad a - a grad b) / (a^2 + b^2)``) of
    differences of robot coordinates.
    """
    x, y = R[:, 0], R[:, 1]
    J = np.zeros((15, 15))
    J[0, _ix(0, 0)] = J[1, _ix(0, 1)] = 1.0

    def atan2_row(a, b, ga, gb):
        return (b * ga - a * gb) / (a * a + b * b)

    def grad(*terms):
        g = np.zeros(15)
        for robot, k, coef in terms:
            g[_ix(robot, k)] += coef
        return g

    # theta_c = atan2(x1 - x2, y2 - y1), eq. 10
    J[2] = atan2_row(x[0] - x[1], y[1] - y[0], grad((0, 0, 1), (1, 0, -1)),
                     grad((1, 1, 1), (0, 1, -1)))
    for row, (i, j) in zip(range(3, 7), [(0, 1), (0, 2), (1, 3), (2, 4)], strict=True):
        dx, dy = x[j] - x[i], y[j] - y[i]
        r = np.hypot(dx, dy)
        J[row] = grad((j, 0, dx / r), (j, 1, dy / r), (i, 0, -dx / r), (i, 1, -dy / r))
    # beta3 = atan2(x3 - x1, y1 - y3) - theta_c, eq. 16
    J[7] = atan2_row(x[2] - x[0], y[0] - y[2], grad((2, 0, 1), (0, 0, -1)),
                     grad((0, 1, 1), (2, 1, -1))) - J[2]
    # beta4 = atan2(y4 - y2, x4 - x2) - theta_c, beta5 = atan2(y5 - y3, x5 - x3) - theta_c
    for row, (i, j) in ((8, (1, 3)), (9, (2, 4))):
        J[row] = atan2_row(y[j] - y[i], x[j] - x[i], grad((j, 1, 1), (i, 1, -1)),
                           grad((j, 0, 1), (i, 0, -1))) - J[2]
    for i in range(N_ROBOTS):  # phi_i = theta_i - theta_c
        J[10 + i] = -J[2]
        J[10 + i, _ix(i, 2)] += 1.0
    return J


def resolved_rate(p: NPParams, R_meas: np.ndarray, v_cluster: np.ndarray) -> np.ndarray:
    """Eq. 2 and the shape servo: solve ``J(R) R_dot = C_dot_AN + K (C_des - C)``.

    Arguments: R_meas (5, 3) tracked poses; v_cluster (3,) AN command in the cluster frame.
    Returns: R_dot (5, 3) world-frame robot velocities [m/s, m/s, rad/s].
    """
    C = forward(R_meas)
    c, s = np.cos(C[2]), np.sin(C[2])
    vx, vy, w = v_cluster
    C_des = np.concatenate([C[:3], np.full(4, p.cluster_size), np.zeros(8)])
    err = C_des - C
    err[7:] = wrap(err[7:])  # beta_i, phi_i (the pose part is zero)
    C_dot = p.gains * err
    C_dot[:3] += [c * vx - s * vy, s * vx + c * vy, w]
    return np.linalg.solve(jacobian(R_meas), C_dot).reshape(N_ROBOTS, 3)


# ---------------------------------------------------------------------------------------------
# One servo step.


def _link(p: NPParams, state: NPState, cmd: np.ndarray, u_drop: np.ndarray,
          u_jit: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Send ``cmd`` (5, 3) at step t; each robot takes the most recently sent command that has
    arrived, if it is newer than the one it has. Returns the new ring and applied command."""
    t = state.t
    lost = u_drop < p.dropout_prob
    delay = np.clip(np.round((p.latency_s + p.latency_jitter_s * u_jit) / p.dt), 0,
                    p.link_slots - 1).astype(np.int64)
    ring = np.concatenate([cmd[None], state.link_cmd[:-1]])
    arrive = np.concatenate([np.where(lost, NEVER, t + delay)[None], state.link_arrive[:-1]])
    applied, applied_sent = state.applied.copy(), state.applied_sent.copy()
    for i in range(N_ROBOTS):
        slots = np.flatnonzero(arrive[:, i] <= t)
        if slots.size and t - slots[0] > applied_sent[i]:  # slot k was sent at step t - k
            applied[i], applied_sent[i] = ring[slots[0], i], t - slots[0]
    return ring, arrive, applied, applied_sent


def tracked(p: NPParams, history: np.ndarray) -> np.ndarray:
    """The poses (5, 3) the tracking system reports: the true poses ``tracking_delay_s``
    ago, from ``history`` (newest first), linear between servo steps, headings unwrapped."""
    lag = p.tracking_delay_s / p.dt
    if lag == 0:
        return history[0]
    k = min(int(np.floor(lag)), len(history) - 2)
    frac = min(lag - k, 1.0)
    out = (1.0 - frac) * history[k] + frac * history[k + 1]
    out[:, 2] = history[k][:, 2] + frac * wrap(history[k + 1][:, 2] - history[k][:, 2])
    return out


def _drive(p: NPParams, state: NPState, v_body: np.ndarray, slip: np.ndarray):
    """Hold body-frame commands (5, 3) for one servo period in ``substeps`` robot steps:
    per wheel PID (anti-windup) on the encoder estimate, first-order motor (exact
    discretisation, the wheel's own gain), encoder counts, forward kinematics with each
    wheel's own radius, the period's slip factors (5, 3) on the body velocity,
    midpoint-heading pose update."""
    dt = p.dt / p.substeps
    decay = 1.0 - np.exp(-dt / p.motor_tau_s)
    w_ref = v_body @ p.wheel_matrix.T
    per_count = 2.0 * np.pi / p.counts_per_rev if p.counts_per_rev > 0 else 0.0
    pose, speed, angle = state.pose.copy(), state.speed, state.angle
    integral, prev_err, w_est = state.integral, state.prev_err, state.w_est
    for _ in range(p.substeps):
        err = w_ref - w_est
        trial = integral + err * dt
        u_raw = p.kp * err + p.ki * trial + p.kd * (err - prev_err) / dt
        u = np.clip(u_raw, -1.0, 1.0)
        hold = (u != u_raw) & (np.sign(err) == np.sign(u_raw))
        integral = np.where(hold, integral, trial)
        new_speed = speed + decay * (p.wheel_speed_max * state.motor_scale * u - speed)
        mean = 0.5 * (speed + new_speed)
        new_angle = angle + mean * dt
        if per_count:
            w_est = (np.floor(new_angle / per_count) - np.floor(angle / per_count)) \
                * per_count / dt
        else:
            w_est = (new_angle - angle) / dt
        speed, angle, prev_err = new_speed, new_angle, err
        v = slip * ((mean * state.wheel_scale) @ p.wheel_matrix_inv.T)  # (5, 3) body velocity
        mid = pose[:, 2] + 0.5 * v[:, 2] * dt
        c, s = np.cos(mid), np.sin(mid)
        pose[:, 0] += (c * v[:, 0] - s * v[:, 1]) * dt
        pose[:, 1] += (s * v[:, 0] + c * v[:, 1]) * dt
        pose[:, 2] += v[:, 2] * dt
    pose[:, 2] = wrap(pose[:, 2])
    return pose, speed, angle, integral, prev_err, w_est


def step(p: NPParams, state: NPState, rng: np.random.Generator) -> NPState:
    """One 10 Hz servo step of one trial, robots at their own rate (``p.substeps`` per step).

    Arguments:
        p: parameters (:func:`params_from`); state: the state at step ``state.t``;
        rng: source of this step's noise (tracking, sensor, dropout, jitter).

    Returns:
        the state one servo period later; a trial that is done (goal held, off the mat,
        diverged, past its duration) keeps its pose and only counts ``t`` on.
    """
    eps_track = rng.standard_normal((N_ROBOTS, 3))
    eps_sense = rng.standard_normal(N_ROBOTS)
    u_drop, u_jit = rng.random(N_ROBOTS), rng.random(N_ROBOTS)
    # Drawn only when on, so that the streams of a model without slip stay as they were.
    slip = 1.0 + p.slip_sigma * rng.standard_normal((N_ROBOTS, 3)) if p.slip_sigma else 1.0
    active = not (state.goal_reached or state.out_of_bounds or state.diverged) and (
        state.t * p.dt < p.duration_s)

    # Sense, state machine (eqs. 6-7), AN law (eqs. 3-5).
    xy = state.pose[:, :2]
    z_true, dist_m, v_near = value_and_distance(p, xy)
    z = read(p, state, z_true, xy, eps_sense)
    history = np.concatenate([state.pose[None], state.history[:-1]])
    R_meas = tracked(p, history) + p.tracking_sigma * eps_track
    d = p.direction
    on_feature = d * (z[0] - z[1]) > p.margin and d * (z[0] - z[2]) > p.margin
    s = 1.0 if on_feature else p.s_off
    z1, z2, z3, z4, z5 = z
    v_cluster = np.array([s * d * p.v_x * np.sign((z2 - z4) + (z3 - z5)),
                          d * p.v_y * np.sign((z2 - z3) + (z4 - z5)),
                          d * p.omega_z * np.sign((z4 - z5) - (z2 - z3))])
    # Cluster control, body frame, speed limits.
    R_dot = resolved_rate(p, R_meas, v_cluster)
    c, sn = np.cos(R_meas[:, 2]), np.sin(R_meas[:, 2])
    cmd = np.stack([c * R_dot[:, 0] + sn * R_dot[:, 1], -sn * R_dot[:, 0] + c * R_dot[:, 1],
                    R_dot[:, 2]], axis=1)
    speed = np.hypot(cmd[:, 0], cmd[:, 1])
    scale = np.minimum(1.0, np.minimum(p.v_max / np.maximum(speed, 1e-12),
                                       p.omega_max / np.maximum(np.abs(cmd[:, 2]), 1e-12)))
    cmd = cmd * scale[:, None]

    # Termination flags from the true state at this step (the engine's metrics, in part).
    in_goal_steps, goal_reached, out_of_bounds = (state.in_goal_steps, state.goal_reached,
                                                  state.out_of_bounds)
    if active:
        on_mat = bool(np.all(np.abs(xy) <= p.half_size_m))
        if p.goal_is_point > 0.5:
            centre = state.pose[1:, :2].mean(axis=0)
            in_goal = np.hypot(*(centre - p.goal_xy)) < p.goal_radius_m
        else:
            in_goal = (p.travel_sign * (v_near[0] - p.goal_v) >= 0.0) and (
                dist_m[0] < p.cluster_size)
        in_goal_steps = in_goal_steps + 1 if (in_goal and on_mat) else 0
        goal_reached = goal_reached or (in_goal_steps >= max(p.hold_steps, 1) and on_mat)
        out_of_bounds = out_of_bounds or not on_mat

    # Servo link and robots.
    ring, arrive, applied, applied_sent = _link(p, state, cmd, u_drop, u_jit)
    pose, speed_w, angle, integral, prev_err, w_est = _drive(p, state, applied, slip)
    ok = all(np.isfinite(a).all() for a in (pose, speed_w, angle, integral, prev_err, w_est,
                                            applied))
    diverged = state.diverged or (active and not ok)
    outputs = dict(t=state.t + 1, in_goal_steps=in_goal_steps, goal_reached=goal_reached,
                   out_of_bounds=out_of_bounds, diverged=diverged, s=s, z=z,
                   v_cluster=v_cluster, cmd=cmd, tracking_err_m=float(dist_m[0]))
    if not (active and ok and not (goal_reached or out_of_bounds)):
        return state._replace(**outputs)
    return state._replace(pose=pose, speed=speed_w, angle=angle, integral=integral,
                          prev_err=prev_err, w_est=w_est, link_cmd=ring, link_arrive=arrive,
                          applied=applied, applied_sent=applied_sent, history=history,
                          **outputs)


def run(p: NPParams, init_state: NPState, n_steps: int, rng: np.random.Generator
        ) -> tuple[NPState, np.ndarray]:
    """``n_steps`` servo steps from ``init_state``.

    Returns:
        the final state and ``poses`` (n_steps, 5, 3): the true poses at the start of each
        step (as the engine's ``Record.pose``); the final state holds the pose after the last.
    """
    poses = np.empty((n_steps, N_ROBOTS, 3))
    state = init_state
    for k in range(n_steps):
        poses[k] = state.pose
        state = step(p, state, rng)
    return state, poses


def run_trials(trials: list[tuple[NPParams, NPState]], n_steps: int, seed: int = 0
               ) -> list[tuple[NPState, np.ndarray]]:
    """Run each ``(params, initial state)`` for ``n_steps`` steps, one trial after another;
    trial ``i`` draws its noise from ``numpy.random.default_rng([seed, i])``.

    Returns: one ``(final state, poses (n_steps, 5, 3))`` per trial, as :func:`run`.
    """
    return [run(p, st, n_steps, np.random.default_rng([seed, i]))
            for i, (p, st) in enumerate(trials)]
