"""Scalar fields (Appendix B, Tables 9-10) against an independent float64 NumPy reference.

The reference below types Table 9 and Table 10 in again (it never reads ``field.PAPER_TABLE``)
and finds the centerline distance by brute force: the squared distance is sampled densely
along the centerline, every sampled local minimum is refined by golden-section search and the
smallest is kept. The reference itself is checked against the exact answer from the real roots
of the stationarity polynomial.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.model import field
from jaxnav.model.field import _paper

SCALE = 1.25  # metres per field unit: the +-2 unit field printed at +-2.5 m
HALF_M = 2.5  # half side of the printed mat [m]

# Table 9 (and the centerlines of its last row as u = a0 + a1 v + a2 v^2 + a3 v^3), typed in.
TABLE9 = {
    1: dict(h=-8.0, x_s=0.0, y_s=-0.125, d_hv=0.7, line=(0.0, -1.0, 0.0, 0.0), nl=False),
    2: dict(h=-5.0, x_s=0.0, y_s=0.2, d_hv=0.7, line=(0.5, -1.0, -0.5, 0.0), nl=False),
    3: dict(h=1.0, x_s=-0.075, y_s=-0.075, d_hv=1.5, line=(0.0, 0.0, 0.0, 1.0), nl=False),
    4: dict(h=1.0, x_s=-0.075, y_s=-0.075, d_hv=0.5, line=(0.0, 0.0, 0.0, 1.0), nl=True),
}
# Table 10: grey min, grey max, grey resolution.
TABLE10 = {
    1: (0.1, 1.0, 0.0001),
    2: (0.2, 0.95, 0.001),
    3: (0.05, 1.0, 0.0001),
    4: (0.05, 1.0, 0.001),
}
# Parameter ranges searched by the brute force (field units). That they hold every nearest
# point is checked on every call (see the end of `ref_project`).
V_RANGE = {1: (-5.5, 5.5), 2: (-6.0, 6.0), 3: (-2.0, 2.0), 4: (-2.0, 2.0)}
V_STEP = 1e-3
FIELDS = [1, 2, 3, 4]


@functools.cache
def paper(n):
    return field.paper_field(n)


_value = jax.jit(field.value)
_dist = jax.jit(field.centerline_distance)
_grad = jax.jit(jax.vmap(jax.grad(field.value, argnums=1), in_axes=(None, 0)))
_print_grey = jax.jit(field.print_grey)


def engine(fn, p, xy):
    return np.asarray(fn(p, jnp.asarray(xy, jnp.float32)), np.float64)


# ---------------------------------------------------------------------------------------------
# Reference (float64 NumPy).


def _curve(line, v):
    a0, a1, a2, a3 = line
    return a0 + a1 * v + a2 * v**2 + a3 * v**3


def _golden(f, lo, hi, n_iter=60):
    """Vectorised golden-section minimisation of f on [lo, hi] (elementwise)."""
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    for _ in range(n_iter):
        c, d = b - g * (b - a), a + g * (b - a)
        left = f(c) < f(d)
        a, b = np.where(left, a, c), np.where(left, d, b)
    return 0.5 * (a + b)


def ref_project(line, uv, v_range, chunk=400):
    """Brute-force nearest centerline point of ``uv`` (N, 2) [field units].

    Returns d2 (N,) squared distance, v (N,) nearest parameter and d2_2nd (N,), the squared
    distance of the best other local minimum (inf if there is none): how close the point is to
    the medial axis, where the nearest point jumps and the distance has a kink.
    """
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    vs = np.arange(v_range[0], v_range[1] + 0.5 * V_STEP, V_STEP)
    cs = _curve(line, vs)
    n = len(uv)
    d2 = np.full(n, np.inf)
    vbest = np.zeros(n)
    d2_2nd = np.full(n, np.inf)
    for i0 in range(0, n, chunk):
        X, Y = uv[i0 : i0 + chunk, :1], uv[i0 : i0 + chunk, 1:]
        f = (cs - X) ** 2 + (vs - Y) ** 2
        m = (f[:, 1:-1] <= f[:, :-2]) & (f[:, 1:-1] <= f[:, 2:])
        rows, cols = np.nonzero(m)
        cols = cols + 1
        Xr, Yr = X[rows, 0], Y[rows, 0]

        def fr(v, Xr=Xr, Yr=Yr):
            return (_curve(line, v) - Xr) ** 2 + (v - Yr) ** 2

        vr = _golden(fr, vs[cols - 1], vs[cols + 1])
        fv = fr(vr)
        order = np.lexsort((fv, rows))
        rows, vr, fv = rows[order], vr[order], fv[order]
        first = np.ones(len(rows), bool)
        first[1:] = rows[1:] != rows[:-1]
        r = rows[first] + i0
        d2[r], vbest[r] = fv[first], vr[first]
        # Second-best: the best remaining local minimum at a clearly different parameter.
        other = ~first & (np.abs(vr - vbest[rows + i0]) > 10 * V_STEP)
        np.minimum.at(d2_2nd, rows[other] + i0, fv[other])
    assert np.all(np.isfinite(d2)), "brute force found no interior minimum"
    # The searched range must hold every candidate nearest point: |v - Y| <= d and
    # |c(v) - X| <= d, which for the cubic u = a3 v^3 gives |v| <= ((|X| + d) / |a3|)^(1/3).
    d = np.sqrt(d2)
    lo, hi = uv[:, 1] - d, uv[:, 1] + d
    if line[:3] == (0.0, 0.0, 0.0):
        r = np.cbrt((np.abs(uv[:, 0]) + d) / abs(line[3]))
        lo, hi = np.maximum(lo, -r), np.minimum(hi, r)
    assert np.all(lo > v_range[0] + V_STEP) and np.all(hi < v_range[1] - V_STEP)
    return d2, vbest, d2_2nd


def ref_distance_m(n, xy_m):
    d2, _, _ = ref_project(TABLE9[n]["line"], np.asarray(xy_m, np.float64) / SCALE, V_RANGE[n])
    return np.sqrt(d2) * SCALE


def _xnl(n, u):
    if not TABLE9[n]["nl"]:
        return np.zeros_like(u), np.zeros_like(u)
    on = u < 1.0  # (1 - unitstep(x - 1)) 0.25 (x + 1)^2
    return np.where(on, 0.25 * (u + 1.0) ** 2, 0.0), np.where(on, 0.5 * (u + 1.0), 0.0)


def ref_value(n, xy_m, with_grad=False):
    """Appendix B's z at ``xy_m`` (N, 2) [m], optionally with its gradient [1/m] (envelope
    theorem: the nearest point's motion does not change d^2 to first order)."""
    t = TABLE9[n]
    uv = np.asarray(xy_m, np.float64).reshape(-1, 2) / SCALE
    u, v = uv[:, 0], uv[:, 1]
    d2, vn, _ = ref_project(t["line"], uv, V_RANGE[n])
    A = t["y_s"] * v + 1.0
    xnl, dxnl = _xnl(n, u)
    B = t["x_s"] * u + 1.0 + xnl
    Q = d2 / t["d_hv"] ** 2 + 1.0
    z = t["h"] * A * B / Q
    if not with_grad:
        return z
    dQu = 2.0 * (u - _curve(t["line"], vn)) / t["d_hv"] ** 2
    dQv = 2.0 * (v - vn) / t["d_hv"] ** 2
    zu = t["h"] * A * ((t["x_s"] + dxnl) * Q - B * dQu) / Q**2
    zv = t["h"] * (t["y_s"] * B * Q - A * B * dQv) / Q**2
    return z, np.stack([zu, zv], -1) / SCALE


