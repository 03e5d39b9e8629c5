"""The plain NumPy loop (``jaxnav.numpy_loop``, float64) against the engine (float32).

The NumPy loop is written from the equations by other routes (polynomial roots for the
centerline, a 15 x 15 solve with the analytic Jacobian for eq. 2), so agreement checks both.

What limits agreement is float32 rounding in the engine, and three discontinuities of the
model, which turn a rounding difference into a finite one: the bang-bang signs of eqs. 3-5,
the floor of the encoder counts and the PID's anti-windup switch. Hence:

- one-step comparisons, from the engine's own state at every step of a noise-free trial, are
  exact to float32 rounding when the encoders report the exact wheel speed
  (``robot.counts_per_rev=0``); with the 2400-count encoders of ``conf/robot``, a wheel angle
  within float32 rounding of a count boundary (and the anti-windup switch behind it) makes a
  few steps differ, so there the bulk of the steps must agree;
- trajectories are compared over a few seconds only (bang-bang laws amplify any difference
  over long horizons), with exact encoders: with the counts, one differing count that flips
  the anti-windup switch parts two trajectories by millimetres within 4 s (measured: 10 of
  40 noise-free trials).
"""

import dataclasses
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _engine import states_and_records

from jaxnav import numpy_loop as nl
from jaxnav.engine import batch, config
from jaxnav.model import cluster, field

N_STEPS = 200  # engine steps stored per trial (20 s: each trial's s switches early on)
N_TRAJ = 40  # trajectory comparison: 4 s
EXACT = ["robot.counts_per_rev=0"]
# Trials of the fixture: (experiment, overrides), all noise-free, trial index 0.
CASES = [(1, EXACT), (2, EXACT), (3, EXACT), (4, EXACT), (1, []), (4, [])]
# float32 positions up to 2.5 m have a 2.4e-7 m ulp, angles up to pi 2.4e-7 rad; a servo step
# rounds them through 10 robot substeps (measured worst over the steps below: 3e-6). A sign
# error or a 10 % gain error anywhere in the step moves a robot by 1e-4 or more.
POSE_TOL = 1e-5  # [m] and [rad], one step
TRAJ_TOL = 2e-5  # [m] and [rad], over N_TRAJ steps (measured: 2e-6)
# Readings are float32 (|z| up to 8: ulp 1e-6): bang-bang arguments closer than this to zero
# may take either sign in the engine.
Z_AMBIGUOUS = 1e-5


def _engine(cases, n_steps=N_STEPS):
    """States before every step and records of trial 0 of each (experiment, overrides) of
    ``cases``, noise-free, from ``rollout.step`` (one batch, the first case's Static, over
    ``n_steps``), with the NumPy loop's parameters of each; and that Static."""
    ps = [config.paper_params(n, "none", ov) for n, ov in cases]
    static = dataclasses.replace(ps[0][1], n_steps=n_steps)
    params = batch.stack([p for p, _ in ps])
    key = batch.trial_keys(0, np.arange(1))[0]
    states, recs = jax.jit(jax.vmap(lambda pj: states_and_records(pj, key, static)))(params)
    states, recs = jax.tree.map(np.asarray, (states, recs))
    return ([nl.params_from(p, static) for p, _ in ps], states, recs), static


@pytest.fixture(scope="module")
def engine_runs():
    """States before every step and records of the CASES trials, from ``rollout.step``."""
    return _engine(CASES)[0]


def _case(n, overrides):
    return CASES.index((n, overrides))


def _at(tree, b, t):
    return jax.tree.map(lambda a: a[b, t], tree)


def _pose_err(a, b):
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    d[..., 2] = nl.wrap(d[..., 2])
    return np.abs(d)


