"""Shards: one sweep split into jobs through Hydra's launchers (joblib, submitit_local), merged
into the rows of the same sweep run in one process; a failed shard is named and rerun alone."""

import logging
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml

from jaxnav import sweep
from jaxnav.engine import rundir
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import parse
from jaxnav.engine.rundir import require_shared_dir

# Three grid points of 20 trials: two shards of 30 rows, so shard 0 ends inside grid point 1.
# The paper's effects, so any difference in a trial's arithmetic would change its row.
SHARDED = [
    "scenario=exp1",
    "noise=paper",
    "cluster_size=0.5,0.6,0.7",
    "trials=20",
    "duration_s=6",
    "record=2",
    "figures=false",
    "chunk_size=32",  # the one-process run's chunks are the shards' (one program for both)
]
MERGED = ("results.parquet", "summary.csv", "trajectories.parquet")


def _read(path):
    return pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)


def _same_as(run, reference):
    for name in MERGED:
        pd.testing.assert_frame_equal(_read(run / name), _read(reference / name), check_exact=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("one-process")
    sweep.run_sweep(SHARDED, out_dir=out)
    return out


def _sweep(args, run, module="jaxnav.sweep"):
    cmd = [sys.executable, "-m", module, *args]
    if module == "jaxnav.sweep":
        cmd.append(f"hydra.run.dir={run}")
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def _pids(run):
    return {
        p.parent.name: yaml.safe_load(p.read_text())["pid"] for p in run.glob("**/provenance.yaml")
    }


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["joblib", "submitit_local"])
def test_shards_through_a_launcher_merge_to_the_one_process_rows(tmp_path, reference, launcher):
    run = tmp_path / "run"
    done = _sweep([*SHARDED, "shards=2", f"hydra/launcher={launcher}"], run)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == str(run / "summary.csv")
    assert f"launching shard(s) 0, 1 of 2 through hydra/launcher={launcher}" in done.stderr
    _same_as(run, reference)
    # Each shard ran in its own process and wrote its own rows.
    pids = _pids(run)
    assert set(pids) == {"run", "0", "1"} and len(set(pids.values())) == 3
    assert sorted(p.name for p in (run / "chunks").iterdir()) == [
        "rows_000000000_000000030.parquet",
        "rows_000000030_000000060.parquet",
    ]
    for i in ("0", "1"):
        assert "rows done" in (run / "shards" / i / "shard.log").read_text()


@pytest.mark.slow
def test_a_failed_shard_is_named_and_rerun_alone(tmp_path, reference):
    run = tmp_path / "run"
    args = [*SHARDED, "shards=2", "hydra/launcher=joblib"]
    # Shard 1 cannot write its rows: a directory stands where its chunk file goes.
    blocked = run / "chunks" / "rows_000000030_000000060.parquet"
    blocked.mkdir(parents=True)
    failed = _sweep(args, run)
    assert failed.returncode == 1, failed.stderr
    last = failed.stderr.strip().splitlines()[-1]
    assert (
        "1 of 2 shard(s) not finished: shard 1 lacks rows 30..59 (failed: IsADirectoryError" in last
    ), last
    assert f"resume={run}" in last
    assert "IsADirectoryError" in (run / "shards" / "1" / "shard.log").read_text()
    assert not (run / "results.parquet").exists()
    merge = _sweep([str(run)], run, module="jaxnav.merge")
    assert merge.returncode == 1 and "shard 1 lacks rows 30..59" in merge.stderr
    shard0 = (run / "chunks" / "rows_000000000_000000030.parquet").stat().st_mtime_ns

    again = _sweep(args, run)  # the same command again: only shard 1 runs (and fails)
    assert again.returncode == 1, again.stderr
    assert "launching shard(s) 1 of 2" in again.stderr
    blocked.rmdir()
    done = _sweep([f"resume={run}"], run)  # what the error message says to run
    assert done.returncode == 0, done.stderr
    assert "launching shard(s) 1 of 2 through hydra/launcher=joblib" in done.stderr
    assert (run / "chunks" / "rows_000000000_000000030.parquet").stat().st_mtime_ns == shard0
    _same_as(run, reference)
    merge = _sweep([str(run)], run, module="jaxnav.merge")
    assert merge.returncode == 0, merge.stderr
    assert merge.stdout == done.stdout  # the same summary, the same path


# Shards of several seconds each, so that one can be killed while the other still runs.
KILLABLE = [
    "scenario=exp1",
    "noise=paper",
    "cluster_size=0.5,0.6,0.7",
    "trials=400",
    "duration_s=120",
    "record=0",
    "figures=false",
]