def mat_points(rng, k, margin=0.0):
    return rng.uniform(-HALF_M + margin, HALF_M - margin, size=(k, 2))


def away_from_cliff(n, xy, tol_units):
    if not TABLE9[n]["nl"]:
        return np.ones(len(xy), bool)
    return np.abs(xy[:, 0] / SCALE - 1.0) > tol_units


def test_reference_distance_matches_exact_polynomial_roots():
    """The brute force agrees with the real roots of d/dv |c(v) - p|^2 = 0 (a test of the test)."""
    rng = np.random.default_rng(0)
    for n in FIELDS:
        line = TABLE9[n]["line"]
        uv = mat_points(rng, 150) / SCALE
        d2_bf, _, _ = ref_project(line, uv, V_RANGE[n])
        P = np.polynomial.Polynomial
        c = P(line)
        for (X, Y), d2 in zip(uv, d2_bf, strict=True):
            f = (c - X) ** 2 + P([-Y, 1.0]) ** 2
            r = f.deriv().roots()
            r = r[np.abs(r.imag) < 1e-7].real
            assert abs(f(r).min() - d2) < 1e-11


# ---------------------------------------------------------------------------------------------
# 1. Field values.


@pytest.mark.parametrize("n", FIELDS)
def test_value_matches_appendix_b(n):
    rng = np.random.default_rng(10 + n)
    xy = mat_points(rng, 4000).astype(np.float32).astype(np.float64)
    xy = xy[away_from_cliff(n, xy, 1e-3)]
    z_ref = ref_value(n, xy)
    z = engine(_value, paper(n), xy)
    err = np.abs(z - z_ref)
    assert np.all(err <= 1e-4 * np.abs(z_ref) + 1e-6), (n, err.max(), xy[np.argmax(err)])
    # h is the height at the origin where the centerline passes through it (exps 1, 3, 4;
    # exp 4's x_nl(0) = 0.25 adds a quarter).
    if n != 2:
        z0 = engine(_value, paper(n), np.zeros((1, 2)))[0]
        assert np.isclose(z0, TABLE9[n]["h"] * (1.25 if TABLE9[n]["nl"] else 1.0), rtol=1e-6)