def _bang_bang_args(z):
    """(..., 5) readings -> (..., 5) the quantities whose signs eqs. 3-7 take."""
    z1, z2, z3, z4, z5 = (z[..., i] for i in range(5))
    return np.stack(
        [z1 - z2, z1 - z3, (z2 - z4) + (z3 - z5), (z2 - z3) + (z4 - z5), (z4 - z5) - (z2 - z3)], -1
    )


def _one_step(engine_runs, b):
    """NumPy step from the engine's state at each step t; errors against the engine at t+1."""
    np_params, states, recs = engine_runs
    rng = np.random.default_rng(0)
    err, out = [], []
    for t in range(states.pose.shape[1] - 1):
        s1 = nl.step(np_params[b], nl.state_from(_at(states, b, t)), rng)
        err.append(_pose_err(s1.pose, states.pose[b, t + 1]).max())
        out.append(s1)
    ambiguous = np.abs(_bang_bang_args(recs.z[b, :-1])).min(-1) < Z_AMBIGUOUS
    return np.array(err), out, ambiguous


@pytest.mark.parametrize("n", [1, 4])
def test_one_step_matches_engine(engine_runs, n):
    """Every step from the engine's state, exact encoders: the pose one step on agrees to
    float32 rounding, and so do the readings, s, the AN command and the robot commands."""
    _, states, recs = engine_runs
    b = _case(n, EXACT)
    err, out, ambiguous = _one_step(engine_runs, b)
    s_eng = recs.s[b, :-1]
    # The comparison covers the state machine's switch and both of its states.
    assert (s_eng == 1).any() and (s_eng == -1).any() and (np.diff(s_eng) != 0).any()
    assert ambiguous.mean() < 0.05
    ok = ~ambiguous
    assert err[ok].max() < POSE_TOL, (err.max(), int(np.argmax(err)))
    np.testing.assert_allclose(np.stack([o.z for o in out]), recs.z[b, :-1], atol=1e-5)
    np.testing.assert_array_equal(np.array([o.s for o in out])[ok], s_eng[ok])
    np.testing.assert_allclose(
        np.stack([o.v_cluster for o in out])[ok], recs.v_cluster[b, :-1][ok], atol=1e-7
    )
    np.testing.assert_allclose(np.stack([o.cmd for o in out])[ok], recs.cmd[b, :-1][ok], atol=1e-5)
    np.testing.assert_allclose(
        [o.tracking_err_m for o in out], recs.tracking_err_m[b, :-1], atol=1e-5
    )
    # Termination too: exp 4 reaches and holds its saddle within the window, and from then on
    # both leave the pose where it is.
    reached = states.metrics.goal_reached[b, 1:]
    np.testing.assert_array_equal([o.goal_reached for o in out], reached)
    assert reached[-1] == (n == 4)


@pytest.fixture(scope="module")
def warm_runs():
    """As ``engine_runs``, for exps 3 and 4 with the warm-started centerline search."""
    runs, static = _engine([(n, [*EXACT, "sim.centerline_search=warm"]) for n in (3, 4)])
    assert static.warm_search
    return runs


@pytest.mark.parametrize("b", [0, 1])
def test_one_step_matches_engine_with_the_warm_started_search(warm_runs, b):
    """The engine's step with ``sim.centerline_search=warm`` (exp 3 through its inflection,
    exp 4 to its saddle) against the NumPy loop's polynomial roots at every step: poses,
    readings and the centerline distance agree to float32 rounding."""
    _, _, recs = warm_runs
    err, out, ambiguous = _one_step(warm_runs, b)
    assert ambiguous.mean() < 0.05
    assert err[~ambiguous].max() < POSE_TOL, (err.max(), int(np.argmax(err)))
    np.testing.assert_allclose(np.stack([o.z for o in out]), recs.z[b, :-1], atol=1e-5)
    np.testing.assert_allclose(
        [o.tracking_err_m for o in out], recs.tracking_err_m[b, :-1], atol=1e-5
    )


