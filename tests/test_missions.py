"""Missions: a state machine that sequences primitives (issue 8, item 3).

conf/field/two_bumps_mission.yaml: the five-robot cluster finds the left hill's top, then
descends the crest to the saddle. The legs' goals are checked against the critical-point
finder, the hand-over in recorded trials, and the results against the legs' times.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.engine import batch, config
from jaxnav.engine.config import ConfigError
from jaxnav.model import field, navigation, rollout, scenario


@pytest.fixture(scope="module")
def mission():
    params, static = config.build(config.compose(["field=two_bumps_mission", "noise=none"]))
    n = 16
    res, final, rec = batch.simulate(
        batch.broadcast(params, n), batch.trial_keys(0, range(n)), static, record=True
    )
    return params, {k: np.asarray(v) for k, v in res.items()}, final, rec


def test_legs_chain_their_goals_from_the_critical_points():
    params, _ = config.build(config.compose(["field=two_bumps_mission"]))
    legs = scenario.all_legs(params.nav, params.scenario)
    cp = field.critical_points(params.field)
    top = cp.xy_m[cp.kind == "max"]
    top = top[np.argmin(top[:, 0])]  # the left hill's
    saddle = cp.xy_m[cp.kind == "saddle"][0]
    np.testing.assert_array_equal(legs.primitive, [navigation.EXTREMUM, navigation.FEATURE])
    np.testing.assert_allclose(legs.goal_xy_m, np.stack([top, saddle]), atol=1e-6)
    np.testing.assert_allclose(saddle, [0.0, 0.0], atol=1e-4)
    # The scalar goal fields are the first leg's, the later legs hold only the second;
    # at_leg(1) reads the second's.
    np.testing.assert_array_equal(params.scenario.goal_xy_m, legs.goal_xy_m[0])
    np.testing.assert_array_equal(params.scenario.later_legs.goal_xy_m, legs.goal_xy_m[1:])
    second = rollout.at_leg(jax.tree.map(jnp.asarray, params), jnp.int32(1))
    assert float(second.nav.primitive) == navigation.FEATURE
    np.testing.assert_array_equal(np.asarray(second.scenario.goal_xy_m), legs.goal_xy_m[1])
    # A plain scenario is a mission of one leg.
    plain, _ = config.build(config.compose(["scenario=exp4"]))
    assert plain.scenario.later_legs.primitive.shape == (0,)
    assert scenario.all_legs(plain.nav, plain.scenario).primitive.shape == (1,)
    np.testing.assert_array_equal(
        scenario.all_legs(plain.nav, plain.scenario).goal_xy_m[0], plain.scenario.goal_xy_m
    )


def test_mission_hands_over_at_the_first_goal_and_succeeds_at_the_last(mission):
    params, r, final, rec = mission
    assert r["success"].all() and (r["legs_done"] == 2).all()
    assert np.all(r["t_leg1_s"] < r["t_leg2_s"]) and np.all(r["t_leg2_s"] == r["t_goal_s"])
    leg = np.asarray(rec.leg)
    t = np.asarray(rec.t_s)
    for i in range(len(leg)):
        switch = np.nonzero(np.diff(leg[i]))[0]
        assert len(switch) == 1  # one hand-over, 0 -> 1, when the first leg's goal was held
        assert leg[i, switch[0] + 1] == 1
        np.testing.assert_allclose(t[i, switch[0]], r["t_leg1_s"][i], atol=1e-4)
    # The cluster ends held at the saddle; the tracking RMS is the descent's, from its start.
    assert np.all(r["centre_goal_dist_m"] < 0.15)
    assert np.all(np.isfinite(r["tracking_rms_m"])) and np.all(np.isnan(r["extremum_dist_m"]))
    assert np.all(r["t_acquire_s"] >= r["t_leg1_s"])


def test_a_mission_cut_short_fails_in_its_first_leg():
    params, static = config.build(
        config.compose(["field=two_bumps_mission", "noise=none", "duration_s=8"])
    )
    res, _, _ = batch.simulate(batch.broadcast(params, 4), batch.trial_keys(0, range(4)), static)
    assert not np.asarray(res["success"]).any() and not np.asarray(res["legs_done"]).any()
    assert np.all(np.isnan(np.asarray(res["t_leg2_s"])))


@pytest.mark.parametrize(
    "override, message",
    [
        ("scenario.then=[{primitive: feature}]", r"scenario.then\[0\]=.*not a leg"),
        (
            "scenario.then=[{primitive: spiral, goal: saddle}]",
            r"scenario.then\[0\].primitive=spiral",
        ),
        (
            "scenario.then=[{primitive: feature, goal: extremum}]",
            r"scenario.then\[0\].goal=extremum: not a goal of scenario.then\[0\].primitive=feature",
        ),
        (
            "scenario.then=[{primitive: feature, goal: saddle, travel: 2}]",
            r"scenario.then\[0\].travel=2: not allowed",
        ),
        (
            "scenario.then=[{primitive: contour, goal: none},{primitive: feature, goal: saddle}]",
            r"scenario.then\[0\].goal=none: a leg without a goal never ends",
        ),
    ],
)
def test_bad_legs_are_refused(override, message):
    with pytest.raises(ConfigError, match=message):
        config.compose(["field=two_bumps_mission", override])
