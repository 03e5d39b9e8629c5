"""Generated blocks of the documentation pages.

A script that regenerates a page's numbers (``jaxnav/analysis/tuning_docs.py``,
``jaxnav/analysis/calibration_docs.py``, ``jaxnav/analysis/fidelity_docs.py``,
``jaxnav/analysis/sensitivity_docs.py``, ``jaxnav/analysis/own_controller_docs.py``,
``jaxnav/analysis/controllers_docs.py``, ``jaxnav/analysis/primitives_docs.py``,
``jaxnav/analysis/missions_docs.py``, ``jaxnav/analysis/fields_docs.py``) owns the text between
``<!-- SCRIPT:KEY -->`` and ``<!-- /SCRIPT:KEY -->`` on its page, SCRIPT its module's name,
and rewrites only that; the prose around the blocks is written by hand.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the clone: the pages are not in the wheel
DOCS = ROOT / "docs"
MARKER = re.compile(r"<!-- (/?)(\w+):(\w+) -->")  # groups: closing slash, script, key


def replace_block(path: Path, script: str, key: str, text: str) -> None:
    """Rewrite the block ``script:key`` of the page ``path`` with ``text`` (both markers must
    exist; everything outside them is kept as it is).

    Args:
        path: the Markdown page that holds the block.
        script: the owning script's module name, the ``SCRIPT`` of the markers
            (``tuning_docs``, ``fields_docs``, ...).
        key: the block's name on that page, the ``KEY`` of the markers.
        text: the block's new content, written between the opening marker's line and the
            closing marker (a newline is added after it).

    Raises:
        SystemExit: with status 1 and the message ``PATH: no block <!-- SCRIPT:KEY --> to
            rewrite`` when the page lacks the pair of markers (the page is left as it was).
    """
    src = path.read_text()
    pattern = re.compile(rf"(<!-- {script}:{key} -->\n).*?(<!-- /{script}:{key} -->)", re.S)
    if not pattern.search(src):
        raise SystemExit(f"{path}: no block <!-- {script}:{key} --> to rewrite")
    path.write_text(pattern.sub(lambda m: m.group(1) + text + "\n" + m.group(2), src))
