"""Configuration: Hydra structured configs behind ``conf/``, and their conversion to Params.

``conf/`` holds the values (the paper's, or ours with a note where the paper gives none); the
dataclasses here give every key its type. :func:`compose` reads ``conf/`` with Hydra's compose
API and command-line style overrides; :func:`build` turns a composed config into the
:class:`jaxnav.rollout.Params` pytree and the :class:`jaxnav.rollout.Static` shape settings.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import inspect
import io
import json
import math
import os
import re
import textwrap
import tokenize
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from jaxnav.model import cluster, field, navigation, omnidrive, scenario, sensing
from jaxnav.model.rollout import Params, Static


def _data_dir(name: str) -> Path:
    """``conf/`` or ``sweeps/``: inside the package when it is installed from a wheel (which
    carries them there), else at the top of the repository it runs from."""
    package = Path(__file__).resolve().parents[1]  # jaxnav/
    return package / name if (package / name).is_dir() else package.parent / name


CONF_DIR = _data_dir("conf")
SWEEPS_DIR = _data_dir("sweeps")
# Whether jaxnav runs from a source tree (a clone), not from an installed wheel.
IN_SOURCE_TREE = CONF_DIR.parent == Path(__file__).resolve().parents[2]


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
    name: str = "exp4"  # the scenario's name, in figure titles
    field_preset: int = _param(4, Allowed(choices=(1, 2, 3, 4)))  # Table 9's row (field=paper)
    direction: float = _param(1.0, Allowed(choices=(-1.0, 1.0)))  # d: +1 ridge, -1 trench
    cluster_size: float = _param(0.5, POSITIVE)  # the paper's d_i setpoint [m]
    duration_s: float = _param(120.0, POSITIVE)  # trial length
    start_v: float = -0.4  # start: the centerline's parameter there (a polyline's: arc length)
    start_along_m: float = _param(0.2, NON_NEGATIVE)
    start_lateral_m: float = _param(0.25, NON_NEGATIVE)
    start_heading_rad: float = _param(0.785, NON_NEGATIVE)
    formation_jitter_m: float = _param(0.02, NON_NEGATIVE)
    heading_jitter_rad: float = _param(0.1, NON_NEGATIVE)
    formation: str = _param("five", Allowed(choices=("five", "triad")))
    primitive: str = _param("feature", Allowed(choices=("feature", "extremum", "contour")))
    level: float = 0.0  # contour: the level followed [scalar units]
    level_tol: float = _param(0.05, POSITIVE)  # contour: on the level within [scalar units]
    # A mission's later legs, each {primitive, goal[, direction][, level][, travel]}; see
    # jaxnav.scenario.
    then: list[Any] = dataclasses.field(default_factory=list)
    goal: str = _param("saddle", Allowed(choices=("saddle", "end", "extremum", "none")))
    goal_saddle: int = _param(1, AT_LEAST_1)  # goal=saddle: the n-th saddle along the travel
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
    sensor_sigma: float = _param(0.0, NON_NEGATIVE)  # per reading [scalar units]
    banding_sigma: float = _param(0.0, NON_NEGATIVE)  # print banding [scalar units]
    banding_wavelength_min_m: float = _param(0.02, POSITIVE)
    banding_wavelength_max_m: float = _param(0.2, POSITIVE)
    quantize: bool = False  # grey saturation and quantization (Table 10)
    tracking_sigma_x_m: float = _param(0.0, NON_NEGATIVE)
    tracking_sigma_y_m: float = _param(0.0, NON_NEGATIVE)
    tracking_sigma_theta_rad: float = _param(0.0, NON_NEGATIVE)
    dropout_prob: float = _param(0.0, PROBABILITY)  # a servo step's command is lost
    latency_s: float = _param(0.0, NON_NEGATIVE)
    latency_jitter_s: float = _param(0.0, NON_NEGATIVE)
    # Beyond the paper's list (its testbed has them; see jaxnav/sensing.py, omnidrive.py).
    footprint_m: float = _param(0.0, NON_NEGATIVE)
    tracking_delay_s: float = _param(0.0, NON_NEGATIVE)
    wheel_radius_sigma: float = _param(0.0, Allowed(0.0, 0.2))
    motor_gain_sigma: float = _param(0.0, Allowed(0.0, 0.5))
    slip_sigma: float = _param(0.0, Allowed(0.0, 0.5))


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
    v_x: float = _param(0.1, NON_NEGATIVE)  # AN speed, longitudinal (eq. 3) [m/s]
    v_y: float = _param(0.1, NON_NEGATIVE)  # AN speed, lateral (eq. 4) [m/s]
    omega_z: float = _param(0.3, NON_NEGATIVE)  # AN turn rate (eq. 5) [rad/s]
    margin: float = _param(0.0, NON_NEGATIVE)  # eqs. 6-7's margin [scalar units]
    s_off: float = _param(-1.0, Allowed(choices=(-1.0, 0.0)))  # s when the criterion fails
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
    max_tracking_delay_s: float = _param(0.5, NON_NEGATIVE)
    n_band_modes: int = _param(8, AT_LEAST_1)


@dataclasses.dataclass
class Config:
    scenario: ScenarioConfig = dataclasses.field(default_factory=ScenarioConfig)
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    seed: int = _param(0, Allowed(0, 2**32 - 1))  # trial k's key: fold_in(key(seed), k)
    # d_i setpoint [m]; null takes the scenario's
    cluster_size: float | None = _param(None, POSITIVE)
    duration_s: float | None = _param(None, POSITIVE)  # trial length; null: the scenario's
    trials: int = _param(1000, AT_LEAST_1)  # trials (initial conditions) per grid point
    chunk_size: int = _param(2048, AT_LEAST_1)  # trials per compiled batch
    record: int = _param(5, NON_NEGATIVE)  # trials per grid point whose trajectories are kept
    record_every: int = _param(1, AT_LEAST_1)  # keep every n-th servo step of those
    figures: bool = True  # draw figures/ when the sweep ends
    sweep: str | None = None  # a named sweep (sweeps/NAME.yaml) or a sweep file PATH.yaml
    resume: str | None = None  # a sweep's directory: run only its missing chunks
    shards: int = _param(1, AT_LEAST_1)  # jobs to split the rows into (hydra/launcher=...)
    shard: int | None = _param(None, NON_NEGATIVE)  # run only this shard, do not merge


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
    if nz.tracking_delay_s > sim.max_tracking_delay_s + 1e-9:
        raise ConfigError(
            f"noise.tracking_delay_s={nz.tracking_delay_s:g}: longer than the pose history "
            f"holds (sim.max_tracking_delay_s={sim.max_tracking_delay_s:g}); it must be <= "
            f"sim.max_tracking_delay_s (raise it to simulate longer delays)")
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
    overrides (``hydra.searchpath=[DIR, ...]`` adds the config groups of the user's
    directories); a bad override raises :class:`ConfigError`."""
    return compose_with_choices(overrides)[0]


