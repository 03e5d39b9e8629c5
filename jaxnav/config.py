"""Configuration: Hydra structured configs behind ``conf/``, and their conversion to Params.

``conf/`` holds the values (the paper's, or ours with a note where the paper gives none); the
dataclasses here give every key its type. :func:`compose` reads ``conf/`` with Hydra's compose
API and command-line style overrides; :func:`build` turns a composed config into the
:class:`jaxnav.rollout.Params` pytree and the :class:`jaxnav.rollout.Static` shape settings.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from jaxnav import cluster, field, navigation, omnidrive, scenario, sensing
from jaxnav.rollout import Params, Static

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


class ConfigError(ValueError):
    """A bad configuration value: the message names the parameter, the value given and what
    is allowed. ``python -m jaxnav.sweep`` prints it and exits with status 2."""


@dataclasses.dataclass(frozen=True)
class Allowed:
    """What a parameter may be: an interval (``lo``/``hi``, each end open or closed) or one of
    ``choices``."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()

    def admits(self, v) -> bool:
        if self.choices:
            return v in self.choices
        return ((v > self.lo if self.lo_open else v >= self.lo)
                and (v < self.hi if self.hi_open else v <= self.hi))

    def __str__(self) -> str:
        if self.choices:
            return "one of " + ", ".join(str(c) for c in self.choices)
        def num(x):
            return str(int(x)) if float(x).is_integer() else f"{x:g}"

        if self.hi == math.inf:
            return f"{'>' if self.lo_open else '>='} {num(self.lo)}"
        return (f"in {'(' if self.lo_open else '['}{num(self.lo)}, {num(self.hi)}"
                f"{')' if self.hi_open else ']'}")


def _param(default, allowed: Allowed | None = None):
    return dataclasses.field(default=default, metadata={"allowed": allowed})


POSITIVE = Allowed(0.0, lo_open=True)
NON_NEGATIVE = Allowed(0.0)
PROBABILITY = Allowed(0.0, 1.0)
AT_LEAST_1 = Allowed(1.0)


@dataclasses.dataclass
class ScenarioConfig:
    name: str = "exp4"
    field_preset: int = _param(4, Allowed(choices=(1, 2, 3, 4)))
    direction: float = _param(1.0, Allowed(choices=(-1.0, 1.0)))
    cluster_size: float = _param(0.5, POSITIVE)
    duration_s: float = _param(120.0, POSITIVE)
    start_v: float = -0.4
    start_along_m: float = _param(0.2, NON_NEGATIVE)
    start_lateral_m: float = _param(0.25, NON_NEGATIVE)
    start_heading_rad: float = _param(0.785, NON_NEGATIVE)
    formation_jitter_m: float = _param(0.02, NON_NEGATIVE)
    heading_jitter_rad: float = _param(0.1, NON_NEGATIVE)
    formation: str = _param("five", Allowed(choices=("five", "triad")))
    primitive: str = _param("feature", Allowed(choices=("feature", "extremum", "contour")))
    level: float = 0.0
    level_tol: float = _param(0.05, POSITIVE)
    # A mission's later legs, each {primitive, goal[, direction][, level][, travel]}; see
    # jaxnav.scenario.
    then: list[Any] = dataclasses.field(default_factory=list)
    goal: str = _param("saddle", Allowed(choices=("saddle", "end", "extremum", "none")))
    goal_inset_m: float = _param(1.2, NON_NEGATIVE)
    goal_radius_m: float = _param(0.15, POSITIVE)
    hold_s: float = _param(5.0, NON_NEGATIVE)


