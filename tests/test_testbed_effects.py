"""The testbed's effects beyond the paper's list (issue 15): sensor footprint, tracking delay,
robot-to-robot differences of wheels, motors and sensors, and wheel slip.

Each is checked against an independent computation (the NumPy loop, brute-force averaging,
the kinematics of uniform motion) and in the direction physics says on one trajectory; at
zero the effects' code is not traced at all (``Static.testbed``), so the step is the one
without them.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from _engine import states_and_records

from jaxnav import numpy_loop as nl
from jaxnav.engine import batch, config, runner
from jaxnav.engine.config import ConfigError
from jaxnav.model import field, lanes, omnidrive, randoms, rollout, sensing

EFFECTS = [
    "noise.footprint_m=0.004",
    "noise.tracking_delay_s=0.15",
    "noise.wheel_radius_sigma=0.03",
    "noise.motor_gain_sigma=0.1",
    "noise.sensor_gain_sigma=0.05",
    "noise.sensor_offset_sigma=0.02",
]


def test_the_effects_are_traced_only_when_some_trial_has_one(tmp_path):
    assert not config.paper_params(1, "paper")[1].testbed
    for ov in EFFECTS + ["noise.slip_sigma=0.05"]:
        assert config.paper_params(1, "none", [ov])[1].testbed, ov
    # A grid where one point has an effect runs them for every point (one program).
    from jaxnav.engine.plan import build_grid, parse

    static = build_grid(parse(["scenario=exp1", "noise=none", "noise.slip_sigma=0,0.05"])).static
    assert static.testbed
    params, static = config.paper_params(1, "none")
    st = jax.eval_shape(lambda k: rollout.init(params, k, static), jax.random.key(0))
    assert st.hw is None and st.cal is None and st.pose_hist is None and st.band.seen is None


@pytest.mark.slow
def test_a_points_rows_do_not_depend_on_the_effects_of_other_grid_points(tmp_path):
    # The noise=paper rows of noise=paper,calibrated once differed from those of noise=paper
    # alone (trial 0's tracking RMS 0.0512 against 0.0772): every point drew 9n words a step
    # instead of 6n, and ran in a program that traced the effects (XLA fused it differently).
    small = ["scenario=exp4", "duration_s=8", "trials=8", "record=0", "figures=false"]
    alone, _ = runner.run_sweep([*small, "noise=paper"], out_dir=tmp_path / "alone")
    mixed, _ = runner.run_sweep([*small, "noise=paper,calibrated"], out_dir=tmp_path / "mixed")
    paper = mixed[mixed["noise"] == "paper"].reset_index(drop=True)
    metrics = [c for c in alone.columns if c not in ("grid_point", "noise")]
    pd.testing.assert_frame_equal(paper[metrics], alone[metrics])
    calibrated = mixed[mixed["noise"] == "calibrated"]
    assert not np.array_equal(calibrated["tracking_rms_m"], paper["tracking_rms_m"])


def test_step_draws_are_prefix_stable_and_the_slips_words_are_their_own():
    key = jax.random.key(11)
    off = rollout.StepDraws.of(key, 5, testbed=False)
    on = rollout.StepDraws.of(key, 5, testbed=True)
    for name in ("track", "sense", "drop", "jitter"):
        np.testing.assert_array_equal(getattr(off, name), getattr(on, name), err_msg=name)
    # The slip's words come from counters the other 6n words do not use.
    slip_words = randoms.words(key, 15, first=30)
    assert not np.isin(np.asarray(slip_words), np.asarray(randoms.words(key, 30))).any()
    np.testing.assert_array_equal(on.slip, randoms.normal(slip_words).reshape(5, 3))


@pytest.mark.parametrize(
    "overrides, says",
    [
        (["noise.tracking_delay_s=0.8"], "sim.max_tracking_delay_s"),
        (["noise.wheel_radius_sigma=0.5"], "noise.wheel_radius_sigma=0.5"),
        (["noise.slip_sigma=-0.1"], "noise.slip_sigma=-0.1"),
    ],
)
def test_bad_values_are_refused_by_name(overrides, says):
    with pytest.raises(ConfigError, match=says.replace(".", r"\.")):
        config.compose(["scenario=exp1", *overrides])


@pytest.fixture(scope="module")
def effects_run():
    """A noise-free exp 1 trial with print banding and every effect but slip (whose stream
    the NumPy loop cannot share), exact encoders: engine states before every step."""
    params, static = config.paper_params(
        1, "none", ["robot.counts_per_rev=0", "noise.banding_sigma=0.05", *EFFECTS]
    )
    static = dataclasses.replace(static, n_steps=120)
    key = batch.trial_keys(0, np.arange(1))[0]
    states, recs = jax.jit(lambda p: states_and_records(p, key, static))(params)
    return nl.params_from(params, static), jax.tree.map(np.asarray, (states, recs))


def test_one_step_matches_the_numpy_loop_with_the_effects_on(effects_run):
    """From the engine's state at every step, the NumPy loop (its own footprint attenuation,
    delay interpolation, per-wheel radius and gain, per-robot sensor gain and offset) gives the
    same readings, commands and next pose to float32 rounding, except where a reading sits at
    a bang-bang sign change."""
    p, (states, recs) = effects_run
    assert np.ptp(states.hw.wheel_scale[0]) > 0.01 and np.ptp(states.hw.motor_scale[0]) > 0.05
    assert np.ptp(states.cal.gain[0]) > 0.02 and np.ptp(states.cal.offset[0]) > 0.01
    rng = np.random.default_rng(0)
    errs, z_err, cmd_err = [], [], []
    for t in range(len(recs.t_s) - 1):
        s1 = nl.step(p, nl.state_from(jax.tree.map(lambda a, t=t: a[t], states)), rng)
        d = s1.pose - states.pose[t + 1]
        d[:, 2] = nl.wrap(d[:, 2])
        errs.append(np.abs(d).max())
        z_err.append(np.abs(s1.z - recs.z[t]).max())
        cmd_err.append(np.abs(s1.cmd - recs.cmd[t]).max())
    errs = np.array(errs)
    assert max(z_err) < 1e-5
    assert np.median(cmd_err) < 1e-5 and np.median(errs) < 1e-6
    assert np.mean(errs < 1e-5) > 0.9, np.mean(errs < 1e-5)
    # The controller saw poses 0.15 s old: the tracked pose is not the true one.
    lag = np.abs(recs.R_meas[10:, :, :2] - recs.pose[10:, :, :2]).max()
    assert lag > 1e-3


def test_tracking_delay_reports_uniform_motion_where_it_was():
    """Robots moving uniformly (headings through the +-pi wrap): a delay of 0.23 s reports
    each pose 0.23 s back along its motion, exactly (linear interpolation of linear motion)."""
    dt, n_slots = 0.1, 5
    v = np.array([[0.1, -0.05, 0.8]] * 5) * np.arange(1, 6)[:, None] / 3
    p0 = np.array([[0.3, -0.2, 3.0]] * 5)
    noise = config.paper_params(1, "none", ["noise.tracking_delay_s=0.23"])[0].noise
    hist = sensing.init_history(jnp.asarray(p0, jnp.float32), n_slots)
    for t in range(1, 8):
        pose = p0 + v * t * dt
        pose[:, 2] = nl.wrap(pose[:, 2])
        seen, hist = sensing.delayed(noise, hist, jnp.asarray(pose, jnp.float32), dt)
    want = p0 + v * (7 * dt - 0.23)
    got = np.asarray(seen, np.float64)
    err = got - want
    err[:, 2] = nl.wrap(err[:, 2])
    np.testing.assert_allclose(err, 0.0, atol=2e-6)
    # At zero delay the true pose itself, bit for bit.
    noise0 = noise._replace(tracking_delay_s=np.float32(0.0))
    pose = jnp.asarray(p0 + 0.01, jnp.float32)
    np.testing.assert_array_equal(np.asarray(sensing.delayed(noise0, hist, pose, dt)[0]), pose)


def test_footprint_averages_the_banding_as_a_spot_would():
    """A Gaussian spot of std 4 mm: the reading's banding equals the banding of the print
    averaged over the spot by brute force (Gauss-Hermite quadrature across the bands), and
    its std over space falls below the point sensor's."""
    base = config.paper_params(
        1, "none", ["noise.banding_sigma=0.05", "noise.banding_wavelength_min_m=0.01"]
    )[0].noise
    spot = base._replace(footprint_m=np.float32(0.004))
    key = jax.random.key(3)
    point_band = sensing.draw_banding(base, key, 8)
    spot_band = sensing.draw_banding(spot, key, 8, footprint=True)
    y = np.linspace(-2.0, 2.0, 4001)
    y32 = jnp.asarray(y, jnp.float32)
    seen = np.asarray(sensing.banding_at(spot, spot_band, y32), np.float64)
    nodes, weights = np.polynomial.hermite_e.hermegauss(40)  # E[f(y + s N(0,1))]
    k, ph = np.asarray(point_band.wavenumber, np.float64), np.asarray(point_band.phase)
    amp = 0.05 * np.sqrt(2.0 / 8)
    printed = amp * np.cos(np.multiply.outer(y[:, None] + 0.004 * nodes, k) + ph).sum(-1)
    brute = printed @ weights / weights.sum()
    np.testing.assert_allclose(seen, brute, atol=2e-6)
    point = np.asarray(sensing.banding_at(base, point_band, y32))
    assert seen.std() < 0.9 * point.std()


