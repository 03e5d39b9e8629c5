"""A user's control law (``controller.law``, ``controller.params``, ``controller.ranges`` of a
controller file): the law by name, ``MODULE:NAME``, imported from the working directory or
``PYTHONPATH`` and made a ``jaxnav.controller.Controller``; its parameters as arrays,
checked against what the file declares; the law checked on one trial's observation."""

from __future__ import annotations

import functools
import importlib
import inspect
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np
from omegaconf import OmegaConf

from jaxnav.engine.config.schema import ConfigError, plain
from jaxnav.model import controller

if TYPE_CHECKING:
    from omegaconf import DictConfig

ARRAY_FILES = (".npy", ".npz")
PARAMS = "controller.params."  # a law's parameter's key: controller.params.NAME


def is_param(key: str) -> bool:
    """Whether ``key`` is a user's law's parameter, ``controller.params.NAME``.

    Args:
        key: a dotted config key.

    Returns:
        True for ``controller.params.NAME`` (NAME without a dot).
    """
    return key.startswith(PARAMS) and key.count(".") == 2


def param_range(cfg: DictConfig, key: str, what: str) -> tuple[float, float]:
    """The range ``[lo, hi]`` that the controller file's ``controller.ranges`` gives the law's
    parameter ``key`` (``controller.params.NAME``), for ``what`` (a tool that searches it).

    Args:
        cfg: a composed config with a user's law.
        key: the parameter's key, ``controller.params.NAME``.
        what: the tool that searches the parameter, for the message (``the tuner``).

    Returns:
        (lo, hi) as floats.

    Raises:
        ConfigError: if the parameter is no scalar of the law's (not a number, or a
            boolean), or ``controller.ranges`` gives it no range.
    """
    name = key.removeprefix(PARAMS)
    value = cfg.controller.params.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(
            f"params={key}: not a number of controller.params (controller.law="
            f"{cfg.controller.law}); {what} takes a law's scalar parameters"
        )
    if name not in cfg.controller.ranges:
        raise ConfigError(
            f"params={key}: no controller.ranges.{name} in the controller file; {what} "
            f"searches a law's parameter in the range [lo, hi] the file gives it"
        )
    lo, hi = (float(x) for x in cfg.controller.ranges[name])
    return lo, hi


def load(spec: str, key: str = "controller.law") -> controller.Controller:
    """The law ``spec`` = ``MODULE:NAME`` (NAME may be dotted: ``mylaws:Laws.pi``), with the
    working directory on the import path (put first where it is not on it already).

    Args:
        spec: the law, ``MODULE:NAME``.
        key: the key that names it, for the message.

    Returns:
        The law as a ``jaxnav.controller.Controller`` (``controller.of``).

    Raises:
        ConfigError: in one line, when ``spec`` is not of that form, its module does not
            import (the module and Python's error), it has no such name, or the name is
            neither a function nor an object with ``init`` and ``step``.
    """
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


def import_root(spec: str) -> str | None:
    """The directory from which the law's module imports (the working directory a sweep ran
    in, for ``mylaws:pi``; the parent of its package for ``pkg.laws:pi`` and ``pkg:pi``), kept
    in a run directory so that its figures, tables and resumes import the law from anywhere.

    The module is imported (it must import).

    Args:
        spec: the law, ``MODULE:NAME``.

    Returns:
        The directory, or None for jaxnav's own laws and a module without a source file.
    """
    module_name = str(spec).partition(":")[0]
    if module_name.split(".")[0] == "jaxnav":
        return None
    source = inspect.getsourcefile(importlib.import_module(module_name))
    if not source:
        return None
    # pkg.laws is pkg/laws.py, one level below the root; pkg is pkg/__init__.py, one too
    depth = module_name.count(".") + (Path(source).name == "__init__.py")
    return str(Path(source).resolve().parents[depth])


def on_import_path(dirs: list[str]) -> None:
    """Put the directories ``dirs`` (``import_root``'s) on the import path, after the
    working directory.

    Args:
        dirs: the directories; one already on the path stays where it is.
    """
    for d in dirs:
        if d not in sys.path:
            sys.path.insert(1, d)


def source_bytes(spec: str) -> bytes:
    """The bytes of the source file of the law's module (for a run's identity: an edited
    law is another sweep).

    Args:
        spec: the law, ``MODULE:NAME`` (its module is imported).

    Returns:
        The file's bytes, or ``b""`` if the module has no source file that can be read.
    """
    module = importlib.import_module(str(spec).partition(":")[0])
    try:
        return Path(inspect.getsourcefile(module) or "").read_bytes()
    except (TypeError, OSError):
        return b""


def undeclared(name: str, choice: str, declared: list[str]) -> ConfigError:
    """A ``controller.params.NAME`` override that the controller file does not declare.

    Args:
        name: the parameter's NAME.
        choice: the controller file chosen (``controller=CHOICE``).
        declared: the parameters it declares.

    Returns:
        The error to raise, naming the parameter, the file and what it declares.
    """
    has = f"it declares {', '.join(declared)}" if declared else "it declares none"
    return ConfigError(
        f"controller.params.{name}: not a parameter of controller={choice}; {has} (a "
        f"controller file's params: lists the law's parameters)"
    )


