"""Reliability: bad input is refused before anything runs, numerical faults are flagged and
contained, and a run's identity is its resolved content (interrupted sweeps, reproducibility
and provenance: tests/test_resume.py)."""

import functools
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from jaxnav import sweep
from jaxnav.engine import batch, config, stats
from jaxnav.engine.config import ConfigError
from jaxnav.model import rollout

TINY = ["duration_s=3", "trials=4", "chunk_size=32", "record=0", "figures=false"]

# (overrides, what the one-line message must say: the parameter, the value, what is allowed)
BAD = [
    (["cluster_size=0"], ["cluster_size=0", "> 0"]),
    (["cluster_size=-0.5"], ["cluster_size=-0.5", "> 0"]),
    (["duration_s=0"], ["duration_s=0", "> 0"]),
    (["scenario.duration_s=-1"], ["scenario.duration_s=-1", "> 0"]),
    (["sim.servo_hz=0"], ["sim.servo_hz=0", "> 0"]),
    (["sim.robot_hz=-100"], ["sim.robot_hz=-100", "> 0"]),
    (["trials=0"], ["trials=0", ">= 1"]),
    (["trials=-5"], ["trials=-5", ">= 1"]),
    (["chunk_size=0"], ["chunk_size=0", ">= 1"]),
    (["record=-1"], ["record=-1", ">= 0"]),
    (["noise.sensor_sigma=-0.001"], ["noise.sensor_sigma=-0.001", ">= 0"]),
    (["noise.tracking_sigma_x_m=-1"], ["noise.tracking_sigma_x_m=-1", ">= 0"]),
    (["noise.dropout_prob=1.5"], ["noise.dropout_prob=1.5", "in [0, 1]"]),
    (["noise.dropout_prob=-0.1"], ["noise.dropout_prob=-0.1", "in [0, 1]"]),
    (
        ["duration_s=0.5", "sim.max_latency_s=2", "noise.latency_s=0.8"],
        ["noise.latency_s=0.8", "longer than the trial", "duration_s=0.5"],
    ),
    (["noise.latency_s=1.5"], ["noise.latency_s=1.5", "sim.max_latency_s=1"]),
    (["cluster_size=0.15"], ["cluster_size=0.15", "overlap", "robot.body_radius_m=0.1", ">= 0.2"]),
    (["scenario=exp9"], ["scenario=exp9", "no such scenario", "exp1, exp2, exp3, exp4"]),
    (["noise=loud"], ["noise=loud", "no such noise", "harsh, none, paper"]),
    (["sweep=nope"], ["sweep=nope", "no such sweep", "paper", "sensitivity", "network"]),
    (["clustr_size=0.5"], ["clustr_size", "did you mean cluster_size?"]),
    (["noise.dropout_prb=0.1"], ["noise.dropout_prb", "did you mean noise.dropout_prob?"]),
    (["cluster_size=abc"], ["cluster_size='abc'", "takes a number"]),
    (["trials=many"], ["trials='many'", "takes a whole number"]),
    (["cluster_size="], ["cluster_size=''", "takes a number"]),
    (["cluster_size=,"], ["cluster_size=,", "no empty items"]),
    (["cluster_size=0.5,"], ["cluster_size=0.5,", "no empty items"]),
    (["cluster_size=range(1,1)"], ["cluster_size=range(1,1)", "empty"]),
    (["cluster_size=0.5,0.05"], ["cluster_size=0.05", "overlap"]),  # one bad grid point
    (["trials=10,20"], ["trials=10,20", "takes one value"]),
    (["shards=0"], ["shards=0", ">= 1"]),
    (["shards=2", "shard=2"], ["shard=2", "shards=2", "in [0, 1]"]),
    (["shards=2,4"], ["shards=2,4", "takes one value"]),
    (
        ["shards=2", "hydra/launcher=nope"],
        ["hydra/launcher", "no such launcher", "joblib", "submitit_local", "submitit_slurm"],
    ),
    (["cluster_size=range(0,1,0)"], ["cluster_size=range(0,1,0)", "step != 0"]),
    (["cluster_size=interval(0,1)"], ["cluster_size=interval(0,1)", "a range needs a design"]),
    (["=0.5"], ["=0.5", "no key"]),
    (["scenario=[exp1]"], ["scenario=[exp1]", "takes one choice"]),
    (["scenario.then=3"], ["scenario.then='3'", "takes a list"]),
    (["scenario.then.x=1"], ["scenario.then.x=1", "takes a whole list"]),
    (["figures=maybe"], ["figures='maybe'", "takes true or false"]),
    (
        ["field.components=[{amp: 1}]"],
        [
            "field.components",
            "field=paper (kind paper)",
            "field kind gaussians",
            "ridge",
            "field=NAME",
        ],
    ),
    (
        ["field=ridge", "field.preset=2"],
        ["field.preset", "field=ridge (kind gaussians)", "field kind paper (field=paper)"],
    ),
    (
        ["hydra.searchpath=[/no/such/dir]"],
        ["hydra.searchpath", "/no/such/dir", "no such directory"],
    ),
]