def _drive(hw=None, slip=None, n_servo=30, v=(0.1, 0.0, 0.0), n=1):
    """Robots held at body command ``v`` for ``n_servo`` servo periods from rest; poses
    (n_servo + 1, n, 5, 3)."""
    params, static = config.paper_params(1, "none", ["robot.counts_per_rev=0"])
    # The n clusters as one batch in the engine's layout: robots' axes first, the batch last.
    cmd = lanes.to_lanes(jnp.broadcast_to(jnp.asarray(v, jnp.float32), (n, 5, 3)))
    hw = (
        None
        if hw is None
        else lanes.to_lanes(omnidrive.Hardware(*(jnp.broadcast_to(h, (n, 5, 3)) for h in hw)))
    )

    def period(carry, slip_t):
        pose, wheels, w_est = carry
        pose, wheels, w_est = omnidrive.drive(
            params.robot, pose, wheels, w_est, cmd, jnp.float32(0.1), static.substeps, hw, slip_t
        )
        return (pose, wheels, w_est), pose

    init = lanes.to_lanes(
        (jnp.zeros((n, 5, 3)), omnidrive.init_wheels((n, 5)), jnp.zeros((n, 5, 3)))
    )
    xs = None if slip is None else jnp.moveaxis(slip, 1, -1)
    _, poses = jax.lax.scan(period, init, xs, length=n_servo)
    return np.concatenate([np.zeros((1, n, 5, 3)), np.moveaxis(np.asarray(poses), -1, 1)])


