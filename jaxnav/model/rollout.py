"""The time loop: one trial as ``init`` and ``step``, scanned with ``lax.scan``.

Each servo step (10 Hz) runs the paper's Fig. 1 from left to right:

    sense (field, sensing) -> s (supervisor) -> AN command (navigation)
    -> robot commands (cluster) -> servo link (network) -> robots (omnidrive, substeps)

and adds a sample to the online metrics. ``Params`` holds everything a sweep may vary, as
array leaves; ``Static`` holds what sets array shapes (changing it recompiles).

The step is written in the lanes layout of ``jaxnav.lanes``: a trial's arrays in their
documented shapes, any batch axes last. One call of ``step`` advances one trial or a
whole batch (``jaxnav.batch.simulate``), with the same code.

The same step serves the smoothed simulator of ``jaxnav.tune`` (``params.nav.smooth_tau``
> 0, see ``jaxnav.smooth``): there a trial never stops early, because stopping at the goal
or off the mat is a step in time that no gradient passes; the tuner's objective scores the
whole horizon instead.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, cast

import jax
import jax.numpy as jnp

from jaxnav.model import (
    cluster,
    controller,
    field,
    lanes,
    metrics,
    navigation,
    network,
    omnidrive,
    randoms,
    scenario,
    sensing,
    smooth,
)
from jaxnav.model.lanes import Leaf


class Params(NamedTuple):
    """Everything a sweep may vary (all array leaves)."""

    field: field.FieldParams
    noise: sensing.NoiseParams
    robot: omnidrive.RobotParams
    nav: navigation.NavParams
    gains: cluster.ClusterGains
    cluster_size: Leaf  # d_i setpoint [m]
    scenario: scenario.ScenarioParams
    # Users' controllers' own parameters: law name (Static.law.name) -> parameter name ->
    # array; None for the shipped controllers, whose parameters are ``nav``. A grid of
    # several laws holds every law's parameters at every point (zeros at the others').
    law: dict[str, dict[str, jax.Array]] | None = None


@dataclasses.dataclass(frozen=True)
class Static:
    """Shape-setting configuration (hashable; a change recompiles).

    Attributes:
        n_steps: servo steps per trial.
        servo_hz: servo rate [Hz].
        substeps: robot steps per servo step (robot rate = servo_hz * substeps).
        link_slots: longest command delay the link holds, in steps, plus one.
        track_slots: servo steps of true poses kept for the tracking delay (the longest
            delay, in whole steps, plus two).
        n_band_modes: cosines in the print banding.
        formation: ``five`` (the paper's cluster) or ``triad`` (three robots), from
            ``jaxnav.cluster.FORMATIONS``.
        plane_laws: whether some leg may run extremum finding or contour following (else
            the five robots' step computes the paper's laws alone, as fast as before).
        law: a user's controller (``jaxnav.controller.of``), written for one trial,
            its parameters ``Params.law[law.name]``; None: the shipped controllers
            (``Params.nav``).
        warm_search: the paper's field searched for each robot's nearest centerline point
            from its last step's (``jaxnav.field.value_and_projection_at`` with a hint):
            the full search's answer, bit for bit, where it is proved, else the full search
            (``sim.centerline_search=warm``). Faster; the step then fuses and rounds
            differently, so trajectories differ from the full search's in last bits.
        saturation: how the robots' commands are scaled to the speed limits
            (``jaxnav.cluster.limit_speed``): ``per_robot``, each on its own, or
            ``formation``, all by one factor (``robot.saturation``).
        metric_poses: the poses the metrics are measured from: ``truth``, the robots' true
            poses, or ``tracked``, the tracking system's (true poses plus its noise, as the
            paper's tables were computed from the OptiTrack's; without its delay, which the
            logs do not have), ``sim.metric_poses``. Goals and termination use the truth.
        uplink: what else crosses the WiFi link, the other way (``sim.uplink``): ``none``
            (the readings and poses reach the controller at once), ``readings`` (each
            robot's reading, late or lost like a command) or ``readings_and_poses`` (its
            reading and its tracked pose in one packet); the workstation holds the newest
            that arrived (``jaxnav.model.network``).
        stop_at_goal: whether a trial stops when it reaches its goal (held ``hold_s`` at a
            saddle), as the shipped scenarios do, or runs on past a point goal (a saddle, an
            extremum) to ``duration_s``, its metrics sampled to the end, as the paper's runs
            went on about exp 4's saddle (``scenario.stop_at_goal``); a finish line ends a
            trial either way.
        mixed_starts: whether some trial starts from the mixture of Section IV's conditions
            (``scenario.start_off_prob`` or ``scenario.start_misaligned_prob`` above zero;
            ``jaxnav.scenario.start_pose``); else its code is not traced.
        testbed: whether some trial has one of the effects beyond the paper's list (sensor
            footprint, tracking delay, robot-to-robot differences of wheels, motors and
            sensors, wheel slip). Else their code is not traced and the step is the one
            without them, bit for bit: XLA contracts products into fused multiply-adds, so
            even a factor of exactly 1 in a product would move last bits.
    """

    n_steps: int = 1200
    servo_hz: float = 10.0
    substeps: int = 10
    link_slots: int = 11
    track_slots: int = 2
    n_band_modes: int = 8
    formation: str = "five"
    plane_laws: bool = False
    warm_search: bool = False
    saturation: str = "per_robot"
    metric_poses: str = "truth"
    uplink: str = "none"
    stop_at_goal: bool = True
    mixed_starts: bool = False
    testbed: bool = False
    law: controller.Controller | None = None

    @property
    def dt_s(self) -> float:
        return 1.0 / self.servo_hz

    @property
    def cluster(self) -> cluster.Formation:
        return cluster.FORMATIONS[self.formation]


class State(NamedTuple):
    """What evolves during a trial."""

    t: jax.Array  # int32 step index
    pose: jax.Array  # (n, 3) true robot poses [m, m, rad] (n = 5, or 3 for the triad)
    # With Static.warm_search (else None): (n,) centerline parameters of the robots' nearest
    # points at the last step, where the next step's search starts.
    v_near: jax.Array | None
    wheels: omnidrive.WheelState
    w_est: jax.Array  # (n, 3) encoder wheel-speed estimates [rad/s]
    link: network.Link
    # With Static.uplink (else None): the readings (and poses) on their way to the
    # workstation, and the newest of each robot's that arrived.
    uplink: network.Link | None
    band: sensing.Banding  # fixed for the trial
    # With Static.testbed (else None): the trial's robots as built (fixed for the trial), and
    # (track_slots, n, 3) true poses of the last steps, newest first (the tracking delay).
    hw: omnidrive.Hardware | None
    cal: sensing.SensorCal | None
    pose_hist: jax.Array | None
    metrics: metrics.Metrics
    ctrl: object  # the controller's own state (jaxnav.controller; the paper's: PaperState)
    size_m: jax.Array  # cluster size setpoint for the next step [m]
    leg: jax.Array  # int32, the mission's current leg (0 for a plain scenario)


class Record(NamedTuple):
    """Per-step record of one trial, for plots (the state at the step's start)."""

    t_s: jax.Array
    pose: jax.Array  # (n, 3)
    s: jax.Array
    z: jax.Array  # (n,) readings [scalar units], as the controller received them
    diff: jax.Array  # (4,) z2-z4, z3-z5, z2-z3, z4-z5 (five robots; (0,) for three)
    grad: jax.Array  # (2,) gradient of the plane through the readings as received [.../m]
    C: jax.Array  # (n_cluster,) cluster vector of the true poses
    R_meas: jax.Array  # (n, 3) tracked poses, as the controller received them
    v_cluster: jax.Array  # (3,) AN command
    cmd: jax.Array  # (n, 3) body-frame commands sent to the robots
    applied: jax.Array  # (n, 3) commands the robots executed (after the link)
    tracking_err_m: jax.Array  # the primitive's tracking sample (level error for a contour)
    active: jax.Array  # bool, the trial had not finished
    size_m: jax.Array  # cluster size setpoint of the step [m]
    leg: jax.Array  # int32, the mission's leg of the step


class TrialKeys(NamedTuple):
    """A trial's keys, one per use (``split_key``)."""

    init: jax.Array  # the initial condition
    noise: jax.Array  # the per-step noise (step t: fold_in(noise, t))
    band: jax.Array  # the print banding
    hardware: jax.Array  # the robots as built (the testbed's effects)
    calibration: jax.Array  # the sensors' calibration (the testbed's effects)


def split_key(key: jax.Array) -> TrialKeys:
    """A trial key -> its ``TrialKeys``.

    Args:
        key: the trial's PRNG key.

    Returns:
        The trial's keys, ``fold_in(key, i)`` for the i-th field of ``TrialKeys``.
    """
    return TrialKeys(*(jax.random.fold_in(key, i) for i in range(len(TrialKeys._fields))))


class StepDraws(NamedTuple):
    """One step's random numbers for each trial, from one hash of its step key
    (``jaxnav.randoms``): standard normals for the tracking noise (n, 3, ...), the sensor
    noise (n, ...) and, with the testbed's effects, the wheel slip (n, 3, ...); uniforms in
    [0, 1) for each packet's loss and latency jitter (n, ...), on the uplink too with
    ``Static.uplink`` ((2, n, ...): loss, jitter)."""

    track: jax.Array
    sense: jax.Array
    drop: jax.Array
    jitter: jax.Array
    slip: jax.Array | None
    uplink: jax.Array | None = None

    @staticmethod
    def of(key: jax.Array, n: int, testbed: bool, uplink: bool = False) -> StepDraws:
        """One step's draws from its step key.

        Args:
            key: the step's PRNG keys, of the batch's shape (``()`` for one trial).
            n: robots in the cluster.
            testbed: whether to draw the wheel slip (the testbed's effects).
            uplink: whether to draw the uplink's packets' loss and jitter.

        Returns:
            The draws, the batch axes last; ``slip`` None without ``testbed``, ``uplink``
                None without ``uplink``.
        """
        # The slip's and the uplink's words by hashes of their own: a trial draws the same
        # tracking, sensor and link numbers whether or not it has those effects.
        bits = randoms.words(key, 6 * n)
        batch = key.shape
        return StepDraws(
            track=randoms.normal(bits[: 3 * n]).reshape((n, 3) + batch),
            sense=randoms.normal(bits[3 * n : 4 * n]),
            drop=randoms.uniform(bits[4 * n : 5 * n]),
            jitter=randoms.uniform(bits[5 * n : 6 * n]),
            slip=(
                randoms.normal(randoms.words(key, 3 * n, first=6 * n)).reshape((n, 3) + batch)
                if testbed
                else None
            ),
            uplink=(
                randoms.uniform(randoms.words(key, 2 * n, first=9 * n)).reshape((2, n) + batch)
                if uplink
                else None
            ),
        )


def init(params: Params, key: jax.Array, static: Static) -> State:
    """Initial state of one trial from its key (initial pose, banding, robot hardware).

    Args:
        params: the trial's parameters (no batch axes).
        key: the trial's PRNG key (``jaxnav.batch.trial_keys``).
        static: shape-setting configuration.

    Returns:
        The state at step 0.
    """
    keys = split_key(key)
    f, nz = static.cluster, params.noise
    pose = scenario.start_pose(
        params.field, params.scenario, params.cluster_size, keys.init, f, static.mixed_starts
    )
    band = sensing.draw_banding(nz, keys.band, static.n_band_modes, footprint=static.testbed)
    n, on = f.n_robots, static.testbed
    size = jnp.asarray(params.cluster_size, jnp.float32)
    t0 = jnp.zeros(jnp.shape(size), jnp.float32)
    return State(
        t=jnp.int32(0),
        pose=pose,
        v_near=field.value_and_projection_at(params.field, pose[:, 0], pose[:, 1])[2]
        if static.warm_search
        else None,
        wheels=omnidrive.init_wheels((n,)),
        w_est=jnp.zeros((n, 3)),
        link=network.init_link(static.link_slots, n),
        uplink=None
        if static.uplink == "none"
        else network.init_link(static.link_slots, n, UPLINK_WIDTH[static.uplink]),
        band=band,
        hw=omnidrive.draw_hardware(nz.wheel_radius_sigma, nz.motor_gain_sigma, keys.hardware, n)
        if on
        else None,
        cal=sensing.draw_calibration(nz, keys.calibration, n) if on else None,
        pose_hist=sensing.init_history(pose, static.track_slots) if on else None,
        metrics=metrics.init_metrics(f, n_legs(params)),
        # A placeholder of the controller state's shapes: the first step replaces it with
        # the controller's init of the first observation.
        ctrl=_controller_start(params, static, pose, n, t0, size),
        size_m=size,
        leg=jnp.int32(0),
    )


# Numbers in a robot's uplink packet: its reading, then its tracked pose (x, y, theta).
UPLINK_WIDTH = {"readings": 1, "readings_and_poses": 4}


def _received(
    p: Params, static: Static, state: State, z: jax.Array, R: jax.Array, draws: StepDraws
) -> tuple[network.Link, jax.Array, jax.Array]:
    """The uplink after this step's packets (readings ``z`` (n, ...), tracked poses ``R``
    (n, 3, ...)), and the readings and poses the workstation holds: the newest of each
    robot's that arrived (``R`` itself when only readings travel). At the first step it holds
    that step's packets, as if the robots had sent them at rest before the trial began."""
    up, u = cast(network.Link, state.uplink), cast(jax.Array, draws.uplink)
    poses = static.uplink == "readings_and_poses"
    packet = jnp.concatenate([z[:, None], R], axis=1) if poses else z[:, None]
    up = up._replace(applied=jnp.where(state.t == 0, packet, up.applied))
    up = network.send(p.noise, up, packet, state.t, static.dt_s, u[0], u[1])
    held = up.applied
    return up, held[:, 0], held[:, 1:] if poses else R


def _controller_start(params, static, pose, n, t0, size):
    """A placeholder of the controller state's shapes, from an observation of zeros."""
    law, own = law_of(params, static)
    return law.init(own, _observation(params, static, pose, jnp.zeros(n), t0, size))


def n_legs(params: Params) -> int:
    """Legs of the trial's mission (a shape: 1 for a plain scenario).

    Args:
        params: the trial's parameters (``params.scenario.later_legs``).

    Returns:
        L, the number of legs.
    """
    return 1 + params.scenario.later_legs.primitive.shape[0]


def at_leg(params: Params, leg: jax.Array) -> Params:
    """``params`` with the navigation law and the goal of the mission's leg ``leg``: the
    first leg's are the scalar fields of ``params.nav`` and ``params.scenario`` themselves
    (so code that sets those sets the first leg), a later leg's come from
    ``params.scenario.later_legs``.

    Args:
        params: the trial's parameters.
        leg: (...) int32, the leg (0 first).

    Returns:
        The parameters of the leg: ``params`` itself for a plain scenario.
    """
    if n_legs(params) == 1:  # a plain scenario (a shape: decided when tracing)
        return params
    nav, sp = params.nav._asdict(), params.scenario._asdict()
    later: dict[str, Any] = {}
    for k, col in params.scenario.later_legs._asdict().items():
        own = nav[k] if k in scenario.NAV_LEG_FIELDS else sp[k]
        later[k] = jnp.where(leg == 0, own, lanes.select(col, leg - 1))
    return params._replace(
        nav=params.nav._replace(**{k: later.pop(k) for k in scenario.NAV_LEG_FIELDS}),
        scenario=params.scenario._replace(**later),
    )


def _min_separation(pose: jax.Array) -> jax.Array:
    n = pose.shape[0]
    return jnp.min(
        jnp.stack(
            [
                jnp.hypot(pose[i, 0] - pose[j, 0], pose[i, 1] - pose[j, 1])
                for i in range(n)
                for j in range(i + 1, n)
            ]
        ),
        axis=0,
    )


@lanes.view(2)
def min_separation(pose: jax.Array) -> jax.Array:
    """(...,) smallest distance between two robots [m], from poses (..., n, 3).

    Args:
        pose: (..., n, 3) robot poses [m, m, rad], any batch axes first.

    Returns:
        (...,) the smallest distance between two robots [m].
    """
    return _min_separation(pose)


def _goal(
    p: Params, f: cluster.Formation, pose: jax.Array, dist1_m: jax.Array, v1: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Is the trial in its goal region; (2, ...) distances of robot 1 and of the cluster's
    centre (``jaxnav.cluster.Formation.centre``) to the goal point [m]."""
    sp = p.scenario
    rel = jnp.stack([pose[0, :2], f.centre(pose)]) - sp.goal_xy_m  # (2, 2, ...)
    dist = jnp.hypot(rel[:, 0], rel[:, 1])
    near_point = dist[1] < sp.goal_radius_m
    past_line = (sp.travel_sign * (v1 - sp.goal_v) >= 0.0) & (dist1_m < p.cluster_size)
    reached = jnp.where(sp.goal_is_point > 0.5, near_point, past_line)
    return reached & (sp.has_goal > 0.5), dist


def law_of(
    params: Params, static: Static, n_batch: int = 0
) -> tuple[controller.Controller, object]:
    """The trial's controller and its parameters: a user's law (``static.law``, applied per
    trial to a batch of ``n_batch`` axes) with ``params.law[static.law.name]``, or the
    shipped laws for the formation, with the plane laws beside the feature laws when some
    leg may run them (``jaxnav.controller.paper``), with ``params.nav``.

    Args:
        params: the trial's parameters.
        static: shape-setting configuration (``static.law``, the formation,
            ``static.plane_laws``).
        n_batch: trailing batch axes a user's law is applied over
            (``jaxnav.controller.per_trial``); the shipped laws need none.

    Returns:
        The controller and its parameters.
    """
    if static.law is not None:
        own = cast(dict, params.law)  # a law of the user's has its parameters here
        return controller.per_trial(static.law, n_batch), own[static.law.name]
    return controller.paper(static.cluster is cluster.FIVE, static.plane_laws), params.nav


def _observation(
    p: Params, static: Static, R: jax.Array, z: jax.Array, t_s: jax.Array, size_m: jax.Array
) -> controller.Observation:
    """The controller's observation: the tracked poses ``R`` (n, 3, ...), the readings ``z``
    (n, ...), the time ``t_s`` [s] and the cluster size setpoint ``size_m`` [m] (...)."""
    return controller.Observation(
        z=z,
        R=R,
        C=static.cluster.forward(R),
        t_s=t_s,
        dt_s=static.dt_s,
        direction=p.nav.direction,
        size_m=size_m,
        primitive=p.nav.primitive,
        level=p.nav.level,
    )


def _finite(tree, n_batch: int) -> jax.Array:
    """Whether every float of each lane's ``tree`` is finite (shape: the batch's)."""
    leaves = [
        lanes.reduce_trial(jnp.all, jnp.isfinite(x), n_batch)
        for x in jax.tree.leaves(tree)
        if jnp.issubdtype(x.dtype, jnp.floating)
    ]
    return jnp.all(jnp.stack(leaves), axis=0)


def _stops(p: Params, m: metrics.Metrics, static: Static) -> jax.Array:
    """Whether a trial with metrics ``m`` is done: at its goal (unless it runs on past a
    point goal, ``Static.stop_at_goal``; a finish line near the mat's edge ends a run
    either way), off the mat or diverged; in the smoothed simulator only when diverged (see
    the module's docstring)."""
    if static.stop_at_goal:
        done = metrics.done(m)
    else:
        line = p.scenario.goal_is_point < 0.5
        done = (m.goal_reached & line) | m.out_of_bounds | m.diverged
    return done & (~smooth.is_smooth(p.nav.smooth_tau) | m.diverged)


def step(params: Params, state: State, key: jax.Array, static: Static) -> tuple[State, Record]:
    """Advance one trial, or a batch of them, by one servo step.

    ``params``, ``state`` and ``key`` may carry batch axes last (``jaxnav.lanes``; ``key``
    of the batch's shape): then the step advances every trial of the batch.

    Args:
        params: trial parameters.
        state: trial state at step ``state.t``.
        key: this step's noise key.
        static: shape-setting configuration.

    Returns:
        The state one servo period later (unchanged if the trial is done), and the record of
            this step.
    """
    p, dt, f = at_leg(params, state.leg), static.dt_s, static.cluster
    draws = StepDraws.of(key, f.n_robots, static.testbed, static.uplink != "none")
    t_s = state.t.astype(jnp.float32) * dt
    active = ~_stops(p, state.metrics, static) & (t_s < p.scenario.duration_s)

    # Sense: the field under each robot's true position; tracked poses.
    x, y = state.pose[:, 0], state.pose[:, 1]
    z_true, dist_m, v_near = field.value_and_projection_at(p.field, x, y, state.v_near)
    z = sensing.read(
        p.field, p.noise, state.band, z_true, state.pose[:, :2], draws.sense, state.cal
    )
    pose_seen, pose_hist = (
        sensing.delayed(p.noise, cast(jax.Array, state.pose_hist), state.pose, dt)
        if static.testbed
        else (state.pose, None)
    )
    R_meas = sensing.track(p.noise, pose_seen, draws.track)
    uplink = None
    if static.uplink != "none":  # what the workstation holds, over the WiFi
        uplink, z, R_meas = _received(p, static, state, z, R_meas, draws)
    # The controller (the first step starts it from its first observation), then
    # cluster-space control.
    law, law_params = law_of(p, static, key.ndim)
    obs = _observation(p, static, R_meas, z, t_s, state.size_m)
    first = state.t == 0
    start = law.init(law_params, obs)
    ctrl = jax.tree.map(lambda a, b: jnp.where(first, a, b), start, state.ctrl)
    ctrl, action = law.step(law_params, ctrl, obs)
    action = controller.completed(action, obs)
    s, v_cluster, C_meas = cast(jax.Array, action.s), action.v, obs.C  # completed: set
    grad, _ = navigation.plane_gradient(R_meas[:, :2], z)  # for the record
    size = state.size_m
    R_dot = cluster.resolved_rate(C_meas, v_cluster, size, p.gains, f)
    cmd = cluster.limit_speed(
        cluster.world_to_body(R_meas, R_dot),
        p.robot.v_max_m_s,
        p.robot.omega_max_rad_s,
        common=static.saturation == "formation",
    )
    # Metrics at this step, from the true state (robot 1's feature distance and the formation
    # from the tracked poses with Static.metric_poses). The tracking sample is the
    # primitive's: robot 1's centerline distance, the centre's distance to the extremum, or
    # the level error.
    C_true = f.forward(state.pose)
    on = jnp.all(field.inside(p.field, x, y), axis=0)
    in_goal, goal_dist = _goal(p, f, state.pose, dist_m[0], v_near[0])
    level_err = jnp.mean(z_true, axis=0) - p.nav.level
    prim = p.nav.primitive
    C_metric, dist1_metric = C_true, dist_m[0]
    if static.metric_poses == "tracked":
        # The tracking system's poses as logged: its noise, not its delay (testbed) or the
        # uplink's.
        delayed = static.testbed or static.uplink == "readings_and_poses"
        R_log = sensing.track(p.noise, state.pose, draws.track) if delayed else R_meas
        C_metric = f.forward(R_log)
        dist1_metric = field.value_and_projection_at(p.field, R_log[:1, 0], R_log[:1, 1])[1][0]
    track = jnp.where(
        prim == navigation.FEATURE,
        dist1_metric,
        jnp.where(prim == navigation.CONTOUR, level_err, goal_dist[1]),
    )
    acquire = jnp.where(
        prim == navigation.CONTOUR, jnp.abs(level_err) < p.scenario.level_tol, s > 0.5
    )
    d_err_m, beta_err_rad = cluster.shape_errors(C_metric, size, f)
    m_new = metrics.update(
        state.metrics,
        t_s=t_s,
        s=s,
        track_err_m=track,
        d_err_m=d_err_m,
        beta_err_rad=beta_err_rad,
        on_mat=on,
        in_goal=in_goal,
        hold_steps=jnp.round(p.scenario.hold_s / dt).astype(jnp.int32),
        goal_dist_m=goal_dist,
        separation_m=_min_separation(state.pose),
        collapse_m=2.0 * p.robot.body_radius_m,
        acquire=acquire,
    )
    m = jax.tree.map(lambda a, b: jnp.where(active, a, b), m_new, state.metrics)
    # A mission's leg that reaches its goal hands over to the next.
    reached = m.goal_reached & ~state.metrics.goal_reached
    last = state.leg >= n_legs(params) - 1
    m = metrics.end_leg(m, state.leg, reached, last)
    leg = state.leg + (reached & ~last).astype(jnp.int32)
    # Servo link and robots.
    link = network.send(p.noise, state.link, cmd, state.t, dt, draws.drop, draws.jitter)
    slip = (
        omnidrive.slip_factors(p.noise.slip_sigma, cast(jax.Array, draws.slip))
        if static.testbed
        else None
    )
    pose, wheels, w_est = omnidrive.drive(
        p.robot,
        state.pose,
        state.wheels,
        state.w_est,
        link.applied,
        jnp.float32(dt),
        static.substeps,
        state.hw,
        slip,
    )
    moved = state._replace(
        t=state.t + 1,
        pose=pose,
        v_near=v_near if static.warm_search else None,
        wheels=wheels,
        w_est=w_est,
        link=link,
        uplink=uplink,
        pose_hist=pose_hist,
        metrics=m,
        ctrl=ctrl,
        size_m=cast(jax.Array, action.size_m),  # completed: set
        leg=leg,
    )
    ok = _finite((pose, wheels, w_est, link.applied), key.ndim)  # metrics hold nan until set
    m = m._replace(diverged=m.diverged | (active & ~ok))
    move = active & ~_stops(p, m, static) & ok
    frozen = state._replace(t=state.t + 1, metrics=m, leg=leg)
    new = jax.tree.map(lambda a, b: jnp.where(move, a, b), moved._replace(metrics=m), frozen)
    diff = navigation.differentials(z) if f is cluster.FIVE else jnp.zeros((0,) + key.shape)
    rec = Record(
        t_s=t_s,
        pose=state.pose,
        s=s,
        z=z,
        diff=diff,
        grad=grad,
        C=C_true,
        R_meas=R_meas,
        v_cluster=v_cluster,
        cmd=cmd,
        applied=link.applied,
        tracking_err_m=track,
        active=active,
        size_m=size,
        leg=state.leg,
    )
    return new, rec


def rollout(
    params: Params,
    key: jax.Array,
    static: Static,
    record: bool = False,
    remat: bool = False,
    truncate: int = 0,
) -> tuple[State, Record | None]:
    """Run one trial for ``static.n_steps`` servo steps.

    Gradients of a closed loop of steep smoothed switches grow exponentially with the
    horizon; a window of ``truncate`` steps bounds that growth.

    Args:
        params: the trial's parameters.
        key: the trial's PRNG key (its initial condition and, by ``split_key``, its noise).
        static: shape-setting configuration.
        record: whether to return the per-step ``Record``; without it no history is kept
            and memory does not grow with the steps.
        remat: recompute each step in reverse mode (``jax.checkpoint``) instead of storing
            its intermediates, for gradients over long horizons (``jaxnav.tune``).
        truncate: K > 0: truncated backpropagation, no gradient flows through the state
            from one window of K steps into the next (values unchanged); 0: none.

    Returns:
        The final state and, if ``record``, the per-step ``Record`` (leading axis
            n_steps), else None.
    """
    noise_key = split_key(key).noise
    return rollout_from(
        params, init(params, key, static), noise_key, static, record, remat, truncate
    )


def rollout_from(
    params: Params,
    state: State,
    noise_key: jax.Array,
    static: Static,
    record: bool = False,
    remat: bool = False,
    truncate: int = 0,
) -> tuple[State, Record | None]:
    """Scan ``step`` from ``state``; step t draws its noise from ``fold_in(noise_key, t)``
    (one trial, or a batch in the lanes layout with ``noise_key`` of the batch's shape;
    records then get a leading (n_steps,) axis and the batch's axes last).

    Args:
        params: the trials' parameters.
        state: the state to start from.
        noise_key: the trials' noise keys (``split_key(key).noise``).
        static: shape-setting configuration.
        record: whether to return the per-step ``Record``s.
        remat: recompute each step in reverse mode (``jax.checkpoint``), as in ``rollout``.
        truncate: K > 0: no gradient through the state from one window of K steps into the
            next, as in ``rollout``; 0: none.

    Returns:
        The state after ``static.n_steps`` steps and, if ``record``, the records, else None.
    """

    def body(st, _):
        if truncate > 0:
            cut = st.t % truncate == 0
            # The size setpoint is a parameter carried in the state (the size law may move
            # it), not a chaotic state: its gradient is kept.
            st = jax.tree.map(lambda a: jnp.where(cut, jax.lax.stop_gradient(a), a), st)._replace(
                size_m=st.size_m
            )
        st, rec = step(params, st, lanes.keyed(jax.random.fold_in, noise_key, st.t), static)
        return st, (rec if record else None)

    return jax.lax.scan(jax.checkpoint(body) if remat else body, state, None, length=static.n_steps)


def results(params: Params, state: State, static: Static = Static()) -> dict[str, jax.Array]:
    """Per-trial metrics (see ``jaxnav.metrics.summarize``) of a final state, by the
    primitive of the leg it ended in.

    Args:
        params: the trials' parameters.
        state: their final state.
        static: shape-setting configuration (the formation).

    Returns:
        The results by column name, ``cluster_size_final_m`` (the last size setpoint [m])
            included.
    """
    p = at_leg(params, state.leg)
    return {
        **metrics.summarize(
            state.metrics,
            state.pose,
            p.cluster_size,
            p.nav.primitive,
            p.scenario.level_tol,
            static.cluster,
            state.leg == n_legs(params) - 1,
        ),
        "cluster_size_final_m": state.size_m,
    }