def check_declared(cfg: DictConfig, choice: str, declared: list[str]) -> None:
    """Refuse a parameter in ``cfg.controller.params`` that the chosen file does not declare
    (added with ``+controller.params.NAME=``), and parameters without a law.

    Args:
        cfg: the composed config.
        choice: the controller file chosen (``controller=CHOICE``).
        declared: the parameters it declares (its ``params:``).

    Raises:
        ConfigError: if a parameter is not declared (``undeclared``), or parameters are
            given without ``controller.law``.
    """
    ct = cfg.controller
    for name in ct.params:
        if name not in declared:
            raise undeclared(name, choice, declared)
    if ct.law is None and len(ct.params):
        raise ConfigError(
            f"controller.params: given without controller.law (controller={choice}); "
            f"parameters are a law's of your own (law: MODULE:NAME)"
        )


def resolve_files(cfg: DictConfig, beside: Path) -> None:
    """Make each array file a parameter names (``.npy``, ``.npz``) an absolute path, a
    relative one taken beside the controller file (directory ``beside``).

    ``cfg`` is changed in place; ``~`` is expanded.

    Args:
        cfg: the composed config.
        beside: the controller file's directory.

    Raises:
        ConfigError: if a named array file does not exist.
    """
    for name, value in cfg.controller.params.items():
        if isinstance(value, str) and value.endswith(ARRAY_FILES):
            path = Path(value).expanduser()
            path = path if path.is_absolute() else beside / path
            if not path.is_file():
                raise ConfigError(
                    f"controller.params.{name}={value}: no such file (looked for {path})"
                )
            OmegaConf.update(cfg, f"controller.params.{name}", str(path.resolve()), merge=False)


def _number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _numbers(v: list) -> bool:
    """Whether a nested list is a non-empty rectangular array of finite numbers (a ragged
    one's elements are lists)."""
    a = np.array(v, dtype=object)
    return a.size > 0 and all(_number(x) for x in a.flat)


def validate(ct: DictConfig) -> None:
    """Each parameter a finite number, a rectangular list of them, or an array file; each
    range ``[lo, hi]`` of a declared scalar parameter, lo < hi, holding its value.

    Args:
        ct: the config's ``controller`` node (its ``params`` and ``ranges``).

    Raises:
        ConfigError: naming the first parameter that is none of those, or the first range
            that names no parameter, is not ``[lo, hi]`` with finite lo < hi, bounds a
            parameter that is not a number, or does not hold the parameter's value.
    """
    values = plain(ct.params)
    for name, v in values.items():
        if isinstance(v, str) and v.endswith(ARRAY_FILES):
            continue
        ok = _number(v) or (isinstance(v, list) and _numbers(v))
        if not ok:
            raise ConfigError(
                f"controller.params.{name}={v!r}: not allowed; a law's parameter is a finite "
                f"number, a list of them (an array), or a {' or '.join(ARRAY_FILES)} file"
            )
    ranges = plain(ct.ranges)
    for name, r in ranges.items():
        if name not in values:
            raise ConfigError(
                f"controller.ranges.{name}: no such parameter; the law's parameters are "
                f"{', '.join(values) or 'none'}"
            )
        if not (isinstance(r, list) and len(r) == 2 and all(map(_number, r)) and r[0] < r[1]):
            raise ConfigError(
                f"controller.ranges.{name}={r}: not a range; write [lo, hi] with finite lo < hi"
            )
        v = values[name]
        if not _number(v):
            raise ConfigError(
                f"controller.ranges.{name}: controller.params.{name} is not a number; a "
                f"range bounds a scalar parameter"
            )
        if not r[0] <= v <= r[1]:
            raise ConfigError(
                f"controller.params.{name}={v:g}: not allowed; controller.params.{name} must "
                f"be in [{r[0]:g}, {r[1]:g}] (controller.ranges.{name})"
            )


@functools.lru_cache(maxsize=64)
def _array_file(path: str, mtime_ns: int):
    if path.endswith(".npz"):
        with np.load(path) as held:
            return {k: np.asarray(held[k], np.float32) for k in held.files}
    return np.asarray(np.load(path), np.float32)


def arrays(ct: DictConfig) -> dict:
    """The law's parameters as float32 arrays by name (an ``.npz`` file: a dict of its
    arrays).

    Array files are cached by path and modification time (an edited file is read again).

    Args:
        ct: the config's ``controller`` node; its array files' paths absolute
            (``resolve_files``) or relative to the working directory.

    Returns:
        Name -> float32 array, or for an ``.npz`` file name -> {array name -> float32 array}.
    """
    out = {}
    for name, v in ct.params.items():
        if isinstance(v, str):
            out[name] = _array_file(v, Path(v).stat().st_mtime_ns)
        else:
            out[name] = np.asarray(plain(v), np.float32)
    return out


def checked(spec: str, params: Mapping, formation: str) -> controller.Controller:
    """The law ``spec``, checked (``jaxnav.controller.check``) on one trial's observation
    of the formation with ``params`` (each law, formation and set of parameter shapes once).

    Args:
        spec: the law, ``MODULE:NAME`` (``load``, whose ``ConfigError`` passes through).
        params: the law's parameters by name (``arrays``); only their shapes count.
        formation: the formation (``five`` or ``triad``).

    Returns:
        The law, loaded.

    Raises:
        ConfigError: in one line, if the check fails.
    """
    law = load(spec)
    shapes = jax.tree.map(lambda a: jax.ShapeDtypeStruct(np.shape(a), np.float32), dict(params))
    key = (law, formation, str(jax.tree.structure(shapes)), str(jax.tree.leaves(shapes)))
    if key not in _CHECKED:
        try:
            controller.check(law, shapes, controller.example_observation(formation))
        except ValueError as e:
            why = str(e).removeprefix(f"law {law.name}: ")
            raise ConfigError(f"controller.law={spec}: {why}") from None
        _CHECKED.add(key)
    return law


_CHECKED: set = set()  # the laws checked so far (a memo: a design builds thousands of points)
