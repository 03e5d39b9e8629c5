"""The tuner's settings: its keys (``tune.*``), the tunable parameters and their intervals."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING

import jax
import numpy as np

from jaxnav import cli
from jaxnav.engine import config
from jaxnav.engine.config import Allowed, ConfigError, laws, param

if TYPE_CHECKING:
    from omegaconf import DictConfig

log = logging.getLogger("jaxnav.tune")
log.setLevel(logging.INFO)
TUNE_YAML = config.CONF_DIR / "tune.yaml"
METHODS = ("gradient", "cmaes")

# Tunable parameters: name -> (where it lives in Params, its config key). Continuous ones
# only: s_off and direction are choices, dwell_s feeds an integer counter (no gradient), the
# size law's keys act only with size_rate_m_s > 0.
_NAV = ("v_x", "v_y", "omega_z", "margin", "band", "filter_tau_s", "hysteresis")
_GAINS = ("k_d", "k_beta", "k_phi")
UNITS = {
    "cluster_size": "m",
    "v_x": "m/s",
    "v_y": "m/s",
    "omega_z": "rad/s",
    "margin": "scalar",
    "band": "scalar",
    "hysteresis": "scalar",
    "filter_tau_s": "s",
}
TUNABLE = {
    "cluster_size": ("cluster_size", "cluster_size"),
    **{n: ("nav", f"controller.{n}") for n in _NAV},
    **{n: ("gains", f"controller.{n}") for n in _GAINS},
}
# A law of the user's (controller.law): its scalar parameters by their full keys, each in the
# interval its file's controller.ranges gives.
LAW_PARAMS = laws.PARAMS
is_law_param = laws.is_param


def where_of(name: str) -> str:
    """Where a tunable parameter lives in Params: cluster_size, nav, gains or law.

    Args:
        name: a ``TUNABLE`` name or a law's ``controller.params.NAME``.
    """
    return "law" if is_law_param(name) else TUNABLE[name][0]


def key_of(name: str) -> str:
    """A tunable parameter's config key.

    Args:
        name: a ``TUNABLE`` name (``v_x`` -> ``controller.v_x``) or a law's
            ``controller.params.NAME`` (its own key).
    """
    return name if is_law_param(name) else TUNABLE[name][1]


def unit_of(name: str) -> str:
    """A tunable parameter's unit, for axis labels.

    Args:
        name: a ``TUNABLE`` name (the gains, not in ``UNITS``: ``1/s``) or a law's
            ``controller.params.NAME`` (the unit its name's suffix gives, else empty).
    """
    return config.unit_of(name) if is_law_param(name) else UNITS.get(name, "1/s")


@dataclasses.dataclass
class TuneConfig:
    """The tuner's keys (``tune.*`` on the command line; defaults in ``conf/tune.yaml``).

    Attributes:
        params: the parameters to tune (``params=[...]``): ``TUNABLE`` names or a law's
            ``controller.params.NAME``.
        iterations: Adam steps (``cmaes``: generations).
        batch: training trials per step, redrawn every step (starts and noise).
        duration_s: the training horizon [s]; None: the scenario's.
        lr: the peak learning rate on the unconstrained parameters u.
        warmup: linear warm-up steps of the learning rate, then cosine decay.
        lr_end_frac: the decay's end, a fraction of the peak.
        clip_norm: gradients are clipped to this global norm.
        tau0: the smoothing temperature at the start [scalar units].
        tau_end: the temperature at the last iteration (annealed geometrically); at most
            ``tau0``.
        w_time: the weight of the soft time to goal (a fraction of the horizon) [m].
        w_fail: the weight of the soft failure probability [m].
        soft_goal_m: the width of the soft "outside the goal region" [m].
        soft_fail_m: the width of the soft failure indicators [m].
        seed: the training keys' seed: ``fold_in(fold_in(key(seed), iteration), trial)``.
        validation_trials: held-out trials per candidate (exact simulator).
        validation_seed: the held-out trials' seed; never ``seed``.
        train_overrides: overrides of the training simulator only (gradient method).
        upper: parameter -> the upper end of its interval (absent: unbounded above).
        remat: recompute each step in reverse mode (memory flat in the horizon).
        truncate_steps: truncated backpropagation in windows of this many servo steps; 0:
            none.
        figures: draw ``figures/tune_history.{pdf,png}``.
        method: ``gradient`` (Adam through the smoothed simulator) or ``cmaes`` (CMA-ES on
            the exact one).
        clip_percentile: gradient: each trial's gradient clipped to this percentile of the
            batch's per-trial norms before averaging [%]; 0: off.
        crn: gradient: the same training trials every iteration.
        popsize: cmaes: candidates per generation.
        sigma0: cmaes: the first step size, a fraction of each parameter's interval.
        candidates: iterates kept (evenly spaced, the last included; cmaes: the search
            means, and the best candidate besides) and validated beside the start.
    """

    params: list[str] = dataclasses.field(
        default_factory=lambda: ["cluster_size", "v_x", "v_y", "omega_z", "margin"]
    )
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
        default_factory=lambda: ["noise.quantize=false", "robot.counts_per_rev=0"]
    )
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
    command line; ``params=[...]`` is ``tune.params=[...]``.

    Args:
        argv: the overrides, Hydra's flags split off.

    Returns:
        The simulated config's overrides, the tuner's dotlist (``tune.`` removed) and
        ``hydra.run.dir``'s value or None.

    Raises:
        ConfigError: for an argument that is not ``key=value``
            (``jaxnav.cli.split_tool_args``).
    """
    return cli.split_tool_args(argv, "tune", ("params",))


def compose_tune(dotlist: list[str]) -> TuneConfig:
    """The tuner's config: ``conf/tune.yaml`` over ``TuneConfig``, then ``dotlist``;
    every value checked (``ConfigError`` names a bad one).

    Args:
        dotlist: the tuner's ``KEY=value`` overrides, without ``tune.``
            (``split_args``).

    Returns:
        The checked settings.

    Raises:
        ConfigError: for a key or value ``jaxnav.cli.tool_config`` refuses; for
            ``tau_end`` above ``tau0``; for ``validation_seed`` equal to ``seed``; for
            ``params`` empty, naming a parameter twice, or naming one that is neither in
            ``TUNABLE`` nor a law's ``controller.params.NAME``; for a key of ``upper`` not in
            ``TUNABLE``.
    """
    tc: TuneConfig = cli.tool_config(TuneConfig, TUNE_YAML, dotlist, "tune")
    if tc.tau_end > tc.tau0:
        raise ConfigError(
            f"tune.tau_end={tc.tau_end:g}: above tune.tau0={tc.tau0:g}; tau is "
            f"annealed down, tau_end must be <= tau0"
        )
    cli.check_seeds("tune", tc.seed, tc.validation_seed)

    def unknown(n: str) -> str:
        continuous = n not in ("s_off", "dwell_s", "direction")
        return (
            f"{'not a tunable parameter' if continuous else 'not continuous'}; params takes "
            f"continuous parameters among {', '.join(TUNABLE)}, or a law's of your own, "
            "controller.params.NAME"
        )

    nothing = "nothing to tune; name at least one of " + ", ".join(TUNABLE)
    cli.check_params(list(tc.params), TUNABLE, nothing, unknown)
    for n in tc.upper:
        if n not in TUNABLE:
            raise ConfigError(
                f"tune.upper.{n}: not a tunable parameter; the keys of "
                f"tune.upper are among {', '.join(TUNABLE)}"
            )
    return tc


@dataclasses.dataclass(frozen=True)
class Interval:
    """Where a parameter may go and the bijection from the real line onto it.

    ``lo < x < hi`` (``hi`` may be inf): ``x = lo + (hi - lo) sigmoid(u)``, else
    ``x = lo + softplus(u)``.

    Attributes:
        name: the parameter.
        lo: the lower end, in the parameter's units.
        hi: the upper end, in the parameter's units; inf: unbounded above.
    """

    name: str
    lo: float
    hi: float

    def forward(self, u: jax.Array) -> jax.Array:
        """x of ``u``: ``lo + (hi - lo) sigmoid(u)``, or ``lo + softplus(u)`` when ``hi`` is
        inf (traceable).

        Args:
            u: the unconstrained value, any shape.

        Returns:
            The parameter in its units, inside the interval; the shape of ``u``.
        """
        if math.isinf(self.hi):
            return self.lo + jax.nn.softplus(u)
        return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(u)

    def inverse(self, x: float) -> float:
        """u of ``x``; an ``x`` on an edge (the paper's margin = 0, say) starts just inside.

        Args:
            x: the parameter in its units; clipped to ``1e-3`` of the interval's width
                inside each edge (of 1 when ``hi`` is inf) first.

        Returns:
            The unconstrained value u with ``forward(u)`` = the clipped ``x``.
        """
        width = 1.0 if math.isinf(self.hi) else self.hi - self.lo
        inside = min(max(x, self.lo + 1e-3 * width), self.hi - 1e-3 * width)
        if math.isinf(self.hi):
            return float(np.log(np.expm1(inside - self.lo)))
        f = (inside - self.lo) / (self.hi - self.lo)
        return float(np.log(f) - np.log1p(-f))


def start_value(cfg: DictConfig, name: str) -> float:
    """A parameter's value in a composed config, in its units.

    Args:
        cfg: a composed simulated config (``jaxnav.config.compose``).
        name: a ``TUNABLE`` name (``cluster_size``: its effective value) or a law's
            ``controller.params.NAME``.

    Returns:
        The value; for a law's parameter ``laws.param_range`` raises ``ConfigError``
        first when it is no number of the law's or has no range.
    """
    if name == "cluster_size":
        return float(config.effective(cfg, "cluster_size"))
    if is_law_param(name):
        laws.param_range(cfg, name, "the tuner")  # a number of the law's
        return float(cfg.controller.params[name.removeprefix(LAW_PARAMS)])
    return float(cfg.controller[name])


def interval(cfg: DictConfig, tc: TuneConfig, name: str) -> Interval:
    """The interval of ``name`` (see ``Interval``).

    For a ``TUNABLE`` name: ``lo`` the config's ``Allowed`` lower end (``cluster_size``:
    twice the robots' body radius), ``hi`` ``tune.upper[name]`` or inf. For a law's
    ``controller.params.NAME``: ``[lo, hi]`` of its file's ``controller.ranges``
    (``laws.param_range``, which raises ``ConfigError`` when it has none); its start value
    is not checked here.

    Args:
        cfg: the composed simulated config, whose values are the start.
        tc: the tuner's settings (its ``upper``).
        name: the parameter.

    Returns:
        The interval.

    Raises:
        ConfigError: for a ``TUNABLE`` name whose ``tune.upper`` is not above ``lo``, or
            whose start value is outside ``[lo, hi]``.
    """
    if is_law_param(name):
        return Interval(name, *laws.param_range(cfg, name, "the tuner"))
    if name == "cluster_size":
        lo = 2.0 * float(cfg.robot.body_radius_m)  # closer, the robots overlap
    else:
        allowed = next(
            f.metadata["allowed"]
            for f in dataclasses.fields(config.ControllerConfig)
            if f.name == name
        )
        lo = float(allowed.lo)
    hi = float(tc.upper.get(name, math.inf))
    key = TUNABLE[name][1]
    if not hi > lo:
        raise ConfigError(f"tune.upper.{name}={hi:g}: not above {name}'s lower end {lo:g}")
    x0 = start_value(cfg, name)
    if not lo <= x0 <= hi:
        raise ConfigError(
            f"{key}={x0:g}: outside the interval the tuner keeps {name} in; "
            f"{key} must be in [{lo:g}, {hi:g}] (tune.upper.{name})"
        )
    return Interval(name, lo, hi)
