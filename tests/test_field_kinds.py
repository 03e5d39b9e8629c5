"""Fields beyond the paper's: sums of Gaussians, images, polyline centerlines (jaxnav.field),
their configuration (conf/field/, jaxnav.config) and their sweeps, against independent
float64 NumPy / SciPy references."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image
from scipy.interpolate import RegularGridInterpolator

from jaxnav import sweep
from jaxnav.engine import batch, config
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import build_grid, parse
from jaxnav.model import field, scenario

HALF_M = 2.5
G = field.Gaussian
rng = np.random.default_rng(8)


def engine(fn, p, x):
    return np.asarray(fn(p, jnp.asarray(x, jnp.float32)), np.float64)


def centres(n):
    """(n,) pixel-centre coordinates [m] of an n-pixel side over the mat (ascending)."""
    return -HALF_M + (np.arange(n) + 0.5) * 2 * HALF_M / n


def mat_points(k, margin=0.0):
    return rng.uniform(-HALF_M + margin, HALF_M - margin, (k, 2))


# ---------------------------------------------------------------------------------------------
# Images: bilinear interpolation.


def ref_bilinear(img, xy):
    """SciPy's linear interpolation on the pixel-centre grid, points clamped into it."""
    n = img.shape[0]
    c = centres(n)
    # Row 0 is the top (+y): flip to ascending y for the grid.
    interp = RegularGridInterpolator((c, c), img[::-1].astype(np.float64), method="linear")
    q = np.clip(xy, c[0], c[-1])
    return interp(np.stack([q[:, 1], q[:, 0]], -1))


def test_bilinear_matches_scipy_on_a_random_image_edges_included():
    img = rng.uniform(0.0, 1.0, (9, 9))
    p = field.make_image_field(img, [[0.0, 0.0], [1.0, 0.0]])
    xy = np.concatenate(
        [mat_points(2000), [[-HALF_M, -HALF_M], [HALF_M, HALF_M], [HALF_M, -HALF_M], [0.0, HALF_M]]]
    )
    np.testing.assert_allclose(engine(field.value, p, xy), ref_bilinear(img, xy), atol=2e-6)


def test_bilinear_is_exact_at_pixel_centres_and_on_linear_images():
    n = 16
    img = rng.uniform(0.0, 1.0, (n, n)).astype(np.float32)
    p = field.make_image_field(img, [[0.0, 0.0], [1.0, 0.0]])
    c = centres(n)
    xy = np.stack(np.meshgrid(c, c[::-1], indexing="xy"), -1).reshape(-1, 2)
    assert np.array_equal(engine(field.value, p, xy), img.reshape(-1).astype(np.float64))
    # A plane is reproduced between the centres (bilinear is exact on linear data) ...
    X, Y = np.meshgrid(c, c[::-1], indexing="xy")
    plane = field.make_image_field(0.5 + 0.07 * X - 0.04 * Y, [[0.0, 0.0], [1.0, 0.0]])
    q = rng.uniform(c[0], c[-1], (2000, 2))
    np.testing.assert_allclose(
        engine(field.value, plane, q), 0.5 + 0.07 * q[:, 0] - 0.04 * q[:, 1], atol=2e-6
    )
    # ... and the grey the sensors read is the image itself: the map is the identity.
    z = engine(field.value, plane, q)
    assert np.array_equal(engine(field.grey_value, plane, q), z)


def _bumps():
    return [G(0.8, -0.6, 0.3, 0.7, 0.7), G(-0.5, 0.9, -0.4, 1.2, 0.5, 0.6)]


def ref_gaussians(comps, xy, offset=0.0, slope=(0.0, 0.0)):
    """The Gaussian-sum formula in float64."""
    z = offset + slope[0] * xy[..., 0] + slope[1] * xy[..., 1]
    for c in comps:
        d = xy - np.array([c.x, c.y])
        rot = np.array([[np.cos(c.angle), np.sin(c.angle)], [-np.sin(c.angle), np.cos(c.angle)]])
        a, b = np.moveaxis(d @ rot.T, -1, 0)
        z = z + c.amp * np.exp(-0.5 * ((a / c.sigma_along) ** 2 + (b / c.sigma_across) ** 2))
    return z