def test_larger_wheels_drive_further_and_weaker_motors_only_later():
    """The wheel loop holds the commanded wheel speed, so a 5 % larger wheel radius drives
    5 % further (steady state), and a 20 % weaker motor reaches the same speed, later."""
    nominal = _drive()
    ones = jnp.ones((1, 5, 3))
    bigger = _drive(omnidrive.Hardware(ones * 1.05, ones))
    weaker = _drive(omnidrive.Hardware(ones, ones * 0.8))
    speed = lambda poses: (poses[-1] - poses[-11])[..., 0] / 1.0  # noqa: E731 (last 1 s)
    np.testing.assert_allclose(speed(bigger), 1.05 * speed(nominal), rtol=2e-3)
    np.testing.assert_allclose(speed(weaker), speed(nominal), rtol=2e-3)
    assert (weaker[2, ..., 0] < nominal[2, ..., 0] - 1e-4).all()  # behind after 0.2 s
    # Hardware of ones is the nominal robot (to float32 rounding).
    np.testing.assert_allclose(_drive(omnidrive.Hardware(ones, ones)), nominal, atol=1e-6)


def test_slip_spreads_the_robots_without_biasing_them():
    """Slip factors of std 0.1 per servo period on 64 robots: their end points spread by
    about 0.1 x speed x sqrt(periods) x period along the motion, their mean stays."""
    n, n_servo, sigma = 64, 30, 0.1
    slip = omnidrive.slip_factors(
        jnp.float32(sigma), jax.random.normal(jax.random.key(0), (n_servo, n, 5, 3))
    )
    nominal = _drive(n_servo=n_servo, n=1)[-1, 0, :, 0]
    x = _drive(slip=slip, n_servo=n_servo, n=n)[-1, ..., 0]  # (n, 5)
    expect = sigma * 0.1 * 0.1 * np.sqrt(n_servo)  # sum of independent per-period errors
    assert 0.7 * expect < x.std() < 1.3 * expect, (x.std(), expect)
    assert abs(x.mean() - nominal.mean()) < 4 * expect / np.sqrt(x.size)
    eps = jax.random.normal(jax.random.key(1), (5, 3))
    np.testing.assert_array_equal(np.asarray(omnidrive.slip_factors(jnp.float32(0), eps)), 1.0)


