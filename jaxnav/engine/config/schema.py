"""The configuration schema: every key's type, default and allowed range, and the data
directories (``conf/``, ``sweeps/``) it is read from."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from pathlib import Path
from typing import Any

from jaxnav.model import field


def _data_dir(name: str) -> Path:
    """``conf/`` or ``sweeps/``: inside the package when it is installed from a wheel (which
    carries them there), else at the top of the repository it runs from."""
    package = Path(__file__).resolve().parents[2]  # jaxnav/
    return package / name if (package / name).is_dir() else package.parent / name


CONF_DIR = _data_dir("conf")
SWEEPS_DIR = _data_dir("sweeps")
# Whether jaxnav runs from a source tree (a clone), not from an installed wheel.
IN_SOURCE_TREE = CONF_DIR.parent == Path(__file__).resolve().parents[3]


def plain(node: Any, resolve: bool = False) -> Any:
    """A config node as plain Python (dicts, lists, values); anything else as it is.

    Args:
        node: an OmegaConf node, or a value already plain.
        resolve: whether to resolve interpolations (``${...}``) on the way.
    """
    from omegaconf import OmegaConf

    return OmegaConf.to_container(node, resolve=resolve) if OmegaConf.is_config(node) else node


def flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted keys: ``{"noise": {"latency_s": 0.1}}`` ->
    ``{"noise.latency_s": 0.1}``; lists and values are leaves.

    Args:
        tree: an OmegaConf node (resolved on the way) or plain nested dicts.
        prefix: put before every key (``"tune."``).

    Returns:
        Dotted key -> leaf value, in the tree's order.
    """
    out: dict[str, Any] = {}
    for k, v in plain(tree, resolve=True).items():
        if isinstance(v, dict) and v:
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def differing(a: dict[str, Any], b: dict[str, Any], ignore: Collection[str] = ()) -> list[str]:
    """The dotted keys whose values differ between two flat configs (``flat``), a key that
    one lacks among them; sorted.

    Args:
        a: the first config's dotted keys and values.
        b: the second's.
        ignore: top-level groups left out (``tracker``: how a run was kept).

    Returns:
        The keys, sorted.
    """
    return [
        k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k) and k.split(".")[0] not in ignore
    ]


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

    def admits(self, v: float | str) -> bool:
        """Whether the value is allowed: one of ``choices`` if there are any, else in the
        interval (each end open or closed as ``lo_open``, ``hi_open`` say).

        Args:
            v: the value (a number, or a string where ``choices`` are strings).

        Returns:
            True if ``v`` is allowed.
        """
        if self.choices or isinstance(v, str):
            return v in self.choices
        return (v > self.lo if self.lo_open else v >= self.lo) and (
            v < self.hi if self.hi_open else v <= self.hi
        )

    def __str__(self) -> str:
        if self.choices:
            return "one of " + ", ".join(str(c) for c in self.choices)

        def num(x):
            return str(int(x)) if float(x).is_integer() else f"{x:g}"

        if self.hi == math.inf:
            return f"{'>' if self.lo_open else '>='} {num(self.lo)}"
        return (
            f"in {'(' if self.lo_open else '['}{num(self.lo)}, {num(self.hi)}"
            f"{')' if self.hi_open else ']'}"
        )


def param(default: Any, allowed: Allowed | None = None) -> Any:
    """A schema field with a default and what it may be, kept in the field's metadata
    (``metadata["allowed"]``, which ``jaxnav.engine.config.validate.check_allowed`` reads).

    Args:
        default: the field's default value (immutable: a number, a string, None).
        allowed: what the value may be, or None for anything of the field's type.

    Returns:
        The ``dataclasses.field`` (typed ``Any``, as ``dataclasses.field`` is, so that it
        stands for the field's value in the class body).
    """
    return dataclasses.field(default=default, metadata={"allowed": allowed})


POSITIVE = Allowed(0.0, lo_open=True)
NON_NEGATIVE = Allowed(0.0)
PROBABILITY = Allowed(0.0, 1.0)
AT_LEAST_1 = Allowed(1.0)