def test_exp4_cliff_is_where_table9_puts_it():
    """x_nl switches off at x = 1 field unit: z drops by the factor (1 - 0.075 + 1 + 1)/0.925."""
    y = 1.0 * SCALE  # on the centerline u = v^3 = 1
    xy = np.array([[SCALE - 1e-4, y], [SCALE + 1e-4, y]])
    z = engine(_value, paper(4), xy)
    np.testing.assert_allclose(z[0] / z[1], (1 - 0.075 + 1.0) / (1 - 0.075), rtol=1e-3)


# ---------------------------------------------------------------------------------------------
# 2. Centerline distance.


def _adversarial_points(n):
    """Points where the nearest centerline point is hard to find (metres)."""
    g = np.linspace(-HALF_M, HALF_M, 101)
    grid = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    edge = np.linspace(-HALF_M, HALF_M, 101)
    corners = np.array([[s * HALF_M, t * HALF_M] for s in (-1, 1) for t in (-1, 1)])
    edges = np.concatenate(
        [np.stack([edge, np.full_like(edge, s * HALF_M)], -1) for s in (-1, 1)]
        + [np.stack([np.full_like(edge, s * HALF_M), edge], -1) for s in (-1, 1)]
    )
    pts = [corners, edges]
    if TABLE9[n]["line"][3] != 0.0 or TABLE9[n]["line"][2] != 0.0:
        # Near the medial axis: two local minima of the distance almost tie.
        d2, _, d2b = ref_project(TABLE9[n]["line"], grid / SCALE, V_RANGE[n])
        gap = (np.sqrt(d2b) - np.sqrt(d2)) * SCALE
        near = grid[gap < 0.06]
        rng = np.random.default_rng(n)
        jit = near[rng.integers(0, len(near), 1500)] + rng.normal(0, 0.01, (1500, 2))
        pts += [near, np.clip(jit, -HALF_M, HALF_M)]
    if TABLE9[n]["line"][3] != 0.0:
        # The concave sides next to the inflection point (u = v^3 at the origin).
        a = np.linspace(0.0, HALF_M, 41)
        b = np.linspace(-0.8, 0.8, 41)
        side = np.stack(np.meshgrid(a, b), -1).reshape(-1, 2)
        pts += [side, -side]
    return np.concatenate(pts).astype(np.float32).astype(np.float64)


@pytest.mark.parametrize("n", FIELDS)
def test_centerline_distance_against_brute_force(n):
    rng = np.random.default_rng(20 + n)
    xy = np.concatenate(
        [mat_points(rng, 3000).astype(np.float32).astype(np.float64), _adversarial_points(n)]
    )
    ref = ref_distance_m(n, xy)
    d = engine(_dist, paper(n), xy)
    err = np.abs(d - ref)
    print(
        f"exp {n}: {len(xy)} points, max |centerline distance - brute force| = "
        f"{err.max():.3g} m at {xy[np.argmax(err)]}"
    )
    assert err.max() < 1e-4, (err.max(), xy[np.argmax(err)], d[np.argmax(err)], ref[np.argmax(err)])


def test_centerline_distance_of_points_on_the_centerline_is_zero():
    for n in FIELDS:
        v = np.linspace(-1.5, 1.5, 301)
        xy = np.stack([_curve(TABLE9[n]["line"], v), v], -1) * SCALE
        xy = xy[np.all(np.abs(xy) <= HALF_M, axis=1)]
        assert engine(_dist, paper(n), xy).max() < 2e-4, n


# ---------------------------------------------------------------------------------------------
# 2b. The warm-started centerline search (the step's): the full search's answer bit for bit.

_full = jax.jit(_paper.project)
_near = jax.jit(_paper.project_near)
_warm = jax.jit(_paper._warm)


def _units(xy_m):
    xy = jnp.asarray(np.asarray(xy_m) / SCALE, jnp.float32)
    return xy[..., 0], xy[..., 1]


