"""Scenarios: where a trial starts and what counts as its goal (Section IV).

A start pose is drawn around a point of the centerline: robot 1 (the cluster's position,
footnote 3) offset along and across the feature, the cluster heading offset from the
direction of travel, each robot jittered off its formation slot. Section IV's trials began
"on the feature, off the feature, aligned and misaligned with the ultimate direction of
travel, as well as with different initial cluster poses": one uniform region with spreads
large enough for both, or a mixture (``MIXED_START_FIELDS``), in which a share of the trials
starts off the feature (robot 1 in a band beside it) and a share misaligned (the heading
offset in a band of its own), the rest in the uniform region.

Goals, computed once per scenario on the host:

- ``end``: the far end of the feature on the mat, a finish line across the centerline where it
  leaves the mat inset by ``goal_inset_m`` (room for the cluster, which reaches ahead of
  robot 1). Reached when robot 1's nearest centerline point passes it while robot 1 is within
  the cluster half-width (the d_i setpoint) of the centerline.
- ``saddle``: the saddle point that descending (ridge) or ascending (trench) the feature from
  the start leads to, from ``jaxnav.field.critical_points``. Reached when the cluster's
  centre stays within ``goal_radius_m`` of it for ``hold_s``.
- ``extremum``: the maximum (d = +1) or minimum (d = -1) that the gradient flow from the start
  point leads to, from the critical-point finder; reached as a saddle is.
- ``none``: no goal (contour following runs for the whole trial).

A mission (Section II-D's state machine sequencing primitives) is a list of legs, each a
primitive, a direction, a level and a goal: the scenario's own, then ``then``. Each later leg
starts where the one before ends (its goal) and keeps the direction of travel along the
centerline unless it names one (``travel``: +1 towards increasing centerline parameter, -1
the other way; from a hilltop both ways descend, so the mission says which way its goal
lies). The first leg is the scenario's own fields (and the navigation law's); ``Legs``
holds the later ones, none for a plain scenario, a mission of one leg; ``all_legs`` lists
every leg.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import cluster, field
from jaxnav.model.lanes import Leaf

if TYPE_CHECKING:
    from jaxnav.model.navigation import NavParams


class Legs(NamedTuple):
    """Legs of a mission: each leaf has a leading (L,) axis, in the mission's order.

    The first three are the navigation law's (``jaxnav.navigation.NavParams``), the rest the
    goal's (as in ``ScenarioParams``).

    Attributes:
        primitive: (L,) each leg's primitive.
        direction: (L,) each leg's d.
        level: (L,) each leg's contour level [scalar units].
        travel_sign: (L,) each leg's direction of travel along the centerline.
        goal_xy_m: (L, 2) each leg's goal point [m].
        goal_v: (L,) centerline parameter of each leg's goal.
        goal_is_point: (L,) 1 for a point goal (saddle, extremum), 0 for a finish line.
        has_goal: (L,) 0 for a leg without a goal (contour following), else 1.
        hold_s: (L,) time to hold a point goal [s].
    """

    primitive: Leaf
    direction: Leaf
    level: Leaf
    travel_sign: Leaf
    goal_xy_m: Leaf
    goal_v: Leaf
    goal_is_point: Leaf
    has_goal: Leaf
    hold_s: Leaf


NAV_LEG_FIELDS = ("primitive", "direction", "level")  # the rest are ScenarioParams fields
# The mixed starts' fields (ScenarioParams, scenario.* keys); both shares 0: one region.
MIXED_START_FIELDS = (
    "start_off_prob",
    "start_off_min_m",
    "start_off_max_m",
    "start_misaligned_prob",
    "start_misaligned_min_rad",
    "start_misaligned_max_rad",
)
GOAL_FIELDS = tuple(k for k in Legs._fields if k not in NAV_LEG_FIELDS)


class ScenarioParams(NamedTuple):
    """Start distribution and goal (array leaves). The goal fields are the first leg's;
    ``later_legs`` holds the mission's later legs, whose goals a trial's step reads from it
    (``jaxnav.rollout.at_leg``).

    Attributes:
        start_v: centerline parameter of the start point (the paper's cubic: its y
            [field units]; a polyline: arc length from its first point [m]).
        start_along_m: half-width of the uniform offset of robot 1 along the centerline [m].
        start_lateral_m: half-width of the uniform offset of robot 1 across the centerline
            [m].
        start_heading_rad: half-width of the uniform cluster heading offset [rad].
        formation_jitter_m: std of each robot's position off its slot [m].
        heading_jitter_rad: std of each robot's heading off the cluster's [rad].
        start_off_prob: share of trials that start off the feature.
        start_off_min_m: least |offset| of robot 1 across the centerline off the feature
            [m].
        start_off_max_m: largest such |offset| [m].
        start_misaligned_prob: share of trials that start misaligned.
        start_misaligned_min_rad: least |heading offset| of a misaligned start [rad].
        start_misaligned_max_rad: largest such |offset| [rad].
        travel_sign: +1 if travel goes towards increasing centerline parameter, else -1.
        goal_xy_m: (2,) goal point [m].
        goal_v: the goal's centerline parameter.
        goal_is_point: 1 for a point goal (saddle, extremum), 0 for a finish line.
        has_goal: 0 when the trial has no goal (contour following), else 1.
        goal_radius_m: radius of a point goal [m].
        hold_s: time to hold a point goal [s].
        level_tol: contour following: the level error that counts as on the contour
            (acquisition, and the RMS a success stays under) [scalar units].
        duration_s: the trial stops changing after this time [s].
        later_legs: the mission's legs after the first (``Legs``, (L - 1,) each; empty
            for a plain scenario).
    """

    start_v: Leaf
    start_along_m: Leaf
    start_lateral_m: Leaf
    start_heading_rad: Leaf
    formation_jitter_m: Leaf
    heading_jitter_rad: Leaf
    start_off_prob: Leaf
    start_off_min_m: Leaf
    start_off_max_m: Leaf
    start_misaligned_prob: Leaf
    start_misaligned_min_rad: Leaf
    start_misaligned_max_rad: Leaf
    travel_sign: Leaf
    goal_xy_m: Leaf
    goal_v: Leaf
    goal_is_point: Leaf
    has_goal: Leaf
    goal_radius_m: Leaf
    hold_s: Leaf
    level_tol: Leaf
    duration_s: Leaf
    later_legs: Legs


def all_legs(nav: NavParams, sp: ScenarioParams) -> Legs:
    """Every leg of the mission, (L,) each, the first from ``nav``'s
    (``jaxnav.navigation.NavParams``) and ``sp``'s own fields (host arrays).

    Args:
        nav: the navigation law's parameters, the first leg's (one trial).
        sp: the scenario, the first leg's goal and ``later_legs`` (one trial).

    Returns:
        Every leg, as float32 NumPy arrays with a leading (L,) axis.
    """
    first = {k: getattr(nav if k in NAV_LEG_FIELDS else sp, k) for k in Legs._fields}
    return Legs(
        *(
            np.concatenate(
                [
                    np.asarray(first[k], np.float32)[None],
                    np.asarray(getattr(sp.later_legs, k), np.float32),
                ]
            )
            for k in Legs._fields
        )
    )


# The goals are computed on the host from a few calls of the field's functions: each call a
# compiled program, not a compilation of every operation it holds (as eager JAX would do).
_point = jax.jit(field.centerline_point)
_value = jax.jit(field.value)
_param = jax.jit(field.centerline_param)


def _centerline_z(fp: field.FieldParams, v: np.ndarray) -> np.ndarray:
    pts = _point(fp, jnp.asarray(v, jnp.float32))
    return np.asarray(_value(fp, pts), np.float64)


def _on_line(fp: field.FieldParams, v: np.ndarray) -> np.ndarray:
    """Parameters ``v`` within [t_lo, t_hi]: a polyline's own length; the cubic's interval
    holds every centerline point on the mat (so the test changes nothing for it on the mat)."""
    return (v >= float(fp.t_lo)) & (v <= float(fp.t_hi))


def travel_sign(fp: field.FieldParams, start_v: float, direction: float) -> float:
    """+1 or -1: which way along the centerline is downhill (ridge, d=+1) or uphill (d=-1).

    Args:
        fp: the field (one, no batch axes).
        start_v: centerline parameter of the start point.
        direction: d, +1 ridge, -1 trench.

    Returns:
        +1.0 towards increasing centerline parameter, -1.0 the other way (+1.0 where the
            centerline is level at ``start_v``).
    """
    z = _centerline_z(fp, np.array([start_v - 0.05, start_v + 0.05]))
    return float(-np.sign(direction * (z[1] - z[0])) or 1.0)


def end_goal(fp: field.FieldParams, start_v: float, sign: float, inset_m: float) -> float:
    """Centerline parameter where the feature leaves the mat inset by ``inset_m``.

    Args:
        fp: the field (one, no batch axes).
        start_v: centerline parameter of the start point.
        sign: direction of travel along the centerline, +1 or -1 (``travel_sign``).
        inset_m: the finish line's inset from the mat's edge [m].

    Returns:
        The centerline parameter just before the travel from ``start_v`` first leaves the
            inset mat (or a polyline's own length), searched in steps of 0.001 up to 20 from
            ``start_v``.

    Raises:
        ValueError: if the point at ``start_v`` lies outside the mat inset by ``inset_m``
            (or off a polyline's own length).
    """
    inner = float(fp.half_size_m) - inset_m
    v = start_v + sign * np.arange(0.0, 20.0, 1e-3)
    pts = np.asarray(_point(fp, jnp.asarray(v, jnp.float32)))
    # A centerline that ends on the mat (a polyline) ends the feature there too.
    inside = np.all(np.abs(pts) <= inner, axis=1) & _on_line(fp, v)
    if not inside[0]:
        raise ValueError(f"scenario: start_v={start_v} lies outside the mat inset by {inset_m} m")
    first_out = np.argmin(inside) if not inside.all() else len(v) - 1
    return float(v[max(first_out - 1, 0)])


def _minima(z: np.ndarray, tol: float) -> list[int]:
    """Indices of the successive minima of a profile ``z``: each is the lowest point of a
    descent that the profile later climbs ``tol`` above (float32 wiggles are not extrema)."""
    out, lo, hi, falling = [], 0, 0, True
    for i in range(1, len(z)):
        if falling:
            if z[i] < z[lo]:
                lo = i
            elif z[i] > z[lo] + tol:
                out.append(lo)
                falling, hi = False, i
        elif z[i] > z[hi]:
            hi = i
        elif z[i] < z[hi] - tol:
            falling, lo = True, i
    return out


def saddle_goal(
    fp: field.FieldParams, start_v: float, sign: float, direction: float, nth: int = 1
) -> np.ndarray:
    """The saddle the travel from ``start_v`` leads to: the ``nth`` minimum of z along the
    centerline in the direction of travel (descending a ridge, ascending a trench: the first
    is where the primitive stops; a later one is reached only by crossing the rise between),
    snapped to the nearest saddle the critical-point finder returns.

    Args:
        fp: the field (one, no batch axes).
        start_v: centerline parameter of the start point.
        sign: direction of travel along the centerline, +1 or -1 (``travel_sign``).
        direction: d, +1 ridge (descended), -1 trench (ascended).
        nth: which minimum along the travel (1: the first).

    Returns:
        (2,) the saddle point [m].

    Raises:
        ValueError: if the travel (up to 10 in centerline parameter, while on the mat)
            meets fewer than ``nth`` minima, or the field has no saddle on the mat.
    """
    v = start_v + sign * np.arange(0.0, 10.0, 1e-3)
    pts = np.asarray(_point(fp, jnp.asarray(v, jnp.float32)))
    on = np.all(np.abs(pts) <= float(fp.half_size_m), axis=1) & _on_line(fp, v)
    v, pts = v[on.cumprod().astype(bool)], pts[on.cumprod().astype(bool)]
    z = direction * _centerline_z(fp, v)  # descending a ridge or ascending a trench lowers it
    minima = _minima(z, 1e-4)
    cp = field.critical_points(fp)
    saddles = cp.xy_m[cp.kind == "saddle"]
    if len(minima) < nth or len(saddles) == 0:
        raise ValueError(
            f"scenario: goal='saddle' but the travel from start_v meets "
            f"{'no' if not minima else f'only {len(minima)}'} saddle(s), not "
            f"saddle number {nth} (scenario.goal_saddle)"
        )
    target = pts[minima[nth - 1]]
    return saddles[np.argmin(np.linalg.norm(saddles - target, axis=1))]


@functools.partial(jax.jit, static_argnames="n_steps")
def _climb(
    fp: field.FieldParams, xy: jax.Array, direction: jax.Array, step_m: jax.Array, n_steps: int
) -> jax.Array:
    """``n_steps`` steps of ``step_m`` [m] from ``xy`` (2,) along the unit gradient of
    ``direction`` x z: the gradient flow's end."""
    grad = jax.grad(lambda xy: direction * field.value(fp, xy))

    def climb(xy, _):
        g = grad(xy)
        return xy + step_m * g / jnp.maximum(jnp.linalg.norm(g), 1e-12), None

    return jax.lax.scan(climb, xy, None, length=n_steps)[0]


def extremum_goal(
    fp: field.FieldParams,
    start_xy_m: np.ndarray,
    direction: float,
    step_m: float = 0.01,
    n_steps: int = 1000,
) -> np.ndarray:
    """The maximum (``direction`` +1) or minimum (-1) that the gradient flow from
    ``start_xy_m`` (2,) [m] leads to (steps of ``step_m`` along the unit gradient), snapped
    to the nearest one the critical-point finder returns.

    Args:
        fp: the field (one, no batch axes).
        start_xy_m: (2,) the start point [m].
        direction: +1 for a maximum, -1 for a minimum.
        step_m: length of each step of the flow [m].
        n_steps: steps of the flow.

    Returns:
        (2,) the extremum [m].

    Raises:
        ValueError: if the field has no extremum of that kind on the mat, or the flow ends
            more than 5 ``step_m`` from the nearest one.
    """
    kind = "max" if direction > 0 else "min"
    end = np.asarray(
        _climb(
            jax.tree.map(jnp.asarray, fp),
            jnp.asarray(start_xy_m, jnp.float32),
            jnp.float32(direction),
            jnp.float32(step_m),
            n_steps,
        )
    )
    cp = field.critical_points(fp)
    found = cp.xy_m[cp.kind == kind]
    if len(found) == 0:
        raise ValueError(f"scenario: goal='extremum' but the field has no {kind} on the mat")
    best = found[np.argmin(np.linalg.norm(found - end, axis=1))]
    if np.linalg.norm(best - end) > 5 * step_m:
        raise ValueError(
            f"scenario: goal='extremum' but the gradient flow from "
            f"{np.round(np.asarray(start_xy_m), 3).tolist()} m ends at "
            f"{np.round(end, 3).tolist()} m, at no {kind}"
        )
    return best


def _param_of(fp: field.FieldParams, xy: np.ndarray) -> float:
    """Centerline parameter of the point nearest ``xy`` [m]."""
    return float(_param(fp, jnp.asarray(xy, jnp.float32)))


def goal_of(
    fp: field.FieldParams,
    goal: str,
    start_v: float,
    sign: float,
    direction: float,
    inset_m: float,
    hold_s: float,
    nth_saddle: int = 1,
) -> tuple[np.ndarray, float, float, float]:
    """(goal point (2,) [m], its centerline parameter, 1 for a point goal, hold [s]) of a leg
    of kind ``goal`` that starts at the centerline parameter ``start_v`` (a saddle goal: the
    ``nth_saddle``-th along the travel).

    Args:
        fp: the field (one, no batch axes).
        goal: the goal's kind, ``end``, ``saddle``, ``extremum`` or ``none``.
        start_v: centerline parameter of the leg's start point.
        sign: direction of travel along the centerline, +1 or -1.
        direction: the leg's d, +1 or -1.
        inset_m: an ``end`` goal's inset from the mat's edge [m].
        hold_s: time to hold a point goal [s].
        nth_saddle: which saddle along the travel a ``saddle`` goal is (1: the first).

    Returns:
        The goal point (2,) [m], its centerline parameter, 1.0 for a point goal (else 0.0)
            and the hold [s] (0.0 for a finish line or no goal); zeros for ``none``.

    Raises:
        ValueError: if ``goal`` is not a goal kind; and as ``end_goal``, ``saddle_goal`` and
            ``extremum_goal`` raise it, when the goal cannot be found.
    """
    if goal == "end":
        goal_v = end_goal(fp, start_v, sign, inset_m)
        return np.asarray(_point(fp, jnp.float32(goal_v))), goal_v, 0.0, 0.0
    if goal in ("saddle", "extremum"):
        start = np.asarray(_point(fp, jnp.float32(start_v)))
        xy = (
            saddle_goal(fp, start_v, sign, direction, nth_saddle)
            if goal == "saddle"
            else extremum_goal(fp, start, direction)
        )
        return xy, _param_of(fp, xy), 1.0, hold_s
    if goal == "none":
        return np.zeros(2), 0.0, 0.0, 0.0
    raise ValueError(
        f"scenario.goal: {goal!r} is not a goal kind; allowed: 'end', 'saddle', 'extremum', 'none'"
    )


def build(
    fp: field.FieldParams,
    direction: float,
    start_v: float,
    goal: str,
    *,
    start_along_m: float,
    start_lateral_m: float,
    start_heading_rad: float,
    formation_jitter_m: float,
    heading_jitter_rad: float,
    goal_inset_m: float,
    start_off_prob: float = 0.0,
    start_off_min_m: float = 0.0,
    start_off_max_m: float = 0.0,
    start_misaligned_prob: float = 0.0,
    start_misaligned_min_rad: float = 0.0,
    start_misaligned_max_rad: float = 0.0,
    goal_radius_m: float,
    hold_s: float,
    duration_s: float,
    level_tol: float = 0.05,
    primitive: int = 0,
    level: float = 0.0,
    then: tuple = (),
    goal_saddle: int = 1,
) -> ScenarioParams:
    """Scenario parameters with the goals of its legs computed from the field (host side).

    Args:
        fp: the field (one, no batch axes).
        direction: the first leg's d, +1 ridge, -1 trench.
        start_v: centerline parameter of the start point.
        goal: the first leg's goal kind (``goal_of``).
        start_along_m: half-width of robot 1's uniform offset along the centerline [m].
        start_lateral_m: half-width of robot 1's uniform offset across it [m].
        start_heading_rad: half-width of the uniform cluster heading offset [rad].
        formation_jitter_m: std of each robot's position off its slot [m].
        heading_jitter_rad: std of each robot's heading off the cluster's [rad].
        goal_inset_m: an ``end`` goal's inset from the mat's edge [m].
        start_off_prob: share of trials that start off the feature (mixed starts).
        start_off_min_m: their robot 1's least |offset| across the centerline [m].
        start_off_max_m: its largest [m].
        start_misaligned_prob: share of trials that start misaligned.
        start_misaligned_min_rad: their least |heading offset| [rad].
        start_misaligned_max_rad: its largest [rad].
        goal_radius_m: radius of a point goal [m].
        hold_s: time to hold a point goal [s].
        duration_s: the trial stops changing after this time [s].
        level_tol: contour following's level tolerance [scalar units].
        primitive: the first leg's primitive (``jaxnav.navigation.PRIMITIVES``).
        level: the first leg's contour level [scalar units].
        then: the mission's later legs, each ``(primitive, direction, level, goal, travel)``;
            each starts from the centerline point nearest the goal before it, travelling
            along the centerline as the leg before unless ``travel`` is +1 or -1.
        goal_saddle: the first leg's saddle goal is the ``goal_saddle``-th along its
            travel.

    Returns:
        The scenario, float32 NumPy leaves; ``later_legs`` holds the legs of ``then``.

    Raises:
        ValueError: as ``goal_of`` raises it, when a leg's goal cannot be found.
    """
    sign = travel_sign(fp, start_v, direction)
    rows, v = [], start_v
    for k, (prim, d, lvl, kind, travel) in enumerate(
        ((primitive, direction, level, goal, 0.0), *then)
    ):
        sign = travel or sign
        xy, goal_v, is_point, hold = goal_of(
            fp, kind, v, sign, d, goal_inset_m, hold_s, goal_saddle if k == 0 else 1
        )
        rows.append((prim, d, lvl, sign, xy, goal_v, is_point, float(kind != "none"), hold))
        v = goal_v
    f32 = np.float32
    legs = Legs(*(np.asarray(col, f32) for col in zip(*rows, strict=True)))
    first = {k: getattr(legs, k)[0] for k in GOAL_FIELDS}
    return ScenarioParams(
        start_v=f32(start_v),
        start_along_m=f32(start_along_m),
        start_lateral_m=f32(start_lateral_m),
        start_heading_rad=f32(start_heading_rad),
        formation_jitter_m=f32(formation_jitter_m),
        heading_jitter_rad=f32(heading_jitter_rad),
        start_off_prob=f32(start_off_prob),
        start_off_min_m=f32(start_off_min_m),
        start_off_max_m=f32(start_off_max_m),
        start_misaligned_prob=f32(start_misaligned_prob),
        start_misaligned_min_rad=f32(start_misaligned_min_rad),
        start_misaligned_max_rad=f32(start_misaligned_max_rad),
        goal_radius_m=f32(goal_radius_m),
        level_tol=f32(level_tol),
        duration_s=f32(duration_s),
        later_legs=Legs(*(col[1:] for col in legs)),
        **first,
    )


def _mixed(
    key: jax.Array, first: int, prob: Leaf, lo: Leaf, hi: Leaf, usual: jax.Array
) -> jax.Array:
    """With probability ``prob`` an offset of |value| uniform in [lo, hi] and a random
    sign, else ``usual``: one component of the mixed starts, drawn from the trial's keys
    ``fold_in(key, first)`` (which) and ``fold_in(key, first + 1)`` (the value)."""
    u = jax.random.uniform(jax.random.fold_in(key, first + 1), (), minval=-1.0, maxval=1.0)
    banded = jnp.sign(u) * (lo + jnp.abs(u) * (hi - lo))
    return jnp.where(jax.random.uniform(jax.random.fold_in(key, first), ()) < prob, banded, usual)


def start_pose(
    fp: field.FieldParams,
    sp: ScenarioParams,
    cluster_size: jax.Array,
    key: jax.Array,
    formation: cluster.Formation = cluster.FIVE,
    mixed: bool = False,
) -> jax.Array:
    """Draw initial robot poses (n, 3) of one trial: the cluster's position (robot 1 of the
    five, the triangle's centroid) and heading drawn, each robot's position but robot 1's
    jittered, and every robot's heading.

    With ``mixed``, the trial starts off the feature with probability ``start_off_prob``
    (robot 1's offset across the centerline uniform in its band, either side, in place of
    the uniform one) and misaligned with probability ``start_misaligned_prob`` (likewise the
    heading offset), independently. Their draws come from keys of their own
    (``fold_in(key, 5..8)``), so that the other draws are those without the mixture.

    Args:
        fp: the field (one trial's).
        sp: the scenario (start point, spreads and travel sign).
        cluster_size: the size setpoint [m].
        key: the trial's initial-condition key.
        formation: the formation.
        mixed: draw the mixed starts (a Python bool, ``Static.mixed_starts``: without it
            their code is not traced, and the step is the one without them, bit for bit).

    Returns:
        (n, 3) the robots' poses [m, m, rad].
    """
    k = jax.random.split(key, 5)
    p0 = field.centerline_point(fp, sp.start_v)
    tangent = sp.travel_sign * field.centerline_tangent(fp, sp.start_v)
    normal = jnp.array([-tangent[1], tangent[0]])
    along = sp.start_along_m * jax.random.uniform(k[0], (), minval=-1.0, maxval=1.0)
    lateral = sp.start_lateral_m * jax.random.uniform(k[1], (), minval=-1.0, maxval=1.0)
    turn = sp.start_heading_rad * jax.random.uniform(k[2], (), minval=-1.0, maxval=1.0)
    if mixed:
        off = (sp.start_off_prob, sp.start_off_min_m, sp.start_off_max_m)
        lateral = _mixed(key, 5, *off, lateral)
        misaligned = (
            sp.start_misaligned_prob,
            sp.start_misaligned_min_rad,
            sp.start_misaligned_max_rad,
        )
        turn = _mixed(key, 7, *misaligned, turn)
    heading = jnp.arctan2(tangent[1], tangent[0]) + turn
    xy1 = p0 + along * tangent + lateral * normal
    C = cluster.shape_setpoint(cluster_size, jnp.concatenate([xy1, heading[None]]), formation)
    R = formation.inverse(C)
    n = formation.n_robots
    jitter_xy = sp.formation_jitter_m * jax.random.normal(k[3], (n, 2))
    jitter_xy = jitter_xy.at[0].set(0.0)  # robot 1 stays where the formation puts it
    jitter_th = sp.heading_jitter_rad * jax.random.normal(k[4], (n,))
    return R + jnp.concatenate([jitter_xy, jitter_th[:, None]], axis=-1)
