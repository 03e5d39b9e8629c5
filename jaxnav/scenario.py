"""Scenarios: where a trial starts and what counts as its goal (Section IV).

A start pose is drawn around a point of the centerline: robot 1 (the cluster's position,
footnote 3) offset along and across the feature, the cluster heading offset from the
direction of travel, each robot jittered off its formation slot. Spreads large enough to
start off the feature and misaligned are what Section IV describes.

Goals, computed once per scenario on the host:

- ``end``: the far end of the feature on the mat, a finish line across the centerline where it
  leaves the mat inset by ``goal_inset_m`` (room for the cluster, which reaches ahead of
  robot 1). Reached when robot 1's nearest centerline point passes it while robot 1 is within
  the cluster half-width (the d_i setpoint) of the centerline.
- ``saddle``: the saddle point that descending (ridge) or ascending (trench) the feature from
  the start leads to, from :func:`jaxnav.field.critical_points`. Reached when robot 1 stays
  within ``goal_radius_m`` of it for ``hold_s``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import cluster, field


class ScenarioParams(NamedTuple):
    """Start distribution and goal (array leaves).

    Attributes:
        start_v: centerline parameter of the start point (the paper's cubic: its y
            [field units]; a polyline: arc length from its first point [m]).
        start_along_m, start_lateral_m: half-widths of uniform offsets of robot 1 [m].
        start_heading_rad: half-width of the uniform cluster heading offset [rad].
        formation_jitter_m: std of each robot's position off its slot [m].
        heading_jitter_rad: std of each robot's heading off the cluster's [rad].
        travel_sign: +1 if travel goes towards increasing centerline parameter, else -1.
        goal_xy_m: (2,) goal point [m]; goal_v: its centerline parameter.
        goal_is_point: 1 for a point goal (saddle, extremum), 0 for a finish line.
        has_goal: 0 when the trial has no goal (contour following), else 1.
        goal_radius_m: radius of a point goal [m]; hold_s: time to hold it [s].
        level_tol: contour following: the level error that counts as on the contour
            (acquisition, and the RMS a success stays under) [scalar units].
        duration_s: the trial stops changing after this time [s].
    """

    start_v: jax.Array
    start_along_m: jax.Array
    start_lateral_m: jax.Array
    start_heading_rad: jax.Array
    formation_jitter_m: jax.Array
    heading_jitter_rad: jax.Array
    travel_sign: jax.Array
    goal_xy_m: jax.Array
    goal_v: jax.Array
    goal_is_point: jax.Array
    has_goal: jax.Array
    goal_radius_m: jax.Array
    hold_s: jax.Array
    level_tol: jax.Array
    duration_s: jax.Array


def _centerline_z(fp: field.FieldParams, v: np.ndarray) -> np.ndarray:
    pts = field.centerline_point(fp, jnp.asarray(v, jnp.float32))
    return np.asarray(field.value(fp, pts), np.float64)


def _on_line(fp: field.FieldParams, v: np.ndarray) -> np.ndarray:
    """Parameters ``v`` within [t_lo, t_hi]: a polyline's own length; the cubic's interval
    holds every centerline point on the mat (so the test changes nothing for it on the mat)."""
    return (v >= float(fp.t_lo)) & (v <= float(fp.t_hi))


def travel_sign(fp: field.FieldParams, start_v: float, direction: float) -> float:
    """+1 or -1: which way along the centerline is downhill (ridge, d=+1) or uphill (d=-1)."""
    z = _centerline_z(fp, np.array([start_v - 0.05, start_v + 0.05]))
    return float(-np.sign(direction * (z[1] - z[0])) or 1.0)


def end_goal(fp: field.FieldParams, start_v: float, sign: float, inset_m: float) -> float:
    """Centerline parameter where the feature leaves the mat inset by ``inset_m``."""
    inner = float(fp.half_size_m) - inset_m
    v = start_v + sign * np.arange(0.0, 20.0, 1e-3)
    pts = np.asarray(field.centerline_point(fp, jnp.asarray(v, jnp.float32)))
    # A centerline that ends on the mat (a polyline) ends the feature there too.
    inside = np.all(np.abs(pts) <= inner, axis=1) & _on_line(fp, v)
    if not inside[0]:
        raise ValueError(f"scenario: start_v={start_v} lies outside the mat inset by {inset_m} m")
    first_out = np.argmin(inside) if not inside.all() else len(v) - 1
    return float(v[max(first_out - 1, 0)])


def saddle_goal(fp: field.FieldParams, start_v: float, sign: float,
                direction: float) -> np.ndarray:
    """The saddle the travel from ``start_v`` leads to: the first extremum of z along the
    centerline in the direction of travel, snapped to the nearest saddle the critical-point
    finder returns."""
    v = start_v + sign * np.arange(0.0, 10.0, 1e-3)
    pts = np.asarray(field.centerline_point(fp, jnp.asarray(v, jnp.float32)))
    on = np.all(np.abs(pts) <= float(fp.half_size_m), axis=1) & _on_line(fp, v)
    v, pts = v[on.cumprod().astype(bool)], pts[on.cumprod().astype(bool)]
    z = direction * _centerline_z(fp, v)  # descending a ridge or ascending a trench lowers it
    run_min = np.minimum.accumulate(z)
    rising = np.nonzero(z > run_min + 1e-4)[0]  # tolerance: float32 wiggles are not extrema
    cp = field.critical_points(fp)
    saddles = cp.xy_m[cp.kind == "saddle"]
    if len(rising) == 0 or len(saddles) == 0:
        raise ValueError("scenario: goal='saddle' but the travel from start_v meets no saddle")
    target = pts[np.argmin(z[: rising[0]])]
    return saddles[np.argmin(np.linalg.norm(saddles - target, axis=1))]


def extremum_goal(fp: field.FieldParams, start_v: float, direction: float,
                  step_m: float = 0.01, n_steps: int = 1000) -> np.ndarray:
    """The maximum (``direction`` +1) or minimum (-1) that the gradient flow from the
    centerline point at ``start_v`` leads to (steps of ``step_m`` along the unit gradient),
    snapped to the nearest one the critical-point finder returns."""
    kind = "max" if direction > 0 else "min"
    pj = jax.tree.map(jnp.asarray, fp)
    grad = jax.grad(lambda xy: direction * field.value(pj, xy))

    def climb(xy, _):
        g = grad(xy)
        return xy + step_m * g / jnp.maximum(jnp.linalg.norm(g), 1e-12), None

    start = field.centerline_point(pj, jnp.float32(start_v))
    end = np.asarray(jax.jit(lambda x: jax.lax.scan(climb, x, None, length=n_steps)[0])(start))
    cp = field.critical_points(fp)
    found = cp.xy_m[cp.kind == kind]
    if len(found) == 0:
        raise ValueError(f"scenario: goal='extremum' but the field has no {kind} on the mat")
    best = found[np.argmin(np.linalg.norm(found - end, axis=1))]
    if np.linalg.norm(best - end) > 5 * step_m:
        raise ValueError(f"scenario: goal='extremum' but the gradient flow from start_v="
                         f"{start_v} ends at {np.round(end, 3).tolist()} m, at no {kind}")
    return best


def _param_of(fp: field.FieldParams, xy: np.ndarray) -> float:
    """Centerline parameter of the point nearest ``xy`` [m]."""
    return float(field.centerline_param(fp, jnp.asarray(xy, jnp.float32)))


def build(
    fp: field.FieldParams, direction: float, start_v: float, goal: str, *,
    start_along_m: float, start_lateral_m: float, start_heading_rad: float,
    formation_jitter_m: float, heading_jitter_rad: float, goal_inset_m: float,
    goal_radius_m: float, hold_s: float, duration_s: float, level_tol: float = 0.05,
) -> ScenarioParams:
    """Scenario parameters with the goal computed from the field (host side)."""
    sign = travel_sign(fp, start_v, direction)
    if goal == "end":
        goal_v = end_goal(fp, start_v, sign, goal_inset_m)
        goal_xy = np.asarray(field.centerline_point(fp, jnp.float32(goal_v)))
        is_point, hold = 0.0, 0.0
    elif goal == "saddle":
        goal_xy = saddle_goal(fp, start_v, sign, direction)
        goal_v, is_point, hold = _param_of(fp, goal_xy), 1.0, hold_s
    elif goal == "extremum":
        goal_xy = extremum_goal(fp, start_v, direction)
        goal_v, is_point, hold = _param_of(fp, goal_xy), 1.0, hold_s
    elif goal == "none":
        goal_xy, goal_v, is_point, hold = np.zeros(2), 0.0, 0.0, 0.0
    else:
        raise ValueError(f"scenario.goal: {goal!r} is not a goal kind; allowed: 'end', "
                         f"'saddle', 'extremum', 'none'")
    f32 = np.float32
    return ScenarioParams(
        start_v=f32(start_v), start_along_m=f32(start_along_m),
        start_lateral_m=f32(start_lateral_m), start_heading_rad=f32(start_heading_rad),
        formation_jitter_m=f32(formation_jitter_m), heading_jitter_rad=f32(heading_jitter_rad),
        travel_sign=f32(sign), goal_xy_m=np.asarray(goal_xy, f32), goal_v=f32(goal_v),
        goal_is_point=f32(is_point), has_goal=f32(goal != "none"),
        goal_radius_m=f32(goal_radius_m), hold_s=f32(hold), level_tol=f32(level_tol),
        duration_s=f32(duration_s),
    )


def start_pose(fp: field.FieldParams, sp: ScenarioParams, cluster_size: jax.Array,
               key: jax.Array, formation: cluster.Formation = cluster.FIVE) -> jax.Array:
    """Draw initial robot poses (n, 3) of one trial: the cluster's position (robot 1 of the
    five, the triangle's centroid) and heading drawn, each robot but robot 1 jittered."""
    k = jax.random.split(key, 5)
    p0 = field.centerline_point(fp, sp.start_v)
    tangent = sp.travel_sign * field.centerline_tangent(fp, sp.start_v)
    normal = jnp.array([-tangent[1], tangent[0]])
    along = sp.start_along_m * jax.random.uniform(k[0], (), minval=-1.0, maxval=1.0)
    lateral = sp.start_lateral_m * jax.random.uniform(k[1], (), minval=-1.0, maxval=1.0)
    heading = jnp.arctan2(tangent[1], tangent[0]) + sp.start_heading_rad * jax.random.uniform(
        k[2], (), minval=-1.0, maxval=1.0)
    xy1 = p0 + along * tangent + lateral * normal
    C = cluster.shape_setpoint(cluster_size, jnp.concatenate([xy1, heading[None]]), formation)
    R = formation.inverse(C)
    n = formation.n_robots
    jitter_xy = sp.formation_jitter_m * jax.random.normal(k[3], (n, 2))
    jitter_xy = jitter_xy.at[0].set(0.0)  # robot 1 stays where the formation puts it
    jitter_th = sp.heading_jitter_rad * jax.random.normal(k[4], (n,))
    return R + jnp.concatenate([jitter_xy, jitter_th[:, None]], axis=-1)
