"""jaxnav: multirobot adaptive navigation (McDonald, Kitts & Neumann, IEEE Access 2019) in JAX.

The package has three parts:

- ``jaxnav.model``: the paper's layers, field to robots, and the time step (pure JAX);
- ``jaxnav.engine``: configuration, batches, designs, summaries and launchers that run
  the model at scale;
- the commands at the top: ``sweep``, ``merge``, ``tune``, ``calibrate``, ``sensitivity``,
  ``bench``, with ``cli`` (what they share) and ``numpy_loop`` (the NumPy oracle).

Each module of the first two parts is also importable by its short name
(``jaxnav.field`` is ``jaxnav.model.field``, one module object), the paths the
documentation has always used. Every name here is imported when first used (PEP 562), so
``import jaxnav`` loads neither JAX nor the statistics libraries until something needs them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from jaxnav import _alias
from jaxnav._version import __version__ as __version__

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
# The short names' modules, and the functions and classes the package exports by name.
_MODULES = {n: f"jaxnav.{'model' if n in _MODEL else 'engine'}.{n}" for n in _MODEL + _ENGINE}
_NAMES = {
    "simulate": "jaxnav.engine.batch",
    "trial_keys": "jaxnav.engine.batch",
    "paper_params": "jaxnav.engine.config",
    "Action": "jaxnav.model.controller",
    "Observation": "jaxnav.model.controller",
    "Params": "jaxnav.model.rollout",
    "State": "jaxnav.model.rollout",
    "Static": "jaxnav.model.rollout",
    "init": "jaxnav.model.rollout",
    "step": "jaxnav.model.rollout",
    "run_sweep": "jaxnav.sweep",  # as python -m jaxnav.sweep runs it, figures included
}

if TYPE_CHECKING:  # the same names, explicitly, for editors and static tools
    from jaxnav.engine import batch as batch
    from jaxnav.engine import config as config
    from jaxnav.engine import design as design
    from jaxnav.engine import launch as launch
    from jaxnav.engine import population as population
    from jaxnav.engine import stats as stats
    from jaxnav.engine.batch import simulate as simulate
    from jaxnav.engine.batch import trial_keys as trial_keys
    from jaxnav.engine.config import paper_params as paper_params
    from jaxnav.model import angles as angles
    from jaxnav.model import cluster as cluster
    from jaxnav.model import controller as controller
    from jaxnav.model import field as field
    from jaxnav.model import lanes as lanes
    from jaxnav.model import metrics as metrics
    from jaxnav.model import navigation as navigation
    from jaxnav.model import network as network
    from jaxnav.model import omnidrive as omnidrive
    from jaxnav.model import randoms as randoms
    from jaxnav.model import rollout as rollout
    from jaxnav.model import scenario as scenario
    from jaxnav.model import sensing as sensing
    from jaxnav.model import smooth as smooth
    from jaxnav.model import supervisor as supervisor
    from jaxnav.model.controller import Action as Action
    from jaxnav.model.controller import Observation as Observation
    from jaxnav.model.rollout import Params as Params
    from jaxnav.model.rollout import State as State
    from jaxnav.model.rollout import Static as Static
    from jaxnav.model.rollout import init as init
    from jaxnav.model.rollout import step as step
    from jaxnav.sweep import run_sweep as run_sweep


def __getattr__(name: str):
    if name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    elif name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
    else:
        raise AttributeError(f"module 'jaxnav' has no attribute {name!r}")
    globals()[name] = value  # found once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULES, *_NAMES})


def _short_name(fullname: str) -> str | None:
    return _MODULES.get(fullname[7:]) if fullname.startswith("jaxnav.") else None


_alias.install("jaxnav", _short_name)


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
