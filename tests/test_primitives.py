"""Extremum finding and contour following with the three-robot triangle (issue 8, item 1).

The triangle's kinematics are checked as the five-robot ones are (tests/test_cluster.py):
against a NumPy reference and a placement built by hand, J J^-1 = I, and the resolved-rate
law. The plane fit and the laws are checked against NumPy and geometry; whole trials against
the critical-point finder and the level they follow.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import test_cluster
from test_cluster import ang_diff

from jaxnav.engine import batch, config
from jaxnav.engine.config import ConfigError
from jaxnav.model import cluster, field, lanes, navigation, scenario

T = cluster.TRIAD
ANGLE_IDX = list(T.angles)  # theta_c, beta, phi1..3


def np_forward(R):
    """Reference forward kinematics in float64: R (..., 3, 3) -> C (..., 9), angles unwrapped."""
    R = np.asarray(R, np.float64)
    x, y, th = R[..., 0], R[..., 1], R[..., 2]
    xc, yc = x.mean(-1), y.mean(-1)
    tc = np.arctan2(y[..., 0] - yc, x[..., 0] - xc)
    a2 = np.arctan2(y[..., 1] - y[..., 0], x[..., 1] - x[..., 0])
    a3 = np.arctan2(y[..., 2] - y[..., 0], x[..., 2] - x[..., 0])
    p = np.hypot(x[..., 1] - x[..., 0], y[..., 1] - y[..., 0])
    q = np.hypot(x[..., 2] - x[..., 0], y[..., 2] - y[..., 0])
    return np.stack([xc, yc, tc, p, q, a3 - a2, *(th[..., i] - tc for i in range(3))], -1)


def place(C):
    """Robots placed by hand for C (k, 9): the triangle drawn with robot 1 at the origin,
    then turned and moved until its centroid and nose direction are C's (float64)."""
    out = []
    for c in np.asarray(C, np.float64):
        xc, yc, tc, p, q, beta = c[:6]
        a2, a3 = np.pi - beta / 2, np.pi + beta / 2  # robots 2 and 3 back-left, back-right
        local = np.array(
            [
                [0.0, 0.0],
                p * np.array([np.cos(a2), np.sin(a2)]),
                q * np.array([np.cos(a3), np.sin(a3)]),
            ]
        )
        local -= local.mean(0)
        turn = tc - np.arctan2(local[0, 1], local[0, 0])
        rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
        xy = local @ rot.T + [xc, yc]
        out.append(np.concatenate([xy, (tc + c[6:9])[:, None]], -1))
    return np.stack(out)


def random_C(rng, k):
    return np.concatenate(
        [
            rng.uniform(-2, 2, (k, 2)),
            rng.uniform(-np.pi, np.pi, (k, 1)),
            rng.uniform(0.3, 1.0, (k, 2)),
            rng.uniform(0.4, 2.4, (k, 1)),
            rng.uniform(-np.pi, np.pi, (k, 3)),
        ],
        -1,
    )


def assert_C_close(C, C_ref, atol=2e-5):
    test_cluster.assert_C_close(C, C_ref, atol, ANGLE_IDX)


def f32(a):
    return jnp.asarray(a, jnp.float32)


# The formation's kinematics in the engine's layout (a trial's axes first, any batch last),
# seen with the batch first as the tests' arrays are.
_forward, _inverse = jax.jit(cluster.triad_forward), jax.jit(cluster.triad_inverse)


def test_triad_forward_and_inverse_against_the_hand_placement():
    rng = np.random.default_rng(0)
    C = random_C(rng, 300)
    R = place(C)
    assert_C_close(np_forward(R), C, atol=1e-9)  # the reference agrees with the placement
    assert_C_close(_forward(f32(R)), C)
    R_eng = np.asarray(_inverse(f32(C)), np.float64)
    np.testing.assert_allclose(R_eng[..., :2], R[..., :2], atol=2e-5)
    np.testing.assert_allclose(ang_diff(R_eng[..., 2], R[..., 2]), 0.0, atol=2e-5)
    assert_C_close(_forward(_inverse(f32(C))), C)
    # The setpoint triangle is equilateral, its nose size / sqrt(3) ahead of the centroid.
    R0 = np.asarray(_inverse(f32([0.0, 0.0, 0.0, 0.5, 0.5, np.pi / 3, 0, 0, 0])))
    side = np.linalg.norm(R0[[1, 2, 0], :2] - R0[:, :2], axis=1)
    np.testing.assert_allclose(side, 0.5, atol=1e-6)
    np.testing.assert_allclose(R0[0, :2], [0.5 / np.sqrt(3), 0.0], atol=1e-6)
    assert R0[1, 1] > 0 > R0[2, 1]  # robot 2 on the left, robot 3 on the right