@pytest.mark.parametrize("overrides,says", BAD, ids=[" ".join(o) for o, _ in BAD])
def test_bad_input_is_refused_before_anything_runs(tmp_path, overrides, says):
    out = tmp_path / "run"
    with pytest.raises(ConfigError) as err:
        sweep.run_sweep([*TINY, *overrides], out_dir=out)
    msg = str(err.value)
    assert "\n" not in msg
    for part in says:
        assert part in msg, msg
    assert not out.exists()  # refused before an output directory (or a compilation)


def test_the_command_line_says_it_in_one_line_and_exits_nonzero(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "jaxnav.sweep",
        *TINY,
        "noise.dropout_prob=2",
        f"hydra.run.dir={tmp_path / 'r'}",
    ]
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "jaxnav.sweep: error: noise.dropout_prob=2.0: not allowed; noise.dropout_prob must be "
        "in [0, 1]"
    ]
    assert "Traceback" not in proc.stderr and not (tmp_path / "r").exists()
    full = subprocess.run(
        cmd, capture_output=True, text=True, timeout=300, env={**env, "HYDRA_FULL_ERROR": "1"}
    )
    assert full.returncode != 0 and "Traceback" in full.stderr  # asked for: shown


# --- numerical faults -------------------------------------------------------------------


@pytest.fixture(scope="module")
def exp1():
    params, static = config.paper_params(1, "paper", ["duration_s=6"])
    return params, static


def _starts(params, static, n):
    """Keys and initial states of trials 0..n-1."""
    keys = batch.trial_keys(0, np.arange(n))
    return keys, _init(jax.tree.map(jnp.asarray, batch.broadcast(params, n)), keys, static)


@functools.partial(jax.jit, static_argnames="static")
def _init(p, keys, static):
    return jax.vmap(lambda pp, k: rollout.init(pp, k, static))(p, keys)


def _batch_from(params, static, states, keys):
    """Run trials with ``params`` from given states, recording every step."""
    p = jax.tree.map(jnp.asarray, batch.broadcast(params, len(keys)))
    res, rec = _rollout(p, states, keys, static)
    return {k: np.asarray(v) for k, v in res.items()}, jax.tree.map(np.asarray, rec)


# One compiled program per (Static, trial count), whatever the parameters and states.
@functools.partial(jax.jit, static_argnames="static")
def _rollout(p, states, keys, static):
    noise_keys = jax.vmap(lambda k: rollout.split_key(k).noise)(keys)
    final, rec = jax.vmap(lambda pp, s, k: rollout.rollout_from(pp, s, k, static, True))(
        p, states, noise_keys
    )
    return jax.vmap(rollout.results)(p, final), rec


@pytest.mark.slow
def test_a_diverged_trial_is_flagged_frozen_and_spoils_nothing(exp1):
    params, static = exp1
    keys, states = _starts(params, static, 6)
    clean, _ = _batch_from(params, static, states, keys)
    # Trial 2's wheels hold a NaN from the start: its state is non-finite after one step.
    speed = states.wheels.speed.at[2, 0, 0].set(jnp.nan)
    broken = states._replace(wheels=states.wheels._replace(speed=speed))
    res, rec = _batch_from(params, static, broken, keys)
    assert res["diverged"].tolist() == [False, False, True, False, False, False]
    assert not res["success"][2]
    # It stopped changing: the true pose after the fault stays where it was.
    assert np.all(rec.pose[2, 1:] == rec.pose[2, 1]) and not rec.active[2, 2:].any()
    for k in clean:  # the other trials are untouched, bit for bit
        np.testing.assert_array_equal(np.delete(res[k], 2), np.delete(clean[k], 2), err_msg=k)
    # The summary counts it and leaves it out of the error statistics.
    df = pd.DataFrame(res)
    row = stats.summarize_group(df)
    assert row["n_diverged"] == 1 and row["n_excluded"] >= 1
    ok = df[~df.diverged & ~df.out_of_bounds]
    assert row["tracking_rms_mean_m"] == pytest.approx(ok.tracking_rms_m.mean())
    assert np.isfinite(row["tracking_rms_mean_m"])


