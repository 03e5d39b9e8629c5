"""Controller design: ``python -m jaxnav.tune [overrides] params=[a,b,...]`` (docs/tuning.md).

Optimises the chosen continuous parameters (cluster size, AN speeds, criterion margin, ...) of
one configuration, by gradient (``tune.method=gradient``: optax through the smoothed
simulator) or by CMA-ES (``tune.method=cmaes``: :mod:`jaxnav.population` on the exact
simulator, one generation one batch), then validates ``tune.candidates`` kept candidates and
the start in the exact simulator on the same held-out trials and returns the best of them by
:func:`paired_verdict`, the start when none is better. For example::

    python -m jaxnav.tune scenario=exp4 params=[cluster_size,v_x,v_y,omega_z,margin]

**Simulator.** Training runs :func:`jaxnav.rollout.step` itself with ``nav.smooth_tau = tau``
> 0 (:mod:`jaxnav.smooth`: sign -> tanh(x / tau) in eqs. 3-5, the criterion's steps ->
sigmoids, s a blend; trials do not stop early), on ``tune.duration_s`` of each trial and the
noise of the base config with ``tune.train_overrides`` (default: the print is not quantized
and the encoders are ideal: a rounded reading has no derivative along the mat, and through
the encoder counts' floor automatic differentiation sees the wheel PID loop without its
feedback). tau is annealed geometrically from
``tune.tau0`` to ``tune.tau_end`` over the iterations; it is an array leaf, so nothing
recompiles. Gradients flow back through windows of ``tune.truncate_steps`` servo steps
only (truncated backpropagation, :func:`jaxnav.rollout.rollout`): through the whole horizon
the closed loop of steep switches makes them grow about tenfold per simulated second.
Within a window they are exact (tests/test_tune.py checks them against central
differences); across windows they are biased towards effects that show within one.

**Objective** (minimised; the mean over a batch of ``tune.batch`` trials whose starts and
noise are redrawn every iteration), per trial:

    J = tracking_rms_m + w_time * time_frac + w_fail * p_fail

- ``tracking_rms_m``: robot 1's distance to the centerline, RMS over the steps, each weighted
  by a soft "acquired" (the running maximum of (s - s_off) / (1 - s_off)), as Section IV-A
  takes it from the first s = 1 on [m];
- ``time_frac``: a soft time to goal as a fraction of the horizon: the mean over the steps of
  sigmoid((g - goal_radius_m) / soft_goal_m), g the distance to the goal (the centre of
  robots 2-5 to a saddle; robot 1 to the finish line's centerline point, counted until first
  reached) [1];
- ``p_fail``: a soft failure, 1 - prod(1 - p_i) over: a robot off the mat (before the goal),
  tracking RMS above the cluster size, not in the goal region at the end of the horizon, two
  robots closer than twice their radius; each p_i a sigmoid of its margin over
  ``soft_fail_m`` [1].

The weights ``w_time`` and ``w_fail`` are in metres (tracking-RMS equivalents).

**Parameters** keep to their intervals by reparameterisation: each is ``lo + (hi - lo)
sigmoid(u)`` when bounded above, else ``lo + softplus(u)``, and Adam works on u. ``lo`` is the
config's :class:`~jaxnav.config.Allowed` lower end (cluster_size: twice the robots' radius);
``hi`` is ``tune.upper[name]`` where given. A start value on the interval's edge starts just
inside it.

**Optimiser:** ``optax.chain(clip_by_global_norm(tune.clip_norm), adam(schedule))`` with a
warm-up and cosine decay of the learning rate (on u).

**Written** (``hydra.run.dir=DIR``, default ``runs/tune/DATE/TIME``): ``history.csv`` (one row
per iteration or generation: objective, its terms, tau and gradient norm or sigma, each
parameter in its units, ``sim_steps``), ``validation/trials.parquet`` (every candidate's
held-out trials), ``validation.csv`` and ``validation.md`` (one row per candidate: success
rate with its Wilson 95% interval, tracking RMS mean with its bootstrap interval, median,
the paired verdict against the start, ``chosen``), ``tuned.yaml`` (the base overrides and
the returned values, in the format of ``sweeps/``: ``python -m jaxnav.sweep
sweep=DIR/tuned.yaml`` runs it as is; under ``tune:`` whether it beat the start),
``figures/tune_history.{pdf,png}`` and ``tune.log``.

Training keys are ``fold_in(fold_in(key(tune.seed), iteration), trial)``; validation trials
are the sweep's ``fold_in(key(tune.validation_seed), trial)``, another seed (checked), so the
held-out starts and noise are never trained on.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import logging
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd
import yaml
from omegaconf import OmegaConf
from statsmodels.stats.contingency_tables import mcnemar

from jaxnav import cli
from jaxnav.engine import batch, config, population, stats
from jaxnav.engine.config import Allowed, ConfigError, param
from jaxnav.engine.plan import NOT_SWEPT, override_key, parse
from jaxnav.engine.rundir import write_atomic
from jaxnav.model import cluster, rollout
from jaxnav.model.rollout import Params

log = logging.getLogger("jaxnav.tune")
log.setLevel(logging.INFO)
TUNE_YAML = config.CONF_DIR / "tune.yaml"
METHODS = ("gradient", "cmaes")

# Tunable parameters: name -> (where it lives in Params, its config key). Continuous ones
# only: s_off and direction are choices, dwell_s feeds an integer counter (no gradient), the
# size law's keys act only with size_rate_m_s > 0.
_NAV = ("v_x", "v_y", "omega_z", "margin", "band", "filter_tau_s", "hysteresis")
_GAINS = ("k_d", "k_beta", "k_phi")
UNITS = {"cluster_size": "m", "v_x": "m/s", "v_y": "m/s", "omega_z": "rad/s",
         "margin": "scalar", "band": "scalar", "hysteresis": "scalar", "filter_tau_s": "s"}
TUNABLE = {"cluster_size": ("cluster_size", "cluster_size"),
           **{n: ("nav", f"controller.{n}") for n in _NAV},
           **{n: ("gains", f"controller.{n}") for n in _GAINS}}


@dataclasses.dataclass
class TuneConfig:
    """The tuner's keys (``tune.*`` on the command line; defaults in ``conf/tune.yaml``)."""

    params: list[str] = dataclasses.field(
        default_factory=lambda: ["cluster_size", "v_x", "v_y", "omega_z", "margin"])
    iterations: int = param(60, config.AT_LEAST_1)
    batch: int = param(32, config.AT_LEAST_1)
    duration_s: float | None = param(60.0, config.POSITIVE)
    lr: float = param(0.1, config.POSITIVE)
    warmup: int = param(4, config.NON_NEGATIVE)
    lr_end_frac: float = param(0.1, config.PROBABILITY)
    clip_norm: float = param(1.0, config.POSITIVE)
    tau0: float = param(0.2, config.POSITIVE)
    tau_end: float = param(0.02, config.POSITIVE)
    w_time: float = param(0.1, config.NON_NEGATIVE)
    w_fail: float = param(0.3, config.NON_NEGATIVE)
    soft_goal_m: float = param(0.05, config.POSITIVE)
    soft_fail_m: float = param(0.02, config.POSITIVE)
    seed: int = param(0, Allowed(0, 2**32 - 1))
    validation_trials: int = param(200, config.AT_LEAST_1)
    validation_seed: int = param(1000, Allowed(0, 2**32 - 1))
    train_overrides: list[str] = dataclasses.field(
        default_factory=lambda: ["noise.quantize=false", "robot.counts_per_rev=0"])
    upper: dict[str, float] = dataclasses.field(default_factory=dict)
    remat: bool = True
    truncate_steps: int = param(50, config.NON_NEGATIVE)
    figures: bool = True
    method: str = param("gradient", Allowed(choices=METHODS))
    clip_percentile: float = param(0.0, Allowed(0.0, 100.0))
    crn: bool = False
    popsize: int = param(8, Allowed(4, 10**6))
    sigma0: float = param(0.2, Allowed(0.0, 1.0, lo_open=True))
    candidates: int = param(5, config.AT_LEAST_1)


