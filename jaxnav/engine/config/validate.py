"""Checks of a composed configuration beyond its types: ranges, cross-key rules, mission
legs."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping

from omegaconf import DictConfig, OmegaConf

from jaxnav.engine.config import fields, laws
from jaxnav.engine.config.schema import Config, ConfigError
from jaxnav.model import navigation

# Largest turn of one robot substep that angles.small_rotation covers (|a| <= 0.5 rad for
# each half substep).
_MAX_SUBSTEP_TURN_RAD = 1.0


def schema_fields(
    schema: type | None = None, prefix: str = ""
) -> Iterator[tuple[str, dataclasses.Field]]:
    """(dotted key, dataclass field) of every leaf of the schema, depth first.

    A field whose default factory is a dataclass is a branch: its fields are walked.

    Args:
        schema: the root dataclass, or None for ``Config``.
        prefix: put before every key (``scenario.`` for the fields of ``ScenarioConfig``).

    Yields:
        (``prefix`` + dotted key, its ``dataclasses.Field``).
    """
    for f in dataclasses.fields(schema or Config):
        sub = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            yield from schema_fields(sub, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name, f


def check_allowed(cfg: DictConfig, schema: type | None = None, prefix: str = "") -> None:
    """Check every value of ``cfg`` against its field's ``Allowed`` in ``schema``.

    A null value passes, a field without ``Allowed`` too; a number that is not finite
    fails.

    Args:
        cfg: the config whose keys are ``schema``'s.
        schema: the dataclass, or None for ``Config``.
        prefix: put before its keys in messages only (``tune.``).

    Raises:
        ConfigError: naming the first bad value and what is allowed.
    """
    for key, f in schema_fields(schema):
        value = OmegaConf.select(cfg, key)
        allowed = f.metadata.get("allowed")
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if (
            allowed is not None
            and value is not None
            and not ((not number or math.isfinite(value)) and allowed.admits(value))
        ):
            raise ConfigError(
                f"{prefix}{key}={value}: not allowed; {prefix}{key} must be {allowed}"
            )


def validate(cfg: DictConfig, ranges: bool = True) -> None:
    """Check every value against its allowed range, and the rules between values (before
    anything is built or compiled).

    The rules: the field (``fields.field_spec``); robots that do not overlap at the cluster
    size; latency within the trial and the link, tracking delay within the pose history;
    banding wavelengths min <= max; the shard among the shards; the mission's legs
    (``legs``); the law's parameters (``laws.validate``); the size law's bounds (when
    ``controller.size_rate_m_s`` > 0); robots at least at the servo rate, each substep turning
    at most 1 rad.

    Args:
        cfg: the composed config.
        ranges: check each value against its allowed range; false for a design's points,
            whose factors were checked at both ends of their ranges.

    Raises:
        ConfigError: naming the first bad value and what is allowed.
    """

    if ranges:
        check_allowed(cfg)
    fields.field_spec(cfg)  # a bad field raises here
    nz, rb, sim = cfg.noise, cfg.robot, cfg.sim
    size, duration = effective(cfg, "cluster_size"), effective(cfg, "duration_s")
    key = "cluster_size" if cfg.cluster_size is not None else "scenario.cluster_size"
    if size < 2 * rb.body_radius_m:
        raise ConfigError(
            f"{key}={size:g}: robots {2 * rb.body_radius_m:g} m across (robot.body_radius_m="
            f"{rb.body_radius_m:g}) would overlap; {key} must be >= {2 * rb.body_radius_m:g}"
        )
    delay = nz.latency_s + nz.latency_jitter_s
    if delay > duration:
        raise ConfigError(
            f"noise.latency_s={nz.latency_s:g} (+ latency_jitter_s={nz.latency_jitter_s:g}): "
            f"longer than the trial (duration_s={duration:g}); the delay must be <= duration_s"
        )
    if delay > sim.max_latency_s + 1e-9:
        raise ConfigError(
            f"noise.latency_s={nz.latency_s:g} (+ latency_jitter_s={nz.latency_jitter_s:g}): "
            f"longer than the link holds (sim.max_latency_s={sim.max_latency_s:g}); the delay "
            f"must be <= sim.max_latency_s (raise it to simulate longer delays)"
        )
    if nz.tracking_delay_s > sim.max_tracking_delay_s + 1e-9:
        raise ConfigError(
            f"noise.tracking_delay_s={nz.tracking_delay_s:g}: longer than the pose history "
            f"holds (sim.max_tracking_delay_s={sim.max_tracking_delay_s:g}); it must be <= "
            f"sim.max_tracking_delay_s (raise it to simulate longer delays)"
        )
    if nz.banding_wavelength_min_m > nz.banding_wavelength_max_m:
        raise ConfigError(
            f"noise.banding_wavelength_min_m={nz.banding_wavelength_min_m:g}: above "
            f"banding_wavelength_max_m={nz.banding_wavelength_max_m:g}; min must be <= max"
        )
    sc = cfg.scenario
    for band in ("start_off", "start_misaligned"):
        unit = "m" if band == "start_off" else "rad"
        lo, hi = sc[f"{band}_min_{unit}"], sc[f"{band}_max_{unit}"]
        if lo > hi:
            raise ConfigError(
                f"scenario.{band}_min_{unit}={lo:g}: above {band}_max_{unit}={hi:g}; min must "
                f"be <= max"
            )
    if cfg.shard is not None and cfg.shard >= cfg.shards:
        raise ConfigError(
            f"shard={cfg.shard}: no such shard of shards={cfg.shards}; shard must "
            f"be in [0, {cfg.shards - 1}]"
        )
    legs(cfg.scenario)
    ct = cfg.controller
    laws.validate(ct)
    if ct.size_rate_m_s > 0 and not 2 * rb.body_radius_m <= ct.size_min_m <= ct.size_max_m:
        raise ConfigError(
            f"controller.size_min_m={ct.size_min_m:g}, size_max_m={ct.size_max_m:g}: the size "
            f"law needs {2 * rb.body_radius_m:g} (2 x robot.body_radius_m) <= size_min_m <= "
            f"size_max_m"
        )
    if sim.robot_hz < sim.servo_hz:
        raise ConfigError(
            f"sim.robot_hz={sim.robot_hz:g}: below sim.servo_hz="
            f"{sim.servo_hz:g}; the robots must run at least at the servo rate"
        )
    rate_hz = sim.servo_hz * substeps(sim)  # the rate the robots really run at
    turn = rb.wheel_speed_max_rad_s * rb.wheel_radius_m / rb.base_radius_m / rate_hz
    if turn > _MAX_SUBSTEP_TURN_RAD:
        raise ConfigError(
            f"sim.robot_hz={sim.robot_hz:g}: a robot substep could turn {turn:.3g} rad; "
            f"the robots (at {rate_hz:g} Hz, a whole multiple of sim.servo_hz) must run at "
            f">= {rate_hz * turn / _MAX_SUBSTEP_TURN_RAD:.3g} Hz for these wheels"
        )


# The goal each primitive's trials run to.
_GOALS = {"feature": ("saddle", "end"), "extremum": ("extremum",), "contour": ("none",)}


_LEG_KEYS = ("primitive", "direction", "level", "goal", "travel")


def legs(sc: DictConfig) -> list[tuple[int, float, float, str, float]]:
    """The mission's legs, checked: ``(primitive code, direction, level, goal, travel)`` for
    the scenario's own leg, then each of ``scenario.then``.

    A leg of ``then`` without a direction takes ``scenario.direction``; without a level, 0;
    without a travel, 0 (the leg before's way).

    Args:
        sc: the config's ``scenario`` node.

    Returns:
        One tuple per leg: the primitive's code (``navigation.PRIMITIVES``), direction
        (+1 or -1), level [scalar units], goal and travel (-1, 0 or 1).

    Raises:
        ConfigError: naming the first leg that is not ``{primitive, goal}`` with optional
            ``direction``, ``level`` and ``travel``, or whose primitive, direction, travel or
            goal is not allowed; a feature leg without the five-robot formation; a leg
            without a goal (``none``) that is not the last.
    """
    out = []
    own = {k: sc[k] for k in _LEG_KEYS if k != "travel"}
    for k, leg in enumerate([own, *sc.then]):
        name = "scenario" if k == 0 else f"scenario.then[{k - 1}]"
        if (
            not isinstance(leg, Mapping)
            or not {"primitive", "goal"} <= set(leg)
            or (set(leg) - set(_LEG_KEYS))
        ):
            raise ConfigError(
                f"{name}={leg}: not a leg; write {{primitive, goal}} with "
                f"optional direction (default scenario.direction), level and "
                f"travel"
            )
        prim, goal = leg["primitive"], leg["goal"]
        direction, level = leg.get("direction", sc.direction), leg.get("level", 0.0)
        if prim not in navigation.PRIMITIVES:
            raise ConfigError(
                f"{name}.primitive={prim}: not allowed; {name}.primitive must be "
                f"one of {', '.join(navigation.PRIMITIVES)}"
            )
        if direction not in (-1, 1):
            raise ConfigError(f"{name}.direction={direction}: not allowed; must be one of -1, 1")
        travel = leg.get("travel", 0)
        if travel not in (-1, 0, 1):
            raise ConfigError(
                f"{name}.travel={travel}: not allowed; must be one of -1, 1 (the "
                f"way along the centerline), or 0 (the leg before's)"
            )
        if prim == "feature" and sc.formation != "five":
            raise ConfigError(
                f"scenario.formation={sc.formation}: the ridge, trench and saddle laws "
                f"({name}.primitive=feature, eqs. 3-7) need the five-robot cluster; "
                f"scenario.formation must be five, or primitive extremum or contour"
            )
        if goal not in _GOALS[prim]:
            raise ConfigError(
                f"{name}.goal={goal}: not a goal of {name}.primitive={prim}; "
                f"{name}.goal must be one of {', '.join(_GOALS[prim])}"
            )
        if goal == "none" and k < len(sc.then):
            raise ConfigError(
                f"{name}.goal=none: a leg without a goal never ends, so it must "
                f"be the mission's last"
            )
        out.append(
            (navigation.PRIMITIVES[prim], float(direction), float(level), str(goal), float(travel))
        )
    return out


def effective(cfg: DictConfig, name: str) -> float:
    """``cluster_size`` or ``duration_s``: the top-level value, else the scenario's.

    Args:
        cfg: the composed config.
        name: ``cluster_size`` or ``duration_s``.

    Returns:
        The value: the cluster size [m] or the trial's duration [s].
    """
    return cfg.scenario[name] if cfg[name] is None else cfg[name]


def substeps(sim: DictConfig) -> int:
    """Robot substeps per servo step: robot_hz / servo_hz, rounded (at least one).

    Args:
        sim: the config's ``sim`` node (``robot_hz``, ``servo_hz`` [Hz]).

    Returns:
        The substeps, at least 1.
    """
    return max(1, int(round(sim.robot_hz / sim.servo_hz)))
