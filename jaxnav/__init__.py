"""jaxnav: multirobot adaptive navigation (McDonald, Kitts & Neumann, IEEE Access 2019) in JAX.

The modules follow the paper's Fig. 1, field to robots:
``field`` -> ``sensing`` -> ``supervisor`` -> ``navigation`` -> ``cluster`` -> ``network``
-> ``omnidrive``; ``rollout`` is the time loop, ``metrics`` its online accumulators,
``scenario`` the start poses and goals, ``batch`` the vmapped batch, ``config`` the Hydra
configuration.
"""

from jaxnav import (
    batch,
    cluster,
    config,
    field,
    metrics,
    navigation,
    network,
    omnidrive,
    rollout,
    scenario,
    sensing,
    supervisor,
)
from jaxnav.batch import simulate, trial_keys
from jaxnav.config import paper_params
from jaxnav.rollout import Params, State, Static, init, step

__version__ = "0.1.0"


def run_sweep(overrides: list[str], **kwargs):
    """Run a sweep as ``python -m jaxnav.sweep`` does; see :func:`jaxnav.sweep.run_sweep`."""
    from jaxnav import sweep  # imported on use, so ``python -m jaxnav.sweep`` runs it fresh

    return sweep.run_sweep(overrides, **kwargs)

__all__ = [
    "Params", "State", "Static", "batch", "cluster", "config", "field", "init", "metrics",
    "navigation", "network", "omnidrive", "paper_params", "rollout", "scenario", "sensing",
    "run_sweep", "simulate", "step", "supervisor", "trial_keys",
]