def test_image_of_a_smooth_field_converges_at_second_order():
    """Rendered at pixel centres and read back bilinearly, a smooth field's error falls as h^2
    (h: pixel pitch) and stays under the bilinear bound h^2 / 8 (|f_xx| + 2 |f_xy| + |f_yy|)."""
    comps = _bumps()
    q = mat_points(4000, margin=0.3)
    errors = []
    for n in (32, 64, 128):
        c = centres(n)
        img = ref_gaussians(comps, np.stack(np.meshgrid(c, c[::-1], indexing="xy"), -1))
        p = field.make_image_field(img, [[0.0, 0.0], [1.0, 0.0]])
        errors.append(np.abs(engine(field.value, p, q) - ref_gaussians(comps, q)).max())
        h = 2 * HALF_M / n
        # Second derivatives of a Gaussian sum are bounded by sum |amp| / sigma_min^2.
        bound = (
            h**2 / 8 * 4 * sum(abs(g.amp) / min(g.sigma_along, g.sigma_across) ** 2 for g in comps)
        )
        assert errors[-1] < bound
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), (errors, ratios)


def test_shipped_exp4_image_prints_the_paper_field_back():
    """conf/field/images/exp4.png (jaxnav/analysis/field_images.py) read back bilinearly is the
    paper's exp-4 grey within interpolation accuracy, away from the cliff at x = 1.25 m (a
    step no interpolation can follow)."""
    img = config.read_image("images/exp4.png")
    assert img.shape == (128, 128)
    p_img = field.make_image_field(img, [[0.0, 0.0], [1.0, 0.0]])
    p4 = field.paper_field(4)
    xy = mat_points(20000)
    h = 2 * HALF_M / 128
    xy = xy[np.abs(xy[:, 0] - 1.25) > 2 * h]
    err = np.abs(engine(field.value, p_img, xy) - engine(field.grey_value, p4, xy))
    # Pixel centres: equal to 16-bit rounding; between them: curvature x h^2 (about 5e-3 at
    # the narrow ridge's crest, whose kink at the medial axis bends it hardest).
    assert np.median(err) < 1e-3 and err.max() < 0.02, (np.median(err), err.max())


# ---------------------------------------------------------------------------------------------
# Polyline centerlines.


def _dense(line, per_segment=4000):
    """Samples of the polyline and their arc lengths (brute force)."""
    pts, s = [], []
    s0 = 0.0
    for a, b in zip(line[:-1], line[1:], strict=True):
        t = np.linspace(0.0, 1.0, per_segment)[:, None]
        pts.append(a + t * (b - a))
        s.append(s0 + t[:, 0] * np.linalg.norm(b - a))
        s0 += np.linalg.norm(b - a)
    return np.concatenate(pts), np.concatenate(s)


def test_polyline_distance_and_arc_length_against_brute_force():
    line = np.array([[-2.0, -1.5], [-0.5, -1.0], [0.3, 0.2], [-0.4, 1.1], [1.5, 1.8], [2.2, 0.4]])
    p = field.make_gaussian_field([G(1.0, 0.0, 0.0, 1.0, 1.0)], line)
    xy = mat_points(1000)
    z, dist, v = (
        np.asarray(a, np.float64)
        for a in field.value_and_projection(p, jnp.asarray(xy, jnp.float32))
    )
    pts, s = _dense(line, 2000)
    d_all = np.linalg.norm(xy[:, None, :] - pts[None], axis=-1)
    step = np.max(np.linalg.norm(np.diff(line, axis=0), axis=1)) / 1999
    np.testing.assert_allclose(dist, d_all.min(axis=1), atol=step / 2 + 1e-5)
    # The arc length names a nearest point ...
    near = engine(field.centerline_point, p, v)
    np.testing.assert_allclose(np.linalg.norm(near - xy, axis=1), dist, atol=1e-5)
    # ... the brute force's, where the nearest point is unique: every other local minimum
    # of the distance along the line (more than 5 cm of arc away) is 1 cm farther.
    best = np.argmin(d_all, axis=1)
    pad = np.pad(d_all, ((0, 0), (1, 1)), constant_values=np.inf)
    local = (d_all <= pad[:, :-2]) & (d_all <= pad[:, 2:])
    other = local & (np.abs(s[None] - s[best][:, None]) > 0.05)
    unique = np.all(np.where(other, d_all, np.inf) > dist[:, None] + 0.01, axis=1)
    assert unique.mean() > 0.8
    np.testing.assert_allclose(v[unique], s[best][unique], atol=step + 1e-4)
    assert np.allclose(engine(field.centerline_distance, p, xy), dist)