# ---------------------------------------------------------------------------------------------
# Command line and config


def split_args(argv: list[str]) -> tuple[list[str], list[str], str | None]:
    """(overrides of the simulated config, ``tune.*`` dotlist, output directory) of a
    command line; ``params=[...]`` is ``tune.params=[...]``."""
    return cli.split_tool_args(argv, "tune", ("params",))


def compose_tune(dotlist: list[str]) -> TuneConfig:
    """The tuner's config: ``conf/tune.yaml`` over :class:`TuneConfig`, then ``dotlist``;
    every value checked (:class:`ConfigError` names a bad one)."""
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(TuneConfig), OmegaConf.load(TUNE_YAML),
                              OmegaConf.from_dotlist(dotlist))
    except Exception as err:
        e = config.explain(err)
        raise ConfigError(f"tune.{e}" if not str(e).startswith("tune.") else str(e)) from err
    config.check_allowed(cfg, TuneConfig, "tune.")
    tc: TuneConfig = OmegaConf.to_object(cfg)
    if tc.tau_end > tc.tau0:
        raise ConfigError(f"tune.tau_end={tc.tau_end:g}: above tune.tau0={tc.tau0:g}; tau is "
                          f"annealed down, tau_end must be <= tau0")
    if tc.validation_seed == tc.seed:
        raise ConfigError(f"tune.validation_seed={tc.validation_seed}: the training seed; the "
                          f"held-out trials need another seed")
    names = list(tc.params)
    if not names:
        raise ConfigError("params=[]: nothing to tune; name at least one of "
                          + ", ".join(TUNABLE))
    for n in names:
        if n not in TUNABLE:
            why = ("not continuous" if n in ("s_off", "dwell_s", "direction")
                   else "not a tunable parameter")
            raise ConfigError(f"params={n}: {why}; params takes continuous parameters among "
                              f"{', '.join(TUNABLE)}")
    if len(set(names)) < len(names):
        raise ConfigError(f"params={','.join(names)}: a parameter named twice")
    for n in tc.upper:
        if n not in TUNABLE:
            raise ConfigError(f"tune.upper.{n}: not a tunable parameter; the keys of "
                              f"tune.upper are among {', '.join(TUNABLE)}")
    return tc