def _assert_same(p, X, Y, hint):
    d2, v = _full(p, X, Y)
    d2_n, v_n = _near(p, X, Y, hint)
    np.testing.assert_array_equal(np.asarray(d2_n), np.asarray(d2))
    np.testing.assert_array_equal(np.asarray(v_n), np.asarray(v))
    return np.asarray(_warm(p, X, Y, hint)[1])


@functools.cache
def _poses_of_the_trials():
    """(4, 8, steps, 5, 3) poses of 8 trials of each experiment under the paper's noise, as
    the engine runs a batch (one program for the four: the experiments share their Static)."""
    from jaxnav.engine import batch, config

    runs = [config.paper_params(n, "paper") for n in FIELDS]
    assert all(static == runs[0][1] for _, static in runs)
    params = batch.stack([p for p, _ in runs for _ in range(8)])
    keys = batch.trial_keys(0, np.tile(np.arange(8), len(FIELDS)))
    rec = batch.simulate(params, keys, runs[0][1], record=True)[2]
    return np.asarray(rec.pose).reshape(len(FIELDS), 8, *rec.pose.shape[1:])


def _trial_poses(n):
    """(steps * trials * 5,) x and y [m] of every robot at every step of 8 trials of exp ``n``
    under the paper's noise, for the whole scenario (exp 3 through its inflection, exp 4 to
    its saddle), and each point's position the step before."""
    pose = _poses_of_the_trials()[FIELDS.index(n)]  # (trials, steps, 5, 3)
    return pose[:, 1:, :, :2].reshape(-1, 2), pose[:, :-1, :, :2].reshape(-1, 2)


@pytest.mark.parametrize("n", FIELDS)
def test_warm_search_is_the_full_search_on_every_step_of_the_trials(n):
    """The step's search from the last step's nearest point: the full search's distance and
    parameter bit for bit at every robot and step of the trials, both within the brute
    force's tolerance, and the warm answer proved (no full search) at most of them."""
    p = paper(n)
    xy, xy_before = _trial_poses(n)
    X, Y = _units(xy)
    hint = _full(p, *_units(xy_before))[1]
    certified = _assert_same(p, X, Y, hint)
    d_ref = ref_distance_m(n, xy)
    d = np.sqrt(np.asarray(_near(p, X, Y, hint)[0], np.float64)) * SCALE
    print(f"exp {n}: {len(xy)} robot-steps, {certified.mean():.2%} proved by the warm search")
    assert np.abs(d - d_ref).max() < 1e-4
    assert certified.mean() > 0.9


@pytest.mark.parametrize("n", FIELDS)
def test_warm_search_is_the_full_search_from_any_hint(n):
    """Whatever the hint (the true parameter, a neighbour's, the other local minimum's, any
    point of the search interval, nan), the answer is the full search's: a wrong hint costs
    time, never the result. Points on the mat, on the concave sides of exp 3's inflection and
    next to the medial axis, where the nearest point jumps."""
    p = paper(n)
    rng = np.random.default_rng(40 + n)
    xy = np.concatenate([mat_points(rng, 2000), _adversarial_points(n)])
    X, Y = _units(xy)
    v = _full(p, X, Y)[1]
    lo, hi = float(p.t_lo), float(p.t_hi)
    hints = [
        v,
        v + jnp.asarray(rng.normal(0.0, 0.05, v.shape), jnp.float32),
        -v,  # the other branch of the symmetric cubic
        jnp.asarray(rng.uniform(lo, hi, v.shape), jnp.float32),
        jnp.full(v.shape, jnp.nan),
    ]
    proved = [_assert_same(p, X, Y, h).mean() for h in hints]
    assert proved[0] > 0.6, proved


def test_warm_search_on_random_cubics():
    """Random cubic centerlines, S-shaped ones (a1 < 0: no bound, full search) among them."""
    rng = np.random.default_rng(7)
    for _ in range(12):
        lo, hi = [-0.5, -1.5, -1.0, -1.0], [0.5, 1.5, 1.0, 1.0]
        coeffs = tuple(float(c) for c in rng.uniform(lo, hi))
        p = _paper.make_field(h=1.0, x_s=0.0, y_s=0.0, d_hv=0.7, coeffs=coeffs)
        xy = mat_points(rng, 1500)
        X, Y = _units(xy)
        v = _full(p, X, Y)[1]
        for h in (v, jnp.asarray(rng.uniform(float(p.t_lo), float(p.t_hi), v.shape), jnp.float32)):
            _assert_same(p, X, Y, h)


