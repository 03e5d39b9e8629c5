"""Online per-trial metrics: accumulated inside the scan, so no history is needed.

A sample is taken at every servo step while the trial is active (not yet at its goal, not off
the mat, not diverged). Tracking error (Section IV-A) is robot 1's true distance to the
centerline, RMS over the samples from the first s = 1 on. Formation errors (Tables 1, 3, 5, 7)
are RMS of d_i - d_des and of wrapped beta_i over all samples, from the true poses.

The other primitives reuse the accumulators: contour following tracks the level error
(the mean of the robots' noise-free readings minus the level, from the first sample within
``level_tol`` of it), extremum finding its distance to the extremum at the end.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.model import cluster, navigation


class Metrics(NamedTuple):
    """Accumulators of one trial (scalars unless noted)."""

    n_samples: jax.Array  # int32, samples taken (cluster active and on the mat)
    n_track: jax.Array  # int32, samples after first s = 1
    track_sq: jax.Array  # sum of squared tracking error [m^2]
    d_sq: jax.Array  # (n_sizes,) sums of squared size errors (d_i; p, q) [m^2]
    beta_sq: jax.Array  # (n_angles,) sums of squared shape-angle errors [rad^2]
    acquired: jax.Array  # bool, s = 1 has happened
    t_acquire: jax.Array  # [s], first time s = 1 (nan if never)
    n_switches: jax.Array  # int32, changes of s between consecutive samples
    n_s_on: jax.Array  # int32, samples with s = 1
    prev_s: jax.Array  # s of the previous sample
    in_goal_steps: jax.Array  # int32, consecutive samples in the goal region
    goal_reached: jax.Array  # bool, reached (and, for a saddle, held)
    t_goal: jax.Array  # [s] (nan if never)
    out_of_bounds: jax.Array  # bool, a robot left the mat
    t_out_of_bounds: jax.Array  # [s] when it left (nan if never)
    diverged: jax.Array  # bool, the state became non-finite
    goal_dist: jax.Array  # (2,) [m] robot 1 and the cluster's centre to the goal, last sample
    min_separation: jax.Array  # [m] closest approach of two robots over the samples
    t_collapse: jax.Array  # [s] first sample with two robots closer than twice their radius
    t_legs: jax.Array  # (L,) [s] when each leg of the mission reached its goal (nan: not yet)


def init_metrics(formation: cluster.Formation = cluster.FIVE, n_legs: int = 1) -> Metrics:
    """The accumulators of one trial before its first sample.

    Args:
        formation: the formation (how many size and shape-angle errors are summed).
        n_legs: L, legs of the trial's mission (1 for a plain scenario).

    Returns:
        The metrics, without batch axes: counts and sums zero, flags False, times nan,
            ``goal_dist`` nan, ``min_separation`` inf.
    """
    i0, f0, no = jnp.int32(0), jnp.float32(0.0), jnp.bool_(False)
    nan = jnp.float32(jnp.nan)
    return Metrics(
        i0,
        i0,
        f0,
        jnp.zeros(formation.n_sizes),
        jnp.zeros(len(formation.shape_angles_rad)),
        no,
        nan,
        i0,
        i0,
        f0,
        i0,
        no,
        nan,
        no,
        nan,
        no,
        jnp.full(2, jnp.nan),
        jnp.float32(jnp.inf),
        nan,
        jnp.full(n_legs, jnp.nan),
    )


def done(m: Metrics) -> jax.Array:
    """A trial that is done stops changing.

    Args:
        m: the trial's metrics.

    Returns:
        (...) bool, the trial reached its goal, left the mat or diverged.
    """
    return m.goal_reached | m.out_of_bounds | m.diverged


def update(
    m: Metrics,
    *,
    t_s: jax.Array,
    s: jax.Array,
    track_err_m: jax.Array,
    d_err_m: jax.Array,
    beta_err_rad: jax.Array,
    on_mat: jax.Array,
    in_goal: jax.Array,
    hold_steps: jax.Array,
    goal_dist_m: jax.Array,
    separation_m: jax.Array,
    collapse_m: jax.Array,
    acquire: jax.Array | None = None,
) -> Metrics:
    """Add the sample at time ``t_s`` of a trial that was active before it.

    Tracking starts at the first sample that ``acquire`` (default: s = 1) holds. A sample
    with a robot off the mat is not counted; it marks the trial out of bounds (at
    ``t_s``). Below ``collapse_m`` the formation has collapsed.

    Args:
        m: the trial's metrics before the sample.
        t_s: (...) time of the sample [s].
        s: (...) the controller's state (the feature is acquired while s > 0.5).
        track_err_m: (...) the primitive's tracking sample: robot 1's distance to the
            centerline [m], the centre's distance to the extremum [m], or a contour's level
            error [scalar units].
        d_err_m: (n_sizes, ...) size errors [m].
        beta_err_rad: (n_angles, ...) shape-angle errors [rad].
        on_mat: (...) bool, every robot is on the mat.
        in_goal: (...) bool, the trial is in its goal region.
        hold_steps: (...) int32, consecutive samples in the goal region needed to reach it
            (taken as at least 1).
        goal_dist_m: (2, ...) distances of robot 1 and of the cluster's centre to the goal
            [m].
        separation_m: (...) the smallest distance between two robots [m].
        collapse_m: (...) the separation below which the formation has collapsed (twice the
            robots' radius) [m].
        acquire: (...) bool, the sample counts as acquisition (default: s = 1, s > 0.5).

    Returns:
        The metrics with the sample added.
    """
    take = on_mat
    i = take.astype(jnp.int32)
    on = s > 0.5
    acquired = m.acquired | ((on if acquire is None else acquire) & take)
    newly = acquired & ~m.acquired
    tracking = acquired & take
    switched = take & (m.n_samples > 0) & (s != m.prev_s)
    in_goal_steps = jnp.where(in_goal & take, m.in_goal_steps + 1, 0)
    reached = (in_goal_steps >= jnp.maximum(hold_steps, 1)) & take
    return Metrics(
        n_samples=m.n_samples + i,
        n_track=m.n_track + tracking.astype(jnp.int32),
        track_sq=m.track_sq + jnp.where(tracking, track_err_m**2, 0.0),
        d_sq=m.d_sq + jnp.where(take, d_err_m**2, 0.0),
        beta_sq=m.beta_sq + jnp.where(take, beta_err_rad**2, 0.0),
        acquired=acquired,
        t_acquire=jnp.where(newly, t_s, m.t_acquire),
        n_switches=m.n_switches + switched.astype(jnp.int32),
        n_s_on=m.n_s_on + (on & take).astype(jnp.int32),
        prev_s=jnp.where(take, s, m.prev_s),
        in_goal_steps=in_goal_steps,
        goal_reached=m.goal_reached | reached,
        t_goal=jnp.where(reached & ~m.goal_reached, t_s, m.t_goal),
        out_of_bounds=m.out_of_bounds | ~on_mat,
        t_out_of_bounds=jnp.where(~on_mat & ~m.out_of_bounds, t_s, m.t_out_of_bounds),
        diverged=m.diverged,
        goal_dist=jnp.where(take, goal_dist_m, m.goal_dist),
        min_separation=jnp.where(
            take, jnp.minimum(m.min_separation, separation_m), m.min_separation
        ),
        t_collapse=jnp.where(
            take & (separation_m < collapse_m) & jnp.isnan(m.t_collapse), t_s, m.t_collapse
        ),
        t_legs=m.t_legs,
    )


def end_leg(m: Metrics, leg: jax.Array, reached: jax.Array, last: jax.Array) -> Metrics:
    """Record when leg ``leg`` reached its goal (if ``reached`` now) and, unless it is the
    mission's ``last``, start the next one: its goal and its tracking start afresh, so the
    trial goes on and the tracking results are the last leg's.

    Args:
        m: the trial's metrics after this step's sample.
        leg: (...) int32, the mission's current leg (0 first).
        reached: (...) bool, the leg reached its goal at this step.
        last: (...) bool, the leg is the mission's last.

    Returns:
        The metrics; with one leg, ``m`` with ``t_legs`` recorded and nothing else changed.
    """
    n_legs = m.t_legs.shape[0]
    index = jnp.arange(n_legs).reshape((n_legs,) + (1,) * jnp.ndim(leg))
    m = m._replace(t_legs=jnp.where(reached & (index == leg), m.t_goal, m.t_legs))
    if n_legs == 1:  # one leg: nothing follows it (a shape, decided when tracing)
        return m
    nan = jnp.float32(jnp.nan)
    fresh = m._replace(
        goal_reached=jnp.bool_(False),
        t_goal=nan,
        in_goal_steps=jnp.int32(0),
        acquired=jnp.bool_(False),
        t_acquire=nan,
        n_track=jnp.int32(0),
        track_sq=jnp.float32(0.0),
    )
    return jax.tree.map(lambda a, b: jnp.where(reached & ~last, a, b), fresh, m)


def _rms(sq: jax.Array, n: jax.Array) -> jax.Array:
    return jnp.where(n > 0, jnp.sqrt(sq / jnp.maximum(n, 1)), jnp.nan)


def summarize(
    m: Metrics,
    final_pose: jax.Array,
    cluster_size_m: jax.Array,
    primitive: jax.Array | int = 0,
    level_tol: jax.Array | float = 0.0,
    formation: cluster.Formation = cluster.FIVE,
    last_leg: jax.Array | bool = True,
) -> dict[str, jax.Array]:
    """Per-trial results (columns of ``results.parquet``), units in the names.

    Success needs that nothing left the mat, nothing diverged and the formation never
    collapsed (two robots closer than twice their radius), and, by primitive
    (``jaxnav.navigation.PRIMITIVES``): ridge, trench, saddle: acquired, the goal reached
    (held, for a saddle) and the tracking RMS under half the cluster width (the d_i setpoint);
    extremum: the extremum reached and held; contour: the level acquired and its RMS error
    (``level_rms``, scalar units) under ``level_tol``. ``extremum_dist_m`` is the centre's
    distance to the extremum at the end.

    A mission (more than one leg) succeeds as its last leg does, reached through every leg
    before it (``last_leg``); ``legs_done`` counts the legs that reached their goals and
    ``t_leg{k}_s`` says when.

    Args:
        m: the trial's final metrics.
        final_pose: (n, 3, ...) the final true poses [m, m, rad].
        cluster_size_m: (...) the d_i setpoint [m] (the tracking RMS a feature's success
            stays under).
        primitive: (...) the primitive of the leg the trial ended in.
        level_tol: (...) the contour's level tolerance [scalar units].
        formation: the formation.
        last_leg: (...) bool, the trial ended in its mission's last leg.

    Returns:
        The results by column name, each (...).
    """
    track = _rms(m.track_sq, m.n_track)
    collapsed = ~jnp.isnan(m.t_collapse)
    feature, contour = primitive == navigation.FEATURE, primitive == navigation.CONTOUR
    ok = ~m.out_of_bounds & ~m.diverged & ~collapsed
    nan = jnp.float32(jnp.nan)
    C = formation.forward(final_pose)
    out = {
        "success": ok
        & last_leg
        & jnp.where(
            feature,
            m.acquired & m.goal_reached & (track < cluster_size_m),
            jnp.where(contour, m.acquired & (track < level_tol), m.goal_reached),
        ),
        "acquired": m.acquired,
        "goal_reached": m.goal_reached,
        "out_of_bounds": m.out_of_bounds,
        "diverged": m.diverged,
        "collapsed": collapsed,
        "t_out_of_bounds_s": m.t_out_of_bounds,
        "t_collapse_s": m.t_collapse,
        "min_separation_m": m.min_separation,
        "tracking_rms_m": jnp.where(feature, track, nan),
        "level_rms": jnp.where(contour, track, nan),
        "extremum_dist_m": jnp.where(primitive == navigation.EXTREMUM, m.goal_dist[1], nan),
        "t_acquire_s": m.t_acquire,
        "t_goal_s": m.t_goal,
        "n_switches": m.n_switches,
        "frac_s_on": jnp.where(m.n_samples > 0, m.n_s_on / jnp.maximum(m.n_samples, 1), jnp.nan),
        "final_x_m": C[0],  # the cluster's position: robot 1 of five (footnote 3), a centroid
        "final_y_m": C[1],
        "final_theta_rad": C[2],
        # At the last sample: computed inside the scan, where the arithmetic is the same for
        # every batch layout (post-scan fusions may round the last bit differently).
        "goal_dist_m": m.goal_dist[0],
        "centre_goal_dist_m": m.goal_dist[1],
        "n_samples": m.n_samples,
    }
    n_legs = m.t_legs.shape[0]
    if n_legs > 1:
        out["legs_done"] = jnp.sum(~jnp.isnan(m.t_legs), axis=0)
        for k in range(n_legs):
            out[f"t_leg{k + 1}_s"] = m.t_legs[k]
    for i, name in enumerate(formation.size_names):
        out[f"rms_{name}_m"] = _rms(m.d_sq[i], m.n_samples)
    for i, name in enumerate(formation.angle_names):
        out[f"rms_{name}_rad"] = _rms(m.beta_sq[i], m.n_samples)
    return out