def test_triad_jacobian_times_inverse_jacobian_is_identity():
    rng = np.random.default_rng(1)
    C = random_C(rng, 40)
    R = place(C)
    jac = jax.vmap(jax.jacfwd(lambda r: T.forward(r.reshape(3, 3))))
    J = np.asarray(jac(f32(R.reshape(-1, 9))), np.float64)
    Jinv = np.asarray(
        jax.vmap(lambda c: jax.jacfwd(T.inverse)(c).reshape(9, 9))(f32(C)), np.float64
    )
    eye = np.broadcast_to(np.eye(9), J.shape)
    np.testing.assert_allclose(J @ Jinv, eye, atol=2e-4)
    # J is the derivative of the reference (central differences).
    h, cols = 1e-6, []
    for j in range(9):
        e = np.zeros(9)
        e[j] = h
        cols.append(
            ang_diff(
                np_forward((R.reshape(-1, 9) + e).reshape(-1, 3, 3)),
                np_forward((R.reshape(-1, 9) - e).reshape(-1, 3, 3)),
            )
            / (2 * h)
        )
    np.testing.assert_allclose(J, np.stack(cols, -1), atol=2e-4)


GAINS = cluster.ClusterGains(np.float32(0.7), np.float32(1.3), np.float32(0.9))
_rr = jax.jit(
    jax.vmap(
        lambda R, v, s: cluster.resolved_rate(T.forward(R), v, s, GAINS, T), in_axes=(0, 0, None)
    )
)


def perfect(rng, k, size):
    C = random_C(rng, k)
    C[:, 3:5], C[:, 5], C[:, 6:] = size, np.pi / 3, 0.0
    return C


def test_triad_resolved_rate_rest_translation_and_turn():
    rng = np.random.default_rng(2)
    k, size = 40, 0.6
    C = perfect(rng, k, size)
    R = place(C)
    at_rest = _rr(f32(R), f32(np.zeros((k, 3))), np.float32(size))
    np.testing.assert_allclose(np.asarray(at_rest), 0.0, atol=2e-5)
    tc = C[:, 2]
    v = np.tile([0.1, -0.05, 0.0], (k, 1))
    want = np.stack(
        [np.cos(tc) * 0.1 + np.sin(tc) * 0.05, np.sin(tc) * 0.1 - np.cos(tc) * 0.05], -1
    )
    R_dot = np.asarray(_rr(f32(R), f32(v), np.float32(size)), np.float64)
    np.testing.assert_allclose(R_dot[..., :2], np.broadcast_to(want[:, None], (k, 3, 2)), atol=2e-5)
    # A pure turn rotates every robot about the centroid (the triangle's position).
    w = 0.3
    R_dot = np.asarray(_rr(f32(R), f32(np.tile([0.0, 0.0, w], (k, 1))), np.float32(size)))
    rel = R[..., :2] - C[:, None, :2]
    np.testing.assert_allclose(R_dot[..., 0], -w * rel[..., 1], atol=2e-5)
    np.testing.assert_allclose(R_dot[..., 1], w * rel[..., 0], atol=2e-5)
    np.testing.assert_allclose(R_dot[..., 2], w, atol=2e-5)


@pytest.mark.parametrize(
    "entry, err, gain", [(3, 0.1, 0.7), (4, -0.12, 0.7), (5, 0.2, 1.3), (7, -0.4, 0.9)]
)
def test_triad_single_shape_error_is_corrected_in_that_entry_only(entry, err, gain):
    rng = np.random.default_rng(3 + entry)
    k, size = 30, 0.6
    C = perfect(rng, k, size)
    C[:, entry] += err
    R = place(C)
    Rd = np.asarray(_rr(f32(R), f32(np.zeros((k, 3))), np.float32(size)), np.float64)
    h = 1e-6
    C_rate = ang_diff(np_forward(R + h * Rd), np_forward(R - h * Rd)) / (2 * h)
    want = np.zeros((k, 9))
    want[:, entry] = -gain * err
    np.testing.assert_allclose(C_rate, want, atol=5e-5)


# ---------------------------------------------------------------------------------------------
# The plane fit and the laws.