@pytest.mark.slow
def test_leaving_the_mat_is_flagged_when_it_happens():
    params, static = config.paper_params(1, "paper", ["duration_s=20"])
    keys, states = _starts(params, static, 4)
    # Exp 1 starts near the mat's edge; descending the trench instead of ascending it drives
    # the cluster off the mat within seconds.
    away = params._replace(nav=params.nav._replace(direction=-params.nav.direction))
    res, rec = _batch_from(away, static, states, keys)
    half = float(params.field.half_size_m)
    off = (np.abs(rec.pose[..., :2]) > half).any(axis=(-1, -2))  # (trial, step)
    assert off.any(axis=1).all() and res["out_of_bounds"].all() and not res["success"].any()
    first = np.argmax(off, axis=1)
    assert (first > 0).all()  # they started on the mat and left it
    np.testing.assert_allclose(res["t_out_of_bounds_s"], rec.t_s[np.arange(4), first])
    assert not rec.active[np.arange(4), first + 1].any()  # and stopped there


def test_a_collapsed_formation_is_flagged(exp1):
    params, static = exp1
    keys, states = _starts(params, static, 6)  # the diverged test's trials: one program
    res, rec = _batch_from(params, static, states, keys)
    # Minimum separation against a brute-force pass over the recorded poses.
    xy = rec.pose[..., :2]
    d = np.linalg.norm(xy[:, :, :, None] - xy[:, :, None, :], axis=-1)
    d[:, :, np.arange(5), np.arange(5)] = np.inf
    d = np.where(rec.active[:, :, None, None], d, np.inf)
    np.testing.assert_allclose(res["min_separation_m"], d.min(axis=(1, 2, 3)), rtol=1e-5)
    assert not res["collapsed"].any() and np.isnan(res["t_collapse_s"]).all()
    # Robots 0.7 m across in a 0.5 m formation: collapsed from the first sample.
    fat = params._replace(robot=params.robot._replace(body_radius_m=np.float32(0.35)))
    res, _ = _batch_from(fat, static, states, keys)
    assert res["collapsed"].all() and (res["t_collapse_s"] == 0).all()
    assert not res["success"].any()


# --- the run identity: resolved content, not spelling ------------------------------------


@pytest.mark.slow
def test_the_same_sweep_spelled_differently_is_the_same_sweep(tmp_path):
    run = tmp_path / "run"
    first, _ = sweep.run_sweep([*TINY, "record=1"], out_dir=run)
    assert len(pd.read_parquet(run / "trajectories.parquet").trial.unique()) == 1
    # Another spelling of a value, other orders, another recording: the same rows, accepted;
    # the trajectories are recorded again for record=2.
    again = ["figures=false", "record=2", "chunk_size=32", "trials=4", "duration_s=3.0"]
    second, _ = sweep.run_sweep(again, out_dir=run)
    pd.testing.assert_frame_equal(second, first, check_exact=True)
    assert len(pd.read_parquet(run / "trajectories.parquet").trial.unique()) == 2
    with pytest.raises(ConfigError, match=r"differs in content.*duration_s: 3.0 -> 4.0"):
        sweep.run_sweep([*TINY, "duration_s=4"], out_dir=run)


def test_an_edited_config_file_or_image_of_the_users_is_another_sweep(tmp_path):
    mine = tmp_path / "mine"
    (mine / "field").mkdir(parents=True)
    shipped = (config.CONF_DIR / "field" / "image_exp4.yaml").read_text()
    image = tmp_path / "exp4.png"
    image.write_bytes((config.CONF_DIR / "field" / "images" / "exp4.png").read_bytes())
    user = mine / "field" / "mine.yaml"
    user.write_text(shipped.replace("images/exp4.png", str(image)))
    args = [f"hydra.searchpath=[file://{mine}]", "field=mine", *TINY]
    run = tmp_path / "run"
    sweep.run_sweep(args, out_dir=run)
    before = pd.read_parquet(run / "results.parquet")
    user.write_text(user.read_text().replace("name: image_exp4", "name: image_exp4\n  hold_s: 2.0"))
    with pytest.raises(ConfigError, match="differs in content.*hold_s"):
        sweep.run_sweep([f"resume={run}"])
    user.write_text(shipped.replace("images/exp4.png", str(image)))
    from PIL import Image

    with Image.open(image) as im:  # the same config, one pixel of the image changed
        pixels = np.array(im)
    pixels[3, 3] = pixels[3, 3] // 2
    Image.fromarray(pixels).save(image)
    with pytest.raises(ConfigError, match="differs in content"):
        sweep.run_sweep([f"resume={run}"])
    pd.testing.assert_frame_equal(pd.read_parquet(run / "results.parquet"), before)


def test_the_identity_holds_the_codes_uncommitted_changes():
    from jaxnav.engine import plan as plans
    from jaxnav.engine import rundir

    grid = plans.build_grid(plans.parse(TINY))
    prov = rundir.provenance()
    clean = rundir.sweep_identity(plans.parse(TINY), grid, {**prov, "git_changes": None})
    edited = rundir.sweep_identity(plans.parse(TINY), grid, {**prov, "git_changes": "ab12"})
    assert clean != edited and clean["content"] == edited["content"]