@dataclasses.dataclass
class FieldConfig:
    """The scalar field (``conf/field/``): the paper's (``kind: paper``), a sum of Gaussians
    (``gaussians``) or a greyscale image (``image``); see :mod:`jaxnav.field`."""

    kind: str = _param("paper", Allowed(choices=tuple(field.KINDS)))
    # paper: Table 9's row; null takes scenario.field_preset.
    preset: int | None = _param(None, Allowed(choices=(1, 2, 3, 4)))
    half_size_m: float = _param(2.5, POSITIVE)  # gaussians, image: half side of the mat [m]
    # gaussians: z = offset + slope . xy + the components [scalar units, per m].
    offset: float = 0.0
    slope: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # Each {amp, x, y, sigma} (a bump) or {amp, x, y, sigma_along, sigma_across, angle_deg}
    # (a ridge) [scalar units, m, m, m, deg].
    components: list[Any] = dataclasses.field(default_factory=list)
    # The polyline centerline [[x, y], ...] [m] (gaussians, image), or (gaussians) the index
    # of the component whose axis, clipped to the mat, is the centerline.
    centerline: list[Any] | None = None
    centerline_axis: int | None = None
    image: str | None = None  # image: a greyscale PNG; relative: to the cwd, else conf/field/
    grey_min: float = _param(0.0, PROBABILITY)  # gaussians: grey map (image: z = grey)
    grey_max: float = _param(1.0, PROBABILITY)
    grey_res: float = _param(0.0, NON_NEGATIVE)


@dataclasses.dataclass
class NoiseConfig:
    sensor_sigma: float = _param(0.0, NON_NEGATIVE)
    banding_sigma: float = _param(0.0, NON_NEGATIVE)
    banding_wavelength_min_m: float = _param(0.02, POSITIVE)
    banding_wavelength_max_m: float = _param(0.2, POSITIVE)
    quantize: bool = False
    tracking_sigma_x_m: float = _param(0.0, NON_NEGATIVE)
    tracking_sigma_y_m: float = _param(0.0, NON_NEGATIVE)
    tracking_sigma_theta_rad: float = _param(0.0, NON_NEGATIVE)
    dropout_prob: float = _param(0.0, PROBABILITY)
    latency_s: float = _param(0.0, NON_NEGATIVE)
    latency_jitter_s: float = _param(0.0, NON_NEGATIVE)


@dataclasses.dataclass
class RobotConfig:
    wheel_radius_m: float = _param(0.024, POSITIVE)
    base_radius_m: float = _param(0.08, POSITIVE)
    alpha0_rad: float = 0.0
    body_radius_m: float = _param(0.1, POSITIVE)
    motor_tau_s: float = _param(0.05, POSITIVE)
    wheel_speed_max_rad_s: float = _param(16.7, POSITIVE)
    kp: float = _param(0.06, NON_NEGATIVE)
    ki: float = _param(1.2, NON_NEGATIVE)
    kd: float = _param(0.0, NON_NEGATIVE)
    counts_per_rev: float = _param(2400.0, NON_NEGATIVE)
    v_max_m_s: float = _param(0.3, POSITIVE)
    omega_max_rad_s: float = _param(2.0, POSITIVE)


@dataclasses.dataclass
class ControllerConfig:
    v_x: float = _param(0.1, NON_NEGATIVE)
    v_y: float = _param(0.1, NON_NEGATIVE)
    omega_z: float = _param(0.3, NON_NEGATIVE)
    margin: float = _param(0.0, NON_NEGATIVE)
    s_off: float = _param(-1.0, Allowed(choices=(-1.0, 0.0)))
    k_d: float = _param(1.0, NON_NEGATIVE)
    k_beta: float = _param(1.0, NON_NEGATIVE)
    k_phi: float = _param(1.0, NON_NEGATIVE)
    band: float = _param(0.0, NON_NEGATIVE)
    filter_tau_s: float = _param(0.0, NON_NEGATIVE)
    hysteresis: float = _param(0.0, NON_NEGATIVE)
    dwell_s: float = _param(0.0, NON_NEGATIVE)
    size_rate_m_s: float = _param(0.0, NON_NEGATIVE)
    size_contrast: float = _param(0.15, POSITIVE)
    size_min_m: float = _param(0.3, POSITIVE)
    size_max_m: float = _param(1.0, POSITIVE)


