"""From a clone, ``analysis`` is ``jaxnav.analysis``: ``python -m analysis.figures`` runs
``jaxnav.analysis.figures``, and ``import analysis.tables`` gives that module itself.

The wheel does not carry this package (a top-level ``analysis`` is a name other projects
use); installed, the spelling is ``python -m jaxnav.analysis.figures``.
"""

from jaxnav import _alias


def _real_name(fullname: str) -> str | None:
    return "jaxnav." + fullname if fullname.startswith("analysis.") else None


_alias.install("analysis", _real_name)
