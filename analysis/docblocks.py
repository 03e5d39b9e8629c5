"""Generated blocks of the docs pages: the text between ``<!-- TOOL:KEY -->`` and
``<!-- /TOOL:KEY -->``, rewritten by the script ``analysis.TOOL`` that makes it."""

from __future__ import annotations

import re
from pathlib import Path


def replace_block(path: Path, tool: str, key: str, text: str) -> None:
    """Rewrite the block between the markers of ``tool:key`` in ``path`` (both must exist)."""
    src = path.read_text()
    pattern = re.compile(rf"(<!-- {tool}:{key} -->\n).*?(<!-- /{tool}:{key} -->)", re.S)
    if not pattern.search(src):
        raise SystemExit(f"{path}: no block <!-- {tool}:{key} --> to rewrite")
    path.write_text(pattern.sub(lambda m: m.group(1) + text + "\n" + m.group(2), src))