@dataclasses.dataclass(frozen=True)
class Interval:
    """Where a parameter may go and the bijection from the real line onto it.

    ``lo < x < hi`` (``hi`` may be inf): ``x = lo + (hi - lo) sigmoid(u)``, else
    ``x = lo + softplus(u)``.
    """

    name: str
    lo: float
    hi: float

    def forward(self, u: jax.Array) -> jax.Array:
        if math.isinf(self.hi):
            return self.lo + jax.nn.softplus(u)
        return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(u)

    def inverse(self, x: float) -> float:
        """u of ``x``; an ``x`` on an edge (the paper's margin = 0, say) starts just inside."""
        width = 1.0 if math.isinf(self.hi) else self.hi - self.lo
        inside = min(max(x, self.lo + 1e-3 * width), self.hi - 1e-3 * width)
        if math.isinf(self.hi):
            return float(np.log(np.expm1(inside - self.lo)))
        f = (inside - self.lo) / (self.hi - self.lo)
        return float(np.log(f) - np.log1p(-f))


def start_value(cfg, name: str) -> float:
    """A parameter's value in a composed config, in its units."""
    if name == "cluster_size":
        return float(config.effective(cfg, "cluster_size"))
    return float(cfg.controller[name])


def interval(cfg, tc: TuneConfig, name: str) -> Interval:
    """The interval of ``name`` (see :class:`Interval`); a start value outside it is a
    :class:`ConfigError`."""
    if name == "cluster_size":
        lo = 2.0 * float(cfg.robot.body_radius_m)  # closer, the robots overlap
    else:
        allowed = next(f.metadata["allowed"] for f in dataclasses.fields(config.ControllerConfig)
                       if f.name == name)
        lo = float(allowed.lo)
    hi = float(tc.upper.get(name, math.inf))
    key = TUNABLE[name][1]
    if not hi > lo:
        raise ConfigError(f"tune.upper.{name}={hi:g}: not above {name}'s lower end {lo:g}")
    x0 = start_value(cfg, name)
    if not lo <= x0 <= hi:
        raise ConfigError(f"{key}={x0:g}: outside the interval the tuner keeps {name} in; "
                          f"{key} must be in [{lo:g}, {hi:g}] (tune.upper.{name})")
    return Interval(name, lo, hi)


# ---------------------------------------------------------------------------------------------
# Parameters and objective (pure, traced)


def with_values(p: Params, names: tuple[str, ...], theta: jax.Array, tau: jax.Array
                ) -> Params:
    """``p`` with parameter ``names[i] = theta[i]`` (natural units) and ``smooth_tau = tau``."""
    nav, gains, size = p.nav._replace(smooth_tau=jnp.asarray(tau, jnp.float32)), p.gains, \
        p.cluster_size
    for i, n in enumerate(names):
        where = TUNABLE[n][0]
        if where == "cluster_size":
            size = theta[i]
        elif where == "nav":
            nav = nav._replace(**{n: theta[i]})
        else:
            gains = gains._replace(**{n: theta[i]})
    return p._replace(nav=nav, gains=gains, cluster_size=size)


@dataclasses.dataclass(frozen=True)
class Weights:
    """The objective's weights and widths (see the module's docstring)."""

    w_time: float = 0.1
    w_fail: float = 0.3
    soft_goal_m: float = 0.05
    soft_fail_m: float = 0.02


def trial_terms(p: Params, rec: rollout.Record, w: Weights) -> dict[str, jax.Array]:
    """The objective's terms for one recorded trial (``rec`` fields with a leading (T,) step
    axis): ``tracking_rms_m``, ``time_frac``, ``p_fail`` and their sum ``objective``."""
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
    return {"objective": track + w.w_time * time_frac + w.w_fail * p_fail,
            "tracking_rms_m": track, "time_frac": time_frac, "p_fail": p_fail}


