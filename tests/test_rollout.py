"""Whole trials: goals reached, determinism, online metrics against the recorded history."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.engine import batch, config
from jaxnav.model import field, rollout

N_PER_EXP = 6


@pytest.fixture(scope="module")
def noise_free():
    """Noise-free trials of all four experiments in one compiled, vmapped batch."""
    ps = [config.paper_params(n, "none")[0] for n in (1, 2, 3, 4)]
    static = config.paper_params(4, "none")[1]
    params = batch.stack([p for p in ps for _ in range(N_PER_EXP)])
    keys = batch.trial_keys(0, np.tile(np.arange(N_PER_EXP), 4))
    res, final, rec = batch.simulate(params, keys, static, record=True)
    res = {k: np.asarray(v) for k, v in res.items()}
    return ps, params, res, jax.tree.map(np.asarray, final), jax.tree.map(np.asarray, rec)


def _exp(n):
    return slice((n - 1) * N_PER_EXP, n * N_PER_EXP)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_noise_free_trials_reach_their_goals(noise_free, n):
    ps, params, res, final, rec = noise_free
    sl = _exp(n)
    # A few starts fail even without noise (of 256 noise-free trials per experiment, 2, 2, 0
    # and 1 in exps 1-4): exp 2's trial 3 sets off the wrong way along the trench and leaves
    # the mat. Allow one such clean failure here, and nothing else.
    fail = ~res["success"][sl]
    assert fail.sum() <= 1, {k: v[sl] for k, v in res.items()}
    assert (res["out_of_bounds"][sl] == fail).all() and not res["diverged"][sl].any()
    # Tracking RMS well under half the cluster width, as in the paper's Tables 2, 4, 6, 8.
    assert (res["tracking_rms_m"][sl] < 0.5 * float(ps[n - 1].cluster_size)).all()


def test_start_poses_cover_the_papers_kinds(noise_free):
    """Section IV: starts on and off the feature, aligned and misaligned."""
    ps, params, res, final, rec = noise_free
    s0 = rec.s[:, 0]
    assert (s0 == 1).any() and (s0 == -1).any()  # the trials above start on and off it
    for p in ps:
        pj = jax.tree.map(jnp.asarray, p)
        st = jax.vmap(lambda k, pj=pj: rollout.init(pj, k, rollout.Static()))(
            batch.trial_keys(0, np.arange(500))
        )
        pose = np.asarray(st.pose)
        z = np.asarray(field.value(pj.field, jnp.asarray(pose[..., :2])))
        d = float(p.nav.direction)
        on = (d * (z[:, 0] - z[:, 1]) > 0) & (d * (z[:, 0] - z[:, 2]) > 0)  # eqs. 6-7
        assert 0.1 < on.mean() < 0.95
        tangent = np.asarray(field.centerline_tangent(pj.field, pj.scenario.start_v))
        heading = np.arctan2(pose[:, 0, 0] - pose[:, 1, 0], pose[:, 1, 1] - pose[:, 0, 1])
        off = np.abs(
            np.angle(np.exp(1j * (heading - np.arctan2(*(tangent[::-1] * p.scenario.travel_sign)))))
        )
        assert (off < np.deg2rad(5)).any() and (off > np.deg2rad(40)).any()


def test_mixed_starts_draw_each_condition_in_its_share_and_band():
    """Section IV's mixed starts (``scenario.start_off_prob``, ``start_misaligned_prob``):
    robot 1's offset across the feature in its band for the share off it, the heading
    offset in its band for the share misaligned, independently; everything else drawn as
    without the mixture, and both shares 0 the poses without it, bit for bit."""
    from scipy import stats as sps

    from jaxnav.model import cluster, scenario

    params, _ = config.paper_params(
        1,
        "none",
        [
            "scenario.start_lateral_m=0.2",
            "scenario.formation_jitter_m=0",  # the cluster's heading exactly the drawn one
            "scenario.heading_jitter_rad=0",
            "scenario.start_heading_rad=0.3",
            "scenario.start_off_prob=0.3",
            "scenario.start_misaligned_prob=0.4",
        ],
    )
    sp, fp = params.scenario, params.field
    keys = batch.trial_keys(0, np.arange(4000))

    def poses(sp, mixed):
        draw = jax.vmap(lambda k: scenario.start_pose(fp, sp, params.cluster_size, k, mixed=mixed))
        return np.asarray(draw(keys), np.float64)

    mixed, plain = poses(sp, True), poses(sp, False)
    C, C0 = np.asarray(cluster.forward(mixed)), np.asarray(cluster.forward(plain))
    p0 = np.asarray(field.centerline_point(fp, sp.start_v))
    t = float(sp.travel_sign) * np.asarray(field.centerline_tangent(fp, sp.start_v))
    normal = np.array([-t[1], t[0]])
    lateral, along = (C[:, :2] - p0) @ normal, (C[:, :2] - p0) @ t
    turn = np.angle(np.exp(1j * (C[:, 2] - np.arctan2(t[1], t[0]))))
    off, mis = np.abs(lateral) > float(sp.start_lateral_m), np.abs(turn) > 0.3 + 1e-6
    for share, p in ((off, 0.3), (mis, 0.4), (off & mis, 0.12)):
        assert sps.binomtest(int(share.sum()), len(share), p).pvalue > 1e-3
    band = (np.abs(lateral[off]) - 0.3) / 0.3  # start_off_min_m, max_m: 0.3, 0.6 (exp1.yaml)
    assert sps.kstest(band, "uniform").pvalue > 1e-3 and 0.4 < (lateral[off] > 0).mean() < 0.6
    turned = (np.abs(turn[mis]) - 0.785) / (1.571 - 0.785)
    assert sps.kstest(turned, "uniform").pvalue > 1e-3 and 0.4 < (turn[mis] > 0).mean() < 0.6
    # The other draws are those without the mixture.
    np.testing.assert_allclose(along, (C0[:, :2] - p0) @ t, atol=1e-6)
    np.testing.assert_array_equal(C[~off & ~mis], C0[~off & ~mis])
    none = sp._replace(start_off_prob=np.float32(0), start_misaligned_prob=np.float32(0))
    np.testing.assert_array_equal(poses(none, True), plain)


def test_tracked_metric_poses_measure_the_tracking_systems_poses():
    """``sim.metric_poses=tracked``: the online tracking and formation errors are those of
    the tracked poses (the record's R_meas, true poses plus the tracking noise), computed
    again from the record by the NumPy loop's own centerline distance and forward
    kinematics; they are not the true poses' errors."""
    from jaxnav import numpy_loop as nl

    overrides = ["duration_s=20", "sim.metric_poses=tracked", "noise.tracking_sigma_x_m=0.01"]
    params, static = config.paper_params(1, "paper", overrides)
    assert static.metric_poses == "tracked" and not static.testbed  # no tracking delay
    keys = batch.trial_keys(0, np.arange(4))
    res, _, rec = batch.simulate(batch.broadcast(params, 4), keys, static, record=True)
    res, rec = {k: np.asarray(v) for k, v in res.items()}, jax.tree.map(np.asarray, rec)
    p = nl.params_from(params, static)
    size = float(params.cluster_size)
    for i in range(4):
        active = rec.active[i] & np.all(np.abs(rec.pose[i, :, :, :2]) <= 2.5, axis=(1, 2))
        take = active & (np.cumsum(rec.s[i] == 1) > 0)
        R = rec.R_meas[i].astype(np.float64)
        dist = np.array([nl.value_and_distance(p, r[:1, :2])[1][0] for r in R])
        np.testing.assert_allclose(rec.tracking_err_m[i], dist, atol=2e-6)
        rms = np.sqrt(np.mean(dist[take] ** 2))
        np.testing.assert_allclose(res["tracking_rms_m"][i], rms, rtol=1e-4)
        d2 = np.array([nl.forward(r)[3] for r in R[active]]) - size
        np.testing.assert_allclose(res["rms_d2_m"][i], np.sqrt(np.mean(d2**2)), rtol=1e-4)
        d2_true = rec.C[i][active][:, 3] - size
        assert abs(res["rms_d2_m"][i] - np.sqrt(np.mean(d2_true**2))) > 1e-4


def test_a_finish_line_ends_a_trial_that_would_run_on_past_its_goal():
    """``scenario.stop_at_goal=false`` runs a trial on past a point goal only: exp 1's
    finish line, inset from the mat's edge, still ends the trial there (active no more,
    the pose frozen), as the run on past a saddle is tested against the NumPy loop."""
    params, static = config.paper_params(
        1, "none", ["duration_s=50", "scenario.stop_at_goal=false"]
    )
    assert not static.stop_at_goal and float(np.ravel(params.scenario.goal_is_point)[0]) == 0.0
    keys = batch.trial_keys(0, np.arange(4))
    res, _, rec = batch.simulate(batch.broadcast(params, 4), keys, static, record=True)
    reached = np.asarray(res["goal_reached"])
    assert reached.sum() >= 2, reached
    for i in np.flatnonzero(reached):
        done_from = int(np.argmin(np.asarray(rec.active[i])))
        assert done_from > 0 and not np.asarray(rec.active[i, done_from:]).any()
        frozen = np.asarray(rec.pose[i, done_from:])
        np.testing.assert_array_equal(frozen, np.broadcast_to(frozen[0], frozen.shape))
    assert not np.asarray(res["out_of_bounds"])[reached].any()


def test_readings_over_the_uplink_arrive_at_once_without_latency_and_late_with_it():
    """``sim.uplink=readings``: without latency or loss the link is transparent (the
    trajectories and readings of the model without it, with the paper's sensor and tracking
    noise: the uplink's draws leave the others as they were); with 0.3 s the controller's
    readings are those sensed 3 steps before (the NumPy loop's readings at the recorded true
    poses; the first step's until then), its tracked poses its own (true without noise)."""
    from jaxnav import numpy_loop as nl

    keys = batch.trial_keys(0, np.arange(2))
    runs = {}
    instant = ["noise.latency_s=0", "noise.latency_jitter_s=0", "noise.dropout_prob=0"]
    for uplink in ("none", "readings"):
        common = ["duration_s=10", f"sim.uplink={uplink}"]
        noisy, static = config.paper_params(1, "paper", [*common, *instant])
        params, static_none = config.paper_params(1, "none", common)
        assert static == static_none and static.uplink == uplink
        assert float(noisy.noise.sensor_sigma) > 0 and np.all(
            np.asarray(noisy.noise.tracking_sigma) > 0
        )
        late = params._replace(noise=params.noise._replace(latency_s=np.float32(0.3)))
        runs[uplink] = jax.tree.map(
            np.asarray, batch.simulate(batch.stack([noisy, late]), keys, static, True)[2]
        )
    off, on = runs["none"], runs["readings"]
    np.testing.assert_allclose(on.pose[0], off.pose[0], atol=1e-6)
    np.testing.assert_allclose(on.z[0], off.z[0], atol=1e-6)
    p = nl.params_from(params, static)
    st = nl.state_from(rollout.init(params, keys[1], static))  # its banding (none here)
    pose = on.pose[1].astype(np.float64)
    sensed = np.array(
        [nl.read(p, st, nl.value_and_distance(p, q[:, :2])[0], q[:, :2], np.zeros(5)) for q in pose]
    )
    np.testing.assert_allclose(on.z[1, 3:], sensed[:-3], atol=1e-5)
    np.testing.assert_allclose(on.z[1, :3], np.broadcast_to(sensed[0], (3, 5)), atol=1e-5)
    assert np.abs(sensed[3:] - sensed[:-3]).max() > 0.01  # the readings changed: a delay shows
    np.testing.assert_array_equal(on.R_meas[1], on.pose[1])


def test_exp4_holds_at_a_saddle_point_from_the_finder(noise_free):
    ps, params, res, final, rec = noise_free
    saddles = field.critical_points(ps[3].field)
    sxy = saddles.xy_m[saddles.kind == "saddle"]
    d = float(ps[3].cluster_size)
    for pose in final.pose[_exp(4)]:
        centre = pose[1:, :2].mean(0)
        # Eq. 3 balances the longitudinal pairs about the centre of robots 2-5 ...
        assert np.min(np.linalg.norm(sxy - centre, axis=1)) < 0.15
        # ... which is d/2 ahead of robot 1, the cluster's position (footnote 3).
        assert np.min(np.linalg.norm(sxy - pose[0, :2], axis=1)) < d / 2 + 0.15


def test_online_metrics_match_the_recorded_history(noise_free):
    ps, params, res, final, rec = noise_free
    for i in range(len(res["success"])):
        active = rec.active[i] & np.all(np.abs(rec.pose[i, :, :, :2]) <= 2.5, axis=(1, 2))
        acquired = np.cumsum(rec.s[i] == 1) > 0
        take = active & acquired
        err = rec.tracking_err_m[i][take]
        np.testing.assert_allclose(res["tracking_rms_m"][i], np.sqrt(np.mean(err**2)), rtol=1e-4)
        d_err = rec.C[i][active][:, 3:7] - float(params.cluster_size[i])
        np.testing.assert_allclose(
            res["rms_d2_m"][i], np.sqrt(np.mean(d_err[:, 0] ** 2)), rtol=1e-4
        )
        np.testing.assert_allclose(
            res["rms_d5_m"][i], np.sqrt(np.mean(d_err[:, 3] ** 2)), rtol=1e-4
        )
        beta = rec.C[i][active][:, 7:10]
        np.testing.assert_allclose(
            res["rms_beta4_rad"][i], np.sqrt(np.mean(beta[:, 1] ** 2)), rtol=1e-4
        )
        s = rec.s[i][active]
        assert res["n_switches"][i] == np.count_nonzero(s[1:] != s[:-1])
        first_on = np.argmax(rec.s[i] == 1)
        np.testing.assert_allclose(res["t_acquire_s"][i], rec.t_s[i][first_on], atol=1e-5)


def test_a_finished_trial_stops_changing(noise_free):
    ps, params, res, final, rec = noise_free
    for i in np.nonzero(res["goal_reached"])[0]:
        done_from = np.argmin(rec.active[i])
        assert done_from > 0 and not rec.active[i, done_from:].any()
        frozen = rec.pose[i, done_from:]
        np.testing.assert_array_equal(frozen, np.broadcast_to(frozen[0], frozen.shape))
        np.testing.assert_array_equal(final.pose[i], frozen[0])


# One program for every parameter set of a Static: parameters and state are its arguments
# (closed over, they would be constants, and each set would compile a program of its own).
_rollout_from = jax.jit(
    lambda p, state, k, static: rollout.rollout_from(p, state, k, static, record=True),
    static_argnums=3,
)


def _two_noise_draws(params, static, key):
    """The same initial state run with two different noise keys."""
    params = jax.tree.map(jnp.asarray, params)
    state = rollout.init(params, key, static)
    return tuple(_rollout_from(params, state, jax.random.key(k), static) for k in (11, 12))


@pytest.fixture(scope="module")
def short_static():
    return config.paper_params(4, "none", ["duration_s=3"])[1]


def test_with_every_effect_at_zero_a_trial_is_deterministic(short_static):
    params, _ = config.paper_params(4, "none", ["duration_s=3"])
    (sa, ra), (sb, rb) = _two_noise_draws(params, short_static, jax.random.key(3))
    for a, b in zip(jax.tree.leaves(ra), jax.tree.leaves(rb), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _first_step(overrides, static):
    params, _ = config.paper_params(4, "none", ["duration_s=3", *overrides])
    return _two_noise_draws(params, static, jax.random.key(5))


EFFECTS = {
    # override: (record fields that must change at step 0, fields that must not)
    "noise.sensor_sigma=0.01": ({"z"}, {"pose", "R_meas"}),
    "noise.tracking_sigma_x_m=0.01": ({"R_meas"}, {"pose", "z"}),
    "noise.dropout_prob=0.5": ({"applied"}, {"pose", "z", "R_meas", "cmd"}),
    "noise.latency_jitter_s=0.5": ({"applied"}, {"pose", "z", "R_meas", "cmd"}),
}


@pytest.mark.parametrize("override", list(EFFECTS))
def test_each_random_effect_changes_what_it_should_and_nothing_else(override, short_static):
    changes, keeps = EFFECTS[override]
    (_, ra), (_, rb) = _two_noise_draws(
        config.paper_params(4, "none", ["duration_s=3", override])[0],
        short_static,
        jax.random.key(5),
    )
    (_, r0), _ = _first_step([], short_static)
    steps = slice(0, 10)
    for name in changes:  # differs between noise draws (it is random) ...
        a, b = np.asarray(getattr(ra, name))[steps], np.asarray(getattr(rb, name))[steps]
        assert not np.array_equal(a, b), name
    for name in keeps:  # ... while at step 0 the rest equals the effect-free trial
        np.testing.assert_array_equal(
            np.asarray(getattr(ra, name))[0], np.asarray(getattr(r0, name))[0], err_msg=name
        )


def test_banding_is_fixed_in_space_within_a_trial_and_differs_between_trials(short_static):
    params, _ = config.paper_params(4, "none", ["duration_s=3", "noise.banding_sigma=0.05"])
    (_, ra), (_, rb) = _two_noise_draws(params, short_static, jax.random.key(5))
    # Same trial (same banding), different per-step noise keys: readings identical.
    np.testing.assert_array_equal(np.asarray(ra.z), np.asarray(rb.z))
    (_, r0), _ = _first_step([], short_static)
    assert not np.array_equal(np.asarray(ra.z)[0], np.asarray(r0.z)[0])
    np.testing.assert_array_equal(np.asarray(ra.pose)[0], np.asarray(r0.pose)[0])
    (_, rc), _ = _two_noise_draws(params, short_static, jax.random.key(6))
    assert not np.array_equal(np.asarray(ra.z)[0], np.asarray(rc.z)[0])


def test_fixed_latency_delays_commands_by_whole_servo_steps(short_static):
    (_, r0), _ = _first_step([], short_static)
    (_, r3), _ = _first_step(["noise.latency_s=0.3"], short_static)
    cmd, applied = np.asarray(r3.cmd), np.asarray(r3.applied)
    np.testing.assert_array_equal(applied[:3], 0.0)  # nothing has arrived for 0.3 s
    np.testing.assert_array_equal(applied[3:], cmd[:-3])
    np.testing.assert_array_equal(np.asarray(r0.applied), np.asarray(r0.cmd))


def test_quantization_puts_readings_on_the_grey_grid(short_static):
    p, _ = config.paper_params(4, "none", ["duration_s=3", "noise.quantize=true"])
    (_, rq), _ = _first_step(["noise.quantize=true"], short_static)
    grey = np.asarray(field.to_grey(p.field, jnp.asarray(rq.z)))
    res = float(p.field.grey_res)
    np.testing.assert_allclose(grey / res, np.round(grey / res), atol=2e-3)
    (_, r0), _ = _first_step([], short_static)
    assert not np.allclose(
        np.asarray(field.to_grey(p.field, jnp.asarray(r0.z))) / res,
        np.round(np.asarray(field.to_grey(p.field, jnp.asarray(r0.z))) / res),
        atol=2e-3,
    )


def test_every_start_pose_lies_on_the_mat():
    for n in (1, 2, 3, 4):
        params, static = config.paper_params(n, "none")
        pj = jax.tree.map(jnp.asarray, params)
        states = jax.vmap(lambda k, pj=pj, st=static: rollout.init(pj, k, st))(
            batch.trial_keys(0, np.arange(2000))
        )
        assert np.all(np.abs(np.asarray(states.pose)[..., :2]) <= 2.5), n
