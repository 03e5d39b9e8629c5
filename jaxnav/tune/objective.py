"""The tuner's objective in the smoothed simulator (pure, traced), and the gradient optimiser."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd

from jaxnav.model import cluster, rollout
from jaxnav.model.rollout import Params
from jaxnav.tune.settings import LAW_PARAMS, TuneConfig, where_of

if TYPE_CHECKING:
    from collections.abc import Callable

# ---------------------------------------------------------------------------------------------
# Parameters and objective (pure, traced)


def with_values(
    p: Params, names: tuple[str, ...], theta: jax.Array, tau: float | jax.Array
) -> Params:
    """``p`` with parameter ``names[i] = theta[i]`` (natural units) and ``smooth_tau = tau``.

    Traceable (``jax.vmap`` over ``theta`` gives a batch of parameters). A law's parameter is
    set in every law of ``p.law`` (a tuned config runs one).

    Args:
        p: the parameters to start from.
        names: the tuned parameters (``jaxnav.tune.TUNABLE`` names or a law's
            ``controller.params.NAME``), in ``theta``'s order.
        theta: (k,) their values [natural units], k = len(names).
        tau: () the smoothing temperature [scalar units]; 0: the exact simulator.

    Returns:
        ``p`` with those values.
    """
    nav, gains, size = (
        p.nav._replace(smooth_tau=jnp.asarray(tau, jnp.float32)),
        p.gains,
        p.cluster_size,
    )
    law = p.law
    for i, n in enumerate(names):
        where = where_of(n)
        if where == "cluster_size":
            size = theta[i]
        elif where == "nav":
            nav = nav._replace(**{n: theta[i]})
        elif where == "law":  # the user's law's parameter (a tuned config runs one law)
            own = n.removeprefix(LAW_PARAMS)
            law = {k: {**v, own: theta[i]} for k, v in law.items()}
        else:
            gains = gains._replace(**{n: theta[i]})
    return p._replace(nav=nav, gains=gains, cluster_size=size, law=law)


@dataclasses.dataclass(frozen=True)
class Weights:
    """The objective's weights and widths (see the module's docstring).

    Attributes:
        w_time: the weight of the soft time to goal (a fraction of the horizon) [m].
        w_fail: the weight of the soft failure probability [m].
        soft_goal_m: the width of the soft "outside the goal region" sigmoid [m].
        soft_fail_m: the width of the soft failure indicators' sigmoids [m].
    """

    w_time: float = 0.1
    w_fail: float = 0.3
    soft_goal_m: float = 0.05
    soft_fail_m: float = 0.02


def trial_terms(p: Params, rec: rollout.Record, w: Weights) -> dict[str, jax.Array]:
    """The objective's terms for one recorded trial: ``tracking_rms_m``, ``time_frac``,
    ``p_fail`` and their weighted sum ``objective`` (see the module's docstring).

    Args:
        p: the trial's parameters (their scenario's goal, the field's half size, the cluster
            size, the robots' radius, ``nav.s_off``).
        rec: the trial's record, fields with a leading (T,) step axis.
        w: the weights and widths.

    Returns:
        The four terms, each () [m] (``tracking_rms_m``, ``objective``) or [1].
    """
    sp, nav = p.scenario, p.nav
    on = jnp.clip((rec.s - nav.s_off) / (1.0 - nav.s_off), 0.0, 1.0)
    acquired = jax.lax.cummax(on) + 1e-3  # never acquired: the plain RMS over the steps
    track = jnp.sqrt(jnp.sum(acquired * rec.tracking_err_m**2) / jnp.sum(acquired))
    centre = cluster.differential_centre(rec.pose)  # (T, 2), the five-robot cluster's
    who = jnp.where(sp.goal_is_point > 0.5, centre, rec.pose[:, 0, :2])
    g = jnp.hypot(who[:, 0] - sp.goal_xy_m[0], who[:, 1] - sp.goal_xy_m[1])
    outside = jax.nn.sigmoid((g - sp.goal_radius_m) / w.soft_goal_m)
    # A finish line counts once crossed (the cluster drives on past it); a saddle is held.
    outside = jnp.where(sp.goal_is_point > 0.5, outside, jax.lax.cummin(outside))
    edge = jnp.max(jnp.abs(rec.pose[..., :2]), axis=(-1, -2)) - p.field.half_size_m
    s = w.soft_fail_m
    p_off = jnp.max(outside * jax.nn.sigmoid(edge / s))
    p_lost = jax.nn.sigmoid((track - p.cluster_size) / s)
    sep = jnp.min(rollout.min_separation(rec.pose))
    p_collapse = jax.nn.sigmoid((2.0 * p.robot.body_radius_m - sep) / s)
    p_fail = 1.0 - (1.0 - p_off) * (1.0 - p_lost) * (1.0 - outside[-1]) * (1.0 - p_collapse)
    time_frac = jnp.mean(outside)
    return {
        "objective": track + w.w_time * time_frac + w.w_fail * p_fail,
        "tracking_rms_m": track,
        "time_frac": time_frac,
        "p_fail": p_fail,
    }


def batch_objective(
    theta: jax.Array,
    tau: jax.Array,
    keys: jax.Array,
    base: Params,
    names: tuple[str, ...],
    static: rollout.Static,
    w: Weights,
    remat: bool = True,
    truncate: int = 0,
    clip_percentile: float = 0.0,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Mean objective over trials ``keys`` (B,) at parameters ``theta`` (k,) [natural units]
    and temperature ``tau``; also the batch means of its terms.

    ``clip_percentile`` = q > 0: the value is the same, but its gradient is the mean of the
    per-trial gradients (with respect to theta) each scaled down to at most the q-th
    percentile of their norms, a non-finite one dropped: a few trials whose loop turned
    chaotic within a window then cannot dominate the batch's direction.

    Args:
        theta: (k,) the tuned parameters' values [natural units].
        tau: () the smoothing temperature [scalar units].
        keys: (B,) the trials' keys (``iteration_keys``).
        base: the parameters the tuned ones are set in (``with_values``).
        names: the tuned parameters, in ``theta``'s order.
        static: the simulation's static settings.
        w: the objective's weights and widths.
        remat: recompute each step in reverse mode (``jaxnav.rollout.rollout``).
        truncate: truncated backpropagation in windows of this many servo steps; 0: none
            (``jaxnav.rollout.rollout``).
        clip_percentile: q [%]; 0 (or less): the plain mean's gradient.

    Returns:
        () the batch's mean objective [m], and the batch means of the terms
        (``trial_terms``).
    """

    def one(th, key):
        p = with_values(base, names, th, tau)
        _, rec = rollout.rollout(p, key, static, record=True, remat=remat, truncate=truncate)
        return trial_terms(p, rec, w)

    if clip_percentile <= 0:
        terms = jax.tree.map(jnp.mean, jax.vmap(one, in_axes=(None, 0))(theta, keys))
        return terms["objective"], terms

    def scored(th, key):
        t = one(th, key)
        return t["objective"], t

    fixed = jax.lax.stop_gradient(theta)  # the per-trial gradients are taken here, once
    (_, terms), g = jax.vmap(jax.value_and_grad(scored, has_aux=True), in_axes=(None, 0))(
        fixed, keys
    )
    g_clip = clip_by_percentile(g, clip_percentile)
    terms = jax.tree.map(jnp.mean, terms)
    # Value J, gradient the clipped mean: d/dtheta of J + (theta - fixed) . g_clip.
    return terms["objective"] + jnp.dot(theta - fixed, g_clip), terms


def clip_by_percentile(g: jax.Array, q: float) -> jax.Array:
    """Mean over the rows of per-trial gradients ``g`` (B, k), each row scaled to a norm of
    at most the ``q``-th percentile of the finite rows' norms; non-finite rows are dropped
    (the mean is over the finite ones).

    Args:
        g: (B, k) one gradient per trial.
        q: the percentile [%], in [0, 100].

    Returns:
        (k,) the clipped mean gradient.
    """
    norm = jnp.linalg.norm(g, axis=1)
    finite = jnp.isfinite(norm)
    limit = jnp.nanpercentile(jnp.where(finite, norm, jnp.nan), q)
    scale = jnp.minimum(1.0, limit / jnp.maximum(norm, 1e-30))
    rows = jnp.where(finite[:, None], g * scale[:, None], 0.0)
    return jnp.sum(rows, axis=0) / jnp.maximum(jnp.sum(finite), 1)


def iteration_keys(seed: int, iteration: int | jax.Array, batch: int) -> jax.Array:
    """(batch,) training keys of one iteration: ``fold_in(fold_in(key(seed), it), trial)``.

    Args:
        seed: ``tune.seed``.
        iteration: the iteration (``cmaes``: the generation), a Python or traced integer.
        batch: the number of trials.

    Returns:
        (batch,) the trials' keys, trial 0 first.
    """
    it = jax.random.fold_in(jax.random.key(seed), iteration)
    return jax.vmap(lambda b: jax.random.fold_in(it, b))(jnp.arange(batch, dtype=jnp.uint32))


def tau_at(tc: TuneConfig, i: jax.Array) -> jax.Array:
    """Geometric annealing: tau0 at iteration 0, tau_end at the last.

    Args:
        tc: the tuner's settings (``tau0``, ``tau_end``, ``iterations``).
        i: () the iteration, 0 to ``tc.iterations - 1``.

    Returns:
        () tau [scalar units].
    """
    frac = i / max(tc.iterations - 1, 1)
    return tc.tau0 * (tc.tau_end / tc.tau0) ** frac


def optimizer(tc: TuneConfig) -> optax.GradientTransformation:
    """Adam on the unconstrained parameters, gradients clipped by their global norm, the
    learning rate warmed up then cosine-decayed to ``lr_end_frac`` of its peak; a step with a
    non-finite gradient is skipped.

    Args:
        tc: the tuner's settings (``lr``, ``warmup``, ``iterations``, ``lr_end_frac``,
            ``clip_norm``).

    Returns:
        The optax transformation.
    """
    schedule = optax.warmup_cosine_decay_schedule(
        init_value=0.0,
        peak_value=tc.lr,
        warmup_steps=tc.warmup,
        decay_steps=max(tc.iterations, tc.warmup + 1),
        end_value=tc.lr * tc.lr_end_frac,
    )
    # A non-finite gradient (a trial whose smoothed loop blew up) skips its step instead of
    # turning every parameter into nan.
    return optax.apply_if_finite(
        optax.chain(optax.clip_by_global_norm(tc.clip_norm), optax.adam(schedule)),
        max_consecutive_errors=max(tc.iterations, 1),
    )


def optimise(
    loss: Callable[[jax.Array, jax.Array, jax.Array], tuple[jax.Array, dict[str, jax.Array]]],
    u0: np.ndarray,
    tc: TuneConfig,
    to_natural: Callable[[jax.Array], jax.Array],
    progress: Callable[[dict], None] | None = None,
) -> tuple[np.ndarray, pd.DataFrame]:
    """Minimise ``loss(theta, tau, iteration) -> (objective, terms)`` over the unconstrained
    ``u`` (theta = ``to_natural(u)``), ``tc.iterations`` steps of ``optimizer(tc)``.

    One compiled update for every iteration: the iteration index and tau are arguments.

    Args:
        loss: the traced objective of theta (k,) [natural units], tau () and the iteration
            () int32: () objective and a dict of () terms.
        u0: (k,) the start, unconstrained.
        tc: the tuner's settings (``iterations``, tau's annealing ``tau_at``, the
            optimiser's).
        to_natural: (k,) u -> (k,) theta, traceable.
        progress: called with each iteration's history row as it is made; None: not.

    Returns:
        The final u (k,), and the history: one row per iteration, at the parameters the
        step started from: ``iteration``, the terms, ``tau``, ``grad_norm`` (of the
        gradient with respect to u) and the parameters in natural units, in columns
        ``0 .. k-1``.
    """
    opt = optimizer(tc)

    @jax.jit
    def update(u, state, i):
        tau = tau_at(tc, i)
        (j, terms), g = jax.value_and_grad(lambda v: loss(to_natural(v), tau, i), has_aux=True)(u)
        upd, state = opt.update(g, state, u)
        return optax.apply_updates(u, upd), state, terms, tau, jnp.linalg.norm(g)

    u = jnp.asarray(u0, jnp.float32)
    state, rows = opt.init(u), []
    for i in range(tc.iterations):
        theta = np.asarray(to_natural(u))
        u, state, terms, tau, gnorm = update(u, state, jnp.int32(i))
        row = {
            "iteration": i,
            **{k: float(v) for k, v in terms.items()},
            "tau": float(tau),
            "grad_norm": float(gnorm),
            **dict(enumerate(theta.tolist())),
        }
        rows.append(row)
        if progress:
            progress(row)
    return np.asarray(u), pd.DataFrame(rows)