@dataclasses.dataclass
class ScenarioConfig:
    name: str = "exp4"  # the scenario's name, in figure titles
    field_preset: int = param(4, Allowed(choices=(1, 2, 3, 4)))  # Table 9's row (field=paper)
    direction: float = param(1.0, Allowed(choices=(-1.0, 1.0)))  # d: +1 ridge, -1 trench
    cluster_size: float = param(0.5, POSITIVE)  # the paper's d_i setpoint [m]
    duration_s: float = param(120.0, POSITIVE)  # trial length
    start_v: float = -0.4  # start: the centerline's parameter there (a polyline's: arc length)
    start_along_m: float = param(0.2, NON_NEGATIVE)
    start_lateral_m: float = param(0.25, NON_NEGATIVE)
    start_heading_rad: float = param(0.785, NON_NEGATIVE)
    formation_jitter_m: float = param(0.02, NON_NEGATIVE)
    heading_jitter_rad: float = param(0.1, NON_NEGATIVE)
    # Mixed starts (Section IV: "on the feature, off the feature, aligned and misaligned"): a
    # share of the trials starts off the feature, robot 1 |offset| across it in the band
    # [min, max], either side; a share misaligned, the heading offset |.| in [min, max].
    start_off_prob: float = param(0.0, PROBABILITY)
    start_off_min_m: float = param(0.3, NON_NEGATIVE)
    start_off_max_m: float = param(0.6, NON_NEGATIVE)
    start_misaligned_prob: float = param(0.0, PROBABILITY)
    start_misaligned_min_rad: float = param(0.785, NON_NEGATIVE)
    start_misaligned_max_rad: float = param(1.571, NON_NEGATIVE)
    formation: str = param("five", Allowed(choices=("five", "triad")))
    primitive: str = param("feature", Allowed(choices=("feature", "extremum", "contour")))
    level: float = 0.0  # contour: the level followed [scalar units]
    level_tol: float = param(0.05, POSITIVE)  # contour: on the level within [scalar units]
    # A mission's later legs, each {primitive, goal[, direction][, level][, travel]}; see
    # jaxnav.scenario.
    then: list[Any] = dataclasses.field(default_factory=list)
    goal: str = param("saddle", Allowed(choices=("saddle", "end", "extremum", "none")))
    goal_saddle: int = param(1, AT_LEAST_1)  # goal=saddle: the n-th saddle along the travel
    goal_inset_m: float = param(1.2, NON_NEGATIVE)
    goal_radius_m: float = param(0.15, POSITIVE)
    hold_s: float = param(5.0, NON_NEGATIVE)
    # false: a trial runs on past a point goal (saddle, extremum) to duration_s, its metrics
    # sampled to the end (the paper's runs went on about the saddle, Fig. 16); true: it
    # stops there. A finish line (goal: end) ends a trial either way.
    stop_at_goal: bool = True


@dataclasses.dataclass
class FieldConfig:
    """The scalar field (``conf/field/``): the paper's (``kind: paper``), a sum of Gaussians
    (``gaussians``) or a greyscale image (``image``); see ``jaxnav.field``."""

    kind: str = param("paper", Allowed(choices=tuple(field.KINDS)))
    # paper: Table 9's row; null takes scenario.field_preset.
    preset: int | None = param(None, Allowed(choices=(1, 2, 3, 4)))
    half_size_m: float = param(2.5, POSITIVE)  # gaussians, image: half side of the mat [m]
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
    grey_min: float = param(0.0, PROBABILITY)  # gaussians: grey map (image: z = grey)
    grey_max: float = param(1.0, PROBABILITY)
    grey_res: float = param(0.0, NON_NEGATIVE)


@dataclasses.dataclass
class NoiseConfig:
    sensor_sigma: float = param(0.0, NON_NEGATIVE)  # per reading [scalar units]
    banding_sigma: float = param(0.0, NON_NEGATIVE)  # print banding [scalar units]
    banding_wavelength_min_m: float = param(0.02, POSITIVE)
    banding_wavelength_max_m: float = param(0.2, POSITIVE)
    quantize: bool = False  # grey saturation and quantization (Table 10)
    tracking_sigma_x_m: float = param(0.0, NON_NEGATIVE)
    tracking_sigma_y_m: float = param(0.0, NON_NEGATIVE)
    tracking_sigma_theta_rad: float = param(0.0, NON_NEGATIVE)
    dropout_prob: float = param(0.0, PROBABILITY)  # a servo step's command is lost
    latency_s: float = param(0.0, NON_NEGATIVE)
    latency_jitter_s: float = param(0.0, NON_NEGATIVE)
    # Beyond the paper's list (its testbed has them; see jaxnav/model/sensing.py, omnidrive.py).
    footprint_m: float = param(0.0, NON_NEGATIVE)
    tracking_delay_s: float = param(0.0, NON_NEGATIVE)
    wheel_radius_sigma: float = param(0.0, Allowed(0.0, 0.2))
    motor_gain_sigma: float = param(0.0, Allowed(0.0, 0.5))
    slip_sigma: float = param(0.0, Allowed(0.0, 0.5))
    sensor_gain_sigma: float = param(0.0, Allowed(0.0, 0.5))  # relative, per robot and trial
    sensor_offset_sigma: float = param(0.0, Allowed(0.0, 0.5))  # [grey], per robot and trial


@dataclasses.dataclass
class RobotConfig:
    wheel_radius_m: float = param(0.024, POSITIVE)
    base_radius_m: float = param(0.08, POSITIVE)
    alpha0_rad: float = 0.0
    body_radius_m: float = param(0.1, POSITIVE)
    motor_tau_s: float = param(0.05, POSITIVE)
    wheel_speed_max_rad_s: float = param(16.7, POSITIVE)
    kp: float = param(0.06, NON_NEGATIVE)
    ki: float = param(1.2, NON_NEGATIVE)
    kd: float = param(0.0, NON_NEGATIVE)
    counts_per_rev: float = param(2400.0, NON_NEGATIVE)
    v_max_m_s: float = param(0.3, POSITIVE)
    omega_max_rad_s: float = param(2.0, POSITIVE)
    # How a command beyond the limits is scaled (docs/paper.md): each robot's on its own, or
    # the whole cluster's by the one factor the fastest robot needs (the formation kept).
    saturation: str = param("per_robot", Allowed(choices=("per_robot", "formation")))