@pytest.fixture(scope="module")
def formation_runs():
    """As ``engine_runs``, for exps 1 and 4 with ``robot.saturation=formation``."""
    runs, static = _engine([(n, [*EXACT, "robot.saturation=formation"]) for n in (1, 4)])
    assert static.saturation == "formation"
    return runs


@pytest.mark.parametrize("b", [0, 1])
def test_one_step_matches_engine_with_one_speed_limit_factor(formation_runs, b):
    """The engine's step with ``robot.saturation=formation`` against the NumPy loop's at
    every step: poses and commands agree to float32 rounding, over steps where the limit
    scales the whole cluster (one robot at its limit, others well below theirs)."""
    np_params, _, recs = formation_runs
    assert np_params[b].saturation == "formation"
    err, out, ambiguous = _one_step(formation_runs, b)
    assert ambiguous.mean() < 0.05
    assert err[~ambiguous].max() < POSE_TOL, (err.max(), int(np.argmax(err)))
    cmd = np.stack([o.cmd for o in out])
    np.testing.assert_allclose(cmd[~ambiguous], recs.cmd[b, :-1][~ambiguous], atol=1e-5)
    p = np_params[b]
    ratio = np.maximum(
        np.hypot(cmd[..., 0], cmd[..., 1]) / p.v_max, np.abs(cmd[..., 2]) / p.omega_max
    )
    limited = np.isclose(ratio.max(-1), 1.0, rtol=1e-6)
    assert limited.sum() >= 5, limited.sum()  # the comparison covers the limit
    # ... where some robot is well below its own limit: each robot's own factor would
    # have left it unscaled, one factor for the cluster slows it too.
    assert (ratio[limited].min(-1) < 0.9).sum() >= 5


@pytest.fixture(scope="module")
def run_on_runs():
    """As ``engine_runs``, for exp 4 with ``scenario.stop_at_goal=false``."""
    runs, static = _engine([(4, [*EXACT, "scenario.stop_at_goal=false"])], n_steps=260)
    assert not static.stop_at_goal
    return runs


def test_one_step_matches_engine_running_on_past_the_goal(run_on_runs):
    """``scenario.stop_at_goal=false``: exp 4 reaches and holds its saddle within 26 s,
    and from then on the engine and the NumPy loop both go on moving the cluster and
    sampling its metrics, their steps agreeing to float32 rounding."""
    np_params, states, recs = run_on_runs
    assert not np_params[0].stop_at_goal
    err, out, ambiguous = _one_step(run_on_runs, 0)
    assert ambiguous.mean() < 0.05
    assert err[~ambiguous].max() < POSE_TOL, (err.max(), int(np.argmax(err)))
    reached = states.metrics.goal_reached[0, 1:]
    np.testing.assert_array_equal([o.goal_reached for o in out], reached)
    after = np.flatnonzero(reached)
    assert len(after) > 20, len(after)  # two seconds and more past the goal
    assert recs.active[0, after].all()
    assert (np.diff(states.metrics.n_samples[0, after]) == 1).all()
    moved = [_pose_err(out[t].pose, states.pose[0, t]).max() for t in after]
    assert np.mean(np.array(moved) > 1e-6) > 0.9, moved


# The readings and poses over the WiFi, a fixed 0.3 s each way (no loss, no jitter: the
# engine's and the NumPy loop's draws differ, and neither uses them then).
UPLINK = ["sim.uplink=readings_and_poses", "noise.latency_s=0.3"]


@pytest.fixture(scope="module")
def uplink_runs():
    """As ``engine_runs``, for exps 1 and 4 with ``UPLINK``."""
    runs, static = _engine([(n, [*EXACT, *UPLINK]) for n in (1, 4)])
    assert static.uplink == "readings_and_poses"
    return runs