def test_warm_search_fallbacks():
    """The full search for the lanes holding points the warm search cannot prove: none, few
    enough to gather, or all of them; in the engine's layout (robots x lanes, each lane its
    own field parameters), each the full search's answer bit for bit."""
    lanes = 32
    p = jax.tree.map(lambda a: jnp.asarray(np.stack([a] * lanes, -1)), paper(3))
    rng = np.random.default_rng(3)
    xy = np.stack([rng.uniform(-0.6, 0.6, (5, lanes)), rng.uniform(-1.0, 1.0, (5, lanes))], -1)
    X, Y = _units(xy)
    v = _full(p, X, Y)[1]
    capacity = lanes // _paper.FALLBACK_SHARE
    for n_bad in (0, 1, capacity, capacity + 1, lanes):
        # A hint a field unit (19 cells) off: no sampled minimum in the window.
        hint = v.at[2, :n_bad].add(1.0)
        proved = _assert_same(p, X, Y, hint)
        assert np.array_equal(~proved.all(axis=0), np.arange(lanes) < n_bad), (n_bad, proved)


# ---------------------------------------------------------------------------------------------
# 3. Grey mapping.


@pytest.mark.parametrize("n", FIELDS)
def test_grey_mapping(n):
    p = paper(n)
    gmin, gmax, res = TABLE10[n]
    rng = np.random.default_rng(30 + n)
    xy = mat_points(rng, 5000)
    z = engine(_value, p, xy)
    zj = jnp.asarray(z, jnp.float32)
    g_lin = np.asarray(field.to_grey(p, zj), np.float64)
    # to_grey / from_grey are inverse maps.
    np.testing.assert_allclose(
        np.asarray(field.from_grey(p, jnp.asarray(g_lin, jnp.float32))),
        z,
        rtol=1e-5,
        atol=1e-5 * abs(TABLE9[n]["h"]),
    )
    gs = np.linspace(0.0, 1.0, 101, dtype=np.float32)
    np.testing.assert_allclose(np.asarray(field.to_grey(p, field.from_grey(p, gs))), gs, atol=1e-6)
    # Linear and increasing: dark = low z.
    zs = np.sort(z)
    gl = np.asarray(field.to_grey(p, jnp.asarray(zs, jnp.float32)), np.float64)
    assert np.all(np.diff(gl) >= 0.0)
    assert gl[-1] - gl[0] > 0.5 * (gmax - gmin)
    slope = np.diff(gl) / np.maximum(np.diff(zs), 1e-30)
    big = np.diff(zs) > 1e-3 * (zs[-1] - zs[0])
    np.testing.assert_allclose(slope[big], (gl[-1] - gl[0]) / (zs[-1] - zs[0]), rtol=1e-3)
    # Printed grey: saturated, on the resolution grid, within Table 10's range, monotone in z.
    printed = engine(_print_grey, p, zs)
    assert np.all((printed >= 0.0) & (printed <= 1.0))
    assert np.all(printed >= gmin - 1e-6) and np.all(printed <= gmax + 1e-6), (
        printed.min(),
        printed.max(),
    )
    np.testing.assert_allclose(printed / res, np.round(printed / res), atol=1e-3)
    assert np.all(np.diff(printed) >= -1e-7)
    inside = (gl >= 0.0) & (gl <= 1.0)
    assert np.all(np.abs(printed - gl)[inside] <= 0.5 * res + 1e-6)  # rounding, not truncation
    # Saturation: far outside the range the print is black or white.
    span = float(p.z_hi - p.z_lo)
    far = jnp.asarray([float(p.z_lo) - 10 * span, float(p.z_hi) + 10 * span], jnp.float32)
    np.testing.assert_array_equal(np.asarray(field.print_grey(p, far)), [0.0, 1.0])


