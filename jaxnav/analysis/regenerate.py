"""Regenerate every documented table and figure: each script that owns a generated block of
the README or a docs page, one after the other.

``python -m analysis.regenerate [--list] [SCRIPT ...]``

The scripts are found in the pages themselves: each ``<!-- SCRIPT:KEY -->`` block names the
module ``jaxnav.analysis.SCRIPT`` that rewrites it (``jaxnav.analysis.blocks``). Each runs as
``python -m jaxnav.analysis.SCRIPT`` in a process of its own, with its default output
directory under ``runs/``, so a script whose runs finished before only rewrites its blocks;
delete its directory to measure anew. ``--list`` names the scripts and their pages and runs
nothing; ``SCRIPT ...`` runs only those. The whole set runs for hours on a 2-core CPU (the
tuning, calibration, sensitivity and learned-controller studies); each page says how long
its own runs take.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from jaxnav import cli
from jaxnav.analysis import blocks


def pages() -> list[Path]:
    """The pages that may hold generated blocks: the README and every page of ``docs/``."""
    return [blocks.ROOT / "README.md", *sorted(blocks.DOCS.glob("*.md"))]


def owners() -> dict[str, list[str]]:
    """Each script that owns a block, with the pages its blocks are on, by script name."""
    found: dict[str, list[str]] = {}
    for page in pages():
        for slash, script, _ in blocks.MARKER.findall(page.read_text()):
            names = found.setdefault(script, [])
            if not slash and page.name not in names:
                names.append(page.name)
    return dict(sorted(found.items()))


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.regenerate``: run the scripts, or list them.

    Args:
        argv: the command line's arguments (default ``sys.argv[1:]``).

    Raises:
        SystemExit: with status 2 for a script that owns no block, with the failed
            script's status if one fails (the scripts after it do not run).
    """
    ap = cli.ArgumentParser(prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="name the scripts, run nothing")
    ap.add_argument("scripts", nargs="*", metavar="SCRIPT", help="run only these")
    args = ap.parse_args(argv)
    known = owners()
    if unknown := [s for s in args.scripts if s not in known]:
        ap.error(f"{', '.join(unknown)}: no such script; known: {', '.join(known)}")
    chosen = args.scripts or list(known)
    for script in chosen:
        if args.list:
            print(f"{script}: {', '.join(known[script])}")
            continue
        print(f"python -m jaxnav.analysis.{script}", file=sys.stderr, flush=True)
        done = subprocess.run([sys.executable, "-m", f"jaxnav.analysis.{script}"])
        if done.returncode != 0:
            print(f"{__spec__.name}: error: {script} failed", file=sys.stderr)
            raise SystemExit(done.returncode)


if __name__ == "__main__":
    main()
