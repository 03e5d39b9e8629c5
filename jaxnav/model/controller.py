"""The controller interface: what the workstation has at a servo step in, a cluster command out.

A controller is a pair of pure functions of one trial, ``init(params, obs) -> state`` and
``step(params, state, obs) -> (state, Action)``: ``params`` its own parameters (array
leaves, so that they vary across a batch), ``state`` anything it carries from one servo step
to the next through the scan (filters, integrators, memory), ``obs`` the
``Observation``. The engine calls ``init`` with the trial's first observation and
``step`` at every servo step, the first included; below the controller nothing depends on
which law it is: the action's cluster-frame velocity goes through the resolved-rate law
(``jaxnav.cluster``), the robots' speed limits, the servo link and the robots.

The shipped controllers implement it (``paper``): the paper's stack (the reading filter,
the state machine of eqs. 6-7 with hysteresis and dwell time, the laws of eqs. 3-5 and the
size law) and the plane laws of extremum finding and contour following. Their parameters
are ``jaxnav.navigation.NavParams``.

Arrays are in the lanes layout of ``jaxnav.lanes``: a trial's documented shape, any
batch axes last.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.model import cluster, navigation, supervisor


class Observation(NamedTuple):
    """What the workstation has at a servo step.

    Attributes:
        z: (n,) readings as received [scalar units] (n robots: 5, or 3 for the triad).
        R: (n, 3) tracked poses (x [m], y [m], heading [rad]), as the tracking system reports
            them.
        C: (n_c,) cluster vector of ``R`` (``jaxnav.cluster``; the five robots':
            x_c, y_c, theta_c, then the shape variables).
        t_s: time since the trial's start [s] (0 at the first step).
        dt_s: servo period [s].
        direction: the scenario's d, +1 ridge descent (or climb to a maximum), -1 trench
            ascent (or descent to a minimum).
        size_m: cluster size setpoint d_i of this step [m].
        primitive: the leg's primitive (``jaxnav.navigation.PRIMITIVES``: 0 feature, 1
            extremum, 2 contour).
        level: the contour's level z_des of the leg [scalar units].
    """

    z: jax.Array
    R: jax.Array
    C: jax.Array
    t_s: jax.Array
    dt_s: float | jax.Array
    direction: jax.Array
    size_m: jax.Array
    primitive: jax.Array
    level: jax.Array


class Action(NamedTuple):
    """What a controller commands at a servo step.

    Attributes:
        v: (3,) cluster-frame velocity command (v_long [m/s], v_lat [m/s], omega [rad/s]);
            x along the formation, y towards robot 2.
        s: the controller's state as the metrics read it: the feature is acquired while
            s > 0.5 (None: 1, for a law without such a notion).
        size_m: the cluster size setpoint for the next step [m] (None: keep this step's).
    """

    v: jax.Array
    s: jax.Array | None = None
    size_m: jax.Array | None = None


def completed(action: Action, obs: Observation) -> Action:
    """``action`` with its defaults filled in: s = 1, the size setpoint kept.

    Args:
        action: the controller's action, ``s`` and ``size_m`` possibly None.
        obs: the step's observation (its ``size_m``, and ``t_s`` for the shape of s).

    Returns:
        The action with ``s`` ones of ``obs.t_s``'s shape where it was None and ``size_m``
            ``obs.size_m`` where it was None.
    """
    return Action(
        action.v,
        jnp.ones_like(obs.t_s) if action.s is None else action.s,
        obs.size_m if action.size_m is None else action.size_m,
    )


@dataclasses.dataclass(frozen=True)
class Controller:
    """A control law: ``init(params, obs) -> state`` and ``step(params, state, obs) ->
    (state, Action)``, pure functions of one trial (hashable: part of the compiled step).

    Attributes:
        name: the law's name (the key of its parameters in ``Params.law``).
        init: ``init(params, obs) -> state``.
        step: ``step(params, state, obs) -> (state, Action)``.
    """

    name: str
    init: Callable[[Any, Observation], Any]
    step: Callable[[Any, Any, Observation], tuple[Any, Action]]


class PaperState(NamedTuple):
    """The shipped controllers' state between steps.

    Attributes:
        z_filt: (n,) filtered readings of the last step [scalar units].
        s: s of the last step (1 on the feature, ``s_off`` off it).
        s_pending: int32, steps the criterion has disagreed with s.
    """

    z_filt: jax.Array
    s: jax.Array
    s_pending: jax.Array


def _paper_init(nav: navigation.NavParams, obs: Observation) -> PaperState:
    """s = 1 before the first reading: the first step takes the criterion's value."""
    like = obs.t_s
    return PaperState(
        z_filt=jnp.zeros_like(obs.z),
        s=jnp.ones_like(like, jnp.float32),
        s_pending=jnp.zeros_like(like, jnp.int32),
    )


def _paper_step(
    nav: navigation.NavParams, state: PaperState, obs: Observation, five: bool, plane_laws: bool
) -> tuple[PaperState, Action]:
    """The reading filter, then the primitive's law on the filtered readings ``z`` at the
    tracked positions, with the measured cluster heading: extremum finding and contour
    following run with s = 1; the feature laws (eqs. 3-7) need the five-robot cluster."""
    first = obs.t_s == 0
    z = navigation.filtered(nav, state.z_filt, obs.z, obs.dt_s, first)
    xy, theta_c = obs.R[:, :2], obs.C[2]
    if five:
        s, pending = supervisor.switch(nav, state.s, state.s_pending, z, obs.dt_s, first)
        v = navigation.command(nav, z, s)
    if not five or plane_laws:
        grad, z_mean = navigation.plane_gradient(xy, z)
        v_plane = navigation.plane_command(nav, grad, z_mean, theta_c, obs.size_m)
    if not five:
        s, pending, v = jnp.ones_like(state.s), state.s_pending, v_plane
    elif plane_laws:
        feature = nav.primitive == navigation.FEATURE
        s, v = jnp.where(feature, s, 1.0), jnp.where(feature, v, v_plane)
    size = navigation.next_size(nav, obs.size_m, z, s, obs.dt_s)
    return PaperState(z, s, pending), Action(v, s, size)


@dataclasses.dataclass(frozen=True)
class _PaperStep:
    """``_paper_step`` for one formation and set of laws (equal by value, so that two
    controllers built alike are one compiled step)."""

    five: bool
    plane_laws: bool

    def __call__(self, nav, state, obs):
        return _paper_step(nav, state, obs, self.five, self.plane_laws)


def paper(five: bool, plane_laws: bool) -> Controller:
    """The shipped controllers, for the five-robot cluster or the triad, with or without the
    plane laws beside the feature laws.

    Args:
        five: the five-robot cluster (else the triad, which runs the plane laws alone).
        plane_laws: some leg may run extremum finding or contour following; without, the
            step computes the paper's laws alone.

    Returns:
        The controller, named ``paper``, its parameters ``jaxnav.navigation.NavParams``.
    """
    return Controller("paper", _paper_init, _PaperStep(five, plane_laws))


def of(law: Any, name: str = "") -> Controller:
    """A ``Controller`` from a user's law, written for one trial: a function
    ``f(params, obs) -> Action`` (a law without state; its state is ``()``), or an object
    with ``init(params, obs) -> state`` and ``step(params, state, obs) -> (state, Action)``.

    Args:
        law: the law: a ``Controller`` (returned as it is), an object with ``init`` and
            ``step``, or a function ``f(params, obs) -> Action``.
        name: the controller's name; empty: the object's type name, or the function's
            ``__name__`` (``law`` if it has none).

    Returns:
        The controller.

    Raises:
        TypeError: if ``law`` is neither a ``Controller``, nor an object with callable
            ``init`` and ``step``, nor callable.
    """
    if isinstance(law, Controller):
        return law
    if callable(getattr(law, "init", None)) and callable(getattr(law, "step", None)):
        return Controller(name or type(law).__name__, law.init, law.step)
    if callable(law):
        return Controller(name or getattr(law, "__name__", "law"), _no_state, _Stateless(law))
    raise TypeError(
        f"{type(law).__name__}: a law is a function f(params, obs) -> Action or an object "
        "with init(params, obs) and step(params, state, obs)"
    )


def _no_state(params, obs) -> tuple:
    return ()


@dataclasses.dataclass(frozen=True)
class _Stateless:
    """A law without state as a controller's step."""

    f: Callable[[Any, Observation], Action]

    def __call__(self, params, state, obs):
        return state, self.f(params, obs)


def per_trial(law: Controller, n_batch: int) -> Controller:
    """``law``, written for one trial, applied to a batch in the lanes layout (``n_batch``
    batch axes last on every array: params, state and observation): one ``jax.vmap`` per
    batch axis. The observation's servo period becomes an array of the batch's shape.

    Args:
        law: the controller, written for one trial.
        n_batch: trailing batch axes (0 returns ``law`` itself).

    Returns:
        The controller of the batch, with ``law``'s name.
    """
    if n_batch == 0:
        return law

    def lift(f):
        for _ in range(n_batch):
            f = jax.vmap(f, in_axes=-1, out_axes=-1)
        return f

    def with_dt(obs: Observation) -> Observation:
        return obs._replace(dt_s=jnp.full(obs.t_s.shape, obs.dt_s, jnp.float32))

    return Controller(
        law.name,
        lambda params, obs: lift(law.init)(params, with_dt(obs)),
        lambda params, state, obs: lift(law.step)(params, state, with_dt(obs)),
    )


def one_line(error: BaseException) -> str:
    """``Type: first line of the message`` of a user's law's or module's error.

    Args:
        error: the exception.

    Returns:
        Its type's name and the first line of its message (empty if it has none).
    """
    return f"{type(error).__name__}: {(str(error).strip().splitlines() or [''])[0]}"


def check(law: Controller, params: Any, obs: Observation) -> None:
    """Refuse a law whose outputs do not have the documented shapes and dtypes, traced
    (``jax.eval_shape``: nothing runs) on one trial's observation ``obs`` with its
    parameters ``params``: ``init``'s state must come back from ``step`` with the same
    structure, shapes and dtypes, and the action's ``v`` be (3,) floats, its ``s`` and
    ``size_m`` (if given) scalars.

    Args:
        law: the controller, written for one trial.
        params: its parameters for one trial (any pytree the law takes).
        obs: one trial's observation (as ``example_observation``'s).

    Raises:
        ValueError: naming the law and what is wrong: if ``init`` or ``step`` fails on
            ``obs`` (its own error, as one line), ``step`` returns no ``Action``, ``step``'s
            state differs from ``init``'s in structure, shapes or dtypes, or an action field
            is not floats of its shape (``v`` None included).
    """

    def spec(tree):
        return jax.tree.map(lambda x: (x.shape, str(x.dtype)), tree)

    try:
        state = jax.eval_shape(law.init, params, obs)
        new_state, action = jax.eval_shape(law.step, params, state, obs)
    except Exception as e:  # the law's own error, as one line
        raise ValueError(
            f"law {law.name}: fails on one trial's observation: {one_line(e)}"
        ) from None
    if not isinstance(action, Action):
        raise ValueError(f"law {law.name}: step returns {type(action).__name__}, not an Action")
    if spec(new_state) != spec(state):
        raise ValueError(
            f"law {law.name}: step's state {spec(new_state)} is not init's {spec(state)}"
        )
    wants = {"v": (3,), "s": (), "size_m": ()}
    for field, shape in wants.items():
        x = getattr(action, field)
        if x is None and field != "v":
            continue
        if x is None or x.shape != shape or not jnp.issubdtype(x.dtype, jnp.floating):
            got = "None" if x is None else f"{x.dtype}{list(x.shape)}"
            raise ValueError(
                f"law {law.name}: Action.{field} is {got}; it must be floats of shape {shape}"
            )


def example_observation(formation: str = "five") -> Observation:
    """One trial's observation of zeros for a formation (``jaxnav.cluster.FORMATIONS``):
    the shapes and dtypes a law sees (for ``check``).

    Args:
        formation: the formation's name, a key of ``jaxnav.cluster.FORMATIONS``
            (``five`` or ``triad``).

    Returns:
        The observation: float32 zeros, with ``dt_s`` 0.1 s, ``direction`` +1 and
            ``size_m`` 0.5 m.
    """
    f = jnp.float32
    n = cluster.FORMATIONS[formation].n_robots
    R = jnp.zeros((n, 3), f)
    return Observation(
        z=jnp.zeros(n, f),
        R=R,
        C=cluster.FORMATIONS[formation].forward(R),
        t_s=f(0.0),
        dt_s=f(0.1),
        direction=f(1.0),
        size_m=f(0.5),
        primitive=f(0.0),
        level=f(0.0),
    )
