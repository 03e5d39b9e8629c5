"""Controllers beyond the paper's bang-bang (saturated proportional laws, filtered readings,
slow switching) and the adaptive cluster size: each against a plain NumPy or Python
computation, each equal to the paper's controller at zero, and in trials."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_layers import _nav

from jaxnav.engine import batch, config
from jaxnav.model import navigation, supervisor

DT = 0.1


def test_saturated_laws_are_bang_bang_at_zero_band_and_clipped_proportional_above():
    rng = np.random.default_rng(0)
    z = rng.normal(scale=0.2, size=(2000, 5)).astype(np.float32)
    s = rng.choice([-1.0, 0.0, 1.0], size=2000).astype(np.float32)
    z1, z2, z3, z4, z5 = z.T
    for band in (0.0, 0.1, 0.5):
        # The layers take a trial's axes first, any batch last (jaxnav.lanes): z.T is (5, 2000).
        v = np.asarray(navigation.command(_nav(1.0, band=band), jnp.asarray(z.T), jnp.asarray(s))).T

        def shape(x, band=band):
            return np.sign(x) if band == 0 else np.clip(x / band, -1.0, 1.0)

        np.testing.assert_allclose(v[:, 0], s * 0.1 * shape((z2 - z4) + (z3 - z5)), atol=1e-7)
        np.testing.assert_allclose(v[:, 1], 0.1 * shape((z2 - z3) + (z4 - z5)), atol=1e-7)
        np.testing.assert_allclose(v[:, 2], 0.3 * shape((z4 - z5) - (z2 - z3)), atol=1e-6)
        inside = np.abs((z2 - z4) + (z3 - z5)) < band
        assert band == 0 or 0 < inside.sum() < len(inside)  # both regimes exercised
    paper = navigation.command(_nav(1.0), jnp.asarray(z.T), jnp.asarray(s))
    assert np.array_equal(
        np.asarray(paper),
        np.asarray(navigation.command(_nav(1.0, band=0.0), jnp.asarray(z.T), jnp.asarray(s))),
    )


def _filter_numpy(z, tau):
    alpha, out = DT / (tau + DT), [z[0]]
    for zt in z[1:]:
        out.append(out[-1] + alpha * (zt - out[-1]))
    return np.array(out)


@pytest.mark.parametrize("tau", [0.0, 0.3, 2.0])
def test_reading_filter_is_the_exponential_filter(tau):
    z = np.random.default_rng(1).normal(size=(200, 5)).astype(np.float32)
    p, zf, got = _nav(filter_tau_s=tau), jnp.zeros(5), []
    for t in range(len(z)):
        zf = navigation.filtered(p, zf, jnp.asarray(z[t]), DT, jnp.bool_(t == 0))
        got.append(np.asarray(zf))
    if tau == 0:
        assert np.array_equal(np.array(got), z)  # exactly the raw readings
    np.testing.assert_allclose(np.array(got), _filter_numpy(z, tau), rtol=1e-5, atol=1e-6)
    # Its step response reaches 1 - 1/e near t = tau (discretely, within a servo period).
    if tau > 0:
        step = _filter_numpy(np.ones((100, 1)) * (np.arange(100) > 0)[:, None], tau)[:, 0]
        assert abs(np.argmax(step >= 1 - np.exp(-1)) * DT - tau) <= DT + 1e-9


def _machine_python(crit_on, crit_off, s_off, dwell_steps):
    """The switching rule written out: s follows the criterion (the "on" one while s = 1)
    once it has disagreed with s for dwell_steps consecutive steps."""
    s, pending, out = None, 0, []
    for t in range(len(crit_on)):
        want = 1.0 if (crit_off[t] if s == 1.0 else crit_on[t]) else s_off
        if s is None:
            s = want
        elif want != s:
            pending += 1
            if pending >= dwell_steps:
                s, pending = want, 0
        else:
            pending = 0
        out.append(s)
    return np.array(out)


@pytest.mark.parametrize("hysteresis,dwell_s", [(0.0, 0.0), (0.2, 0.0), (0.0, 0.5), (0.2, 0.3)])
def test_slow_switching_against_the_rule_written_out(hysteresis, dwell_s):
    rng = np.random.default_rng(2)
    # A slowly varying straddle with noise, so the criterion chatters near its threshold.
    t = np.arange(400)
    base = 0.4 * np.sin(t / 25.0)[:, None] * np.array([0, -1, -1, 0, 0])
    z = (base + rng.normal(scale=0.15, size=(400, 5))).astype(np.float32)
    margin = 0.05
    p = _nav(1.0, margin=margin, hysteresis=hysteresis, dwell_s=dwell_s)
    s, pending, got = jnp.float32(1.0), jnp.int32(0), []
    for k in range(len(z)):
        s, pending = supervisor.switch(p, s, pending, jnp.asarray(z[k]), DT, jnp.bool_(k == 0))
        got.append(float(s))
    on = np.asarray(supervisor.criterion(jnp.asarray(z.T), 1.0, margin))
    off = np.asarray(supervisor.criterion(jnp.asarray(z.T), 1.0, margin - hysteresis))
    want = _machine_python(on, off, -1.0, round(dwell_s / DT))
    np.testing.assert_array_equal(np.array(got), want)
    paper = np.asarray(supervisor.next_state(jnp.asarray(z.T), 1.0, margin, -1.0))
    switches = np.count_nonzero(np.diff(want))
    if hysteresis == dwell_s == 0:
        np.testing.assert_array_equal(want, paper)  # the paper's memoryless machine
    else:
        assert switches < np.count_nonzero(np.diff(paper))  # slower switching


def test_size_law_against_numpy():
    rng = np.random.default_rng(3)
    z = rng.normal(scale=0.3, size=(3000, 5)).astype(np.float32)
    size = rng.uniform(0.25, 1.05, 3000).astype(np.float32)
    s = rng.choice([-1.0, 1.0], 3000).astype(np.float32)
    for d in (1.0, -1.0):
        p = _nav(d, size_rate_m_s=0.05, size_contrast=0.15, size_min_m=0.3, size_max_m=1.0)
        got = np.asarray(
            navigation.next_size(p, jnp.asarray(size), jnp.asarray(z.T), jnp.asarray(s), DT)
        )
        c = d * (z[:, 0] - 0.5 * (z[:, 1] + z[:, 2]))
        step = DT * 0.05
        want = size + step * np.clip((0.15 - c) / 0.15, -1, 1)
        # Inside [0.3, 1.0] it stays there; outside, it moves towards it at the full rate.
        want = np.clip(want, np.minimum(0.3, size + step), np.maximum(1.0, size - step))
        want = np.where(s == 1.0, want, size)
        np.testing.assert_allclose(got, want, rtol=1e-6)
        assert np.any(got > size) and np.any(got < size)
        assert np.all(np.abs(got - size) <= step * (1 + 1e-5))
        outside = (s == 1.0) & ((size < 0.3 - step) | (size > 1.0 + step))
        assert outside.any() and np.all(np.abs(got - size)[outside] >= step * (1 - 1e-5))
    frozen = navigation.next_size(
        _nav(1.0), jnp.asarray(size), jnp.asarray(z.T), jnp.ones(3000), DT
    )
    assert np.array_equal(np.asarray(frozen), size)  # rate 0: the paper's constant size


def _trials(n_exp, controller, overrides=(), n=6):
    params, static = config.paper_params(n_exp, "none", [f"controller={controller}", *overrides])
    res, _, rec = batch.simulate(
        batch.broadcast(params, n), batch.trial_keys(0, range(n)), static, record=True
    )
    return jax.tree.map(np.asarray, res), jax.tree.map(np.asarray, rec)


def test_adaptive_size_grows_on_the_wide_ridge_and_shrinks_on_the_narrow_one():
    """Exp 3's wide ridge needs 0.8 m (Section IV-C), exp 4's narrow one 0.5 m (IV-D): from
    the wrong end of the range the size law moves towards them, the fixed size does not."""
    wide, rec = _trials(3, "adaptive", ["cluster_size=0.3"])
    assert np.all(wide["cluster_size_final_m"] > 0.6), wide["cluster_size_final_m"]
    assert np.all(rec.size_m[:, 0] == np.float32(0.3))  # it starts at the configured size
    assert np.all(np.diff(rec.size_m, axis=1) <= 0.02 * DT + 1e-6)  # at most its rate
    narrow, _ = _trials(4, "adaptive", ["cluster_size=0.8"])
    # (one trial in six may spend too little time on the feature to shrink: it adapts
    # only while s = 1)
    assert (narrow["cluster_size_final_m"] < 0.6).sum() >= 5, narrow["cluster_size_final_m"]
    fixed, _ = _trials(3, "paper", ["cluster_size=0.3"])
    assert np.all(fixed["cluster_size_final_m"] == np.float32(0.3))


@pytest.mark.parametrize("controller", ["proportional", "filtered", "slow"])
def test_each_controller_runs_the_paper_experiments(controller):
    """Noise-free, each controller acquires exp 1's trench and exp 4's ridge and follows the
    trench to its end; all but the filtered one hold exp 4's saddle. (The filter's lag turns
    the bang-bang hold into a wider limit cycle, outside the goal radius: a finding, which
    the shipped sweep shows under the paper's effects too.)"""
    for n_exp in (1, 4):
        res, _ = _trials(n_exp, controller)
        assert res["acquired"].all(), (n_exp, res)
        if n_exp == 1 or controller != "filtered":
            assert res["success"].mean() >= 5 / 6, (n_exp, res)
        else:
            assert (res["centre_goal_dist_m"] < 0.4).all(), res  # near the saddle, not on it
