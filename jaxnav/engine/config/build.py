"""From a composed configuration to the model's ``Params`` pytree and ``Static`` settings:
fields (``conf/field/``), goals, scenarios, and the paper's experiments."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from omegaconf import DictConfig

from jaxnav.engine.config import fields, laws
from jaxnav.engine.config.compose import compose
from jaxnav.engine.config.schema import ConfigError
from jaxnav.engine.config.validate import effective, legs, substeps
from jaxnav.model import cluster, navigation, omnidrive, scenario, sensing
from jaxnav.model.rollout import Params, Static

# ScenarioParams fields no goal depends on: set after the (cached) goal computation, so that
# a fit or a design over start spreads does not rerun the critical-point finder.
_NOT_GOALS = (
    "start_along_m",
    "start_lateral_m",
    "start_heading_rad",
    "formation_jitter_m",
    "heading_jitter_rad",
    *scenario.MIXED_START_FIELDS,
    "goal_radius_m",
    "duration_s",
    "level_tol",
)


@functools.lru_cache(maxsize=256)
def _goals(
    spec: str, direction: float, start_v: float, goal: str, items: tuple
) -> scenario.ScenarioParams:
    try:
        zeros: dict[str, Any] = dict.fromkeys(_NOT_GOALS, 0.0)
        return scenario.build(
            fields.from_spec(spec),
            direction,
            start_v,
            goal,
            **dict(items),
            **zeros,
        )
    except ValueError as err:
        raise ConfigError(f"scenario.start_v={start_v:g}, scenario.goal={goal}: {err}") from err


def _scenario(
    spec: str, direction: float, start_v: float, goal: str, items: tuple
) -> scenario.ScenarioParams:
    given = dict(items)
    sp = _goals(
        spec, direction, start_v, goal, tuple((k, v) for k, v in items if k not in _NOT_GOALS)
    )
    not_goals: dict[str, Any] = {k: np.float32(given[k]) for k in _NOT_GOALS}
    return sp._replace(**not_goals)


# The noise keys beyond the paper's list; any of them above zero traces their code
# (rollout.Static.testbed).
TESTBED_EFFECTS = (
    "footprint_m",
    "tracking_delay_s",
    "wheel_radius_sigma",
    "motor_gain_sigma",
    "slip_sigma",
    "sensor_gain_sigma",
    "sensor_offset_sigma",
)


def build(cfg: DictConfig) -> tuple[Params, Static]:
    """Params (array leaves) and Static (shapes) of one composed config.

    ``ConfigError`` passes through from building it: a scenario whose goal cannot be found
    (``scenario.start_v``, ``scenario.goal``), or a user's law that fails its check on one
    trial (``laws.checked``).

    Args:
        cfg: the composed, validated config (``compose``).

    Returns:
        (params, static): the ``jaxnav.model.rollout.Params`` pytree, float32 leaves, and
        the ``jaxnav.model.rollout.Static`` settings (steps, rates, buffer slots, formation,
        the law).
    """
    sc, nz, rb, ct, sim = cfg.scenario, cfg.noise, cfg.robot, cfg.controller, cfg.sim
    f32 = np.float32
    cluster_size, duration_s = effective(cfg, "cluster_size"), effective(cfg, "duration_s")
    spec = fields.field_spec(cfg)
    fp = fields.from_spec(spec)
    mission = legs(sc)
    extra = dict(
        start_along_m=sc.start_along_m,
        start_lateral_m=sc.start_lateral_m,
        start_heading_rad=sc.start_heading_rad,
        formation_jitter_m=sc.formation_jitter_m,
        heading_jitter_rad=sc.heading_jitter_rad,
        **{k: sc[k] for k in scenario.MIXED_START_FIELDS},
        goal_inset_m=sc.goal_inset_m,
        goal_radius_m=sc.goal_radius_m,
        hold_s=sc.hold_s,
        duration_s=float(duration_s),
        level_tol=sc.level_tol,
        primitive=navigation.PRIMITIVES[sc.primitive],
        level=float(sc.level),
        then=tuple(mission[1:]),
        goal_saddle=int(sc.goal_saddle),
    )
    sp = _scenario(
        spec, float(sc.direction), float(sc.start_v), str(sc.goal), tuple(sorted(extra.items()))
    )
    noise = sensing.NoiseParams(
        sensor_sigma=f32(nz.sensor_sigma),
        banding_sigma=f32(nz.banding_sigma),
        banding_wavelength_min_m=f32(nz.banding_wavelength_min_m),
        banding_wavelength_max_m=f32(nz.banding_wavelength_max_m),
        quantize=f32(1.0 if nz.quantize else 0.0),
        tracking_sigma=np.array(
            [nz.tracking_sigma_x_m, nz.tracking_sigma_y_m, nz.tracking_sigma_theta_rad], f32
        ),
        dropout_prob=f32(nz.dropout_prob),
        latency_s=f32(nz.latency_s),
        latency_jitter_s=f32(nz.latency_jitter_s),
        **{k: f32(nz[k]) for k in TESTBED_EFFECTS},
    )
    robot = omnidrive.RobotParams(**{k: f32(rb[k]) for k in omnidrive.RobotParams._fields})
    from_scenario = {
        "direction": f32(sc.direction),
        "level": f32(sc.level),
        "primitive": f32(navigation.PRIMITIVES[sc.primitive]),
        "smooth_tau": f32(0.0),
    }  # exact; only jaxnav.tune smooths
    nav = navigation.NavParams(
        **from_scenario,
        **{k: f32(ct[k]) for k in navigation.NavParams._fields if k not in from_scenario},
    )
    gains = cluster.ClusterGains(f32(ct.k_d), f32(ct.k_beta), f32(ct.k_phi))
    law, own = None, None
    if ct.law is not None:  # a law of the user's: its parameters, checked on one trial
        own = laws.arrays(ct)
        law = laws.checked(str(ct.law), own, str(sc.formation))
        own = {law.name: own}
    params = Params(fp, noise, robot, nav, gains, f32(cluster_size), sp, own)
    static = Static(
        n_steps=int(round(float(duration_s) * sim.servo_hz)),
        servo_hz=float(sim.servo_hz),
        substeps=substeps(sim),
        link_slots=int(math.ceil(sim.max_latency_s * sim.servo_hz)) + 1,
        track_slots=int(math.floor(sim.max_tracking_delay_s * sim.servo_hz + 1e-9)) + 2,
        n_band_modes=int(sim.n_band_modes),
        warm_search=sim.centerline_search == "warm",
        saturation=str(cfg.robot.saturation),
        metric_poses=str(sim.metric_poses),
        uplink=str(sim.uplink),
        stop_at_goal=bool(sc.stop_at_goal),
        mixed_starts=sc.start_off_prob > 0 or sc.start_misaligned_prob > 0,
        formation=str(sc.formation),
        plane_laws=any(leg[0] != navigation.FEATURE for leg in mission),
        testbed=any(nz[k] > 0 for k in TESTBED_EFFECTS),
        law=law,
    )
    return params, static


def paper_params(
    n: int, noise: str = "none", overrides: list[str] | tuple[str, ...] = ()
) -> tuple[Params, Static]:
    """Params of the paper's experiment ``n`` (1..4) with a noise preset (``none``, ``paper``,
    ``harsh``) and further Hydra overrides.

    Args:
        n: the experiment, 1 to 4 (``scenario=expN``).
        noise: the noise preset (``noise=NAME``): ``none``, ``paper`` or ``harsh``.
        overrides: further Hydra overrides, applied after those two.

    Returns:
        (params, static) of the composed config (``build``).
    """
    return build(compose([f"scenario=exp{n}", f"noise={noise}", *overrides]))