@dataclasses.dataclass
class ControllerConfig:
    # A law of your own (docs/own-controller.md): MODULE:NAME, imported from the working
    # directory or PYTHONPATH; null: the shipped laws, whose keys follow.
    law: str | None = None
    # The law's own parameters by name: a number, a list of numbers or a .npy/.npz file
    # (relative: beside the controller file).
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    # A parameter's range by name, lo and hi: where sweeps, designs and the tuner take it.
    ranges: dict[str, Any] = dataclasses.field(default_factory=dict)
    v_x: float = param(0.1, NON_NEGATIVE)  # AN speed, longitudinal (eq. 3) [m/s]
    v_y: float = param(0.1, NON_NEGATIVE)  # AN speed, lateral (eq. 4) [m/s]
    omega_z: float = param(0.3, NON_NEGATIVE)  # AN turn rate (eq. 5) [rad/s]
    margin: float = param(0.0, NON_NEGATIVE)  # eqs. 6-7's margin [scalar units]
    s_off: float = param(-1.0, Allowed(choices=(-1.0, 0.0)))  # s when the criterion fails
    k_d: float = param(1.0, NON_NEGATIVE)
    k_beta: float = param(1.0, NON_NEGATIVE)
    k_phi: float = param(1.0, NON_NEGATIVE)
    band: float = param(0.0, NON_NEGATIVE)
    filter_tau_s: float = param(0.0, NON_NEGATIVE)
    hysteresis: float = param(0.0, NON_NEGATIVE)
    dwell_s: float = param(0.0, NON_NEGATIVE)
    size_rate_m_s: float = param(0.0, NON_NEGATIVE)
    size_contrast: float = param(0.15, POSITIVE)
    size_min_m: float = param(0.3, POSITIVE)
    size_max_m: float = param(1.0, POSITIVE)


@dataclasses.dataclass
class SimConfig:
    servo_hz: float = param(10.0, POSITIVE)
    robot_hz: float = param(100.0, POSITIVE)
    max_latency_s: float = param(1.0, NON_NEGATIVE)
    max_tracking_delay_s: float = param(0.5, NON_NEGATIVE)
    n_band_modes: int = param(8, AT_LEAST_1)
    centerline_search: str = param("full", Allowed(choices=("full", "warm")))
    # The poses the metrics are measured from: the robots' true ones, or the tracking
    # system's (with its noise, as the paper's tables were measured).
    metric_poses: str = param("truth", Allowed(choices=("truth", "tracked")))
    # What travels from the robots to the workstation over the WiFi, late or lost like the
    # commands: nothing (the readings and poses at once), the readings, or readings and poses.
    uplink: str = param("none", Allowed(choices=("none", "readings", "readings_and_poses")))


@dataclasses.dataclass
class TrackerConfig:
    # Where a run is logged besides its directory (docs/runs.md): nowhere, or MLflow
    # (pip install "jaxnav[mlflow]"). How a run is kept, not what it computes.
    kind: str = param("none", Allowed(choices=("none", "mlflow")))
    # MLflow's tracking URI; null: a SQLite store in outputs/mlflow/ (no server).
    uri: str | None = None
    experiment: str = "jaxnav"  # the MLflow experiment the runs go to


@dataclasses.dataclass
class Config:
    scenario: ScenarioConfig = dataclasses.field(default_factory=ScenarioConfig)
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    tracker: TrackerConfig = dataclasses.field(default_factory=TrackerConfig)
    seed: int = param(0, Allowed(0, 2**32 - 1))  # trial k's key: fold_in(key(seed), k)
    # d_i setpoint [m]; null takes the scenario's
    cluster_size: float | None = param(None, POSITIVE)
    duration_s: float | None = param(None, POSITIVE)  # trial length; null: the scenario's
    trials: int = param(1000, AT_LEAST_1)  # trials (initial conditions) per grid point
    chunk_size: int = param(2048, AT_LEAST_1)  # trials per compiled batch
    record: int = param(5, NON_NEGATIVE)  # trials per grid point whose trajectories are kept
    record_every: int = param(1, AT_LEAST_1)  # keep every n-th servo step of those
    figures: bool = True  # draw figures/ when the sweep ends
    sweep: str | None = None  # a named sweep (sweeps/NAME.yaml) or a sweep file PATH.yaml
    resume: str | None = None  # a sweep's directory: run only its missing chunks
    shards: int = param(1, AT_LEAST_1)  # jobs to split the rows into (hydra/launcher=...)
    shard: int | None = param(None, NON_NEGATIVE)  # run only this shard, do not merge