def batch_objective(theta: jax.Array, tau: jax.Array, keys: jax.Array, base: Params,
                    names: tuple[str, ...], static: rollout.Static, w: Weights,
                    remat: bool = True, truncate: int = 0, clip_percentile: float = 0.0
                    ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Mean objective over trials ``keys`` (B,) at parameters ``theta`` (k,) [natural units]
    and temperature ``tau``; also the batch means of its terms. ``remat``, ``truncate``: see
    :func:`jaxnav.rollout.rollout`.

    ``clip_percentile`` = q > 0: the value is the same, but its gradient is the mean of the
    per-trial gradients (with respect to theta) each scaled down to at most the q-th
    percentile of their norms, a non-finite one dropped: a few trials whose loop turned
    chaotic within a window then cannot dominate the batch's direction.
    """

    def one(th, key):
        p = with_values(base, names, th, tau)
        _, rec = rollout.rollout(p, key, static, record=True, remat=remat,
                                 truncate=truncate)
        return trial_terms(p, rec, w)

    if clip_percentile <= 0:
        terms = jax.tree.map(jnp.mean, jax.vmap(one, in_axes=(None, 0))(theta, keys))
        return terms["objective"], terms
    def scored(th, key):
        t = one(th, key)
        return t["objective"], t

    fixed = jax.lax.stop_gradient(theta)  # the per-trial gradients are taken here, once
    (_, terms), g = jax.vmap(jax.value_and_grad(scored, has_aux=True),
                             in_axes=(None, 0))(fixed, keys)
    g_clip = clip_by_percentile(g, clip_percentile)
    terms = jax.tree.map(jnp.mean, terms)
    # Value J, gradient the clipped mean: d/dtheta of J + (theta - fixed) . g_clip.
    return terms["objective"] + jnp.dot(theta - fixed, g_clip), terms


def clip_by_percentile(g: jax.Array, q: float) -> jax.Array:
    """Mean over the rows of per-trial gradients ``g`` (B, k), each row scaled to a norm of
    at most the ``q``-th percentile of the finite rows' norms; non-finite rows count as 0."""
    norm = jnp.linalg.norm(g, axis=1)
    finite = jnp.isfinite(norm)
    limit = jnp.nanpercentile(jnp.where(finite, norm, jnp.nan), q)
    scale = jnp.minimum(1.0, limit / jnp.maximum(norm, 1e-30))
    rows = jnp.where(finite[:, None], g * scale[:, None], 0.0)
    return jnp.sum(rows, axis=0) / jnp.maximum(jnp.sum(finite), 1)


def iteration_keys(seed: int, iteration: jax.Array, batch: int) -> jax.Array:
    """(batch,) training keys of one iteration: ``fold_in(fold_in(key(seed), it), trial)``."""
    it = jax.random.fold_in(jax.random.key(seed), iteration)
    return jax.vmap(lambda b: jax.random.fold_in(it, b))(jnp.arange(batch, dtype=jnp.uint32))


def tau_at(tc: TuneConfig, i: jax.Array) -> jax.Array:
    """Geometric annealing: tau0 at iteration 0, tau_end at the last."""
    frac = i / max(tc.iterations - 1, 1)
    return tc.tau0 * (tc.tau_end / tc.tau0) ** frac


def optimizer(tc: TuneConfig) -> optax.GradientTransformation:
    """Adam on the unconstrained parameters, gradients clipped by their global norm, the
    learning rate warmed up then cosine-decayed to ``lr_end_frac`` of its peak; a step with a
    non-finite gradient is skipped."""
    schedule = optax.warmup_cosine_decay_schedule(
        init_value=0.0, peak_value=tc.lr, warmup_steps=tc.warmup,
        decay_steps=max(tc.iterations, tc.warmup + 1), end_value=tc.lr * tc.lr_end_frac)
    # A non-finite gradient (a trial whose smoothed loop blew up) skips its step instead of
    # turning every parameter into nan.
    return optax.apply_if_finite(
        optax.chain(optax.clip_by_global_norm(tc.clip_norm), optax.adam(schedule)),
        max_consecutive_errors=max(tc.iterations, 1))


def optimise(loss, u0: np.ndarray, tc: TuneConfig, to_natural, progress=None
             ) -> tuple[np.ndarray, pd.DataFrame]:
    """Minimise ``loss(theta, tau, iteration) -> (objective, terms)`` over the unconstrained
    ``u`` (theta = ``to_natural(u)``), ``tc.iterations`` Adam steps; returns the final u and
    the history (one row per iteration, at the parameters the step started from).

    One compiled update for every iteration: the iteration index and tau are arguments.
    """
    opt = optimizer(tc)

    @jax.jit
    def update(u, state, i):
        tau = tau_at(tc, i)
        (j, terms), g = jax.value_and_grad(lambda v: loss(to_natural(v), tau, i),
                                           has_aux=True)(u)
        upd, state = opt.update(g, state, u)
        return optax.apply_updates(u, upd), state, terms, tau, jnp.linalg.norm(g)

    u = jnp.asarray(u0, jnp.float32)
    state, rows = opt.init(u), []
    for i in range(tc.iterations):
        theta = np.asarray(to_natural(u))
        u, state, terms, tau, gnorm = update(u, state, jnp.int32(i))
        row = {"iteration": i, **{k: float(v) for k, v in terms.items()}, "tau": float(tau),
               "grad_norm": float(gnorm), **dict(enumerate(theta.tolist()))}
        rows.append(row)
        if progress:
            progress(row)
    return np.asarray(u), pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------
# The whole job


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def tuned_overrides(base: list[str], names: list[str], values: np.ndarray) -> list[str]:
    """The base overrides, then ``key=value`` of each tuned parameter (these win)."""
    keys = {TUNABLE[n][1] for n in names}
    kept = [o for o in base if o.split("=", 1)[0] not in keys]
    return kept + [f"{TUNABLE[n][1]}={_fmt(float(v))}" for n, v in zip(names, values,
                                                                           strict=True)]


def write_tuned(path: Path, overrides: list[str], header: str, about: dict | None = None
                ) -> None:
    """``tuned.yaml`` in the format of ``sweeps/`` (the sweep reads only ``overrides``;
    ``about`` goes under the key ``tune``)."""
    text = "".join(f"# {line}\n" for line in header.splitlines())
    body = {"overrides": overrides, **({"tune": about} if about else {})}
    write_atomic(path, text + yaml.safe_dump(body, sort_keys=False))


@functools.partial(jax.jit, static_argnames=("names", "static"))
def exact_results(thetas: jax.Array, keys: jax.Array, base: Params, names: tuple[str, ...],
                  static: rollout.Static) -> dict[str, jax.Array]:
    """Per-trial metrics (:func:`jaxnav.rollout.results`) of candidates ``thetas`` (P, k)
    [natural units] on trials ``keys`` (B,), the same trials for every candidate, in the
    exact simulator (smooth_tau = 0); each value (P, B). One batch of P x B trials."""
    n_cand, n_trials = thetas.shape[0], keys.shape[0]
    params = jax.vmap(lambda th: with_values(base, names, th, 0.0))(thetas)
    flat = jax.tree.map(lambda x: jnp.repeat(x, n_trials, axis=0), params)
    res, _, _ = batch.simulate(flat, keys[jnp.tile(jnp.arange(n_trials), n_cand)], static)
    return jax.tree.map(lambda x: x.reshape(n_cand, n_trials), res)


def exact_objective(res: dict[str, np.ndarray], horizon_s: float, w: Weights) -> np.ndarray:
    """The objective's exact counterpart per trial (same shape as ``res``'s values): tracking
    RMS [m] (the cluster size when there is none) + ``w_time`` x time to goal / horizon (1
    when never reached) + ``w_fail`` x (1 - success)."""
    track = np.where(np.isfinite(res["tracking_rms_m"]), res["tracking_rms_m"],
                     res["cluster_size_final_m"])
    t_goal = np.asarray(res["t_goal_s"], np.float64)
    time_frac = np.where(np.isfinite(t_goal), t_goal / horizon_s, 1.0)
    fail = 1.0 - np.asarray(res["success"], np.float64)
    return track + w.w_time * time_frac + w.w_fail * fail


def _kept(trials: pd.DataFrame) -> np.ndarray:
    """(n,) bool: the trials whose errors the statistics keep (neither diverged nor off the
    mat, as :func:`jaxnav.stats.summarize_group`)."""
    return ~(trials["diverged"].to_numpy(bool) | trials["out_of_bounds"].to_numpy(bool))


def paired_verdict(start: pd.DataFrame, cand: pd.DataFrame, alpha: float = 0.05) -> dict:
    """Is ``cand`` better than ``start``, on the same trials (rows in trial order)?

    Better: a success rate significantly higher (exact McNemar test of the paired outcomes,
    p < alpha) with a tracking RMS not significantly higher; or a success rate at least the
    start's with a tracking RMS significantly lower. The tracking RMS is compared by the
    paired differences over the trials where both have one (neither diverged nor off the
    mat): significant when their bootstrap 95% interval of the mean excludes 0.
    """
    a, b = start["success"].to_numpy(bool), cand["success"].to_numpy(bool)
    table = [[np.sum(a & b), np.sum(a & ~b)], [np.sum(~a & b), np.sum(~a & ~b)]]
    p = float(mcnemar(table, exact=True).pvalue) if table[0][1] + table[1][0] else 1.0
    both = _kept(start) & _kept(cand)
    diff = (cand["tracking_rms_m"].to_numpy(float) - start["tracking_rms_m"].to_numpy(float))
    diff = diff[both & np.isfinite(diff)]
    mean = float(diff.mean()) if len(diff) else np.nan
    lo, hi = stats.bootstrap_mean(diff) if len(diff) else (np.nan, np.nan)
    more, fewer = int(np.sum(~a & b)), int(np.sum(a & ~b))
    if more > fewer and p < alpha and not lo > 0:
        verdict, better = "better: more successes", True
    elif more >= fewer and hi < 0:
        verdict, better = "better: lower tracking RMS", True
    elif fewer > more and p < alpha:
        verdict, better = "worse: fewer successes", False
    elif lo > 0:
        verdict, better = "worse: higher tracking RMS", False
    else:
        verdict, better = "not better", False
    return {"better": better, "verdict": verdict, "success_diff": (more - fewer) / len(a),
            "mcnemar_p": p, "tracking_diff_mean_m": mean, "tracking_diff_lo_m": lo,
            "tracking_diff_hi_m": hi}


VALIDATION_COLUMNS = ["candidate", "n", "success_rate", "success_lo", "success_hi",
                      "tracking_rms_mean_m", "tracking_rms_mean_lo_m", "tracking_rms_mean_hi_m",
                      "tracking_rms_median_m", "t_goal_median_s", "n_out_of_bounds",
                      "n_collapsed", "verdict", "chosen"]


def validate_candidates(thetas: np.ndarray, labels: list[str], params: Params,
                        names: tuple[str, ...], static: rollout.Static, tc: TuneConfig
                        ) -> tuple[pd.DataFrame, pd.DataFrame, int]:
    """Candidates ``thetas`` (P, k), row 0 the start, on the held-out trials (the sweep's
    keys ``fold_in(key(tune.validation_seed), trial)``, the same for every candidate) in the
    exact simulator ``params``/``static``. Returns the per-trial rows (a ``candidate``
    column), one summary row per candidate with its :func:`paired_verdict` against the
    start, and the row of the chosen one: among those better than the start the one with
    the most successes, then the lowest tracking RMS mean; the start when none is."""
    keys = batch.trial_keys(tc.validation_seed, np.arange(tc.validation_trials))
    res = {k: np.asarray(v) for k, v in exact_results(jnp.asarray(thetas, jnp.float32), keys,
                                                       params, names, static).items()}
    trials = [pd.DataFrame({k: v[i] for k, v in res.items()}).assign(
        candidate=label, trial=np.arange(tc.validation_trials))
        for i, label in enumerate(labels)]
    rows = []
    for i, df in enumerate(trials):
        verdict = ({"better": False, "verdict": "start"} if i == 0
                   else paired_verdict(trials[0], df))
        rows.append({"candidate": labels[i], **stats.summarize_group(df),
                     "t_goal_median_s": float(df["t_goal_s"].median()), **verdict,
                     **dict(zip(names, np.asarray(thetas[i], float).tolist(), strict=True))})
    table = pd.DataFrame(rows)
    better = table.index[table["better"]]
    chosen = 0
    if len(better):
        chosen = int(table.loc[better].sort_values(
            ["success_rate", "tracking_rms_mean_m"], ascending=[False, True]).index[0])
    table["chosen"] = table.index == chosen
    table = table[[c for c in VALIDATION_COLUMNS if c in table] +
                  [c for c in table if c not in VALIDATION_COLUMNS]]
    return pd.concat(trials, ignore_index=True), table, chosen


def kept_iterations(n_iterations: int, k: int) -> list[int]:
    """``k`` evenly spaced iterations in 1..n_iterations (the last included): the iterates
    kept as candidates, each the parameters after that many steps."""
    return sorted({int(round(x)) for x in np.linspace(0, n_iterations, k + 1)[1:]})


def plot_history(history: pd.DataFrame, names: list[str], stem: Path) -> list[Path]:
    """Objective (with its terms and tau) and each parameter over the iterations (CMA-ES:
    the generations, the search distribution's mean)."""
    from analysis import style

    n_panels = 1 + len(names)
    ncols = 2 if n_panels > 1 else 1
    nrows = -(-n_panels // ncols)
    fig, axes = style.figure(nrows, ncols, width_in=style.PAGE_IN,
                             height_in=1.6 * nrows + 0.3, squeeze=False)
    it = history["iteration"]
    population = "sigma" in history  # CMA-ES: generations, the population's mean J
    step = "generation" if population else "iteration"
    ax = axes.flat[0]
    ax.plot(it, history["objective"], label="objective J")
    ax.plot(it, history["tracking_rms_m"], label="tracking RMS [m]")
    ax.set(xlabel=step, ylabel="J, population mean [m]" if population
           else "J, training batch [m]")
    if "tau" in history:  # the gradient method's temperature
        twin = ax.twinx()
        twin.semilogy(it, history["tau"], color=style.REFERENCE, ls=":", label="tau")
        twin.set_ylabel("tau [scalar units]")
        twin.spines["right"].set_visible(True)
    ax.legend(loc="upper left")
    for k, n in enumerate(names):
        a = axes.flat[k + 1]
        a.plot(it, history[n], color=style.PALETTE[(k + 2) % len(style.PALETTE)])
        a.set(xlabel=step, ylabel=f"{n} [{UNITS.get(n, '1/s')}]"
              + (", search mean" if population else ""))
    for a in list(axes.flat)[n_panels:]:
        a.set_visible(False)
    return style.save(fig, stem)


def run_gradient(tc: TuneConfig, names: tuple[str, ...], intervals: list[Interval],
                 x0: np.ndarray, params: Params, static: rollout.Static, w: Weights,
                 progress) -> tuple[pd.DataFrame, np.ndarray, list[str]]:
    """Adam through the smoothed simulator (``params``: the training config). Returns the
    history, the kept iterates (K, k) and their labels."""
    u0 = np.array([iv.inverse(x) for iv, x in zip(intervals, x0, strict=True)], np.float32)

    def to_natural(u):
        return jnp.stack([iv.forward(u[i]) for i, iv in enumerate(intervals)])

    def loss(theta, tau, i):
        keys = iteration_keys(tc.seed, 0 if tc.crn else i, tc.batch)
        return batch_objective(theta, tau, keys, params, names, static, w, tc.remat,
                               tc.truncate_steps, tc.clip_percentile)

    u, history = optimise(loss, u0, tc, to_natural, progress)
    history = history.rename(columns=dict(enumerate(names)))
    history["sim_steps"] = (history["iteration"] + 1) * tc.batch * static.n_steps
    final = np.asarray(to_natural(jnp.asarray(u)), np.float64)
    kept = kept_iterations(tc.iterations, tc.candidates)
    thetas = np.stack([final if i == tc.iterations else
                       history.loc[i, list(names)].to_numpy(np.float64) for i in kept])
    return history, thetas, [f"iteration {i}" for i in kept]


def run_cmaes(tc: TuneConfig, names: tuple[str, ...], intervals: list[Interval],
              x0: np.ndarray, params: Params, static: rollout.Static, w: Weights,
              progress) -> tuple[pd.DataFrame, np.ndarray, list[str]]:
    """CMA-ES (:func:`jaxnav.population.cma_minimize`) on the exact simulator ``params``:
    each generation is one batch of ``popsize x batch`` trials, every candidate on the
    generation's same trials. Returns the history, the kept candidates (the search
    distribution's means at evenly spaced generations, and the best candidate evaluated)
    and their labels."""
    horizon = static.n_steps * static.dt_s
    terms = []

    def evaluate(x):
        keys = iteration_keys(tc.seed, len(terms), tc.batch)
        res = {k: np.asarray(v) for k, v in exact_results(jnp.asarray(x, jnp.float32), keys,
                                                           params, names, static).items()}
        terms.append({"tracking_rms_m": float(np.nanmean(res["tracking_rms_m"])),
                      "success_rate": float(np.mean(res["success"]))})
        return exact_objective(res, horizon, w).mean(axis=1)

    def report(g, x, losses):
        progress({"iteration": g, "objective": float(np.mean(losses)), "tau": 0.0,
                  **dict(enumerate(x[int(np.argmin(losses))].tolist()))})

    pop = population.cma_minimize(
        evaluate, x0, [iv.lo for iv in intervals], [iv.hi for iv in intervals],
        sigma0=tc.sigma0, generations=tc.iterations, popsize=tc.popsize, seed=tc.seed,
        callback=report, names=list(names))
    history = pd.DataFrame({
        "iteration": pop["generation"], "objective": pop["mean_loss"],
        "best_objective": pop["best_loss"], **pd.DataFrame(terms),
        **{n: pop[f"mean_{n}"] for n in names}, **{f"best_{n}": pop[n] for n in names},
        "sigma": pop["sigma"], "sim_steps": pop["n_evaluations"] * tc.batch * static.n_steps})
    kept = [g - 1 for g in kept_iterations(tc.iterations, tc.candidates)]
    best = int(pop["best_loss"].idxmin())
    thetas = np.stack([*(pop.loc[g, [f"mean_{n}" for n in names]].to_numpy(np.float64)
                         for g in kept), pop.loc[best, list(names)].to_numpy(np.float64)])
    return history, thetas, [f"mean at generation {g}" for g in kept] + [
        f"best of generation {best}"]


def tune(argv: list[str], out_dir: str | Path | None = None) -> dict:
    """Run the tuner as the command line does (see the module's docstring); returns a dict
    with ``out``, ``history``, ``validation`` (DataFrames), ``tuned`` (name -> value),
    ``beats_start`` and ``tuned_yaml``; progress goes to the ``jaxnav.tune`` logger. Bad
    input raises :class:`ConfigError` before anything compiles."""
    base_args, tune_args, run_dir = split_args(argv)
    plan = parse(base_args)  # expands sweep=NAME|PATH; refuses malformed overrides
    if plan.axes:
        key, values = plan.axes[0]
        raise ConfigError(f"{key}={','.join(values)}: the tuner optimises one configuration; "
                          f"{key} takes one value")
    tc = compose_tune(tune_args)
    base = [f for f in plan.fixed if override_key(f) not in NOT_SWEPT]
    cfg = config.compose(base)
    horizon = [f"duration_s={tc.duration_s:g}"] if tc.duration_s else []
    # The gradient trains on the smoothed simulator, which needs tune.train_overrides; CMA-ES
    # on the exact one with the scenario's own noise.
    train = (list(tc.train_overrides) if tc.method == "gradient" else []) + horizon
    train_cfg = config.compose(base + train)
    names = list(tc.params)
    intervals = [interval(cfg, tc, n) for n in names]
    x0 = np.array([start_value(cfg, n) for n in names])

    sc = train_cfg.scenario
    if sc.formation != "five" or sc.primitive != "feature" or len(sc.then):
        raise ConfigError(
            f"scenario.primitive={sc.primitive} (scenario.formation={sc.formation}, "
            f"{1 + len(sc.then)} leg(s)): the tuner's objective scores the paper's ridge, trench "
            f"and saddle tasks; tune a five-robot scenario of one leg with primitive=feature")
    if tc.method == "cmaes":
        for iv in intervals:
            if math.isinf(iv.hi):
                raise ConfigError(f"tune.upper.{iv.name}: not set; tune.method=cmaes searches "
                                  f"a bounded box: set tune.upper.{iv.name} to a value above "
                                  f"{iv.lo:g}")
    out = Path(out_dir or run_dir or Path("runs") / "tune" / datetime.datetime.now().strftime(
        "%Y-%m-%d/%H-%M-%S"))
    out.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out / "tune.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    log.addHandler(handler)
    try:
        train_params, static = config.build(train_cfg)
        train_params = jax.tree.map(jnp.asarray, train_params)
        w = Weights(tc.w_time, tc.w_fail, tc.soft_goal_m, tc.soft_fail_m)
        tnames = tuple(names)
        log.info("tune: %s %s from %s, %d iterations of %d trials x %d steps, on %s",
                 tc.method, names, dict(zip(names, x0.tolist(), strict=True)), tc.iterations,
                 tc.batch * (tc.popsize if tc.method == "cmaes" else 1), static.n_steps,
                 jax.devices()[0])
        t0 = time.perf_counter()

        def report(row):
            log.info("tune: it %3d  J %.4f  tau %.4g  %s  (%.0f s)", row["iteration"],
                     row["objective"], row["tau"], "  ".join(
                         f"{n} {row[k]:.4g}" for k, n in enumerate(names)),
                     time.perf_counter() - t0)

        run = run_gradient if tc.method == "gradient" else run_cmaes
        history, thetas, labels = run(tc, tnames, intervals, x0, train_params, static, w,
                                      report)
        train_s = time.perf_counter() - t0
        write_atomic(out / "history.csv", history)
        log.info("tune: trained in %.1f s, %d simulated trial-steps", train_s,
                 int(history["sim_steps"].iloc[-1]))

        exact_params, exact_static = config.build(cfg)
        trials, table, chosen = validate_candidates(
            np.concatenate([x0[None], thetas]), ["start", *labels],
            jax.tree.map(jnp.asarray, exact_params), tnames, exact_static, tc)
        valid = out / "validation"
        valid.mkdir(exist_ok=True)
        write_atomic(valid / "trials.parquet", trials)
        write_atomic(out / "validation.csv", table)
        write_atomic(out / "validation.md", table[VALIDATION_COLUMNS].to_markdown(
            index=False, floatfmt=".4g") + "\n")
        tuned = np.concatenate([x0[None], thetas])[chosen]
        beats = chosen > 0
        verdict = (f"chosen: {table['candidate'][chosen]} ({table['verdict'][chosen]})"
                   if beats else "no candidate beat the start: these are the start's values")
        tuned_yaml = out / "tuned.yaml"
        write_tuned(tuned_yaml, tuned_overrides(base, names, tuned),
                    f"python -m jaxnav.tune {' '.join(argv)}\n"
                    f"start: {dict(zip(names, x0.round(6).tolist(), strict=True))}\n"
                    f"{verdict}\n"
                    f"run with: python -m jaxnav.sweep sweep={tuned_yaml}",
                    {"method": tc.method, "beats_start": bool(beats),
                     "chosen": str(table["candidate"][chosen]), "verdict": verdict})
        log.info("tune: %s; %s", verdict, dict(zip(names, tuned.round(5).tolist(),
                                                    strict=True)))
        if tc.figures:
            plot_history(history, names, out / "figures" / "tune_history")
        log.info("tune: done in %.1f s", time.perf_counter() - t0)
    finally:
        log.removeHandler(handler)
        handler.close()
    return {"out": out, "history": history, "validation": table, "train_s": train_s,
            "tuned": dict(zip(names, tuned.tolist(), strict=True)), "beats_start": beats,
            "verdict": verdict, "trials": trials, "tuned_yaml": tuned_yaml}


def help_text(argv: list[str]) -> str:
    """``--help``: the usage, the tuner's keys (from :class:`TuneConfig`) with the values
    ``argv`` gives them, and where the simulated config's keys are listed."""
    return cli.tool_help(
        "python -m jaxnav.tune [--help] [--cfg job] [--config-dir DIR] [overrides] "
        "params=[a,b,...]", __doc__.split("\n\n")[1],
        OmegaConf.structured(compose_tune(split_args(argv)[1])), TuneConfig, "tune",
        (f"tunable parameters (params=[...]): {', '.join(TUNABLE)}", ""))


def configs_text(argv: list[str]) -> str:
    """``--cfg job``: the tuner's composed config and the simulated configuration's."""
    base, tune_args, _ = split_args(argv)
    plan = parse(base)
    tc = OmegaConf.structured(compose_tune(tune_args))
    return (f"# tune\n{OmegaConf.to_yaml(tc)}\n# the configuration tuned\n"
            f"{OmegaConf.to_yaml(config.compose(plan.fixed))}")


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.WARNING, format="[%(name)s] %(message)s")
    done = cli.tool_main("jaxnav.tune", sys.argv[1:] if argv is None else argv, help_text,
                         configs_text, tune)
    if done is None:
        return
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(done["validation"][VALIDATION_COLUMNS].to_string(
            index=False, float_format=lambda v: f"{v:.4g}"))
    print(done["verdict"])
    print(done["tuned_yaml"])


if __name__ == "__main__":
    main()