@dataclasses.dataclass
class SimConfig:
    servo_hz: float = _param(10.0, POSITIVE)
    robot_hz: float = _param(100.0, POSITIVE)
    max_latency_s: float = _param(1.0, NON_NEGATIVE)
    n_band_modes: int = _param(8, AT_LEAST_1)


@dataclasses.dataclass
class Config:
    scenario: ScenarioConfig = dataclasses.field(default_factory=ScenarioConfig)
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    seed: int = _param(0, Allowed(0, 2**32 - 1))
    cluster_size: float | None = _param(None, POSITIVE)
    duration_s: float | None = _param(None, POSITIVE)
    trials: int = _param(1000, AT_LEAST_1)
    chunk_size: int = _param(2048, AT_LEAST_1)
    record: int = _param(5, NON_NEGATIVE)
    record_every: int = _param(1, AT_LEAST_1)
    figures: bool = True
    sweep: str | None = None
    resume: str | None = None
    shards: int = _param(1, AT_LEAST_1)
    shard: int | None = _param(None, NON_NEGATIVE)


# Largest turn of one robot substep that angles.small_rotation covers (|a| <= 0.5 rad for
# each half substep).
_MAX_SUBSTEP_TURN_RAD = 1.0


def _schema_fields(schema=None, prefix: str = ""):
    """(dotted key, dataclass field) of every leaf of the schema, depth first."""
    for f in dataclasses.fields(schema or Config):
        sub = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            yield from _schema_fields(sub, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name, f


def check_allowed(cfg: DictConfig, schema=None, prefix: str = "") -> None:
    """Check every value of ``cfg`` against its field's :class:`Allowed` in ``schema`` (a
    dataclass, default :class:`Config`; ``prefix`` names its keys in messages); raise
    :class:`ConfigError` naming the first bad one."""
    for key, f in _schema_fields(schema):
        value = OmegaConf.select(cfg, key)
        allowed = f.metadata.get("allowed")
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if allowed is not None and value is not None and not (
                (not number or math.isfinite(value)) and allowed.admits(value)):
            raise ConfigError(f"{prefix}{key}={value}: not allowed; {prefix}{key} must be "
                              f"{allowed}")


def validate(cfg: DictConfig, ranges: bool = True) -> None:
    """Check every value against its allowed range (unless ``ranges`` is false: a design's
    points, whose factors were checked at both ends of their ranges), and the rules between
    values; raise :class:`ConfigError` naming the first bad one (before anything is built or
    compiled)."""

    if ranges:
        check_allowed(cfg)
    _field_spec(cfg)  # a bad field raises here
    nz, rb, sim = cfg.noise, cfg.robot, cfg.sim
    size, duration = _effective(cfg, "cluster_size"), _effective(cfg, "duration_s")
    key = "cluster_size" if cfg.cluster_size is not None else "scenario.cluster_size"
    if size < 2 * rb.body_radius_m:
        raise ConfigError(
            f"{key}={size:g}: robots {2 * rb.body_radius_m:g} m across (robot.body_radius_m="
            f"{rb.body_radius_m:g}) would overlap; {key} must be >= {2 * rb.body_radius_m:g}")
    delay = nz.latency_s + nz.latency_jitter_s
    if delay > duration:
        raise ConfigError(
            f"noise.latency_s={nz.latency_s:g} (+ latency_jitter_s={nz.latency_jitter_s:g}): "
            f"longer than the trial (duration_s={duration:g}); the delay must be <= duration_s")
    if delay > sim.max_latency_s + 1e-9:
        raise ConfigError(
            f"noise.latency_s={nz.latency_s:g} (+ latency_jitter_s={nz.latency_jitter_s:g}): "
            f"longer than the link holds (sim.max_latency_s={sim.max_latency_s:g}); the delay "
            f"must be <= sim.max_latency_s (raise it to simulate longer delays)")
    if nz.banding_wavelength_min_m > nz.banding_wavelength_max_m:
        raise ConfigError(
            f"noise.banding_wavelength_min_m={nz.banding_wavelength_min_m:g}: above "
            f"banding_wavelength_max_m={nz.banding_wavelength_max_m:g}; min must be <= max")
    if cfg.shard is not None and cfg.shard >= cfg.shards:
        raise ConfigError(f"shard={cfg.shard}: no such shard of shards={cfg.shards}; shard must "
                          f"be in [0, {cfg.shards - 1}]")
    legs(cfg.scenario)
    ct = cfg.controller
    if ct.size_rate_m_s > 0 and not 2 * rb.body_radius_m <= ct.size_min_m <= ct.size_max_m:
        raise ConfigError(
            f"controller.size_min_m={ct.size_min_m:g}, size_max_m={ct.size_max_m:g}: the size "
            f"law needs {2 * rb.body_radius_m:g} (2 x robot.body_radius_m) <= size_min_m <= "
            f"size_max_m")
    if sim.robot_hz < sim.servo_hz:
        raise ConfigError(f"sim.robot_hz={sim.robot_hz:g}: below sim.servo_hz="
                          f"{sim.servo_hz:g}; the robots must run at least at the servo rate")
    rate_hz = sim.servo_hz * _substeps(sim)  # the rate the robots really run at
    turn = rb.wheel_speed_max_rad_s * rb.wheel_radius_m / rb.base_radius_m / rate_hz
    if turn > _MAX_SUBSTEP_TURN_RAD:
        raise ConfigError(
            f"sim.robot_hz={sim.robot_hz:g}: a robot substep could turn {turn:.3g} rad; "
            f"the robots (at {rate_hz:g} Hz, a whole multiple of sim.servo_hz) must run at "
            f">= {rate_hz * turn / _MAX_SUBSTEP_TURN_RAD:.3g} Hz for these wheels")


# The goal each primitive's trials run to.
_GOALS = {"feature": ("saddle", "end"), "extremum": ("extremum",), "contour": ("none",)}


_LEG_KEYS = ("primitive", "direction", "level", "goal", "travel")


def legs(sc) -> list[tuple[int, float, float, str, float]]:
    """The mission's legs, checked: ``(primitive code, direction, level, goal, travel)`` for
    the scenario's own leg, then each of ``scenario.then``."""
    out = []
    own = {k: sc[k] for k in _LEG_KEYS if k != "travel"}
    for k, leg in enumerate([own, *sc.then]):
        name = "scenario" if k == 0 else f"scenario.then[{k - 1}]"
        if not isinstance(leg, Mapping) or not {"primitive", "goal"} <= set(leg) or (
                set(leg) - set(_LEG_KEYS)):
            raise ConfigError(f"{name}={leg}: not a leg; write {{primitive, goal}} with "
                              f"optional direction (default scenario.direction), level and "
                              f"travel")
        prim, goal = leg["primitive"], leg["goal"]
        direction, level = leg.get("direction", sc.direction), leg.get("level", 0.0)
        if prim not in navigation.PRIMITIVES:
            raise ConfigError(f"{name}.primitive={prim}: not allowed; {name}.primitive must be "
                              f"one of {', '.join(navigation.PRIMITIVES)}")
        if direction not in (-1, 1):
            raise ConfigError(f"{name}.direction={direction}: not allowed; must be one of -1, 1")
        travel = leg.get("travel", 0)
        if travel not in (-1, 0, 1):
            raise ConfigError(f"{name}.travel={travel}: not allowed; must be one of -1, 1 (the "
                              f"way along the centerline), or 0 (the leg before's)")
        if prim == "feature" and sc.formation != "five":
            raise ConfigError(
                f"scenario.formation={sc.formation}: the ridge, trench and saddle laws "
                f"({name}.primitive=feature, eqs. 3-7) need the five-robot cluster; "
                f"scenario.formation must be five, or primitive extremum or contour")
        if goal not in _GOALS[prim]:
            raise ConfigError(f"{name}.goal={goal}: not a goal of {name}.primitive={prim}; "
                              f"{name}.goal must be one of {', '.join(_GOALS[prim])}")
        if goal == "none" and k < len(sc.then):
            raise ConfigError(f"{name}.goal=none: a leg without a goal never ends, so it must "
                              f"be the mission's last")
        out.append((navigation.PRIMITIVES[prim], float(direction), float(level), str(goal),
                    float(travel)))
    return out


def _effective(cfg: DictConfig, name: str):
    """``cluster_size`` or ``duration_s``: the top-level value, else the scenario's."""
    return cfg.scenario[name] if cfg[name] is None else cfg[name]


def _substeps(sim) -> int:
    """Robot substeps per servo step: robot_hz / servo_hz, rounded (at least one)."""
    return max(1, int(round(sim.robot_hz / sim.servo_hz)))


def compose(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """The composed, type-checked and validated config of ``conf/config.yaml`` with Hydra
    overrides; a bad override raises :class:`ConfigError`."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = typed(hydra_compose(config_name="config", overrides=list(overrides)))
    except Exception as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1" or isinstance(err, ConfigError):
            raise
        raise explain(err) from err
    validate(cfg)
    return cfg


def known_keys() -> list[str]:
    """Every dotted key of the schema."""
    return [key for key, _ in _schema_fields()]


OVERRIDE_FORMS = ("write key=value, a comma list (key=a,b) or a range "
                  "(key='range(0,1,0.1)'), with no empty items")


def explain(err: Exception) -> ConfigError:
    """A Hydra or OmegaConf error as one :class:`ConfigError` line for the user."""
    from hydra.errors import (
        ConfigCompositionException,
        MissingConfigException,
        OverrideParseException,
    )
    from omegaconf.errors import ConfigKeyError, ValidationError

    msg = str(err)
    if isinstance(err, MissingConfigException) and (
            m := re.search(r"Could not find '(\w+)/([^']*)'", msg)):
        group, choice = m.groups()
        known = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
        return ConfigError(f"{group}={choice}: no such {group}; known: {', '.join(known)}")
    if isinstance(err, ConfigCompositionException | ConfigKeyError) and (
            m := re.search(r"(?:override|Key) '([^']+)'", msg)):
        key = m.group(1)
        near = difflib.get_close_matches(key, known_keys(), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]}?" if near else "; see conf/ for the keys"
        return ConfigError(f"{key}: no such key{hint}")
    if isinstance(err, ValidationError) and (m := re.search(r"full_key: (\S+)", msg)):
        value = re.search(r"Value '(.*)' of type", msg)
        kind = re.search(r"converted to (\w+)", msg)
        kind = {"Float": "a number", "Integer": "a whole number", "Boolean": "true or false"
                }.get(kind.group(1) if kind else "", "another type")
        return ConfigError(f"{m.group(1)}={value.group(1) if value else '?'!r}: not a valid "
                           f"value; {m.group(1)} takes {kind}")
    if isinstance(err, OverrideParseException):
        return ConfigError(f"{msg.splitlines()[0]}: {OVERRIDE_FORMS}")
    return ConfigError(msg.splitlines()[0] if msg else type(err).__name__)


def typed(cfg: DictConfig) -> DictConfig:
    """Merge ``cfg`` into the structured schema, which checks every key and type."""
    schema = OmegaConf.structured(Config)
    known = {k: cfg[k] for k in cfg if k in schema}
    return OmegaConf.merge(schema, known)


# ---------------------------------------------------------------------------------------------
# Fields from conf/field/: checked and reduced to a plain spec (a JSON string, the cache key).

_BUMP_KEYS, _RIDGE_KEYS = {"amp", "x", "y", "sigma"}, {"amp", "x", "y", "sigma_along",
                                                      "sigma_across", "angle_deg"}


def _number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key}={value!r}: not a finite number; {key} must be one")
    return float(value)


def _positive(key: str, value) -> float:
    if _number(key, value) <= 0:
        raise ConfigError(f"{key}={value!r}: not allowed; {key} must be > 0")
    return float(value)


def _components(fc) -> list[field.Gaussian]:
    comps = OmegaConf.to_container(fc.components)
    if not 1 <= len(comps) <= field.MAX_COMPONENTS:
        raise ConfigError(f"field.components: {len(comps)} components; a gaussians field has "
                          f"1 to {field.MAX_COMPONENTS}")
    out = []
    for i, c in enumerate(comps):
        key = f"field.components[{i}]"
        if not isinstance(c, dict) or set(c) not in (_BUMP_KEYS, _RIDGE_KEYS):
            raise ConfigError(
                f"{key}={c!r}: not a component; write {{{', '.join(sorted(_BUMP_KEYS))}}} (a "
                f"bump) or {{{', '.join(sorted(_RIDGE_KEYS))}}} (a ridge)")
        amp, x, y = (_number(f"{key}.{k}", c[k]) for k in ("amp", "x", "y"))
        if "sigma" in c:
            sa = sc = _positive(f"{key}.sigma", c["sigma"])
            angle = 0.0
        else:
            sa, sc = (_positive(f"{key}.{k}", c[k]) for k in ("sigma_along", "sigma_across"))
            angle = math.radians(_number(f"{key}.angle_deg", c["angle_deg"]))
        out.append(field.Gaussian(amp, x, y, sa, sc, angle))
    return out


def _polyline(key: str, points) -> list[list[float]]:
    pts = OmegaConf.to_container(points) if not isinstance(points, list) else points
    if not isinstance(pts, list) or not all(
            isinstance(q, list | tuple) and len(q) == 2 for q in pts):
        raise ConfigError(f"{key}={pts!r}: not a polyline; write [[x0, y0], [x1, y1], ...] [m]")
    if not 2 <= len(pts) <= field.MAX_POLYLINE:
        raise ConfigError(f"{key}: {len(pts)} points; a polyline centerline has 2 to "
                          f"{field.MAX_POLYLINE} points")
    pts = [[_number(f"{key}[{i}]", a), _number(f"{key}[{i}]", b)] for i, (a, b) in enumerate(pts)]
    for i in range(1, len(pts)):
        if pts[i] == pts[i - 1]:
            raise ConfigError(f"{key}[{i}]={pts[i]}: repeats the point before it; consecutive "
                              f"points must differ")
    return pts


def _axis_in_mat(g: field.Gaussian, half_m: float) -> list[list[float]]:
    """The component's axis line clipped to the mat square: the centerline of a ridge."""
    c, d = np.array([g.x, g.y]), np.array([math.cos(g.angle), math.sin(g.angle)])
    with np.errstate(divide="ignore"):
        ends = np.sort(np.concatenate([(-half_m - c) / d, (half_m - c) / d]).reshape(2, 2),
                       axis=0)  # per axis the entry and exit parameter
    lo, hi = float(np.max(ends[0])), float(np.min(ends[1]))
    if not lo < hi:
        raise ConfigError(f"field.centerline_axis: component ({g.x:g}, {g.y:g}) has an axis "
                          f"that misses the mat; give field.centerline instead")
    return [list(map(float, c + lo * d)), list(map(float, c + hi * d))]


def resolve_image(path: str) -> Path:
    """An image path as given (absolute, or relative to the cwd), else in ``conf/field/``."""
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        return p
    return CONF_DIR / "field" / p


def read_image(path: str) -> np.ndarray:
    """A square 8- or 16-bit greyscale PNG as (n, n) grey in [0, 1] (row 0 at the top)."""
    from PIL import Image, UnidentifiedImageError

    where = resolve_image(path)
    try:
        with Image.open(where) as im:
            mode, size = im.mode, im.size
            data = np.asarray(im)
    except FileNotFoundError:
        raise ConfigError(f"field.image={path}: no such file (looked for {where}); give a "
                          f"greyscale PNG, absolute or relative to the cwd or conf/field/"
                          ) from None
    except (UnidentifiedImageError, OSError) as err:
        raise ConfigError(f"field.image={path}: not an image ({err}); give a greyscale "
                          f"PNG") from None
    full = {"L": 255.0, "I;16": 65535.0, "I;16B": 65535.0, "I": 65535.0}
    if mode not in full:
        raise ConfigError(f"field.image={path}: image mode {mode}, not greyscale; allowed: "
                          f"8- or 16-bit greyscale (modes L, I;16)")
    if size[0] != size[1] or not 2 <= size[0] <= field.MAX_IMAGE_PX:
        raise ConfigError(f"field.image={path}: {size[0]} x {size[1]} pixels; allowed: square, "
                          f"2 x 2 to {field.MAX_IMAGE_PX} x {field.MAX_IMAGE_PX}")
    return data.astype(np.float64) / full[mode]


def _field_spec(cfg: DictConfig) -> str:
    """The checked field of ``cfg`` as a JSON string (the cache key of its FieldParams).
    Raises :class:`ConfigError` naming the bad key."""
    fc = cfg.field
    if fc.kind == "paper":
        preset = cfg.scenario.field_preset if fc.preset is None else fc.preset
        return json.dumps({"kind": "paper", "preset": int(preset)})
    half = float(fc.half_size_m)
    spec: dict = {"kind": fc.kind, "half_size_m": half}
    if fc.kind == "gaussians":
        comps = _components(fc)
        slope = [_number(f"field.slope[{i}]", s) for i, s in enumerate(fc.slope)]
        if len(slope) != 2:
            raise ConfigError(f"field.slope={slope}: {len(slope)} numbers; write [dz/dx, dz/dy]")
        if fc.grey_min >= fc.grey_max:
            raise ConfigError(f"field.grey_min={fc.grey_min:g}: not below grey_max="
                              f"{fc.grey_max:g}; grey_min must be < grey_max")
        spec.update(components=[c._asdict() for c in comps], offset=float(fc.offset),
                    slope=slope, grey=[fc.grey_min, fc.grey_max, fc.grey_res])
        if (fc.centerline is None) == (fc.centerline_axis is None):
            raise ConfigError("field.centerline: a gaussians field needs one of "
                              "field.centerline (a polyline) or field.centerline_axis")
        if fc.centerline_axis is not None:
            if not 0 <= fc.centerline_axis < len(comps):
                raise ConfigError(f"field.centerline_axis={fc.centerline_axis}: no such "
                                  f"component; allowed: 0 to {len(comps) - 1}")
            spec["centerline"] = _axis_in_mat(comps[fc.centerline_axis], half)
    else:  # image
        if fc.image is None:
            raise ConfigError("field.image=null: an image field needs field.image (a PNG)")
        read_image(fc.image)  # checks it
        where = resolve_image(fc.image).resolve()
        spec.update(image=str(where), mtime=where.stat().st_mtime_ns)
        if fc.centerline is None:
            raise ConfigError("field.centerline=null: an image field needs field.centerline "
                              "(a polyline [[x0, y0], [x1, y1], ...] [m])")
    if "centerline" not in spec:
        spec["centerline"] = _polyline("field.centerline", fc.centerline)
    return json.dumps(spec, sort_keys=True)


@functools.lru_cache(maxsize=64)
def _field(spec: str) -> field.FieldParams:
    s = json.loads(spec)
    if s["kind"] == "paper":
        return field.paper_field(s["preset"])
    if s["kind"] == "gaussians":
        lo, hi, res = s["grey"]
        return field.make_gaussian_field(
            [field.Gaussian(**c) for c in s["components"]], s["centerline"], s["offset"],
            tuple(s["slope"]), s["half_size_m"], lo, hi, res)
    return field.make_image_field(read_image(s["image"]), s["centerline"], s["half_size_m"])


@functools.lru_cache(maxsize=256)
def _scenario(spec: str, direction: float, start_v: float, goal: str, items: tuple
              ) -> scenario.ScenarioParams:
    try:
        return scenario.build(_field(spec), direction, start_v, goal, **dict(items))
    except ValueError as err:
        raise ConfigError(f"scenario.start_v={start_v:g}, scenario.goal={goal}: {err}") from err


def build(cfg: DictConfig) -> tuple[Params, Static]:
    """Params (array leaves) and Static (shapes) of one composed config."""
    sc, nz, rb, ct, sim = cfg.scenario, cfg.noise, cfg.robot, cfg.controller, cfg.sim
    f32 = np.float32
    cluster_size, duration_s = _effective(cfg, "cluster_size"), _effective(cfg, "duration_s")
    spec = _field_spec(cfg)
    fp = _field(spec)
    mission = legs(sc)
    extra = dict(
        start_along_m=sc.start_along_m, start_lateral_m=sc.start_lateral_m,
        start_heading_rad=sc.start_heading_rad, formation_jitter_m=sc.formation_jitter_m,
        heading_jitter_rad=sc.heading_jitter_rad, goal_inset_m=sc.goal_inset_m,
        goal_radius_m=sc.goal_radius_m, hold_s=sc.hold_s, duration_s=float(duration_s),
        level_tol=sc.level_tol, primitive=navigation.PRIMITIVES[sc.primitive],
        level=float(sc.level), then=tuple(mission[1:]),
    )
    sp = _scenario(spec, float(sc.direction), float(sc.start_v), str(sc.goal),
                   tuple(sorted(extra.items())))
    noise = sensing.NoiseParams(
        sensor_sigma=f32(nz.sensor_sigma), banding_sigma=f32(nz.banding_sigma),
        banding_wavelength_min_m=f32(nz.banding_wavelength_min_m),
        banding_wavelength_max_m=f32(nz.banding_wavelength_max_m),
        quantize=f32(1.0 if nz.quantize else 0.0),
        tracking_sigma=np.array([nz.tracking_sigma_x_m, nz.tracking_sigma_y_m,
                                 nz.tracking_sigma_theta_rad], f32),
        dropout_prob=f32(nz.dropout_prob), latency_s=f32(nz.latency_s),
        latency_jitter_s=f32(nz.latency_jitter_s),
    )
    robot = omnidrive.RobotParams(**{k: f32(rb[k]) for k in omnidrive.RobotParams._fields})
    from_scenario = {"direction": f32(sc.direction), "level": f32(sc.level),
                     "primitive": f32(navigation.PRIMITIVES[sc.primitive]),
                     "smooth_tau": f32(0.0)}  # exact; only jaxnav.tune smooths
    nav = navigation.NavParams(**from_scenario, **{
        k: f32(ct[k]) for k in navigation.NavParams._fields if k not in from_scenario})
    gains = cluster.ClusterGains(f32(ct.k_d), f32(ct.k_beta), f32(ct.k_phi))
    params = Params(fp, noise, robot, nav, gains, f32(cluster_size), sp)
    static = Static(
        n_steps=int(round(float(duration_s) * sim.servo_hz)), servo_hz=float(sim.servo_hz),
        substeps=_substeps(sim),
        link_slots=int(math.ceil(sim.max_latency_s * sim.servo_hz)) + 1,
        n_band_modes=int(sim.n_band_modes), formation=str(sc.formation),
        plane_laws=any(leg[0] != navigation.FEATURE for leg in mission),
    )
    return params, static


def paper_params(n: int, noise: str = "none", overrides: list[str] | tuple[str, ...] = ()
                 ) -> tuple[Params, Static]:
    """Params of the paper's experiment ``n`` (1..4) with a noise preset (``none``, ``paper``,
    ``harsh``) and further Hydra overrides."""
    return build(compose([f"scenario=exp{n}", f"noise={noise}", *overrides]))
