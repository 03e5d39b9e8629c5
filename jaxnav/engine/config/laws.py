"""A user's control law by name: ``MODULE:NAME``, imported from the working directory or
``PYTHONPATH``, made a :class:`jaxnav.controller.Controller` (``controller.law`` of a
controller file; the config path that reads it is still to come)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from jaxnav.engine.config.schema import ConfigError
from jaxnav.model import controller


def load(spec: str, key: str = "controller.law") -> controller.Controller:
    """The law ``spec`` = ``MODULE:NAME`` (NAME may be dotted: ``mylaws:Laws.pi``), with the
    working directory first on the import path; :class:`ConfigError` in one line when it
    is not of that form, its module does not import (the module and Python's error), it
    has no such name, or the name is neither a function nor an object with ``init`` and
    ``step``."""
    module_name, sep, name = str(spec).partition(":")
    if not sep or not module_name or not name:
        raise ConfigError(f"{key}={spec}: not allowed; a law is MODULE:NAME, e.g. mylaws:pi")
    cwd = str(Path.cwd())
    if cwd not in sys.path:
        sys.path.insert(0, cwd)
    try:
        obj = importlib.import_module(module_name)
    except Exception as e:  # any error of the user's module, as one line
        raise ConfigError(
            f"{key}={spec}: module {module_name} does not import: {controller.one_line(e)}"
        ) from None
    for part in name.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"{key}={spec}: module {module_name} has no {name}")
        obj = getattr(obj, part)
    try:
        return controller.of(obj, spec)
    except TypeError as e:
        raise ConfigError(f"{key}={spec}: not a law: {e}") from None