@pytest.mark.parametrize("b", [0, 1])
def test_one_step_matches_engine_with_readings_and_poses_over_the_link(uplink_runs, b):
    """``sim.uplink=readings_and_poses`` with a 0.3 s latency: the engine's step against the
    NumPy loop's at every step (its own ring of packets, from the engine's state): poses,
    the readings the controller received and the commands agree to float32 rounding; and the
    poses it received are the true poses of 3 steps before (the first step's before that,
    as if sent at rest)."""
    np_params, states, recs = uplink_runs
    assert np_params[b].uplink == "readings_and_poses"
    err, out, ambiguous = _one_step(uplink_runs, b)
    assert ambiguous.mean() < 0.05
    assert err[~ambiguous].max() < POSE_TOL, (err.max(), int(np.argmax(err)))
    np.testing.assert_allclose(np.stack([o.z for o in out]), recs.z[b, :-1], atol=1e-5)
    ok = ~ambiguous
    np.testing.assert_allclose(np.stack([o.cmd for o in out])[ok], recs.cmd[b, :-1][ok], atol=1e-5)
    pose, R = recs.pose[b], recs.R_meas[b]
    np.testing.assert_array_equal(R[3:], pose[:-3])
    np.testing.assert_array_equal(R[:3], np.broadcast_to(pose[0], R[:3].shape))
    assert np.abs(pose[3:] - pose[:-3]).max() > 0.01  # the cluster moved: a delay shows


