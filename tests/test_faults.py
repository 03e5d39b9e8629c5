"""A run directory never holds rows it does not describe: provoked with copied, truncated and
stray files, edited code, concurrent starts, kills during writes, a launcher that dies, a
comma in a path and a file system that refuses writes (issue 27)."""

import errno
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from jaxnav import sweep
from jaxnav.engine import plan, rundir
from jaxnav.engine.config import ConfigError
from jaxnav.engine.rundir import IncompleteSweep

# Two chunks of 32 rows and one recorded trial per grid point.
SMALL = [
    "duration_s=3",
    "trials=32",
    "cluster_size=0.5,0.6",
    "chunk_size=32",
    "record=1",
    "figures=false",
]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two finished sweeps that differ only in their seed."""
    root = tmp_path_factory.mktemp("runs")
    for seed in (0, 1):
        sweep.run_sweep([*SMALL, f"seed={seed}"], out_dir=root / f"seed{seed}")
    return root


def _copy(runs, name, tmp_path):
    out = tmp_path / name
    shutil.copytree(runs / name, out)
    return out


def _chunks(out):
    return sorted((out / "chunks").glob("rows_*.parquet"))


def _results(out):
    return pd.read_parquet(out / "results.parquet")


@pytest.mark.slow
def test_a_chunk_of_another_sweep_is_set_aside_and_its_rows_run_again(runs, tmp_path):
    # A chunk copied from the seed-1 sweep into the seed-0 directory was merged with exit 0,
    # its seed column still saying 0.
    out = _copy(runs, "seed0", tmp_path)
    foreign = _chunks(out)[1]
    shutil.copy(_chunks(runs / "seed1")[1], foreign)
    with pytest.raises(IncompleteSweep, match="rows 32..63"):
        rundir.finish(out)
    assert [p.name for p in (out / "set_aside" / "chunks").iterdir()] == [foreign.name]
    again, _ = sweep.run_sweep([f"resume={out}"])
    pd.testing.assert_frame_equal(again, _results(runs / "seed0"), check_exact=True)


def test_a_stray_shorter_chunk_does_not_hide_a_valid_one(runs, tmp_path):
    out = _copy(runs, "seed0", tmp_path)
    stray = out / "chunks" / "rows_000000000_000000016.parquet"
    shutil.copy(_chunks(runs / "seed1")[0], stray)  # another sweep's, under a shorter name
    results, _ = rundir.finish(out)
    pd.testing.assert_frame_equal(results, _results(runs / "seed0"), check_exact=True)


def test_a_truncated_chunk_or_trajectories_file_is_set_aside_and_made_again(runs, tmp_path):
    # Once: a pyarrow traceback ("Parquet magic bytes not found") at every resume.
    out = _copy(runs, "seed0", tmp_path)
    for f in (_chunks(out)[0], out / "trajectories.parquet"):
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    again, _ = sweep.run_sweep([f"resume={out}"])
    pd.testing.assert_frame_equal(again, _results(runs / "seed0"), check_exact=True)
    pd.testing.assert_frame_equal(
        pd.read_parquet(out / "trajectories.parquet"),
        pd.read_parquet(runs / "seed0" / "trajectories.parquet"),
        check_exact=True,
    )
    assert len(list((out / "set_aside").rglob("*.parquet"))) == 2


def test_chunks_without_a_sweep_yaml_are_refused(runs, tmp_path):
    out = tmp_path / "orphans"
    shutil.copytree(runs / "seed0" / "chunks", out / "chunks")
    with pytest.raises(ConfigError, match="holds chunks/ but no sweep.yaml"):
        sweep.run_sweep(SMALL, out_dir=out)
    with pytest.raises(ConfigError, match="no sweep there"):
        rundir.finish(out)


def test_rows_of_edited_code_are_refused(runs, tmp_path, monkeypatch):
    # A sweep of an edited checkout, resumed with the clean code, was accepted.
    out = _copy(runs, "seed0", tmp_path)
    real = rundir.provenance
    monkeypatch.setattr(rundir, "provenance", lambda: {**real(), "git_changes": "0123abcd"})
    with pytest.raises(ConfigError, match="differs in git_changes"):
        sweep.run_sweep([f"resume={out}"])


def test_of_two_sweeps_started_in_one_directory_exactly_one_proceeds(tmp_path):
    plans = [plan.parse([*SMALL, f"seed={s}"]) for s in (0, 1)]
    grids = [plan.build_grid(p) for p in plans]
    for attempt in range(10):
        out = tmp_path / f"race{attempt}"
        start, outcome = threading.Barrier(2), [None, None]

        def go(i, out=out, start=start, outcome=outcome):
            start.wait()
            try:
                rundir.prepare(plans[i], grids[i], out)
                outcome[i] = "ran"
            except ConfigError:
                outcome[i] = "refused"

        threads = [threading.Thread(target=go, args=(i,)) for i in (0, 1)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(outcome) == ["ran", "refused"], (attempt, outcome)


def test_a_kill_while_a_figure_is_written_leaves_no_half_file(runs, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from jaxnav.analysis import figures

    out = _copy(runs, "seed0", tmp_path)
    real = Figure.savefig
    calls = []

    def dying(self, fname, *args, **kwargs):
        calls.append(fname)
        if len(calls) == 3:  # the second figure's PDF: half written, then the process dies
            real(self, fname, *args, **kwargs)
            raise KeyboardInterrupt
        return real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", dying)
    with pytest.raises(KeyboardInterrupt):
        figures.make_all(out)
    written = list((out / "figures").glob("*.p*"))
    assert len(written) == 2 and all(p.stat().st_size > 1000 for p in written)
    assert not (out / "figures" / "index.md").exists()  # not finished, and it says so
    monkeypatch.setattr(Figure, "savefig", real)
    figures.make_all(out)
    assert (out / "figures" / "index.md").is_file()


def test_a_kill_during_the_merge_leaves_no_results_without_summary(runs, tmp_path, monkeypatch):
    out = _copy(runs, "seed0", tmp_path)
    for f in ("results.parquet", "summary.csv", "summary.md"):
        (out / f).unlink()
    real = rundir.write_atomic

    def dying(path, data, exclusive=False):
        if path.name == "summary.md":
            tmp = path.with_name(f".{path.name}.{os.uname().nodename}.999999999.dead.tmp")
            tmp.write_text("half")  # what a SIGKILL during the write leaves
            raise KeyboardInterrupt
        return real(path, data, exclusive)

    monkeypatch.setattr(rundir, "write_atomic", dying)
    with pytest.raises(KeyboardInterrupt):
        rundir.finish(out)
    assert not (out / "results.parquet").exists()
    monkeypatch.setattr(rundir, "write_atomic", real)
    rundir.finish(out)  # the next run removes the dead process's temporary
    assert not list(out.glob(".*.tmp")) and (out / "summary.md").is_file()


def test_merge_names_a_shard_still_running_and_does_not_advise_a_resume(runs, tmp_path):
    out = _copy(runs, "seed0", tmp_path)
    _chunks(out)[1].unlink()
    marker = out / "shards" / "0" / "running.yaml"
    marker.parent.mkdir(parents=True)
    stamp = rundir.stamp_of(rundir.read_meta(out)["identity"])
    marker.write_text(f"host: {os.uname().nodename}\npid: {os.getpid()}\nstamp: {stamp}\n")
    with pytest.raises(IncompleteSweep) as err:
        rundir.finish(out)
    said = str(err.value)
    assert f"still running on {os.uname().nodename} pid {os.getpid()}" in said
    assert "wait for shard(s) 0" in said and "resume=" not in said


def test_a_shard_stops_when_its_launcher_is_gone(tmp_path):
    # The joblib launcher's workers ran on with parent 1 after it was killed.
    child_pid = tmp_path / "child.pid"
    (tmp_path / "shard.py").write_text(
        "import os, sys, time\n"
        "from jaxnav.engine import shards\n"
        "shards.stop_with_launcher(int(sys.argv[1]), poll_s=0.1)\n"
        f"open({str(child_pid)!r}, 'w').write(str(os.getpid()))\n"
        "time.sleep(60)\n"
    )
    (tmp_path / "launcher.py").write_text(
        "import os, subprocess, sys, time\n"
        f"subprocess.Popen([sys.executable, {str(tmp_path / 'shard.py')!r}, str(os.getpid())])\n"
        "time.sleep(60)\n"
    )
    here = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}  # this checkout
    launcher = subprocess.Popen([sys.executable, str(tmp_path / "launcher.py")], env=here)
    t0 = time.time()
    while not child_pid.exists() or not child_pid.read_text():
        assert time.time() - t0 < 60
        time.sleep(0.05)
    pid = int(child_pid.read_text())
    assert rundir.process_alive(pid)
    launcher.kill()
    launcher.wait()
    while rundir.process_alive(pid) and time.time() - t0 < 60:
        time.sleep(0.05)
    assert not rundir.process_alive(pid)


def test_a_comma_in_the_run_directory_is_refused_and_quoting_keeps_it():
    with pytest.raises(ConfigError, match="a comma makes it a list of paths; quote"):
        plan.parse(["hydra.run.dir=/tmp/x/a,b"])
    assert plan.parse(["hydra.run.dir='/tmp/x/a,b'"]).run_dir == "/tmp/x/a,b"


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_a_refused_write_is_one_line_with_its_own_exit_status(tmp_path, monkeypatch, capsys, code):
    def refuse(out, a, b, rows, stamp):
        raise OSError(code, os.strerror(code), str(rundir.chunk_path(out, a, b)))

    monkeypatch.setattr(rundir, "write_chunk", refuse)
    with pytest.raises(SystemExit) as exit_:
        sweep.main(
            [
                "duration_s=2",
                "trials=2",
                "record=0",
                "figures=false",
                f"hydra.run.dir={tmp_path / 'run'}",
            ]
        )
    assert exit_.value.code == 3
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # after the progress bar's lines
    assert last.startswith("jaxnav.sweep: error: ") and "Traceback" not in err
    assert os.strerror(code) in last and "run the same command again" in last
