"""Shard coordination: which shards of a sweep are running, and where.

A sweep cut into ``shards=N`` runs each shard's contiguous slice of rows
(:func:`jaxnav.engine.rundir.shard_rows`) as a job of its own, on this host or on others,
all writing into one shared run directory. While shard I runs, ``shards/I/running.yaml``
names its host and process (:func:`running`); a launcher that stopped early waits for the
shards still running on this host and learns which may still run elsewhere
(:func:`running_elsewhere`), before it says what is missing.
"""

from __future__ import annotations

import contextlib
import os
import platform
import time
from pathlib import Path

import yaml

from jaxnav.engine.rundir import log_dir, write_atomic


@contextlib.contextmanager
def running(shard_dir: Path):
    """While a shard runs, ``shards/I/running.yaml`` names its host and process, so that a
    launcher that stopped early can wait for the shards still running on this host."""
    marker = shard_dir / "running.yaml"
    write_atomic(marker, yaml.safe_dump({"host": platform.node(), "pid": os.getpid()}))
    try:
        yield
    finally:
        marker.unlink(missing_ok=True)


def running_elsewhere(out: Path, shards: list[int], poll_s: float = 0.5) -> list[int]:
    """Wait while any of ``shards`` still runs on this host; return those that may still run
    on other hosts (their marker names another host, whose processes we cannot see). A
    marker left by a killed process (its pid is gone) counts as not running."""
    while True:
        here, elsewhere = [], []
        for i in shards:
            marker = log_dir(out, i) / "running.yaml"
            try:
                who = yaml.safe_load(marker.read_text())
            except (FileNotFoundError, yaml.YAMLError):
                continue
            if who["host"] != platform.node():
                elsewhere.append(i)
            elif _alive(int(who["pid"])):
                here.append(i)
        if not here:
            return elsewhere
        time.sleep(poll_s)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # no signal: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, as another user's
    return True
