"""jaxnav: multirobot adaptive navigation (McDonald, Kitts & Neumann, IEEE Access 2019) in JAX.

The package has three parts:

- :mod:`jaxnav.model`: the paper's layers, field to robots, and the time step (pure JAX);
- :mod:`jaxnav.engine`: configuration, batches, designs, summaries and launchers that run
  the model at scale;
- the commands at the top: ``sweep``, ``merge``, ``tune``, ``calibrate``, ``sensitivity``,
  ``bench``, with ``cli`` (what they share) and ``numpy_loop`` (the NumPy oracle).

Each module of the first two parts is also importable by its short name
(``jaxnav.field`` is ``jaxnav.model.field``), the paths the documentation has always used.
"""

import importlib
import sys

from jaxnav._version import __version__ as __version__
from jaxnav.engine.batch import simulate, trial_keys
from jaxnav.engine.config import paper_params
from jaxnav.model.controller import Action, Observation
from jaxnav.model.rollout import Params, State, Static, init, step

_MODEL = (
    "angles",
    "cluster",
    "controller",
    "field",
    "lanes",
    "metrics",
    "navigation",
    "network",
    "omnidrive",
    "randoms",
    "rollout",
    "scenario",
    "sensing",
    "smooth",
    "supervisor",
)
_ENGINE = ("batch", "config", "design", "launch", "population", "stats")
# Short names for the modules of the two parts: ``import jaxnav.field`` and ``from jaxnav
# import field`` give the module itself, not a copy.
for _name in _MODEL + _ENGINE:
    _part = "model" if _name in _MODEL else "engine"
    sys.modules[f"{__name__}.{_name}"] = globals()[_name] = importlib.import_module(
        f"{__name__}.{_part}.{_name}"
    )


def run_sweep(overrides: list[str], **kwargs):
    """Run a sweep as ``python -m jaxnav.sweep`` does, figures included; see
    :func:`jaxnav.sweep.run_sweep`."""
    from jaxnav import sweep  # imported on use, so ``python -m jaxnav.sweep`` runs it fresh

    return sweep.run_sweep(overrides, **kwargs)


__all__ = [
    "Action",
    "Observation",
    "Params",
    "State",
    "Static",
    "batch",
    "cluster",
    "config",
    "controller",
    "field",
    "init",
    "metrics",
    "navigation",
    "network",
    "omnidrive",
    "paper_params",
    "rollout",
    "scenario",
    "sensing",
    "run_sweep",
    "simulate",
    "step",
    "supervisor",
    "trial_keys",
]
