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
    sweep,
)
from jaxnav.batch import simulate, trial_keys
from jaxnav.config import paper_params
from jaxnav.rollout import Params, State, Static, init, step
from jaxnav.sweep import run_sweep

__version__ = "0.1.0"

__all__ = [
    "Params", "State", "Static", "batch", "cluster", "config", "field", "init", "metrics",
    "navigation", "network", "omnidrive", "paper_params", "rollout", "scenario", "sensing",
    "run_sweep", "simulate", "step", "supervisor", "sweep", "trial_keys",
]