def _raw_compose(overrides) -> DictConfig:
    """Hydra's composition of ``conf/config.yaml`` with ``overrides``, its ``hydra`` key
    kept; not typed, not checked."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides),
                             return_hydra_config=True)


def compose_with_choices(overrides: list[str] | tuple[str, ...] = ()
                         ) -> tuple[DictConfig, dict[str, str]]:
    """:func:`compose`, and the choice of each config group (``{"scenario": "exp4", ...}``)."""
    try:
        raw = _raw_compose(overrides)
        choices = {g: raw.hydra.runtime.choices.get(g) for g in GROUPS}
        for g, c in choices.items():
            if c is None:  # Hydra's list of choices ([a, b]): several files at once
                raise ConfigError(f"{g}={_given(g, overrides)}: a group takes one choice; "
                                  f"a comma list ({g}=a,b) makes a sweep axis")
        cfg = typed(raw)  # drops the hydra key
    except Exception as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1" or isinstance(err, ConfigError):
            raise
        raise explain(err, overrides) from err
    validate(cfg)
    return cfg, choices


GROUPS = ("scenario", "field", "noise", "robot", "controller")


def search_dirs(overrides: list[str] | tuple[str, ...]) -> list[Path]:
    """The user's config directories that the last ``hydra.searchpath=[...]`` override names
    (``file://`` or plain paths; ``pkg://`` entries are Hydra's alone), in order."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    given = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") == "hydra.searchpath"]
    if not given:
        return []
    try:
        value = OverridesParser.create().parse_override(given[-1]).value()
    except Exception as err:
        raise ConfigError(f"{given[-1]}: cannot parse it; write hydra.searchpath=[DIR, ...] "
                          f"(or --config-dir DIR)") from err
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{given[-1]}: not a list of directories; write "
                          f"hydra.searchpath=[DIR, ...] (or --config-dir DIR)")
    dirs = [Path(v.removeprefix("file://")) for v in value if not v.startswith("pkg://")]
    for d in dirs:
        if not d.is_dir():
            raise ConfigError(f"hydra.searchpath: {d}: no such directory; give directories "
                              f"that hold field/, scenario/, noise/, robot/, controller/ or "
                              f"sweeps/ files")
    return dirs


