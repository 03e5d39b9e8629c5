"""Configuration: Hydra structured configs behind ``conf/``, and their conversion to Params.

``conf/`` holds the values (the paper's, or ours with a note where the paper gives none); the
dataclasses here give every key its type. :func:`compose` reads ``conf/`` with Hydra's compose
API and command-line style overrides; :func:`build` turns a composed config into the
:class:`jaxnav.rollout.Params` pytree and the :class:`jaxnav.rollout.Static` shape settings.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from jaxnav import cluster, field, navigation, omnidrive, scenario, sensing
from jaxnav.rollout import Params, Static

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


@dataclasses.dataclass
class ScenarioConfig:
    name: str = "exp4"
    field_preset: int = 4
    direction: float = 1.0
    cluster_size: float = 0.5
    duration_s: float = 120.0
    start_v: float = -0.4
    start_along_m: float = 0.2
    start_lateral_m: float = 0.25
    start_heading_rad: float = 0.785
    formation_jitter_m: float = 0.02
    heading_jitter_rad: float = 0.1
    goal: str = "saddle"
    goal_inset_m: float = 1.2
    goal_radius_m: float = 0.15
    hold_s: float = 5.0


@dataclasses.dataclass
class NoiseConfig:
    sensor_sigma: float = 0.0
    banding_sigma: float = 0.0
    banding_wavelength_min_m: float = 0.02
    banding_wavelength_max_m: float = 0.2
    quantize: bool = False
    tracking_sigma_x_m: float = 0.0
    tracking_sigma_y_m: float = 0.0
    tracking_sigma_theta_rad: float = 0.0
    dropout_prob: float = 0.0
    latency_s: float = 0.0
    latency_jitter_s: float = 0.0


@dataclasses.dataclass
class RobotConfig:
    wheel_radius_m: float = 0.024
    base_radius_m: float = 0.08
    alpha0_rad: float = 0.0
    body_radius_m: float = 0.1
    motor_tau_s: float = 0.05
    wheel_speed_max_rad_s: float = 16.7
    kp: float = 0.06
    ki: float = 1.2
    kd: float = 0.0
    counts_per_rev: float = 2400.0
    v_max_m_s: float = 0.3
    omega_max_rad_s: float = 2.0


@dataclasses.dataclass
class ControllerConfig:
    v_x: float = 0.1
    v_y: float = 0.1
    omega_z: float = 0.3
    margin: float = 0.0
    s_off: float = -1.0
    k_d: float = 1.0
    k_beta: float = 1.0
    k_phi: float = 1.0


@dataclasses.dataclass
class SimConfig:
    servo_hz: float = 10.0
    robot_hz: float = 100.0
    max_latency_s: float = 1.0
    n_band_modes: int = 8


@dataclasses.dataclass
class Config:
    scenario: ScenarioConfig = dataclasses.field(default_factory=ScenarioConfig)
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    seed: int = 0
    cluster_size: float | None = None
    duration_s: float | None = None
    trials: int = 1000
    chunk_size: int = 2048
    record: int = 5
    record_every: int = 1
    figures: bool = True
    sweep: str | None = None


def compose(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """The composed, type-checked config of ``conf/config.yaml`` with Hydra overrides."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=list(overrides))
    return typed(cfg)


def typed(cfg: DictConfig) -> DictConfig:
    """Merge ``cfg`` into the structured schema, which checks every key and type."""
    schema = OmegaConf.structured(Config)
    known = {k: cfg[k] for k in cfg if k in schema}
    return OmegaConf.merge(schema, known)


@functools.lru_cache(maxsize=64)
def _field(preset: int) -> field.FieldParams:
    return field.paper_field(preset)


@functools.lru_cache(maxsize=256)
def _scenario(preset: int, direction: float, start_v: float, goal: str, items: tuple
              ) -> scenario.ScenarioParams:
    return scenario.build(_field(preset), direction, start_v, goal, **dict(items))


def build(cfg: DictConfig) -> tuple[Params, Static]:
    """Params (array leaves) and Static (shapes) of one composed config."""
    sc, nz, rb, ct, sim = cfg.scenario, cfg.noise, cfg.robot, cfg.controller, cfg.sim
    f32 = np.float32
    cluster_size = sc.cluster_size if cfg.cluster_size is None else cfg.cluster_size
    duration_s = sc.duration_s if cfg.duration_s is None else cfg.duration_s
    fp = _field(int(sc.field_preset))
    extra = dict(
        start_along_m=sc.start_along_m, start_lateral_m=sc.start_lateral_m,
        start_heading_rad=sc.start_heading_rad, formation_jitter_m=sc.formation_jitter_m,
        heading_jitter_rad=sc.heading_jitter_rad, goal_inset_m=sc.goal_inset_m,
        goal_radius_m=sc.goal_radius_m, hold_s=sc.hold_s, duration_s=float(duration_s),
    )
    sp = _scenario(int(sc.field_preset), float(sc.direction), float(sc.start_v), str(sc.goal),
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
    nav = navigation.NavParams(v_x=f32(ct.v_x), v_y=f32(ct.v_y), omega_z=f32(ct.omega_z),
                               direction=f32(sc.direction), margin=f32(ct.margin),
                               s_off=f32(ct.s_off))
    gains = cluster.ClusterGains(f32(ct.k_d), f32(ct.k_beta), f32(ct.k_phi))
    params = Params(fp, noise, robot, nav, gains, f32(cluster_size), sp)
    static = Static(
        n_steps=int(round(float(duration_s) * sim.servo_hz)), servo_hz=float(sim.servo_hz),
        substeps=max(1, int(round(sim.robot_hz / sim.servo_hz))),
        link_slots=int(math.ceil(sim.max_latency_s * sim.servo_hz)) + 1,
        n_band_modes=int(sim.n_band_modes),
    )
    return params, static


def paper_params(n: int, noise: str = "none", overrides: list[str] | tuple[str, ...] = ()
                 ) -> tuple[Params, Static]:
    """Params of the paper's experiment ``n`` (1..4) with a noise preset (``none``, ``paper``,
    ``harsh``) and further Hydra overrides."""
    return build(compose([f"scenario=exp{n}", f"noise={noise}", *overrides]))