# Regression test. At commit 966f157, jaxnav.field.make_field took z_hi (the top of the grey
# map's z range) as the max over a 501 x 501 grid only, which misses the sup of exp 4's field
# at the cliff x -> 1.25 m from below: z -> 1.78144 at (1.25-, 1.236) m, but z_hi = 1.77496, so
# the true top of the mat mapped to grey 1.0035 > grey_max = 1 (3.5 resolution steps) and a
# strip 1.240 m <= x < 1.25 m around y = 1.24 m printed saturated. make_field now adds the line
# just before the cliff to its grid; this test fails without that.
@pytest.mark.parametrize("n", FIELDS)
def test_grey_range_is_the_z_range_over_the_mat(n):
    """to_grey sends min and max of z over the mat to Table 10's grey min and max, to within
    half a grey resolution step. z's extremes lie on the mat's edges, and for exp 4 at the
    cliff; the reference searches a grid, the edges densely and the cliff's lower side."""
    p = paper(n)
    gmin, gmax, res = TABLE10[n]
    g_ref = np.linspace(-HALF_M, HALF_M, 81)
    e_ref = np.linspace(-HALF_M, HALF_M, 1001)
    pts = [np.stack(np.meshgrid(g_ref, g_ref), -1).reshape(-1, 2)]
    pts += [np.stack([e_ref, np.full_like(e_ref, s * HALF_M)], -1) for s in (-1, 1)]
    pts += [np.stack([np.full_like(e_ref, s * HALF_M), e_ref], -1) for s in (-1, 1)]
    if TABLE9[n]["nl"]:
        pts += [np.stack([np.full_like(e_ref, SCALE - 1e-9), e_ref], -1)]
    z_ref = ref_value(n, np.concatenate(pts))
    zr = np.array([z_ref.min(), z_ref.max()])
    g_ext = np.asarray(field.to_grey(p, jnp.asarray(zr, jnp.float32)))
    np.testing.assert_allclose(g_ext, [gmin, gmax], atol=0.5 * res)


def test_quantize_with_zero_resolution_is_identity_and_rounds_otherwise():
    g = jnp.asarray(np.random.default_rng(3).uniform(-0.2, 1.2, 1000), jnp.float32)
    np.testing.assert_array_equal(np.asarray(field.quantize(g, jnp.float32(0.0))), np.asarray(g))
    q = np.asarray(field.quantize(g, jnp.float32(0.25)), np.float64)
    np.testing.assert_allclose(q, np.round(np.asarray(g, np.float64) * 4) / 4, atol=1e-6)


def test_on_mat():
    p = paper(1)
    rng = np.random.default_rng(4)
    inside = rng.uniform(-HALF_M, HALF_M, (1000, 2))
    out = rng.uniform(-HALF_M, HALF_M, (1000, 2))
    axis = rng.integers(0, 2, 1000)
    out[np.arange(1000), axis] = rng.choice([-1, 1], 1000) * rng.uniform(2.5001, 4.0, 1000)
    edge = np.array([[HALF_M, HALF_M], [-HALF_M, 0.0], [0.0, -HALF_M], [HALF_M, -HALF_M]])
    assert np.asarray(field.on_mat(p, jnp.asarray(inside, jnp.float32))).all()
    assert np.asarray(field.on_mat(p, jnp.asarray(edge, jnp.float32))).all()
    assert not np.asarray(field.on_mat(p, jnp.asarray(out, jnp.float32))).any()


# ---------------------------------------------------------------------------------------------
# 4. Critical points.


def _fd_grad_hess(fun, xy, h):
    """Central finite differences of a scalar function of (N, 2) points -> (N, 2), (N, 2, 2)."""
    xy = np.asarray(xy, np.float64)
    e = np.eye(2) * h
    offs = [
        np.zeros(2),
        e[0],
        -e[0],
        e[1],
        -e[1],
        e[0] + e[1],
        e[0] - e[1],
        -e[0] + e[1],
        -e[0] - e[1],
    ]
    vals = fun(np.concatenate([xy + o for o in offs])).reshape(9, len(xy))
    f0, fxp, fxm, fyp, fym, fpp, fpm, fmp, fmm = vals
    g = np.stack([fxp - fxm, fyp - fym], -1) / (2 * h)
    hxx = (fxp - 2 * f0 + fxm) / h**2
    hyy = (fyp - 2 * f0 + fym) / h**2
    hxy = (fpp - fpm - fmp + fmm) / (4 * h**2)
    return g, np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], -2)


def _kind(eig):
    return np.where(eig[:, 1] < 0, "max", np.where(eig[:, 0] > 0, "min", "saddle"))


