"""The calibration's settings: its keys (``calibrate.*``) and the metrics a target may name."""

from __future__ import annotations

import dataclasses

from jaxnav import cli
from jaxnav.analysis import paper
from jaxnav.engine import config
from jaxnav.engine.config import Allowed, ConfigError, param

CALIBRATE_YAML = config.CONF_DIR / "calibrate.yaml"
FORMATION = paper.FORMATION
# The per-trial metrics a target may name (results.parquet columns).
# t_reach_s: when the held visit of a point goal began (t_goal_s less the scenario's hold_s).
METRICS = ("tracking_rms_m", *(f"rms_{k}" for k in FORMATION), "t_reach_s", "t_acquire_s")
# The fewest sets an ABC posterior accepts (calibrate.abc_accept x calibrate.abc_samples).
MIN_ACCEPTED = 20
# Validation trials start here, past any fit's trial indices (fold_in keys: independent).
HELD_OUT_TRIAL0 = 1 << 20


@dataclasses.dataclass
class CalibrateConfig:
    """The calibration's keys (``calibrate.*`` on the command line; defaults in
    ``conf/calibrate.yaml``)."""

    params: list[str] = dataclasses.field(default_factory=list)
    targets: str = "paper"
    holdout: str | None = None
    base: list[str] = dataclasses.field(default_factory=lambda: ["noise=paper"])
    trials: int = param(32, config.AT_LEAST_1)
    generations: int = param(16, config.AT_LEAST_1)
    popsize: int | None = param(None, Allowed(4.0))
    sigma0: float = param(0.25, Allowed(0.0, 1.0, lo_open=True))
    seed: int = param(0, Allowed(0, 2**32 - 1))
    validation_trials: int = param(200, config.AT_LEAST_1)
    w_fail: float = param(1.0, config.NON_NEGATIVE)
    method: str = param("cmaes", Allowed(choices=("cmaes", "abc")))
    abc_samples: int = param(256, config.AT_LEAST_1)
    abc_accept: float = param(0.1, Allowed(0.0, 1.0, lo_open=True))
    chunk_size: int = param(2048, config.AT_LEAST_1)
    figures: bool = True
    # {group: {key: [lo, hi]}}: calibrate.ranges.noise.slip_sigma=[0,0.3] on the command line
    ranges: dict[str, dict[str, list[float]]] = dataclasses.field(default_factory=dict)

    def range_of(self) -> dict[str, list[float]]:
        """The ranges by dotted key (``noise.slip_sigma``)."""
        return {f"{g}.{k}": r for g, keys in self.ranges.items() for k, r in keys.items()}


def split_args(argv: list[str]) -> tuple[list[str], list[str], str | None]:
    """(overrides of the simulated model, ``calibrate.*`` dotlist, output directory) of a
    command line; ``params=``, ``targets=`` and ``holdout=`` need no prefix
    (``jaxnav.cli.split_tool_args``: ``ConfigError`` for an argument that is no override).

    Args:
        argv: the command line, Hydra's flags removed.

    Returns:
        the model's overrides, the calibration's own ``KEY=VALUE`` (prefix removed), and
        ``hydra.run.dir`` (None when not given).
    """
    return cli.split_tool_args(argv, "calibrate", ("params", "targets", "holdout"))


def compose_calibrate(dotlist: list[str]) -> CalibrateConfig:
    """``conf/calibrate.yaml`` over ``CalibrateConfig``, then ``dotlist``; every value
    checked (``ConfigError`` names a bad one).

    Args:
        dotlist: the calibration's own ``KEY=VALUE`` overrides (``split_args``' second).

    Returns:
        the calibration's settings.

    Raises:
        ConfigError: if a value is not allowed (``jaxnav.cli.tool_config``), if ``params``
            is empty or names a key twice, if a fitted key has no range (neither in
            ``calibrate.ranges`` nor a user's law's parameter), or if a range is not
            ``[lo, hi]`` with lo < hi, or if ``method=abc`` would accept fewer than
            ``MIN_ACCEPTED`` sets.
    """
    cc: CalibrateConfig = cli.tool_config(CalibrateConfig, CALIBRATE_YAML, dotlist, "calibrate")
    ranges = cc.range_of()
    cli.check_params(  # a law's parameter: its file's range (job)
        list(cc.params),
        ranges,
        "nothing to fit; name keys among " + ", ".join(ranges),
        lambda k: (
            f"no plausible range for it in calibrate.ranges; fit keys among "
            f"{', '.join(ranges)}, or give its range (calibrate.ranges.{k}=[lo,hi])"
        ),
    )
    for k, r in ranges.items():
        if len(r) != 2 or not r[0] < r[1]:
            raise ConfigError(f"calibrate.ranges.{k}={r}: not a range; write [lo, hi] with lo < hi")
    n_accepted = round(cc.abc_accept * cc.abc_samples)
    if cc.method == "abc" and n_accepted < MIN_ACCEPTED:
        # Fewer accepted sets make even a parameter that changes nothing look pinned: the
        # 5-95 % interval of k uniform draws spans about (k - 1) / (k + 1) of the range.
        raise ConfigError(
            f"calibrate.abc_accept={cc.abc_accept:g} x calibrate.abc_samples={cc.abc_samples}: "
            f"accepts {n_accepted} sets; a posterior needs at least {MIN_ACCEPTED} (raise either)"
        )
    return cc