@pytest.mark.parametrize("n", [1, 4])
def test_one_step_matches_engine_with_encoder_counts(engine_runs, n):
    """The same with the robots' 2400-count encoders: a wheel whose angle ends a substep
    within float32 rounding of a count boundary (probability ~1e-3 per wheel and substep)
    counts differently, so a minority of steps differ; the bulk agrees to float32 rounding."""
    b = _case(n, [])
    err, _, ambiguous = _one_step(engine_runs, b)
    err = err[~ambiguous]
    assert np.median(err) < 1e-6, np.median(err)
    assert np.mean(err < POSE_TOL) > 0.8, np.mean(err < POSE_TOL)  # measured: 0.9-0.97


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_short_trajectory_matches_engine(engine_runs, n):
    """N_TRAJ steps from the same initial state, noise-free, exact encoders. Kept short: the
    bang-bang laws amplify float32 vs float64 differences over long horizons. Steps are
    compared up to the first where the NumPy loop's readings sit so close to a sign change
    of eqs. 3-7 that float32 rounding could take the other branch."""
    np_params, states, recs = engine_runs
    b = _case(n, EXACT)
    rng = np.random.default_rng(1)
    state = nl.state_from(_at(states, b, 0))
    poses, zs = [], []
    for _ in range(N_TRAJ):
        poses.append(state.pose)
        state = nl.step(np_params[b], state, rng)
        zs.append(state.z)
    poses.append(state.pose)
    close = np.abs(_bang_bang_args(np.stack(zs))).min(-1) < 1e-4
    upto = int(np.argmax(close)) + 1 if close.any() else N_TRAJ
    assert upto >= 30, f"trajectory passes a sign change at step {upto}"
    err = _pose_err(np.stack(poses)[: upto + 1], states.pose[b, : upto + 1])
    assert err[..., :2].max() < TRAJ_TOL and err[..., 2].max() < TRAJ_TOL, err.max(axis=(0, 1))
    # The run() helper returns the same trajectory (poses at the start of each step).
    _, run_poses = nl.run(
        np_params[b], nl.state_from(_at(states, b, 0)), N_TRAJ, np.random.default_rng(2)
    )
    np.testing.assert_allclose(run_poses, np.stack(poses)[:N_TRAJ], atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_field_and_centerline_distance_match_engine(n):
    params, static = config.paper_params(n, "none")
    fp, p = params.field, nl.params_from(params, static)
    rng = np.random.default_rng(n)
    xy = rng.uniform(-2.5, 2.5, (3000, 2)).astype(np.float32)
    if n == 4:  # x_nl's cliff at x = 1.25 m: float32 and float64 may fall on either side
        xy = xy[np.abs(xy[:, 0] - 1.25) > 1e-4]
    z, dist, _ = nl.value_and_distance(p, xy.astype(np.float64))
    pj, xj = jax.tree.map(jnp.asarray, fp), jnp.asarray(xy)
    z_eng = np.asarray(jax.jit(field.value)(pj, xj), np.float64)
    d_eng = np.asarray(jax.jit(field.centerline_distance)(pj, xj), np.float64)
    scale = float(max(abs(fp.z_lo), abs(fp.z_hi)))
    np.testing.assert_allclose(z, z_eng, atol=2e-6 * scale)
    np.testing.assert_allclose(dist, d_eng, atol=1e-5)
    assert dist.min() < 0.02 and dist.max() > 1.0  # points on and far off the feature


def test_jacobian_and_resolved_rate():
    """The analytic Jacobian against central differences of eqs. 8-22, and eq. 2 against the
    engine's resolved-rate law (derivative of the closed-form inverse) at random formations."""
    rng = np.random.default_rng(0)
    k = 20
    C = np.concatenate(
        [
            rng.uniform(-2, 2, (k, 2)),
            rng.uniform(-np.pi, np.pi, (k, 1)),
            rng.uniform(0.3, 0.9, (k, 4)),
            rng.uniform(-0.5, 0.5, (k, 3)),
            rng.uniform(-1, 1, (k, 5)),
        ],
        axis=1,
    )
    R = np.asarray(jax.jit(cluster.inverse)(jnp.asarray(C, jnp.float32)), np.float64)
    v = rng.uniform(-0.1, 0.1, (k, 3))
    gains = cluster.ClusterGains(jnp.float32(1.0), jnp.float32(2.0), jnp.float32(0.5))
    R_dot_eng = np.asarray(
        jax.jit(jax.vmap(cluster.resolved_rate, in_axes=(0, 0, None, None)))(
            cluster.forward(jnp.asarray(R, jnp.float32)),
            jnp.asarray(v, jnp.float32),
            jnp.float32(0.6),
            gains,
        )
    )
    p = nl.params_from(*config.paper_params(1, "none"))._replace(
        cluster_size=0.6,
        gains=np.concatenate([np.zeros(3), np.full(4, 1.0), np.full(3, 2.0), np.full(5, 0.5)]),
    )
    h = 1e-6
    for i in range(k):
        fd = np.stack(
            [
                nl.wrap(
                    nl.forward(R[i] + h * e.reshape(5, 3)) - nl.forward(R[i] - h * e.reshape(5, 3))
                )
                / (2 * h)
                for e in np.eye(15)
            ],
            axis=1,
        )
        np.testing.assert_allclose(nl.jacobian(R[i]), fd, atol=1e-6)
        np.testing.assert_allclose(nl.resolved_rate(p, R[i], v[i]), R_dot_eng[i], atol=2e-5)


def test_link_delays_and_drops_commands(engine_runs):
    """With a fixed 0.3 s latency each robot executes the command sent 3 steps earlier; with
    every packet lost it keeps the command it had."""
    np_params, states, _ = engine_runs
    b = _case(1, EXACT)
    p = np_params[b]._replace(latency_s=0.3)
    st = nl.state_from(_at(states, b, 0))
    rng = np.random.default_rng(0)
    sent, applied = [], []
    for _ in range(8):
        st = nl.step(p, st, rng)
        sent.append(st.cmd)
        applied.append(st.applied)
    np.testing.assert_array_equal(applied[:3], np.zeros((3, 5, 3)))
    np.testing.assert_array_equal(applied[3:], sent[:5])
    q = p._replace(dropout_prob=1.0)  # from step 8 on: the three in flight still arrive
    for _ in range(6):
        st = nl.step(q, st, rng)
        sent.append(st.cmd)
        applied.append(st.applied)
    np.testing.assert_array_equal(applied[8:11], sent[5:8])
    np.testing.assert_array_equal(applied[11:], [sent[7]] * 3)
    assert np.abs(sent[-1] - sent[7]).max() > 0  # new commands were sent, none arrived


def test_uplink_delays_and_drops_readings(engine_runs):
    """``uplink=readings`` with a fixed 0.3 s latency: the controller's readings are those
    the robots sensed 3 steps earlier (the first step's until then); with every packet lost
    it keeps the last it had, while the robots' readings change."""
    np_params, states, _ = engine_runs
    b = _case(1, EXACT)
    p = np_params[b]._replace(latency_s=0.3, uplink="readings")
    st = nl.state_from(_at(states, b, 0))
    st = st._replace(
        up_ring=np.zeros((p.link_slots, 5, 1)),
        up_arrive=np.full((p.link_slots, 5), nl.NEVER),
        up_held=np.zeros((5, 1)),
    )
    rng = np.random.default_rng(0)

    def sensed(st):  # what the robots read where they are (noise-free)
        xy = st.pose[:, :2]
        return nl.read(p, st, nl.value_and_distance(p, xy)[0], xy, np.zeros(5))

    received, read = [], []
    for q in [p] * 8 + [p._replace(dropout_prob=1.0)] * 6:
        read.append(sensed(st))
        st = nl.step(q, st, rng)
        received.append(st.z)
    np.testing.assert_array_equal(received[:3], [read[0]] * 3)
    np.testing.assert_array_equal(received[3:11], read[:8])  # the 3 in flight still arrive
    np.testing.assert_array_equal(received[11:], [read[7]] * 3)
    assert np.abs(read[-1] - read[7]).max() > 0  # the robots read anew, nothing arrived


def test_paper_noise_runs_and_is_reproducible(engine_runs):
    """The paper's effects on: finite, reproducible from the seed, and the seed matters."""
    _, states, _ = engine_runs
    params, static = config.paper_params(4, "paper")
    p = nl.params_from(jax.tree.map(jnp.asarray, params), static)  # jax leaves work too
    assert p.sensor_sigma > 0 and p.dropout_prob > 0 and p.quantize == 1.0
    # Trial 0's initial state does not depend on the noise preset (same banding wavelengths).
    start = nl.state_from(_at(states, _case(4, []), 0))
    starts = [(p, start), (p._replace(latency_jitter_s=0.0), start)]
    a = nl.run_trials(starts, 30, seed=3)
    b = nl.run_trials(starts, 30, seed=3)
    c = nl.run_trials(starts, 30, seed=4)
    for (fa, pa), (_, pb), (_, pc) in zip(a, b, c, strict=True):
        assert pa.shape == (30, 5, 3) and np.isfinite(pa).all() and fa.t == 30
        np.testing.assert_array_equal(pa, pb)
        assert np.abs(pa[-1] - pc[-1]).max() > 0  # the noise streams matter
        assert not fa.diverged and not fa.out_of_bounds


def test_module_imports_no_jax():
    """The numpy_loop package loaded on its own, with JAX and jaxnav made unimportable."""
    path = Path(nl.__file__)  # its __init__.py
    code = (
        "import sys, importlib.util\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('jax', 'jaxlib', 'jaxnav'):\n"
        "            raise ImportError(name)\n"
        "sys.meta_path.insert(0, Block())\n"
        f"spec = importlib.util.spec_from_file_location('numpy_loop', {str(path)!r},\n"
        f"    submodule_search_locations=[{str(path.parent)!r}])\n"
        "m = importlib.util.module_from_spec(spec); sys.modules['numpy_loop'] = m\n"
        "spec.loader.exec_module(m)\n"
        "assert callable(m.run_trials) and m.step.__module__ == 'numpy_loop.step'\n"
        "assert not any(k.split('.')[0] in ('jax', 'jaxlib') for k in sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
