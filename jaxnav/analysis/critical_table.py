"""The table of the shipped fields' critical points (``jaxnav/model/field/critical_points.json``).

``python -m analysis.critical_table`` runs the critical-point finder on every shipped field
(the paper's four experiments and every ``conf/field/`` file) and writes the table that
``jaxnav.field.critical_points`` reads before it searches, so that a sweep of a shipped
scenario does not compile the finder's program before its first trial. Rerun it when a
shipped field or the finder changes; ``tests/test_field.py`` recomputes every entry and fails
where the table is stale.
"""

from __future__ import annotations

import argparse
import json

from jaxnav.engine import config
from jaxnav.engine.config import fields
from jaxnav.model import field
from jaxnav.model.field import _critical


def shipped_fields() -> dict[str, field.FieldParams]:
    """Every shipped field by name: ``exp1``..``exp4`` (the paper's, ``field=paper``) and
    each file of ``conf/field/`` of another kind."""
    out = {f"exp{n}": field.paper_field(n) for n in field.PAPER_TABLE}
    for name in config.group_choices("field"):
        cfg = config.compose([f"field={name}"])
        if cfg.field.kind != "paper":
            out[name] = fields.from_spec(fields.field_spec(cfg))
    return out


def table() -> dict[str, dict]:
    """The table's entries: the finder's result for each shipped field, by its key."""
    return {
        _critical.table_key(p, **_critical.FINDER): _critical.to_json(field.find_critical_points(p))
        for p in shipped_fields().values()
    }


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.critical_table``: write ``table()`` to
    ``jaxnav/model/field/critical_points.json`` (``_critical.TABLE``) and print how many
    fields it holds.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``); it takes none but ``--help``.
    """
    argparse.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__).parse_args(argv)
    entries = table()
    _critical.TABLE.write_text(json.dumps(entries, indent=1, sort_keys=True) + "\n")
    print(f"{len(entries)} fields in {_critical.TABLE}")


if __name__ == "__main__":
    main()