def _launch_two_shards(launcher: str, run):
    """KILLABLE as two shards through ``hydra/launcher=LAUNCHER``, started in the background;
    returns once both shards run: (the command's process, the shards' running.yaml paths)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "jaxnav.sweep",
            *KILLABLE,
            "shards=2",
            f"hydra/launcher={launcher}",
            f"hydra.run.dir={run}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    markers = [run / "shards" / i / "running.yaml" for i in ("0", "1")]
    t0 = time.time()
    while not all(m.exists() for m in markers):  # both shards are running
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < 300
        time.sleep(0.05)
    return proc, markers


@pytest.mark.slow
def test_a_killed_job_is_waited_for_named_and_rerun(tmp_path):
    """submitit's launcher stops at the first job that dies; the command waits for the
    shard still running on this host, then names only the dead one."""
    run = tmp_path / "run"
    proc, markers = _launch_two_shards("submitit_local", run)
    os.kill(yaml.safe_load(markers[0].read_text())["pid"], signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 1, err
    last = err.strip().splitlines()[-1]
    assert (
        "1 of 2 shard(s) not finished: shard 0 lacks rows 0..599 (failed: "
        "hydra/launcher=submitit_local stopped" in last
    ), last
    assert "shard 1" not in last  # it was waited for, and finished
    assert not markers[1].exists() and markers[0].exists()  # the dead one's marker stays

    again = _sweep([f"resume={run}"], run)
    assert again.returncode == 0, again.stderr
    assert "launching shard(s) 0 of 2 through hydra/launcher=submitit_local" in again.stderr
    results = pd.read_parquet(run / "results.parquet")
    assert len(results) == 1200 and not results.diverged.any()


def test_shards_stop_when_their_launcher_is_killed(tmp_path):
    """The joblib launcher's workers once ran on with parent 1 after it was killed; now each
    shard watches its launcher and stops (its finished chunks kept), and merge advises a resume."""
    run = tmp_path / "run"
    proc, markers = _launch_two_shards("joblib", run)
    pids = [yaml.safe_load(m.read_text())["pid"] for m in markers]
    proc.kill()
    proc.communicate(timeout=60)
    killed = time.time()
    while any(rundir.process_alive(p) for p in pids):
        # Each shard's 600 trials of 120 s take minutes: stopped, not finished.
        assert time.time() - killed < 30, "a shard runs on without its launcher"
        time.sleep(0.1)
    assert rundir.pending(run)
    with pytest.raises(rundir.IncompleteSweep, match="resume="):
        rundir.finish(run)  # nothing claims to be running any more: a resume is advised


def test_shards_by_hand_at_once_then_merge(tmp_path, reference):
    """``shard=I`` runs one shard's rows, as a scheduler's array task would; started together,
    the shards agree on one sweep.yaml, and ``python -m jaxnav.merge`` merges them."""
    run = tmp_path / "run"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "jaxnav.sweep",
                *SHARDED,
                "shards=2",
                f"shard={i}",
                f"hydra.run.dir={run}",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in (0, 1)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        assert f"python -m jaxnav.merge {run}" in err
    assert not (run / "results.parquet").exists()
    merge = _sweep([str(run)], run, module="jaxnav.merge")
    assert merge.returncode == 0, merge.stderr
    _same_as(run, reference)
    # A shard of another cut of the same directory is refused.
    with pytest.raises(ConfigError, match="is cut into shards=2"):
        sweep.run_sweep([*SHARDED, "shards=3", "shard=0"], out_dir=run)


def test_a_shard_needs_a_named_directory():
    with pytest.raises(ConfigError, match="shard=1: needs the directory every shard shares"):
        require_shared_dir(parse(["shards=2", "shard=1"]), None)


@pytest.mark.slow
def test_basic_launcher_runs_the_shards_in_this_process(tmp_path, reference):
    """``shards=N`` without a launcher: Hydra's basic one, one shard after another, here; the
    process's logging is as it was before."""
    root, jax_log = logging.getLogger(), logging.getLogger("jax")
    before = (root.handlers[:], root.level, jax_log.level)
    run = tmp_path / "run"
    results, summary = sweep.run_sweep([*SHARDED, "shards=2"], out_dir=run)
    assert (root.handlers[:], root.level, jax_log.level) == before
    _same_as(run, reference)
    assert len(results) == 60 and list(summary.cluster_size) == [0.5, 0.6, 0.7]
    for i in ("0", "1"):
        assert "rows done" in (run / "shards" / i / "shard.log").read_text()
