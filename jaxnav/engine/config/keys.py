"""What the schema says about its keys: owners, comments, units and labels (for help texts,
reference pages and figure labels)."""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import io
import re
import textwrap
import tokenize
from typing import Any

from jaxnav.engine.config.schema import Config
from jaxnav.engine.config.validate import schema_fields


def schema_owner(key: str, schema: type | None = None) -> type:
    """The dataclass of ``schema`` (default ``Config``) that holds the dotted key's
    leaf.

    Args:
        key: a dotted key of the schema (``scenario.cluster_size``); each part but the last
            must name a nested dataclass field.
        schema: the root dataclass, or None for ``Config``.

    Returns:
        The dataclass that has the key's last part as a field (``schema`` itself for a
        top-level key).
    """
    owner: Any = schema or Config
    for part in key.split(".")[:-1]:
        owner = next(f.default_factory for f in dataclasses.fields(owner) if f.name == part)
    return owner


@functools.cache
def schema_comments(schema: type) -> dict[str, str]:
    """The comments on each field of a dataclass's source: the comment lines right above it
    and the one at its end, joined.

    Cached per dataclass.

    Args:
        schema: the dataclass (its source must be readable: ``inspect.getsource``).

    Returns:
        Field name -> its comments, joined with spaces ("" for a field without any).
    """
    src = textwrap.dedent(inspect.getsource(schema))
    lines = src.splitlines()
    notes = {
        tok.start[0]: tok.string.lstrip("#").strip()
        for tok in tokenize.generate_tokens(io.StringIO(src).readline)
        if tok.type == tokenize.COMMENT
    }
    own_line = {n for n in notes if lines[n - 1].lstrip().startswith("#")}
    out = {}
    (cls,) = ast.parse(src).body
    for node in cls.body if isinstance(cls, ast.ClassDef) else []:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            above: list[str] = []
            n = node.lineno - 1
            while n in own_line:
                above.insert(0, notes[n])
                n -= 1
            ends = [
                notes[k]
                for k in range(node.lineno, (node.end_lineno or node.lineno) + 1)
                if k in notes and k not in own_line
            ]
            out[node.target.id] = " ".join(above + ends)
    return out


# Units read from a key's suffix, longest first (``omega_max_rad_s`` is rad/s, not s).
UNIT_SUFFIXES = {
    "_rad_s": "rad/s",
    "_m_s": "m/s",
    "_hz": "Hz",
    "_rad": "rad",
    "_deg": "deg",
    "_m": "m",
    "_s": "s",
}


def unit_of(key: str, note: str = "") -> str:
    """A key's unit: from its name's suffix (``latency_s``: s), else the last ``[unit]`` of
    its comment in the schema (``note``), else empty.

    Args:
        key: the key, dotted or not (only its last part's suffix counts: ``UNIT_SUFFIXES``).
        note: its comment in the schema (``schema_comments``); a bracket holding a list
            (with a comma or braces) is no unit.

    Returns:
        The unit (``m``, ``rad/s``, ``scalar units``), or "".
    """
    name = key.rsplit(".", 1)[-1]
    for suffix, unit in UNIT_SUFFIXES.items():
        if name.endswith(suffix):
            return unit
    found = re.findall(r"\[([^\[\],{}]{1,24})\]", note)  # one unit, not a list
    return found[-1] if found else ""


def value_label(key: str, value: object) -> str:
    """``key=value`` with the value's unit: ``cluster_size=0.5 m``.

    A key the schema does not know, a key without a unit, and one in ``scalar units`` get
    no unit.

    Args:
        key: a dotted key of the schema.
        value: its value, shown as ``str`` shows it (a number, or text already formatted).

    Returns:
        ``key=value``, then a space and the unit if it has one.
    """
    owner = schema_owner(key) if key in known_keys() else None
    note = schema_comments(owner).get(key.rsplit(".", 1)[-1], "") if owner else ""
    unit = unit_of(key, note) if key in known_keys() else ""
    return f"{key}={value}{' ' + unit if unit and unit != 'scalar units' else ''}"


def known_keys() -> list[str]:
    """Every dotted key of the schema."""
    return [key for key, _ in schema_fields()]


def exact(value: float) -> str:
    """A number as an override's text that composes to exactly ``value``: Python's shortest
    repr of the float64, which reads back bit for bit (a value rounded to a few digits would
    run another model than the one a tuner or calibration validated).

    Args:
        value: the number (converted to a Python float first).

    Returns:
        Its ``repr`` as a float (``0.1``, ``2.0``).
    """
    return repr(float(value))