@pytest.mark.parametrize("n", [3, 5])
def test_plane_gradient_is_least_squares(n):
    rng = np.random.default_rng(10 + n)
    xy = rng.uniform(-1, 1, (200, n, 2))
    a, b, c = rng.normal(size=(3, 200))
    z_lin = a[:, None] * xy[..., 0] + b[:, None] * xy[..., 1] + c[:, None]
    g, z_mean = lanes.from_lanes(navigation.plane_gradient(*lanes.to_lanes((f32(xy), f32(z_lin)))))
    np.testing.assert_allclose(np.asarray(g), np.stack([a, b], -1), rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(np.asarray(z_mean), z_lin.mean(-1), atol=1e-5)
    z = z_lin + rng.normal(size=z_lin.shape)
    g, _ = lanes.from_lanes(navigation.plane_gradient(*lanes.to_lanes((f32(xy), f32(z)))))
    want = [
        np.linalg.lstsq(np.c_[x, np.ones(n)], zz, rcond=None)[0][:2]
        for x, zz in zip(xy, z, strict=True)
    ]
    np.testing.assert_allclose(np.asarray(g), want, rtol=1e-3, atol=1e-3)


def _nav(**given):
    zero = {k: 0.0 for k in navigation.NavParams._fields}
    return navigation.NavParams(**{**zero, **{k: jnp.float32(v) for k, v in given.items()}})


def _plane_command(nav, xy, z, theta, size):
    """``navigation.plane_command`` of a batch given batch first, (batch, 3)."""
    xy, z, theta = lanes.to_lanes((f32(xy), f32(z), f32(theta)))
    return np.asarray(
        lanes.from_lanes(
            navigation.plane_command(nav, *navigation.plane_gradient(xy, z), theta, f32(size))
        )
    )


def _world(cmd, theta_c):
    """A cluster-frame command (..., 3) as a world velocity (..., 2)."""
    c, s = np.cos(theta_c), np.sin(theta_c)
    return np.stack([c * cmd[..., 0] - s * cmd[..., 1], s * cmd[..., 0] + c * cmd[..., 1]], -1)


def _triangle_on_plane(rng, k, a, b):
    xy = np.asarray(_inverse(f32(perfect(rng, k, 0.5))))[..., :2]
    return xy, a * xy[..., 0] + b * xy[..., 1]


def test_extremum_law_climbs_or_descends_the_gradient():
    rng = np.random.default_rng(20)
    xy, z = _triangle_on_plane(rng, 50, 0.3, -0.4)  # gradient (0.3, -0.4), |g| = 0.5 /m
    theta = rng.uniform(-np.pi, np.pi, 50)
    g_hat = np.array([0.6, -0.8])
    for d in (1.0, -1.0):
        nav = _nav(v_x=0.1, direction=d, primitive=navigation.EXTREMUM)
        cmd = _plane_command(nav, xy, z, theta, 0.5)
        want = np.broadcast_to(d * 0.1 * g_hat, (50, 2))
        np.testing.assert_allclose(_world(cmd, theta), want, atol=1e-5)
        np.testing.assert_allclose(cmd[:, 2], 0.0)
    # Inside the band the speed is proportional: |g| size / band = 0.25 / 0.5 of v_x.
    nav = _nav(v_x=0.1, direction=1.0, band=0.5, primitive=navigation.EXTREMUM)
    cmd = _plane_command(nav, xy, z, theta, 0.5)
    np.testing.assert_allclose(np.linalg.norm(_world(cmd, theta), axis=-1), 0.05, atol=1e-5)


def test_contour_law_follows_the_level_and_corrects_across_it():
    rng = np.random.default_rng(21)
    xy, z = _triangle_on_plane(rng, 50, 0.0, 1.0)  # higher towards +y
    theta = rng.uniform(-np.pi, np.pi, 50)
    z_mean = z.mean(-1)
    # (a band: bang-bang would correct at full speed on either side of a rounding error)
    nav = _nav(v_x=0.1, v_y=0.05, direction=1.0, band=0.1, primitive=navigation.CONTOUR)
    on = nav._replace(level=jnp.asarray(z_mean, jnp.float32))
    v = _world(_plane_command(on, xy, z, theta, 0.5), theta)
    # On the level: along the level set only, heading -x, which keeps the higher side (+y)
    # on the right.
    np.testing.assert_allclose(v[:, 1], 0.0, atol=1e-4)
    np.testing.assert_allclose(v[:, 0], -0.1, atol=1e-4)
    # Below the level it also climbs towards it at v_y; direction -1 reverses the travel.
    low = nav._replace(level=jnp.float32(z_mean.max() + 1), direction=jnp.float32(-1.0))
    below = _plane_command(low, xy, z, theta, 0.5)
    np.testing.assert_allclose(
        _world(below, theta), np.broadcast_to([0.1, 0.05], (50, 2)), atol=1e-4
    )


# ---------------------------------------------------------------------------------------------
# Whole trials, without noise, on conf/field/hill_top.yaml's hill and pit: one compiled
# program for every case.


@pytest.fixture(scope="module")
def trials():
    n = 32
    # (15 s of the contour: under half a loop, so its angle round the hill is unambiguous)
    extra = {"hill_top": [], "pit_bottom": [], "hill_contour": ["duration_s=15"]}
    built = {
        name: config.build(config.compose([f"field={name}", "noise=none", *more]))
        for name, more in extra.items()
    }
    static = built["hill_top"][1]  # the longest; the contour's trials stop at its duration
    assert static.formation == "triad" and all(s.formation == "triad" for _, s in built.values())
    params = batch.stack([p for p, _ in built.values() for _ in range(n)])
    keys = batch.trial_keys(0, np.tile(np.arange(n), len(built)))
    res, _, _ = batch.simulate(jax.tree.map(jnp.asarray, params), keys, static)
    out = {
        name: {k: np.asarray(v)[i * n : (i + 1) * n] for k, v in res.items()}
        for i, name in enumerate(built)
    }
    return out, {name: p for name, (p, _) in built.items()}


@pytest.mark.parametrize(
    "case, kind, where", [("hill_top", "max", (-0.9, 0.45)), ("pit_bottom", "min", (0.9, -0.45))]
)
def test_extremum_finding_reaches_the_critical_point(trials, case, kind, where):
    res, params = trials
    r = res[case]
    cp = field.critical_points(params[case].field)
    target = cp.xy_m[cp.kind == kind]
    assert len(target) == 1  # the finder's, not the Gaussian's centre (the other pulls it)
    np.testing.assert_allclose(target[0], where, atol=0.02)
    np.testing.assert_allclose(params[case].scenario.goal_xy_m, target[0], atol=1e-6)
    assert r["success"].all() and r["goal_reached"].all()
    final = np.stack([r["final_x_m"], r["final_y_m"]], -1)  # the centroid
    dist = np.linalg.norm(final - target[0], axis=1)
    assert np.all(dist < 0.1)  # the goal radius, held for 5 s
    np.testing.assert_allclose(r["extremum_dist_m"], dist, atol=1e-4)
    assert np.all(np.isnan(r["tracking_rms_m"])) and np.all(np.isnan(r["level_rms"]))


def test_contour_following_holds_the_level(trials):
    res, params = trials
    r = res["hill_contour"]
    assert r["success"].all() and not r["goal_reached"].any()
    assert np.median(r["level_rms"]) < 0.01  # scalar units; level_tol 0.05
    assert np.all(np.isnan(r["extremum_dist_m"])) and np.all(r["rms_p_m"] < 0.05)
    # The law holds the mean of the three readings at the level, not the centroid's value:
    # with a 0.5 m triangle on a hill of sigma 0.6 m the centroid sits well inside the level
    # set (r = 0.71 m). Brute force: along the ray from the hill through the final centroid,
    # the radius where a perfect triangle of the final heading reads 0.5 on average.
    end = np.stack([r["final_x_m"], r["final_y_m"]], -1)
    hill = np.array([-0.9, 0.45])
    radius = np.linalg.norm(end - hill, axis=1)
    ray = (end - hill) / radius[:, None]
    R_grid = np.linspace(0.4, 0.9, 1001)
    C = np.zeros((len(end), len(R_grid), 9))
    C[..., :2] = hill + R_grid[None, :, None] * ray[:, None]
    C[..., 2], C[..., 3:5], C[..., 5] = r["final_theta_rad"][:, None], 0.5, np.pi / 3
    robots = np.asarray(_inverse(f32(C)))[..., :2]
    mean_z = np.asarray(field.value(params["hill_contour"].field, f32(robots))).mean(-1)
    R_star = R_grid[np.argmin(np.abs(mean_z - 0.5), axis=1)]
    np.testing.assert_allclose(radius, R_star, atol=0.02)
    assert np.all(radius < 0.68)  # inside the level set
    # It went round the hill clockwise (the hill on the right, d = +1): about 1.5 m (v_x for
    # 15 s) along a loop of radius about 0.6 m, 2.5 rad.
    start = np.array([-1.53, 0.77]) - hill
    rel = end - hill
    turned = np.arctan2(start[0] * rel[:, 1] - start[1] * rel[:, 0], rel @ start)
    assert np.all((turned > -3.1) & (turned < -1.8))


def test_exp4_extremum_goal_is_its_maximum():
    cp = field.critical_points(field.paper_field(4))
    start = np.asarray(field.centerline_point(field.paper_field(4), jnp.float32(-0.45)))
    goal = scenario.extremum_goal(field.paper_field(4), start, 1.0)
    np.testing.assert_allclose(goal, cp.xy_m[cp.kind == "max"][0])
    with pytest.raises(ValueError, match="no min on the mat"):
        scenario.extremum_goal(field.paper_field(4), start, -1.0)


def test_triad_config_errors():
    with pytest.raises(ConfigError, match=r"scenario.formation=triad: .*five-robot"):
        config.compose(["scenario.formation=triad"])
    with pytest.raises(
        ConfigError,
        match=r"scenario.goal=saddle: not a goal of "
        r"scenario.primitive=extremum; .* extremum",
    ):
        config.compose(["field=hill_top", "scenario.goal=saddle"])
    with pytest.raises(ConfigError, match=r"scenario.primitive=spiral"):
        config.compose(["scenario.primitive=spiral"])