def test_polyline_points_tangents_and_ends():
    line = np.array([[-1.0, 0.0], [0.0, 0.0], [0.0, 2.0]])
    p = field.make_image_field(np.zeros((2, 2)), line)
    np.testing.assert_allclose(
        engine(field.centerline_point, p, [0.0, 0.5, 1.0, 2.0, 3.0]),
        [[-1, 0], [-0.5, 0], [0, 0], [0, 1], [0, 2]],
        atol=1e-6,
    )
    # Beyond the ends a point stays at the end (the feature ends there).
    np.testing.assert_allclose(
        engine(field.centerline_point, p, [-1.0, 9.0]), [[-1, 0], [0, 2]], atol=1e-6
    )
    np.testing.assert_allclose(
        engine(field.centerline_tangent, p, [0.5, 1.5, 3.0]), [[1, 0], [0, 1], [0, 1]], atol=1e-6
    )
    assert float(p.t_lo) == 0.0 and float(p.t_hi) == pytest.approx(3.0)


@pytest.mark.slow
def test_padding_for_a_sweep_changes_no_value():
    """Fields of every kind padded to common shapes and vmapped give, bit for bit, what each
    gives in a sweep of its own: padded Gaussians add exactly 0, padded polyline points are
    never nearest first, padded image pixels are never read."""
    fields = [
        field.paper_field(4),
        field.make_gaussian_field(_bumps(), [[-2.0, 0.0], [2.0, 0.5]]),
        field.make_gaussian_field(  # 19 segments: padded to 32, the others to 16
            [G(1.0, 0.5, 0.5, 1.0, 0.4, 0.3)],
            np.stack([np.linspace(-2, 2, 20), np.sin(np.linspace(-2, 2, 20))], -1),
        ),
        field.make_image_field(rng.uniform(0, 1, (12, 12)), [[0.0, -2.0], [0.0, 2.0]]),
    ]
    padded = field.pad_to_common(fields)
    assert len({tuple(np.shape(x) for x in f) for f in padded}) == 1
    assert padded[0].line_xy.shape == (33, 2) and padded[0].g_amp.shape == (2,)
    stacked = jax.tree.map(jnp.asarray, batch.stack(padded))
    assert field.kinds_present(jax.tree.map(lambda x: x[0], stacked)) == (0, 1, 2)
    xy = jnp.asarray(mat_points(64), jnp.float32)
    v = jnp.asarray(rng.uniform(0.0, 2.0, 64), jnp.float32)

    def all_of(f):
        return (
            *field.value_and_projection(f, xy),
            field.centerline_point(f, v),
            field.centerline_tangent(f, v),
        )

    together = jax.vmap(all_of)(stacked)
    for i, f in enumerate(fields):
        # Alone as a sweep of this field alone runs it: vmapped, unpadded.
        alone = jax.vmap(all_of)(jax.tree.map(jnp.asarray, batch.stack([f, f])))
        for a, b in zip(alone, together, strict=True):
            assert np.array_equal(np.asarray(a[0]), np.asarray(b[i])), i
    # A grid of paper fields alone keeps the paper's shapes: only its code is traced.
    paper = field.pad_to_common([field.paper_field(1), field.paper_field(4)])
    assert all(field.kinds_present(f) == (field.KIND_PAPER,) for f in paper)


# ---------------------------------------------------------------------------------------------
# Sums of Gaussians.


def test_gaussian_sum_value_and_gradient():
    comps = _bumps()
    p = field.make_gaussian_field(comps, [[-2.0, 0.0], [2.0, 0.0]], offset=0.2, slope=(0.05, -0.1))
    xy = mat_points(2000)
    ref = ref_gaussians(comps, xy, 0.2, (0.05, -0.1))
    np.testing.assert_allclose(engine(field.value, p, xy), ref, atol=2e-6)
    grad = np.asarray(
        jax.vmap(jax.grad(field.value, argnums=1), in_axes=(None, 0))(
            jax.tree.map(jnp.asarray, p), jnp.asarray(xy, jnp.float32)
        ),
        np.float64,
    )
    eps = 1e-5
    fd = np.stack(
        [
            (
                ref_gaussians(comps, xy + eps * e, 0.2, (0.05, -0.1))
                - ref_gaussians(comps, xy - eps * e, 0.2, (0.05, -0.1))
            )
            / (2 * eps)
            for e in np.eye(2)
        ],
        -1,
    )
    np.testing.assert_allclose(grad, fd, atol=1e-5)
    # The grey map takes the range over the mat onto [grey_min, grey_max].
    assert float(p.z_lo) == pytest.approx(ref.min(), abs=0.02)
    assert float(p.z_hi) == pytest.approx(ref.max(), abs=0.02)