def group_choices(group: str, dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The choices of a config group: the shipped ``conf/GROUP/*.yaml`` and those of the
    user's directories ``dirs``, sorted."""
    return sorted({p.stem for d in [*dirs, CONF_DIR] for p in (d / group).glob("*.yaml")})


def schema_owner(key: str, schema=None) -> type:
    """The dataclass of ``schema`` (default :class:`Config`) that holds the dotted key's
    leaf."""
    owner = schema or Config
    for part in key.split(".")[:-1]:
        owner = next(f.default_factory for f in dataclasses.fields(owner) if f.name == part)
    return owner


@functools.cache
def schema_comments(schema: type) -> dict[str, str]:
    """The comments on each field of a dataclass's source: the comment lines right above it
    and the one at its end, joined."""
    src = textwrap.dedent(inspect.getsource(schema))
    lines = src.splitlines()
    notes = {tok.start[0]: tok.string.lstrip("#").strip()
             for tok in tokenize.generate_tokens(io.StringIO(src).readline)
             if tok.type == tokenize.COMMENT}
    own_line = {n for n in notes if lines[n - 1].lstrip().startswith("#")}
    out = {}
    for node in ast.parse(src).body[0].body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            above, n = [], node.lineno - 1
            while n in own_line:
                above.insert(0, notes[n])
                n -= 1
            ends = [notes[k] for k in range(node.lineno, node.end_lineno + 1)
                    if k in notes and k not in own_line]
            out[node.target.id] = " ".join(above + ends)
    return out


# Units read from a key's suffix, longest first (``omega_max_rad_s`` is rad/s, not s).
UNIT_SUFFIXES = {"_rad_s": "rad/s", "_m_s": "m/s", "_hz": "Hz", "_rad": "rad", "_deg": "deg",
                 "_m": "m", "_s": "s"}


def unit_of(key: str, note: str = "") -> str:
    """A key's unit: from its name's suffix (``latency_s``: s), else the last ``[unit]`` of
    its comment in the schema (``note``), else empty."""
    name = key.rsplit(".", 1)[-1]
    for suffix, unit in UNIT_SUFFIXES.items():
        if name.endswith(suffix):
            return unit
    found = re.findall(r"\[([^\[\],{}]{1,24})\]", note)  # one unit, not a list
    return found[-1] if found else ""


def value_label(key: str, value) -> str:
    """``key=value`` with the value's unit: ``cluster_size=0.5 m``."""
    owner = schema_owner(key) if key in known_keys() else None
    note = schema_comments(owner).get(key.rsplit(".", 1)[-1], "") if owner else ""
    unit = unit_of(key, note) if key in known_keys() else ""
    return f"{key}={value}{' ' + unit if unit and unit != 'scalar units' else ''}"


def known_keys() -> list[str]:
    """Every dotted key of the schema."""
    return [key for key, _ in _schema_fields()]


OVERRIDE_FORMS = ("write key=value, a comma list (key=a,b) or a range "
                  "(key='range(0,1,0.1)'), with no empty items")


def explain(err: Exception, overrides: list[str] | tuple[str, ...] = ()) -> ConfigError:
    """A Hydra or OmegaConf error as one :class:`ConfigError` line for the user, who gave
    ``overrides`` (their ``hydra.searchpath`` names the user's config directories)."""
    from hydra.errors import (
        ConfigCompositionException,
        MissingConfigException,
        OverrideParseException,
    )
    from omegaconf.errors import ConfigKeyError, ValidationError

    msg = str(err)
    dirs = search_dirs(overrides)
    if isinstance(err, MissingConfigException) and (
            m := re.search(r"Could not find '(\w+)/([^']*)'", msg)):
        group, choice = m.groups()
        known = group_choices(group, dirs)
        return ConfigError(f"{group}={choice}: no such {group}; known: {', '.join(known)}")
    if isinstance(err, ConfigCompositionException | ConfigKeyError) and (
            m := re.search(r"(?:override|Key) '([^']+)'", msg)):
        key = m.group(1)
        if key in known_keys() and key.split(".")[0] in GROUPS:
            return _key_of_other_choices(key, overrides, dirs)
        near = difflib.get_close_matches(key, known_keys(), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]}?" if near else "; see conf/ for the keys"
        return ConfigError(f"{key}: no such key{hint}")
    if isinstance(err, ValidationError) and (m := re.search(r"full_key: (\S+)", msg)):
        key = m.group(1)
        value = re.search(r"Value '(.*)' (?:of type|is not)", msg)
        value = value.group(1) if value else _given(key, overrides)
        kind = re.search(r"converted to (\w+)|not a valid (\w+)|not a (ListConfig)", msg)
        kind = {"Float": "a number", "float": "a number", "Integer": "a whole number",
                "int": "a whole number", "Boolean": "true or false", "bool": "true or false",
                "ListConfig": "a list [a, b, ...]"}.get(
            next((k for k in kind.groups() if k), "") if kind else "", "another type")
        return ConfigError(f"{key}={value!r}: not a valid value; {key} takes {kind}")
    if isinstance(err, OverrideParseException):
        return ConfigError(f"{msg.splitlines()[0]}: {OVERRIDE_FORMS}")
    line = msg.splitlines()[0] if msg else type(err).__name__
    # Hydra names no key when an override indexes into a list (scenario.then.x=1): name the
    # first override whose key is neither a schema key nor a group nor Hydra's.
    odd = [o for o in overrides if (k := o.split("=", 1)[0].lstrip("+~")) not in known_keys()
           and k not in GROUPS and not k.startswith("hydra")]
    if odd:
        return ConfigError(f"{odd[0]}: cannot apply it ({line}); a list key takes a whole "
                           f"list, key=[a, b]")
    return ConfigError(line)


def _given(key: str, overrides) -> str:
    """The value the last override of ``key`` gives, as written ("?" if none does)."""
    given = [o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0].lstrip("+~") == key]
    return given[-1] if given else "?"


def _key_of_other_choices(key: str, overrides, dirs) -> ConfigError:
    """A schema key that the chosen group file does not set (``field.components`` under
    ``field=paper``): which choices of that group set it (each composed, so that a file's
    own defaults count)."""
    group = key.split(".")[0]
    absent = object()
    having, kinds = [], set()
    for c in group_choices(group, dirs):
        raw = _raw_compose([*_searchpath(overrides), f"{group}={c}"])
        if OmegaConf.select(raw, key, default=absent) is not absent:
            having.append(c)
            kinds.add(str(raw.field.kind) if group == "field" else "")
    chosen = _given(group, overrides)
    chosen = f"{group}={_default_choice(group) if chosen == '?' else chosen}"
    if group == "field":
        chosen += f" (kind {_raw_compose([*_searchpath(overrides), chosen]).field.kind})"
        which = f"a key of field kind {' and '.join(sorted(kinds))}"
    else:
        which = "a key of other choices"
    if not having:
        return ConfigError(f"{key}: not a key of {chosen}, nor of any other {group}= choice")
    return ConfigError(f"{key}: not a key of {chosen}; {key} is {which} "
                       f"({group}={', '.join(having)}): choose one of those with {group}=NAME")


def _searchpath(overrides) -> list[str]:
    return [o for o in overrides if o.split("=", 1)[0].lstrip("+~") == "hydra.searchpath"][-1:]


def _default_choice(group: str) -> str:
    """The group's choice in ``conf/config.yaml``'s defaults list."""
    for entry in OmegaConf.load(CONF_DIR / "config.yaml").defaults:
        if isinstance(entry, Mapping) and group in entry:
            return str(entry[group])
    return "?"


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


# ScenarioParams fields no goal depends on: set after the (cached) goal computation, so that
# a fit or a design over start spreads does not rerun the critical-point finder.
_NOT_GOALS = ("start_along_m", "start_lateral_m", "start_heading_rad", "formation_jitter_m",
              "heading_jitter_rad", "goal_radius_m", "duration_s", "level_tol")


@functools.lru_cache(maxsize=256)
def _goals(spec: str, direction: float, start_v: float, goal: str, items: tuple
           ) -> scenario.ScenarioParams:
    try:
        return scenario.build(_field(spec), direction, start_v, goal, **dict(items),
                              **dict.fromkeys(_NOT_GOALS, 0.0))
    except ValueError as err:
        raise ConfigError(f"scenario.start_v={start_v:g}, scenario.goal={goal}: {err}") from err


def _scenario(spec: str, direction: float, start_v: float, goal: str, items: tuple
              ) -> scenario.ScenarioParams:
    given = dict(items)
    sp = _goals(spec, direction, start_v, goal,
                tuple((k, v) for k, v in items if k not in _NOT_GOALS))
    return sp._replace(**{k: np.float32(given[k]) for k in _NOT_GOALS})


# The noise keys beyond the paper's list; any of them above zero traces their code
# (rollout.Static.testbed).
TESTBED_EFFECTS = ("footprint_m", "tracking_delay_s", "wheel_radius_sigma", "motor_gain_sigma",
                   "slip_sigma")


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
        level=float(sc.level), then=tuple(mission[1:]), goal_saddle=int(sc.goal_saddle),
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
        **{k: f32(nz[k]) for k in TESTBED_EFFECTS},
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
        track_slots=int(math.floor(sim.max_tracking_delay_s * sim.servo_hz + 1e-9)) + 2,
        n_band_modes=int(sim.n_band_modes), formation=str(sc.formation),
        plane_laws=any(leg[0] != navigation.FEATURE for leg in mission),
        testbed=any(nz[k] > 0 for k in TESTBED_EFFECTS),
    )
    return params, static


def paper_params(n: int, noise: str = "none", overrides: list[str] | tuple[str, ...] = ()
                 ) -> tuple[Params, Static]:
    """Params of the paper's experiment ``n`` (1..4) with a noise preset (``none``, ``paper``,
    ``harsh``) and further Hydra overrides."""
    return build(compose([f"scenario=exp{n}", f"noise={noise}", *overrides]))