def ref_critical_points(n, n_grid=81):
    """Critical points of the reference field, found independently of the engine's finder.

    Seeds: local minima of the reference |grad z| over an n_grid^2 grid of the mat. Newton on
    the envelope-theorem gradient with a finite-difference Jacobian, in float64.
    """
    g1 = np.linspace(-HALF_M, HALF_M, n_grid)
    grid = np.stack(np.meshgrid(g1, g1), -1)
    _, gr = ref_value(n, grid.reshape(-1, 2), with_grad=True)
    gn = np.linalg.norm(gr, axis=-1).reshape(n_grid, n_grid)
    pad = np.pad(gn, 1, constant_values=np.inf)
    nb = np.stack(
        [
            pad[1 + di : n_grid + 1 + di, 1 + dj : n_grid + 1 + dj]
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            if di or dj
        ]
    )
    seeds = grid[np.all(gn[None] <= nb, axis=0)]

    def grad(x):
        return ref_value(n, x, with_grad=True)[1]

    x = seeds.copy()
    h = 1e-6
    for _ in range(40):
        g = grad(x)
        J = np.stack(
            [
                (grad(x + [h, 0]) - grad(x - [h, 0])) / (2 * h),
                (grad(x + [0, h]) - grad(x - [0, h])) / (2 * h),
            ],
            -1,
        )
        ok = np.abs(np.linalg.det(J)) > 1e-12
        step = np.zeros_like(x)
        step[ok] = np.linalg.solve(J[ok], g[ok][..., None])[..., 0]
        norm = np.linalg.norm(step, axis=-1, keepdims=True)
        x = x - step * np.minimum(1.0, 0.1 / np.maximum(norm, 1e-300))
        x = np.clip(x, -HALF_M - 0.05, HALF_M + 0.05)
    g = grad(x)
    keep = (np.linalg.norm(g, axis=-1) < 1e-8) & np.all(np.abs(x) <= HALF_M, axis=-1)
    if TABLE9[n]["nl"]:
        keep &= np.abs(x[:, 0] / SCALE - 1.0) > 1e-3
    pts = []
    for p in x[keep]:
        if all(np.linalg.norm(p - q) > 1e-4 for q in pts):
            pts.append(p)
    pts = np.array(pts).reshape(-1, 2)
    _, H = _fd_grad_hess(lambda q: ref_value(n, q), pts, 1e-4)
    return pts, _kind(np.linalg.eigvalsh(H)), seeds


