"""Shard coordination: which shards of a sweep are running, and where.

A sweep cut into ``shards=N`` runs each shard's contiguous slice of rows
(``jaxnav.engine.rundir.shard_rows``) as a job of its own, on this host or on others,
all writing into one shared run directory. While shard I runs, ``shards/I/running.yaml``
names its host and process (``running``); a launcher that stopped early waits for the
shards still running on this host and learns which may still run elsewhere
(``running_elsewhere``), before it says what is missing.
"""

from __future__ import annotations

import contextlib
import os
import platform
import threading
import time
from pathlib import Path

import yaml

from jaxnav.engine.rundir import log, process_alive, running_shard, write_atomic


@contextlib.contextmanager
def running(shard_dir: Path, stamp: str):
    """While a shard runs, ``shards/I/running.yaml`` names its host and process and the
    sweep's stamp (``jaxnav.engine.rundir.stamp_of``), so that a launcher that stopped
    early can wait for the shards still running on this host, and a merge can name them.

    A context manager: the marker is written (atomically) on entry and removed on exit,
    however the block ends.

    Args:
        shard_dir: the shard's directory, ``shards/I/`` of the run directory
            (``jaxnav.engine.rundir.log_dir``).
        stamp: the sweep's stamp, which tells this sweep's markers from another's.
    """
    marker = shard_dir / "running.yaml"
    who = {"host": platform.node(), "pid": os.getpid(), "stamp": stamp}
    write_atomic(marker, yaml.safe_dump(who))
    try:
        yield
    finally:
        marker.unlink(missing_ok=True)


def running_elsewhere(out: Path, shards: list[int], poll_s: float = 0.5) -> list[int]:
    """Wait while any of ``shards`` still runs on this host; return those that may still run
    on other hosts (their marker names another host, whose processes we cannot see). A
    marker left by a killed process (its pid is gone) counts as not running.

    Args:
        out: the sweep's run directory.
        shards: the shard indices to look at.
        poll_s: seconds between looks at the markers [s].

    Returns:
        The shards of ``shards`` whose marker names another host, sorted.
    """
    while True:
        who = {i: w for i in shards if (w := running_shard(out, i))}
        here = [i for i, w in who.items() if w.startswith(f"{platform.node()} pid ")]
        if not here:
            return sorted(set(who) - set(here))
        time.sleep(poll_s)


# "HOST PID" of the process that launched this shard (set by jaxnav.engine.launch).
LAUNCHER_ENV = "JAXNAV_LAUNCHER"


def launcher_here() -> int | None:
    """The pid of the launcher of this process, if it runs on this host (else None)."""
    host, _, pid = os.environ.get(LAUNCHER_ENV, "").rpartition(" ")
    return int(pid) if host == platform.node() and pid.isdigit() else None


def stop_with_launcher(launcher_pid: int | None, poll_s: float = 1.0) -> None:
    """In a shard's process: end it (status 143, as a SIGTERM would) once the launcher
    process is gone, so that a killed launcher leaves no shards running on with nobody to
    merge them (their finished chunks stay).

    Returns at once; a daemon thread watches the launcher.

    Args:
        launcher_pid: the pid of the launcher process on this host (``launcher_here``);
            None: the shard was not launched from this host (a scheduler's node), and runs
            on.
        poll_s: seconds between looks at the launcher process [s].
    """
    if launcher_pid is None:
        return

    def watch():
        while process_alive(launcher_pid):
            time.sleep(poll_s)
        log.warning("sweep: the launcher (pid %d) is gone: this shard stops", launcher_pid)
        os._exit(143)

    threading.Thread(target=watch, daemon=True, name="jaxnav-launcher-watch").start()