def test_critical_points_of_one_bump_and_of_two_bumps():
    one = field.critical_points(
        field.make_gaussian_field([G(1.0, 0.3, -0.2, 0.5, 0.5)], [[-2, 0], [2, 0]])
    )
    assert list(one.kind) == ["max"]
    np.testing.assert_allclose(one.xy_m[0], [0.3, -0.2], atol=1e-4)
    np.testing.assert_allclose(one.hess_eig[0], [-4.0, -4.0], rtol=1e-3)  # -amp / sigma^2
    # Two equal bumps at x = +-a: tops where x = a tanh(a x / sigma^2), a saddle midway.
    a, sig = 1.0, 0.6
    two = field.critical_points(
        field.make_gaussian_field(
            [G(1.0, -a, 0.0, sig, sig), G(1.0, a, 0.0, sig, sig)], [[-2, 0], [2, 0]]
        )
    )
    assert list(two.kind) == ["max", "saddle", "max"]
    x = a
    for _ in range(200):
        x = a * np.tanh(a * x / sig**2)
    np.testing.assert_allclose(two.xy_m[[0, 2], 0], [-x, x], atol=1e-4)
    np.testing.assert_allclose(two.xy_m[:, 1], 0.0, atol=1e-4)
    np.testing.assert_allclose(two.xy_m[1], [0.0, 0.0], atol=1e-4)
    e = 2 * np.exp(-(a**2) / (2 * sig**2))
    np.testing.assert_allclose(
        two.hess_eig[1], [-e / sig**2, e * (a**2 / sig**4 - 1 / sig**2)], rtol=1e-3
    )


def test_image_critical_points_find_the_saddles_of_the_print():
    """Ground truth of an image: critical points of the smoothed print. On two bumps printed
    at 128 px the saddle is at the origin within a fifth of a pixel; on the shipped exp-4
    print both of the formula's saddles are found within two pixels."""
    c = centres(128)
    grid = np.stack(np.meshgrid(c, c[::-1], indexing="xy"), -1)
    img = ref_gaussians([G(0.6, -1.0, 0.0, 0.6, 0.6), G(0.6, 1.0, 0.0, 0.6, 0.6)], grid) + 0.2
    cp = field.critical_points(field.make_image_field(img, [[-2, 0], [2, 0]]))
    h = 2 * HALF_M / 128
    assert sorted(cp.kind) == ["max", "max", "saddle"]
    np.testing.assert_allclose(cp.xy_m[cp.kind == "saddle"][0], [0.0, 0.0], atol=0.2 * h)
    exp4 = field.critical_points(
        field.make_image_field(config.read_image("images/exp4.png"), [[-2, 0], [2, 0]])
    )
    truth = field.find_critical_points(field.paper_field(4))
    found = exp4.xy_m[exp4.kind == "saddle"]
    for s in truth.xy_m[truth.kind == "saddle"]:
        assert np.min(np.linalg.norm(found - s, axis=1)) < 2 * h


# ---------------------------------------------------------------------------------------------
# Scenarios, configuration and sweeps.


def test_scenario_goals_on_polyline_fields():
    """Goals from the field for every kind: the two-bump saddle, the finish line where a
    ridge's axis leaves the inset mat, and starts on the centerline."""
    p, _ = config.build(config.compose(["field=two_bumps"]))
    np.testing.assert_allclose(p.scenario.goal_xy_m, [0.0, 0.0], atol=1e-4)
    assert float(p.scenario.travel_sign) == 1.0  # from x = -0.8 m downhill is towards +x
    p, _ = config.build(config.compose(["field=ridge"]))
    inner = HALF_M - 1.2
    np.testing.assert_allclose(p.scenario.goal_xy_m, [-inner, -inner], atol=2e-3)
    assert float(p.scenario.travel_sign) == -1.0 and float(p.scenario.goal_is_point) == 0.0
    start = scenario.start_pose(
        p.field,
        p.scenario._replace(start_along_m=np.float32(0), start_lateral_m=np.float32(0)),
        p.cluster_size,
        jax.random.key(0),
    )
    np.testing.assert_allclose(start[0, :2], [0.783, 0.783], atol=2e-3)
    # A polyline that ends on the mat ends the feature there.
    fp = field.make_image_field(np.zeros((2, 2)), [[0.0, -1.0], [0.0, 0.5]])
    assert scenario.end_goal(fp, 0.2, 1.0, 0.5) == pytest.approx(1.5, abs=2e-3)


def _png(path, array, mode=None):
    Image.fromarray(array, mode).save(path)
    return str(path)