def _lateral_offsets(sensors):
    """Exp 3's wide ridge, noise-free, one start, 40 s, once per sensor calibration of
    ``sensors`` (a list of (gains (5,), offsets (5,) [grey])): robot 1's mean signed distance
    from the centerline [m], positive toward robot 2's side, over the steps after the
    first 13 s with s = 1."""
    params, static = config.paper_params(3, "none")
    static = dataclasses.replace(static, testbed=True, n_steps=400)
    key = batch.trial_keys(0, np.arange(1))[0]
    st = rollout.init(params, key, static)
    gains, offsets = (jnp.asarray(np.stack(a), jnp.float32) for a in zip(*sensors, strict=True))
    cals = sensing.SensorCal(gains, offsets)
    run = jax.vmap(
        lambda cal: rollout.rollout_from(
            params, st._replace(cal=cal), rollout.split_key(key).noise, static, record=True
        )[1]
    )
    rec = jax.jit(run)(cals)
    pose = np.asarray(rec.pose, np.float64)  # (variants, steps, 5, 3)
    _, _, v = field.value_and_projection_at(
        params.field, rec.pose[:, :, 0, 0], rec.pose[:, :, 0, 1]
    )
    point = np.asarray(field.centerline_point(params.field, v))  # (variants, steps, 2)
    tangent = np.asarray(field.centerline_tangent(params.field, v))
    cross = lambda d: tangent[..., 0] * d[..., 1] - tangent[..., 1] * d[..., 0]  # noqa: E731
    off = cross(pose[:, :, 0, :2] - point)
    side = np.sign(cross(pose[:, :, 1, :2] - pose[:, :, 0, :2]))
    late = np.asarray(rec.active) & (np.asarray(rec.s) > 0.5) & (np.arange(400) >= 130)
    assert (late.sum(axis=1) > 100).all()
    return np.array([np.mean((off * side)[i][late[i]]) for i in range(len(sensors))])


def test_a_sensor_bias_moves_the_cluster_off_the_ridge_toward_the_side_reading_high():
    """Eq. 4 settles where the lateral differentials cancel: on a ridge, sensors on robot 2's
    side (robots 2, 4) reading 0.05 grey high hold the cluster where those robots are truly
    lower, toward their side; the same bias on robots 3, 5 moves it as far the other way;
    twice the bias, twice as far; a 10 % gain on robots 2, 4 (reading higher where the print
    is bright) moves it toward their side too."""
    ones, zero = np.ones(5), np.zeros(5)
    high24, high35 = np.array([0, 1, 0, 1, 0.0]), np.array([0, 0, 1, 0, 1.0])
    ideal, r24, r35, r24x2, g24 = _lateral_offsets(
        [
            (ones, zero),
            (ones, 0.05 * high24),
            (ones, 0.05 * high35),
            (ones, 0.1 * high24),
            (ones + 0.1 * high24, zero),
        ]
    )
    toward, away = r24 - ideal, ideal - r35
    assert toward > 0.05 and away > 0.05, (ideal, r24, r35)
    assert abs(toward - away) < 0.3 * toward, (toward, away)
    assert 1.6 * toward < r24x2 - ideal < 2.4 * toward, (toward, r24x2 - ideal)
    assert g24 - ideal > 0.03, (ideal, g24)
    np.testing.assert_array_equal(  # zero spreads: ideal sensors, exactly
        np.asarray(sensing.draw_calibration(sensing.NoiseParams(*[0.0] * 9), jax.random.key(0), 5)),
        np.stack([ones, zero]),
    )