def test_exp4_critical_points_against_an_independent_search():
    cp = field.find_critical_points(paper(4))
    assert len(cp.xy_m) > 0 and np.sum(cp.kind == "saddle") >= 2  # DESIGN: more than one
    # Each returned point: zero gradient and Hessian signs by finite differences of field.value
    # (float32, on a small stencil) ...
    p = paper(4)

    def fval(q):
        return engine(_value, p, q)

    g32, _ = _fd_grad_hess(fval, cp.xy_m, 2e-3)
    _, H32 = _fd_grad_hess(fval, cp.xy_m, 2e-2)
    assert np.all(np.linalg.norm(g32, axis=-1) < 5e-3), g32
    np.testing.assert_array_equal(_kind(np.linalg.eigvalsh(H32)), cp.kind)
    # ... and of the float64 reference.
    g64, H64 = _fd_grad_hess(lambda q: ref_value(4, q), cp.xy_m, 1e-4)
    assert np.all(np.linalg.norm(g64, axis=-1) < 1e-4), g64
    np.testing.assert_array_equal(_kind(np.linalg.eigvalsh(H64)), cp.kind)
    np.testing.assert_allclose(cp.hess_eig, np.linalg.eigvalsh(H64), rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(cp.value, ref_value(4, cp.xy_m), rtol=1e-5)
    # The set is complete: an independent search of the reference finds the same points.
    ref_xy, ref_kind, _ = ref_critical_points(4)
    print(
        f"exp 4 critical points (engine): {cp.xy_m.tolist()} {cp.kind.tolist()}; "
        f"(reference): {ref_xy.tolist()} {ref_kind.tolist()}"
    )
    assert len(ref_xy) == len(cp.xy_m), (ref_xy, cp.xy_m)
    for q, k in zip(ref_xy, ref_kind, strict=True):
        i = np.argmin(np.linalg.norm(cp.xy_m - q, axis=1))
        assert np.linalg.norm(cp.xy_m[i] - q) < 1e-3, (q, cp.xy_m[i])
        assert cp.kind[i] == k


@pytest.mark.parametrize("n", [1, 2, 3])
def test_exps_1_to_3_have_no_critical_points_on_the_mat(n):
    # Independent verification first: no Newton-converged critical point of the reference from
    # any seed, and the reference gradient stays well away from zero on a dense grid.
    ref_xy, _, _ = ref_critical_points(n, n_grid=51)
    assert len(ref_xy) == 0, (n, ref_xy)
    g1 = np.linspace(-HALF_M, HALF_M, 81)
    grid = np.stack(np.meshgrid(g1, g1), -1).reshape(-1, 2)
    _, gr = ref_value(n, grid, with_grad=True)
    gmin = np.linalg.norm(gr, axis=-1).min()
    assert gmin > 0.02 * abs(TABLE9[n]["h"]), gmin
    # The finder (about 5 s of compilation per call) is run on exp 3 only: the cubic ridge of
    # exp 4 without its x_nl, where a spurious saddle would be most likely. Exps 1 and 2 are
    # verified by the reference alone.
    if n == 3:
        cp = field.find_critical_points(paper(n))
        assert len(cp.xy_m) == 0, cp


def test_critical_points_of_an_analytic_field():
    """Centerline u = 0 (so d = |u| exactly), y_s = -1, x_s = 0.5, x_nl = -u^2 everywhere.

    z = h (1 - v) (1 + 0.5 u - u^2) / (u^2/d_hv^2 + 1). dz/dv = -h g(u) vanishes only where
    1 + 0.5 u - u^2 = 0, u = (0.5 +- sqrt(4.25)) / 2, and there dz/du = h (1 - v) g'(u)
    vanishes only at v = 1: two saddles, with z_uu = z_vv = 0 and z_uv = -h g'(u).
    """
    h, d_hv = 1.5, 0.9
    p = field.make_field(
        h=h,
        x_s=0.5,
        y_s=-1.0,
        d_hv=d_hv,
        coeffs=(0.0, 0.0, 0.0, 0.0),
        nl_amp=-1.0,
        nl_shift=0.0,
        nl_cut=10.0,
    )
    u0 = np.array([(0.5 - np.sqrt(4.25)) / 2, (0.5 + np.sqrt(4.25)) / 2])
    want = np.stack([u0, np.ones(2)], -1) * SCALE
    gp = (0.5 - 2 * u0) / (u0**2 / d_hv**2 + 1)  # g'(u0), the numerator being zero there
    eig = np.abs(h * gp) / SCALE**2
    cp = field.find_critical_points(p)
    np.testing.assert_array_equal(cp.kind, ["saddle", "saddle"])
    np.testing.assert_allclose(cp.xy_m, want, atol=1e-3)
    np.testing.assert_allclose(cp.hess_eig, np.stack([-eig, eig], -1), rtol=1e-3)
    np.testing.assert_allclose(cp.value, 0.0, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# 5. Derivatives.


@pytest.mark.parametrize("n", FIELDS)
def test_autodiff_gradient_matches_finite_differences(n):
    rng = np.random.default_rng(50 + n)
    xy = mat_points(rng, 600, margin=0.01).astype(np.float32).astype(np.float64)
    d2, _, d2b = ref_project(TABLE9[n]["line"], xy / SCALE, V_RANGE[n])
    smooth = (np.sqrt(d2b) - np.sqrt(d2) > 0.05) & away_from_cliff(n, xy, 0.02)
    xy = xy[smooth][:300]
    g_fd, _ = _fd_grad_hess(lambda q: ref_value(n, q), xy, 1e-4)
    _, g_env = ref_value(n, xy, with_grad=True)
    np.testing.assert_allclose(g_env, g_fd, atol=1e-6 * abs(TABLE9[n]["h"]))  # the reference
    g = engine(_grad, paper(n), xy)
    scale_g = np.linalg.norm(g_fd, axis=-1, keepdims=True) + 1e-2 * abs(TABLE9[n]["h"])
    assert np.all(np.abs(g - g_fd) <= 2e-4 * scale_g), np.abs(g - g_fd).max()


@pytest.mark.slow
def test_the_table_holds_every_shipped_field_as_the_finder_finds_it():
    # critical_points reads the shipped fields' from critical_points.json: every shipped field
    # must be there (else a shipped sweep compiles the finder), and each entry must be what
    # the finder finds today (else the table is stale: python -m analysis.critical_table).
    import json

    from jaxnav.analysis import critical_table
    from jaxnav.model.field import _critical

    table = json.loads(_critical.TABLE.read_text())
    shipped = critical_table.shipped_fields()
    assert {"exp4", "two_bumps", "hill_top", "image_exp4"} <= set(shipped)
    for name, p in shipped.items():
        key = _critical.table_key(p, **_critical.FINDER)
        assert key in table, f"{name}: not in the table; run python -m analysis.critical_table"
        held, found = _critical.from_json(table[key]), field.find_critical_points(p)
        assert list(held.kind) == list(found.kind), name
        for a, b in zip(held, found, strict=True):
            if a.dtype.kind == "f":
                np.testing.assert_array_equal(a, b, err_msg=name)
        assert field.critical_points(p) is not None
    # Another field, or other arguments, are not in the table: the finder runs.
    other = field.make_field(1.0, 0.0, 0.0, 0.5, (0.0, 0.0, 0.0, 1.0))
    assert _critical.table_key(other, **_critical.FINDER) not in table
    p4 = shipped["exp4"]
    assert _critical.table_key(p4, **{**_critical.FINDER, "n_seeds": 21}) not in table
