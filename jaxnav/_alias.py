"""One module under a second name, as one module object.

``import jaxnav.field`` is ``jaxnav.model.field`` (``jaxnav/__init__.py``) and, from a clone,
``import analysis.figures`` and ``python -m analysis.figures`` are ``jaxnav.analysis.figures``
(``analysis/__init__.py``, which the wheel does not carry).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence
    from types import ModuleType


class _Loader(importlib.abc.Loader):
    """Loads the alias as the real module: the import system returns what ``sys.modules``
    holds after ``exec_module``."""

    def __init__(self, real: str):
        self.real = real

    def exec_module(self, module) -> None:
        sys.modules[module.__name__] = importlib.import_module(self.real)

    def get_code(self, fullname: str):
        """The real module's code, which ``python -m alias`` runs as ``__main__``."""
        spec = importlib.util.find_spec(self.real)
        return spec.loader.get_code(self.real)


class Finder(importlib.abc.MetaPathFinder):
    """Finds ``fullname`` as the module ``real_name(fullname)`` (None: not an alias)."""

    def __init__(self, key: str, real_name: Callable[[str], str | None]):
        self.key, self.real_name = key, real_name

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None = None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        """The alias's spec, whose loader puts the real module in its place.

        Args:
            fullname: the dotted name being imported.
            path: the parent package's ``__path__`` (None for a top-level module); unused.
            target: the module being reloaded, if any; unused.

        Returns:
            A spec for ``fullname``, or None when it is no alias or its real module cannot
            be found (the other finders then look).
        """
        real = self.real_name(fullname)
        found = None if real is None else importlib.util.find_spec(real)
        if real is None or found is None:
            return None
        # The real file as origin: ``python -m alias`` sets sys.argv[0] to it.
        return importlib.machinery.ModuleSpec(fullname, _Loader(real), origin=found.origin)


def install(key: str, real_name: Callable[[str], str | None]) -> None:
    """Add the finder for one family of aliases once (``key`` names the family).

    Args:
        key: the family's name; a second call with the same key adds nothing.
        real_name: the real module's name for an alias, or None for any other name.
    """
    if not any(isinstance(f, Finder) and f.key == key for f in sys.meta_path):
        sys.meta_path.append(Finder(key, real_name))
