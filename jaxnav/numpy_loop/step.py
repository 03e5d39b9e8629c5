"""The oracle's servo step, and its loops over the steps and the trials."""

from __future__ import annotations

import numpy as np

from .layers import read, resolved_rate, value_and_distance
from .params import N_ROBOTS, NEVER, NPParams, NPState, wrap

# ---------------------------------------------------------------------------------------------
# One servo step.


def _link(
    p: NPParams,
    t: int,
    link: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    packet: np.ndarray,
    u_drop: np.ndarray,
    u_jit: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Send ``packet`` (5, k) at step ``t`` over ``link`` = (ring, arrival steps, held packet,
    its send step); each end takes the most recently sent packet of its robot's that has
    arrived, if it is newer than the one it holds. Returns the new link's four arrays."""
    ring, arrive, held, held_sent = link
    lost = u_drop < p.dropout_prob
    delay = np.clip(
        np.round((p.latency_s + p.latency_jitter_s * u_jit) / p.dt), 0, p.link_slots - 1
    ).astype(np.int64)
    ring = np.concatenate([packet[None], ring[:-1]])
    arrive = np.concatenate([np.where(lost, NEVER, t + delay)[None], arrive[:-1]])
    held, held_sent = held.copy(), held_sent.copy()
    for i in range(N_ROBOTS):
        slots = np.flatnonzero(arrive[:, i] <= t)
        if slots.size and t - slots[0] > held_sent[i]:  # slot k was sent at step t - k
            held[i], held_sent[i] = ring[slots[0], i], t - slots[0]
    return ring, arrive, held, held_sent


def tracked(p: NPParams, history: np.ndarray) -> np.ndarray:
    """The poses (5, 3) the tracking system reports: the true poses ``tracking_delay_s``
    ago, from ``history`` (newest first), linear between servo steps, headings unwrapped.

    Args:
        p: the trial's parameters (``tracking_delay_s``, ``dt``).
        history: (H, 5, 3) true poses of the last servo steps, newest first [m, m, rad]
            (a delay beyond the history takes its oldest pose).

    Returns:
        (5, 3) the delayed poses [m, m, rad], before tracking noise.
    """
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
            w_est = (np.floor(new_angle / per_count) - np.floor(angle / per_count)) * per_count / dt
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

    Args:
        p: parameters (``params_from``).
        state: the state at step ``state.t``.
        rng: source of this step's noise (tracking, sensor, dropout, jitter, and slip when
            ``slip_sigma`` is not 0), drawn at every step, done or not.

    Returns:
        the state one servo period later; a trial that is done (goal held, unless it runs
        on past it, ``stop_at_goal``; off the mat, diverged, past its duration), or becomes
        done at this step, keeps its pose, wheels, links and history: it only counts ``t``
        on and updates its termination flags and the last step's outputs (``s``, ``z``,
        ``v_cluster``, ``cmd``, ``tracking_err_m``).
    """
    eps_track = rng.standard_normal((N_ROBOTS, 3))
    eps_sense = rng.standard_normal(N_ROBOTS)
    u_drop, u_jit = rng.random(N_ROBOTS), rng.random(N_ROBOTS)
    # Drawn only when on, so that the streams of a model without them stay as they were.
    slip = 1.0 + p.slip_sigma * rng.standard_normal((N_ROBOTS, 3)) if p.slip_sigma else 1.0
    up_drop, up_jit = rng.random((2, N_ROBOTS)) if p.uplink != "none" else (None, None)
    stops_at_goal = p.stop_at_goal or p.goal_is_point < 0.5  # a finish line ends a run
    stopped = state.goal_reached and stops_at_goal
    active = not (stopped or state.out_of_bounds or state.diverged) and (
        state.t * p.dt < p.duration_s
    )

    # Sense, state machine (eqs. 6-7), AN law (eqs. 3-5).
    xy = state.pose[:, :2]
    z_true, dist_m, v_near = value_and_distance(p, xy)
    z = read(p, state, z_true, xy, eps_sense)
    history = np.concatenate([state.pose[None], state.history[:-1]])
    track_noise = p.tracking_sigma * eps_track  # (5, 3): the tracking system's error
    R_meas = tracked(p, history) + track_noise
    uplink = (state.up_ring, state.up_arrive, state.up_held, state.up_held_sent)
    if p.uplink != "none":  # the workstation holds the newest reading (and pose) arrived
        poses = p.uplink == "readings_and_poses"
        packet = np.concatenate([z[:, None], R_meas], 1) if poses else z[:, None]
        held = packet if state.t == 0 else state.up_held  # sent at rest before the trial
        uplink = _link(p, state.t, (*uplink[:2], held, uplink[3]), packet, up_drop, up_jit)
        z = uplink[2][:, 0]
        R_meas = uplink[2][:, 1:] if poses else R_meas
    d = p.direction
    on_feature = d * (z[0] - z[1]) > p.margin and d * (z[0] - z[2]) > p.margin
    s = 1.0 if on_feature else p.s_off
    z1, z2, z3, z4, z5 = z
    v_cluster = np.array(
        [
            s * d * p.v_x * np.sign((z2 - z4) + (z3 - z5)),
            d * p.v_y * np.sign((z2 - z3) + (z4 - z5)),
            d * p.omega_z * np.sign((z4 - z5) - (z2 - z3)),
        ]
    )
    # Cluster control, body frame, speed limits.
    R_dot = resolved_rate(p, R_meas, v_cluster)
    c, sn = np.cos(R_meas[:, 2]), np.sin(R_meas[:, 2])
    cmd = np.stack(
        [c * R_dot[:, 0] + sn * R_dot[:, 1], -sn * R_dot[:, 0] + c * R_dot[:, 1], R_dot[:, 2]],
        axis=1,
    )
    speed = np.hypot(cmd[:, 0], cmd[:, 1])
    scale = np.minimum(
        1.0,
        np.minimum(
            p.v_max / np.maximum(speed, 1e-12), p.omega_max / np.maximum(np.abs(cmd[:, 2]), 1e-12)
        ),
    )
    if p.saturation == "formation":  # one factor for the cluster: the formation kept
        scale = np.full_like(scale, scale.min())
    cmd = cmd * scale[:, None]

    # Termination flags from the true state at this step (the engine's metrics, in part).
    in_goal_steps, goal_reached, out_of_bounds = (
        state.in_goal_steps,
        state.goal_reached,
        state.out_of_bounds,
    )
    if active:
        on_mat = bool(np.all(np.abs(xy) <= p.half_size_m))
        if p.goal_is_point > 0.5:
            centre = state.pose[1:, :2].mean(axis=0)
            in_goal = np.hypot(*(centre - p.goal_xy)) < p.goal_radius_m
        else:
            in_goal = (p.travel_sign * (v_near[0] - p.goal_v) >= 0.0) and (
                dist_m[0] < p.cluster_size
            )
        in_goal_steps = in_goal_steps + 1 if (in_goal and on_mat) else 0
        goal_reached = goal_reached or (in_goal_steps >= max(p.hold_steps, 1) and on_mat)
        out_of_bounds = out_of_bounds or not on_mat

    # Robot 1's distance to the feature, as the metrics measure it: from the true pose, or
    # from the tracking system's (its noise without its delay).
    tracking_err_m = dist_m[0]
    if p.metric_poses == "tracked":
        logged = state.pose[:1, :2] + track_noise[:1, :2]
        tracking_err_m = value_and_distance(p, logged)[1][0]

    # Servo link and robots.
    link = (state.link_cmd, state.link_arrive, state.applied, state.applied_sent)
    ring, arrive, applied, applied_sent = _link(p, state.t, link, cmd, u_drop, u_jit)
    pose, speed_w, angle, integral, prev_err, w_est = _drive(p, state, applied, slip)
    ok = all(
        np.isfinite(a).all() for a in (pose, speed_w, angle, integral, prev_err, w_est, applied)
    )
    diverged = state.diverged or (active and not ok)
    outputs = dict(
        t=state.t + 1,
        in_goal_steps=in_goal_steps,
        goal_reached=goal_reached,
        out_of_bounds=out_of_bounds,
        diverged=diverged,
        s=s,
        z=z,
        v_cluster=v_cluster,
        cmd=cmd,
        tracking_err_m=float(tracking_err_m),
    )
    if not (active and ok and not ((goal_reached and stops_at_goal) or out_of_bounds)):
        return state._replace(**outputs)
    return state._replace(
        pose=pose,
        speed=speed_w,
        angle=angle,
        integral=integral,
        prev_err=prev_err,
        w_est=w_est,
        link_cmd=ring,
        link_arrive=arrive,
        applied=applied,
        applied_sent=applied_sent,
        up_ring=uplink[0],
        up_arrive=uplink[1],
        up_held=uplink[2],
        up_held_sent=uplink[3],
        history=history,
        **outputs,
    )


def run(
    p: NPParams, init_state: NPState, n_steps: int, rng: np.random.Generator
) -> tuple[NPState, np.ndarray]:
    """``n_steps`` servo steps from ``init_state``.

    Args:
        p: the trial's parameters (``params_from``).
        init_state: the state to start from (``state_from``).
        n_steps: servo steps to run.
        rng: source of the trial's noise, drawn from step after step.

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


def run_trials(
    trials: list[tuple[NPParams, NPState]], n_steps: int, seed: int = 0
) -> list[tuple[NPState, np.ndarray]]:
    """Run each ``(params, initial state)`` for ``n_steps`` steps, one trial after another;
    trial ``i`` draws its noise from ``numpy.random.default_rng([seed, i])``.

    Args:
        trials: each trial's ``(params, initial state)`` (``params_from``, ``state_from``).
        n_steps: servo steps per trial.
        seed: the first entry of every trial's generator seed.

    Returns:
        one ``(final state, poses (n_steps, 5, 3))`` per trial, as ``run``.
    """
    return [
        run(p, st, n_steps, np.random.default_rng([seed, i])) for i, (p, st) in enumerate(trials)
    ]