BAD_FIELDS = [
    (
        ["field=image_trench", "field.image=nope/missing.png"],
        "field.image=nope/missing.png: no such file",
    ),
    (["field=two_bumps", "field.centerline=[[0,0]]"], "field.centerline: 1 points; .* 2 to 64"),
    (
        [
            "field=two_bumps",
            "field.centerline=[" + ",".join(f"[{i / 100},0]" for i in range(65)) + "]",
        ],
        "field.centerline: 65 points; .* 2 to 64",
    ),
    (["field=two_bumps", "field.centerline=[[0,0],[0,0]]"], r"field.centerline\[1\]=.*must differ"),
    (
        [
            "field=two_bumps",
            "field.components=[" + ",".join(["{amp:1,x:0,y:0,sigma:1}"] * 17) + "]",
        ],
        "field.components: 17 components; .* 1 to 16",
    ),
    (
        ["field=two_bumps", "field.components=[{amp:1,x:0,y:0,sigma:-1}]"],
        r"field.components\[0\].sigma=-1: not allowed; .* > 0",
    ),
    (
        ["field=two_bumps", "field.components=[{amp:1,x:0,sigma:1}]"],
        r"field.components\[0\]=.*not a component; write \{amp, sigma, x, y\}",
    ),
    (
        ["field=ridge", "field.centerline_axis=3"],
        "field.centerline_axis=3: no such component; allowed: 0 to 0",
    ),
    (["field=two_bumps", "field.centerline=null"], "needs one of field.centerline"),
    (
        ["field=image_trench", "field.centerline=null"],
        "field.centerline=null: an image field needs",
    ),
    (["field.kind=nope"], "field.kind=nope: not allowed; .* one of paper, gaussians, image"),
    (["field=nope"], "field=nope: no such field; known: .*image_exp4, .*paper, .*two_bumps"),
]


@pytest.mark.parametrize(("overrides", "message"), BAD_FIELDS)
def test_bad_fields_are_refused_naming_parameter_value_and_what_is_allowed(overrides, message):
    with pytest.raises(ConfigError, match=message):
        config.build(config.compose(overrides))


def test_bad_images_are_refused(tmp_path):
    rgb = _png(tmp_path / "rgb.png", np.zeros((8, 8, 3), np.uint8))
    wide = _png(tmp_path / "wide.png", np.zeros((8, 12), np.uint8))
    big = _png(tmp_path / "big.png", np.zeros((600, 600), np.uint8))
    text = tmp_path / "text.png"
    text.write_text("not a png")
    for path, message in (
        (rgb, "image mode RGB, not greyscale; allowed: 8- or 16-bit"),
        (wide, "12 x 8 pixels; allowed: square, 2 x 2 to 512 x 512"),
        (big, "600 x 600 pixels; allowed: square"),
        (str(text), "not an image"),
    ):
        with pytest.raises(ConfigError, match=re.escape(f"field.image={path}: ") + message):
            config.compose(["field=image_trench", f"field.image={path}"])
    ok = _png(tmp_path / "ok.png", np.full((4, 4), 51, np.uint8))
    p, _ = config.build(config.compose(["field=image_trench", f"field.image={ok}"]))
    assert p.field.image.shape == (4, 4) and np.allclose(p.field.image, 0.2)


@pytest.mark.slow
def test_a_sweep_over_two_fields_of_one_kind_is_one_program(tmp_path):
    """field=two_bumps,ridge (Gaussian sums of 2 and 1 components) in one compiled program;
    each field's rows are its own: they differ, and the ridge's are, bit for bit, those of a
    sweep of the ridge alone (padded to two components there, one here)."""
    tiny = ["noise=paper", "duration_s=3", "trials=4", "chunk_size=32", "record=0", "figures=false"]
    results, summary = sweep.run_sweep(["field=two_bumps,ridge", *tiny], out_dir=tmp_path / "both")
    log = (tmp_path / "both" / "sweep.log").read_text()
    assert re.search(r"rows done, 1 program\(s\) compiled", log), log
    assert list(summary.field) == ["two_bumps", "ridge"] and len(results) == 8
    a, b = (results[results.field == f] for f in ("two_bumps", "ridge"))
    assert not np.allclose(a.tracking_rms_m.to_numpy(), b.tracking_rms_m.to_numpy())
    alone, _ = sweep.run_sweep(["field=ridge", *tiny], out_dir=tmp_path / "alone")
    metrics = [c for c in alone.columns if c not in ("field", "grid_point", "seed")]
    np.testing.assert_array_equal(b[metrics].to_numpy(float), alone[metrics].to_numpy(float))
    built = build_grid(parse(["field=two_bumps,ridge"]))[2]
    assert built.field.g_amp.shape == (2, 2) and list(np.asarray(built.field.kind)) == [1, 1]
