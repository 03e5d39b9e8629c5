"""Interrupted sweeps resume to the same rows, the same seed gives the same rows, and every
run says what made it (its config, versions and commit)."""

import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pandas as pd
import pytest
import yaml

from jaxnav import sweep
from jaxnav.engine import batch, runner
from jaxnav.engine.config import ConfigError

# --- interrupted sweeps -------------------------------------------------------------------

# Chunks of about a second each, so that the kill lands mid-sweep even when the compiled
# program comes from the cache: four of them, the kill after the second.
RESUMABLE = [
    "duration_s=120",
    "trials=512",
    "chunk_size=256",
    "record=0",
    "figures=false",
    "cluster_size=0.5,0.6",
]


def _start(args, run_dir):
    return subprocess.Popen(
        [sys.executable, "-m", "jaxnav.sweep", *args, f"hydra.run.dir={run_dir}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_chunks(run_dir, n, proc, timeout=300):
    t0 = time.time()
    while len(list((run_dir / "chunks").glob("rows_*.parquet"))) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run = tmp_path_factory.mktemp("whole")
    proc = _start(RESUMABLE, run)
    assert proc.wait(timeout=600) == 0, proc.communicate()
    return run


@pytest.mark.slow
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_sweep_resumes_to_the_same_rows(tmp_path, uninterrupted, how):
    run = tmp_path / "run"
    proc = _start(RESUMABLE, run)
    _wait_for_chunks(run, 2, proc)
    proc.send_signal(how)
    _, err = proc.communicate(timeout=120)
    if how == signal.SIGTERM:
        assert proc.returncode == 130 and f"resume={run}" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    kept = sorted(p.name for p in (run / "chunks").glob("rows_*.parquet"))
    assert len(kept) >= 2 and not (run / "results.parquet").exists()  # part done
    done = subprocess.run(
        [sys.executable, "-m", "jaxnav.sweep", f"resume={run}"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert f"rows already in {run / 'chunks'}" in (run / "sweep.log").read_text()
    pd.testing.assert_frame_equal(
        pd.read_parquet(run / "results.parquet"),
        pd.read_parquet(uninterrupted / "results.parquet"),
        check_exact=True,
    )
    pd.testing.assert_frame_equal(
        pd.read_csv(run / "summary.csv"),
        pd.read_csv(uninterrupted / "summary.csv"),
        check_exact=True,
    )


def test_another_sweep_into_a_used_directory_is_refused(uninterrupted):
    before = pd.read_parquet(uninterrupted / "results.parquet")
    other = [a.replace("0.5,0.6", "0.5,0.7") for a in RESUMABLE]
    with pytest.raises(ConfigError, match="holds another sweep's results .*content.*axes"):
        sweep.run_sweep(other, out_dir=uninterrupted)
    pd.testing.assert_frame_equal(pd.read_parquet(uninterrupted / "results.parquet"), before)
    with pytest.raises(ConfigError, match="no sweep to resume"):
        sweep.run_sweep([f"resume={uninterrupted / 'nothing'}"])


@pytest.mark.slow
def test_a_run_directorys_sweep_yaml_runs_the_sweep_again(tmp_path, uninterrupted):
    # docs/reproducibility.md: sweep=DIR/sweep.yaml once ended in "no list under the key
    # overrides".
    again, _ = sweep.run_sweep([f"sweep={uninterrupted / 'sweep.yaml'}"], out_dir=tmp_path)
    pd.testing.assert_frame_equal(
        again, pd.read_parquet(uninterrupted / "results.parquet"), check_exact=True
    )


# --- reproducibility ------------------------------------------------------------------------


@pytest.mark.slow
def test_same_seed_same_rows_other_seed_other_rows(tmp_path, uninterrupted):
    again, _ = sweep.run_sweep(RESUMABLE, out_dir=tmp_path / "again")
    pd.testing.assert_frame_equal(
        again, pd.read_parquet(uninterrupted / "results.parquet"), check_exact=True
    )
    other, _ = sweep.run_sweep([*RESUMABLE, "seed=1"], out_dir=tmp_path / "seed1")
    assert (other.seed == 1).all()
    assert (other.final_x_m != again.final_x_m).mean() > 0.9


def test_another_seed_runs_the_program_compiled_for_the_first(tmp_path):
    # The seed reaches the program as an argument (a uint32), not as a constant in it: the
    # same keys as fold_in(key(seed), k) for a Python int, over the whole range allowed.
    keys = jax.jit(lambda s: jax.random.key_data(batch.trial_keys(s, np.arange(3))))
    for seed in (0, 1, 2**31 - 1, 2**31, 2**32 - 1):
        expected = jax.random.key_data(batch.trial_keys(seed, np.arange(3)))
        np.testing.assert_array_equal(keys(np.uint32(seed)), expected, err_msg=str(seed))
    # So a sweep with another seed loads the first seed's program from the cache (the
    # suite's, tests/conftest.py) instead of compiling its own.
    small = ["duration_s=3", "trials=4", "record=0", "figures=false"]
    first, _ = sweep.run_sweep([*small, "seed=11"], out_dir=tmp_path / "a")
    hits = runner._CACHE_HITS[0]
    other, _ = sweep.run_sweep([*small, "seed=12"], out_dir=tmp_path / "b")
    assert runner._CACHE_HITS[0] > hits
    assert (other.final_x_m != first.final_x_m).all()


def test_every_run_records_its_config_versions_and_commit(uninterrupted):
    prov = yaml.safe_load((uninterrupted / "provenance.yaml").read_text())
    import jaxnav

    assert prov["jaxnav"] == jaxnav.__version__
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"],
        capture_output=True,
        text=True,
        cwd=os.path.dirname(jaxnav.__file__),
    ).stdout.strip()
    assert prov["git_commit"] == (commit or None)
    for lib in ("jax", "jaxlib", "numpy", "hydra-core"):
        assert prov["versions"][lib], lib
    assert prov["versions"]["jax"] == jax.__version__
    assert prov["versions"]["numpy"] == np.__version__
    cfg = yaml.safe_load((uninterrupted / "config.yaml").read_text())
    assert cfg["trials"] == 512 and cfg["noise"]["dropout_prob"] == pytest.approx(0.15)
