"""Scalar fields: the paper's (Appendix B, Tables 9-10), sums of Gaussians, and images.

A field is one of three kinds, told apart by the ``kind`` leaf of :class:`FieldParams`:

- ``KIND_PAPER`` (0): the Appendix-B formula around a cubic centerline (below);
- ``KIND_GAUSSIANS`` (1): a plane plus a sum of anisotropic Gaussians (bumps and ridges),
  ``z = offset + slope . xy + sum_k amp_k exp(-(a_k^2 / sa_k^2 + c_k^2 / sc_k^2) / 2)`` with
  ``(a_k, c_k)`` the position along and across component k's axis [m];
- ``KIND_IMAGE`` (2): a greyscale image printed over the mat, read back by bilinear
  interpolation between pixel centres; its scalar value *is* its grey value (z = grey, the
  grey map the identity), so the sensors read exactly the interpolated image.

Kinds 1 and 2 have a polyline centerline (metres; its parameter ``v`` is arc length [m]),
kind 0 the paper's cubic. A kind's arrays are empty (size 0) in a field of another kind, and
:func:`pad_to_common` pads the fields of a sweep to common shapes, so fields of every kind
stack into one ``Params`` pytree: a sweep over fields is one compiled program. Which kinds a
traced function computes is decided from those (static) shapes: a grid of paper fields only
runs the paper's code, unchanged; a mixed grid computes each kind present and selects by
``kind``.

The paper's kind (one code path serves all four experiments) is

    z = h (y_s v + 1) (x_s u + 1 + x_nl(u)) / ((d / d_hv)^2 + 1)

in field units (u, v) = (x, y) / scale, where the paper's +-2 field domain is printed at
about +-2.5 m (scale = 1.25 m per field unit), ``d`` is the shortest distance (field units)
to the centerline ``u = a0 + a1 v + a2 v^2 + a3 v^3`` and
``x_nl(u) = nl_amp (u + nl_shift)^2`` for ``u < nl_cut``, else 0 (Table 9, exp 4). The
printed formula's ``x_s y`` is read as ``y_s y`` (see DESIGN.md); Table 9 gives no ``y_nl``.

Every coefficient is an array leaf of :class:`FieldParams`, so fields can be swept and
``vmap``-ed like any other parameter. Positions are in metres, shape ``(..., 2)``; the
engine's step calls the ``*_at`` forms with x and y apart and the field's leaves carrying the
batch axes last (:mod:`jaxnav.lanes`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import lanes

# Resolution of the centerline search (see `_project`): a static shape, not a parameter.
N_T_GRID = 64
N_NEWTON = 4

KIND_PAPER, KIND_GAUSSIANS, KIND_IMAGE = 0, 1, 2
KINDS = {"paper": KIND_PAPER, "gaussians": KIND_GAUSSIANS, "image": KIND_IMAGE}
# Upper limits (validated in config): a sweep's arrays take the largest of its fields, so
# these bound memory, they do not set shapes.
MAX_COMPONENTS = 16  # Gaussian components of one field
MAX_POLYLINE = 64  # points of a polyline centerline
MAX_IMAGE_PX = 512  # pixels on the side of a (square) image
# Polylines have a whole multiple of this many segments (padding repeats the last point): XLA's
# CPU code rounds the last bit of a distance differently in the vector loop over segments than
# in its remainder, and a field's values must not depend on how far a sweep pads it.
SEGMENT_LANES = 16


class FieldParams(NamedTuple):
    """Coefficients of one field; every leaf is an array (scalar per field).

    Attributes:
        h: height at the origin [scalar units].
        x_s, y_s: slopes in x and y [1 / field unit].
        d_hv: half-value distance [field units].
        coeffs: (4,) centerline ``u = a0 + a1 v + a2 v^2 + a3 v^3`` [field units].
        nl_amp, nl_shift, nl_cut: x nonlinearity ``nl_amp (u + nl_shift)^2 for u < nl_cut``.
        scale_m: metres per field unit (1.25: +-2 units printed at +-2.5 m).
        half_size_m: half side of the printed mat [m].
        grey_min, grey_max, grey_res: Table 10 grey range and colormap resolution (0: none).
        z_lo, z_hi: range of z over the mat [scalar units], mapped onto [grey_min, grey_max].
        t_lo, t_hi: centerline parameter interval that holds every nearest point of the mat
            (a polyline: 0 and its length [m]).
        kind: int32, ``KIND_PAPER``, ``KIND_GAUSSIANS`` or ``KIND_IMAGE``.
        g_amp, g_x, g_y, g_sigma_along, g_sigma_across, g_angle: (K,) Gaussian components:
            amplitude [scalar units], centre [m], widths along and across the axis [m], axis
            angle from +x [rad]; K = 0 unless kind 1 (padding: amplitude 0).
        g_offset: constant [scalar units]; g_slope: (2,) plane gradient [scalar units / m].
        image: (N, N) grey in [0, 1], row 0 along the mat's top edge (+y), column 0 along its
            left edge (-x); N = 0 unless kind 2 (padding: rows and columns past image_px).
        image_px: pixels on the image's side (its own N, before padding).
        line_xy: (M, 2) polyline centerline [m]: M = 0 for kind 0, else M - 1 a whole
            multiple of ``SEGMENT_LANES`` (padding: the last point repeated).
        line_s: (M,) arc length at each polyline point [m].
    """

    h: jax.Array
    x_s: jax.Array
    y_s: jax.Array
    d_hv: jax.Array
    coeffs: jax.Array
    nl_amp: jax.Array
    nl_shift: jax.Array
    nl_cut: jax.Array
    scale_m: jax.Array
    half_size_m: jax.Array
    grey_min: jax.Array
    grey_max: jax.Array
    grey_res: jax.Array
    z_lo: jax.Array
    z_hi: jax.Array
    t_lo: jax.Array
    t_hi: jax.Array
    kind: jax.Array = np.int32(KIND_PAPER)
    g_amp: jax.Array = np.zeros(0, np.float32)
    g_x: jax.Array = np.zeros(0, np.float32)
    g_y: jax.Array = np.zeros(0, np.float32)
    g_sigma_along: jax.Array = np.zeros(0, np.float32)
    g_sigma_across: jax.Array = np.zeros(0, np.float32)
    g_angle: jax.Array = np.zeros(0, np.float32)
    g_offset: jax.Array = np.float32(0.0)
    g_slope: jax.Array = np.zeros(2, np.float32)
    image: jax.Array = np.zeros((0, 0), np.float32)
    image_px: jax.Array = np.float32(2.0)  # 2, not 0, keeps an unused branch finite
    line_xy: jax.Array = np.zeros((0, 2), np.float32)
    line_s: jax.Array = np.zeros(0, np.float32)


# Table 9 and Table 10, one row per experiment. Centerlines as (a0, a1, a2, a3).
PAPER_TABLE = {
    1: dict(h=-8.0, x_s=0.0, y_s=-0.125, d_hv=0.7, coeffs=(0.0, -1.0, 0.0, 0.0),
            nl_amp=0.0, grey_min=0.1, grey_max=1.0, grey_res=0.0001),
    2: dict(h=-5.0, x_s=0.0, y_s=0.2, d_hv=0.7, coeffs=(0.5, -1.0, -0.5, 0.0),
            nl_amp=0.0, grey_min=0.2, grey_max=0.95, grey_res=0.001),
    3: dict(h=1.0, x_s=-0.075, y_s=-0.075, d_hv=1.5, coeffs=(0.0, 0.0, 0.0, 1.0),
            nl_amp=0.0, grey_min=0.05, grey_max=1.0, grey_res=0.0001),
    4: dict(h=1.0, x_s=-0.075, y_s=-0.075, d_hv=0.5, coeffs=(0.0, 0.0, 0.0, 1.0),
            nl_amp=0.25, grey_min=0.05, grey_max=1.0, grey_res=0.001),
}


def make_field(
    h: float,
    x_s: float,
    y_s: float,
    d_hv: float,
    coeffs: tuple[float, float, float, float],
    nl_amp: float = 0.0,
    nl_shift: float = 1.0,
    nl_cut: float = 1.0,
    grey_min: float = 0.0,
    grey_max: float = 1.0,
    grey_res: float = 0.0,
    scale_m: float = 1.25,
    half_size_m: float = 2.5,
) -> FieldParams:
    """Build a field and the quantities derived from it once, on the host.

    ``z_lo, z_hi`` (the grey map's range) and ``t_lo, t_hi`` (the centerline search interval)
    depend on the whole mat, so they are computed here rather than in every traced step.
    """
    f32 = np.float32
    base = FieldParams(
        h=f32(h), x_s=f32(x_s), y_s=f32(y_s), d_hv=f32(d_hv),
        coeffs=np.asarray(coeffs, f32), nl_amp=f32(nl_amp), nl_shift=f32(nl_shift),
        nl_cut=f32(nl_cut), scale_m=f32(scale_m), half_size_m=f32(half_size_m),
        grey_min=f32(grey_min), grey_max=f32(grey_max), grey_res=f32(grey_res),
        z_lo=f32(0.0), z_hi=f32(1.0), t_lo=f32(0.0), t_hi=f32(0.0),
    )
    t_lo, t_hi = _search_interval(base)
    base = base._replace(t_lo=f32(t_lo), t_hi=f32(t_hi))
    xs = np.linspace(-half_size_m, half_size_m, 501)
    grid = np.stack(np.meshgrid(xs, xs, indexing="xy"), axis=-1).reshape(-1, 2)
    # The sup may sit on the nonlinearity's cliff (exp 4), which no grid row hits: add the
    # line just before it.
    x_cut = np.nextafter(np.float32(nl_cut * scale_m), np.float32(-np.inf))
    if nl_amp != 0 and abs(x_cut) <= half_size_m:
        ys = np.linspace(-half_size_m, half_size_m, 5001)
        grid = np.concatenate([grid, np.stack([np.full_like(ys, x_cut), ys], -1)])
    z = np.asarray(jax.jit(value)(jax.tree.map(jnp.asarray, base), jnp.asarray(grid, jnp.float32)))
    return base._replace(z_lo=f32(z.min()), z_hi=f32(z.max()))


def paper_field(n: int) -> FieldParams:
    """Field parameters of the paper's experiment ``n`` (1..4), Tables 9-10."""
    if n not in PAPER_TABLE:
        raise ValueError(f"paper_field: n={n!r} is not an experiment; allowed: 1, 2, 3, 4")
    return make_field(**PAPER_TABLE[n])


def _polyline(points_m) -> tuple[np.ndarray, np.ndarray]:
    """(m, 2) points [m] -> (points, cumulative arc length [m]), float32, padded (the last
    point repeated) to a whole multiple of ``SEGMENT_LANES`` segments."""
    pts = np.asarray(points_m, np.float64).reshape(-1, 2)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    n_seg = SEGMENT_LANES * -(-(len(pts) - 1) // SEGMENT_LANES)
    pad = n_seg + 1 - len(pts)
    return (np.pad(pts, ((0, pad), (0, 0)), mode="edge").astype(np.float32),
            np.pad(s, (0, pad), mode="edge").astype(np.float32))


def _not_paper(half_size_m: float, centerline_m, **leaves) -> FieldParams:
    """A field of kind 1 or 2: the paper's leaves neutral (and finite, so that a mixed
    sweep's unselected paper branch stays finite), field units = metres."""
    f32 = np.float32
    line_xy, line_s = _polyline(centerline_m)
    return FieldParams(
        h=f32(0.0), x_s=f32(0.0), y_s=f32(0.0), d_hv=f32(1.0), coeffs=np.zeros(0, f32),
        nl_amp=f32(0.0), nl_shift=f32(1.0), nl_cut=f32(1.0), scale_m=f32(1.0),
        half_size_m=f32(half_size_m), grey_min=f32(0.0), grey_max=f32(1.0), grey_res=f32(0.0),
        z_lo=f32(0.0), z_hi=f32(1.0), t_lo=f32(0.0), t_hi=line_s[-1], line_xy=line_xy,
        line_s=line_s, **leaves)


class Gaussian(NamedTuple):
    """One component of a Gaussian-sum field: a bump (``sigma_along == sigma_across``) or a
    ridge (an elongated Gaussian: long along its axis, narrow across it).

    Attributes:
        amp: height [scalar units] (negative: a pit or a trench); x, y: centre [m];
        sigma_along, sigma_across: standard deviations along and across the axis [m];
        angle: the axis's direction from +x [rad].
    """

    amp: float
    x: float
    y: float
    sigma_along: float
    sigma_across: float
    angle: float = 0.0

    def axis(self, n_sigma: float = 3.0) -> np.ndarray:
        """(2, 2) the axis from ``-n_sigma`` to ``+n_sigma`` sigma_along [m]: a ridge's
        centerline."""
        d = n_sigma * self.sigma_along * np.array([np.cos(self.angle), np.sin(self.angle)])
        return np.array([[self.x, self.y]]) + np.array([-d, d])


def make_gaussian_field(
    components: list[Gaussian], centerline_m, offset: float = 0.0,
    slope: tuple[float, float] = (0.0, 0.0), half_size_m: float = 2.5,
    grey_min: float = 0.0, grey_max: float = 1.0, grey_res: float = 0.0,
) -> FieldParams:
    """A plane ``offset + slope . xy`` plus Gaussian ``components`` (kind 1), with a polyline
    centerline ``centerline_m`` (M, 2) [m]; the grey map takes the range of z over the mat
    onto [grey_min, grey_max] as for the paper's fields."""
    f32 = np.float32
    comps = list(components) or [Gaussian(0.0, 0.0, 0.0, 1.0, 1.0)]  # K >= 1: kind shows
    col = {name: np.array([getattr(c, name) for c in comps], f32) for name in Gaussian._fields}
    base = _not_paper(
        half_size_m, centerline_m, kind=np.int32(KIND_GAUSSIANS), g_amp=col["amp"],
        g_x=col["x"], g_y=col["y"], g_sigma_along=col["sigma_along"],
        g_sigma_across=col["sigma_across"], g_angle=col["angle"], g_offset=f32(offset),
        g_slope=np.asarray(slope, f32))
    base = base._replace(grey_min=f32(grey_min), grey_max=f32(grey_max), grey_res=f32(grey_res))
    xs = np.linspace(-half_size_m, half_size_m, 501)
    grid = np.stack(np.meshgrid(xs, xs, indexing="xy"), axis=-1).reshape(-1, 2)
    # A component's extremum lies near its centre, between grid points: add the centres.
    centres = np.clip(np.stack([col["x"], col["y"]], -1), -half_size_m, half_size_m)
    grid = np.concatenate([grid, centres])
    z = np.asarray(jax.jit(value)(jax.tree.map(jnp.asarray, base), jnp.asarray(grid, f32)))
    return base._replace(z_lo=f32(z.min()), z_hi=f32(z.max()))


def make_image_field(image: np.ndarray, centerline_m, half_size_m: float = 2.5) -> FieldParams:
    """The greyscale ``image`` (n, n) in [0, 1] printed over the whole mat (kind 2): row 0
    along the top edge (+y), column 0 along the left edge (-x); z = grey."""
    img = np.asarray(image, np.float32)
    if img.ndim != 2 or img.shape[0] != img.shape[1] or img.shape[0] < 2:
        raise ValueError(f"make_image_field: image of shape {img.shape}; it must be square, "
                         f"at least 2 x 2")
    return _not_paper(half_size_m, centerline_m, kind=np.int32(KIND_IMAGE), image=img,
                      image_px=np.float32(img.shape[0]))


def pad_to_common(fields: list[FieldParams]) -> list[FieldParams]:
    """Fields padded to common shapes, so that they stack into one sweep.

    Padding never changes a field's values: Gaussian components of amplitude 0, image rows
    and columns past ``image_px`` (never read), polyline points repeating the last one
    (segments of length 0, at the line's full length), a zero cubic. A kind that no field has
    stays empty, so its code is not traced.
    """
    f32 = np.float32

    def width(name, axis=-1):
        return max(np.shape(getattr(f, name))[axis] for f in fields)

    K, N, M, C = width("g_amp"), width("image"), width("line_xy", -2), width("coeffs")
    out = []
    for f in fields:
        k, n, m = np.shape(f.g_amp)[-1], np.shape(f.image)[-1], np.shape(f.line_xy)[-2]
        pad_k = dict(g_amp=0.0, g_x=0.0, g_y=0.0, g_sigma_along=1.0, g_sigma_across=1.0,
                     g_angle=0.0)
        rep = {name: np.pad(np.asarray(getattr(f, name), f32), (0, K - k),
                            constant_values=fill) for name, fill in pad_k.items()}
        line_xy, line_s = np.asarray(f.line_xy, f32), np.asarray(f.line_s, f32)
        if M and not m:  # a paper field among polyline fields: any finite line will do
            line_xy, line_s = _polyline([[0.0, 0.0], [1.0, 0.0]])
            m = len(line_xy)
        rep["line_xy"] = np.pad(line_xy, ((0, M - m), (0, 0)), mode="edge") if M else line_xy
        rep["line_s"] = np.pad(line_s, (0, M - m), mode="edge") if M else line_s
        rep["image"] = np.pad(np.asarray(f.image, f32), ((0, N - n), (0, N - n)))
        rep["coeffs"] = np.pad(np.asarray(f.coeffs, f32), (0, C - np.shape(f.coeffs)[-1]))
        out.append(f._replace(**rep))
    return out


def _search_interval(p: FieldParams) -> tuple[float, float]:
    """Centerline parameter interval [t_lo, t_hi] holding the nearest point of every mat point.

    If R bounds the distance from any mat point to the centerline, every nearest point has
    |v| <= H + R and |u(v)| <= H + R (H: half size). R is the brute-force largest distance
    over a grid of the mat plus the grid's half diagonal (distance is 1-Lipschitz).
    """
    a = np.asarray(p.coeffs, np.float64)
    H = float(p.half_size_m / p.scale_m)
    v = np.linspace(-50.0 * H, 50.0 * H, 200_001)
    u = a[0] + v * (a[1] + v * (a[2] + v * a[3]))
    step = 2 * H / 40
    g = np.linspace(-H, H, 41)
    pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    near = (np.abs(u) <= 10 * H) & (np.abs(v) <= 10 * H)
    un, vn = u[near][None], v[near][None]
    R = max(float(np.sqrt(((c[:, :1] - un) ** 2 + (c[:, 1:] - vn) ** 2).min(axis=1)).max())
            for c in np.array_split(pts, 16)) + step / np.sqrt(2.0)  # chunks: bounded memory
    ok = (np.abs(v) <= H + R) & (np.abs(u) <= H + R)
    return float(v[ok].min()), float(v[ok].max())


def _poly(c: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Centerline u(v) and its first two derivatives (Horner), for ``c = (a0, a1, a2, a3)``."""
    u = c[0] + v * (c[1] + v * (c[2] + v * c[3]))
    du = c[1] + v * (2.0 * c[2] + v * 3.0 * c[3])
    ddu = 2.0 * c[2] + v * 6.0 * c[3]
    return u, du, ddu


# From here to the public functions, positions come as two arrays x, y of any one shape, and
# a field's leaves may carry batch axes last (the lanes layout of :mod:`jaxnav.lanes`): a
# field's scalars broadcast against positions (n, ...), its vectors (K, ...) are spread.


def _n_inner(p: FieldParams, x: jax.Array) -> int:
    """Axes of the positions ``x`` before the field's batch axes (robots, grid points)."""
    return x.ndim - jnp.ndim(p.h)


def _project(p: FieldParams, X: jax.Array, Y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Nearest centerline point of field-unit positions ``(X, Y)``.

    Samples the squared distance f(v) on a fixed grid over [t_lo, t_hi], keeps its sampled
    local minima (a cubic centerline gives f at most three local minima), refines each by
    Newton's method on f'(v) = 0 inside its grid cell, and keeps the best. Gradients flow
    through the Newton steps, which at convergence give the implicit derivative, so second
    derivatives of the field are exact too.

    Returns:
        d2: squared distance [field units^2]; v: parameter of the nearest point (shape of X).
    """
    frac = jnp.linspace(0.0, 1.0, N_T_GRID, dtype=X.dtype).reshape((N_T_GRID,) + (1,) * X.ndim)
    v_grid = p.t_lo + frac * (p.t_hi - p.t_lo)  # (N, 1..., batch)
    cell = (p.t_hi - p.t_lo) / (N_T_GRID - 1)
    u_grid, _, _ = _poly(p.coeffs, v_grid)

    # A sampled local minimum is no higher than its left neighbour and lower than its right.
    # f is materialised before it is shifted: recomputed inside each comparison, it could
    # round differently there and lose a minimum on a tie.
    f = jax.lax.optimization_barrier((u_grid - X) ** 2 + (v_grid - Y) ** 2)  # (N, *X.shape)
    is_min = jnp.concatenate([f[:1] < f[1:2], (f[1:-1] <= f[:-2]) & (f[1:-1] < f[2:]),
                              f[-1:] <= f[-2:-1]])
    # Newton from each candidate: the best refined point wins; ties go to the first along
    # the curve.
    best_d2 = best_v = None
    for i in _local_minima(is_min):
        v0 = jax.lax.stop_gradient(p.t_lo + i * cell)
        v = v0
        for _ in range(N_NEWTON):
            u, du, ddu = _poly(p.coeffs, v)
            g = (u - X) * du + (v - Y)  # f'/2
            gp = du * du + (u - X) * ddu + 1.0  # f''/2
            v = jnp.clip(v - g / jnp.where(gp > 1e-6, gp, 1e-6), v0 - cell, v0 + cell)
        u, _, _ = _poly(p.coeffs, v)
        d2 = (u - X) ** 2 + (v - Y) ** 2
        if best_d2 is None:
            best_d2, best_v = d2, v
        else:
            take = d2 < best_d2
            best_d2, best_v = jnp.where(take, d2, best_d2), jnp.where(take, v, best_v)
    return best_d2, best_v


def _local_minima(is_min: jax.Array) -> list[jax.Array]:
    """Indices (3 arrays (...)) of the sampled local minima flagged in ``is_min`` (N, ...).

    A sampled local minimum brackets a true one, and f has at most three, so at most three
    are flagged: the first, the last and (when there are three) the one between, which is
    what the flagged indices sum to besides those two. Fewer minima repeat the first. Plain
    sums and extrema, not ``lax.top_k`` or ``argmin``, which XLA runs on a CPU as a sort or a
    pair reduction per row, several times slower.
    """
    n_grid = is_min.shape[0]
    n = jnp.arange(n_grid).reshape((n_grid,) + (1,) * (is_min.ndim - 1))
    first = jnp.min(jnp.where(is_min, n, n_grid - 1), axis=0)
    last = jnp.max(jnp.where(is_min, n, first), axis=0)
    total = jnp.sum(jnp.where(is_min, n, 0), axis=0)
    count = jnp.sum(is_min, axis=0)
    middle = jnp.where(count == 3, jnp.clip(total - first - last, 0, n_grid - 1), first)
    return [first, middle, last]


def _value_units(p: FieldParams, u: jax.Array, v: jax.Array, d2: jax.Array) -> jax.Array:
    """Appendix B formula at field-unit positions given the squared centerline distance."""
    x_nl = jnp.where(u < p.nl_cut, p.nl_amp * (u + p.nl_shift) ** 2, 0.0)
    return p.h * (p.y_s * v + 1.0) * (p.x_s * u + 1.0 + x_nl) / (d2 / p.d_hv**2 + 1.0)


def _paper_value(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    u, v = x / p.scale_m, y / p.scale_m
    d2, _ = _project(p, u, v)
    return _value_units(p, u, v, d2)


def _paper_projection(p: FieldParams, x: jax.Array, y: jax.Array
                      ) -> tuple[jax.Array, jax.Array, jax.Array]:
    u, v = x / p.scale_m, y / p.scale_m
    d2, t = _project(p, u, v)
    return _value_units(p, u, v, d2), jnp.sqrt(d2) * p.scale_m, t


def _cubic_point(p: FieldParams, v: jax.Array) -> jax.Array:
    u, _, _ = _poly(p.coeffs, v)
    return jnp.stack([u, v], axis=-1) * p.scale_m


def _cubic_tangent(p: FieldParams, v: jax.Array) -> jax.Array:
    _, du, _ = _poly(p.coeffs, v)
    t = jnp.stack([du, jnp.ones_like(du)], axis=-1)
    return t / jnp.linalg.norm(t, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# Sums of Gaussians, images and polylines (kinds 1 and 2).


def _gaussians_value(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """Plane plus Gaussian components at ``(x, y)`` [m] [scalar units].

    A Python loop over the (few) components rather than a sum over a K axis: padding
    components (amplitude 0) then add exactly 0, so a field's values do not depend on how
    far a sweep pads it.
    """
    z = p.g_offset + p.g_slope[0] * x + p.g_slope[1] * y
    for k in range(p.g_amp.shape[0]):
        dx, dy = x - p.g_x[k], y - p.g_y[k]
        cos, sin = jnp.cos(p.g_angle[k]), jnp.sin(p.g_angle[k])
        along, across = cos * dx + sin * dy, cos * dy - sin * dx
        z = z + p.g_amp[k] * jnp.exp(-0.5 * ((along / p.g_sigma_along[k]) ** 2
                                             + (across / p.g_sigma_across[k]) ** 2))
    return z


def _image_value(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """Bilinear interpolation of the image at ``(x, y)`` [m]: grey in [0, 1].

    Pixel (row r, column c) of an n x n image covers a square of side 2 H / n; its value sits
    at its centre, x = -H + (c + 1/2) 2H/n, y = H - (r + 1/2) 2H/n. Between the outermost
    centres and the mat's edge the edge pixels' values extend (clamped coordinates).
    """
    if jnp.ndim(p.h) > 0:  # a gather needs each lane's own image: one lane at a time
        return lanes.per_lane(_image_value, jnp.ndim(p.h))(p, x, y)
    n = p.image_px
    pitch = 2.0 * p.half_size_m / n
    col = jnp.clip((x + p.half_size_m) / pitch - 0.5, 0.0, n - 1.0)
    row = jnp.clip((p.half_size_m - y) / pitch - 0.5, 0.0, n - 1.0)
    # The lower corner stops one short of the last pixel, so that its neighbour exists; at
    # the last centre the weight of that neighbour is then exactly 1.
    c0 = jnp.minimum(jnp.floor(col), n - 2.0)
    r0 = jnp.minimum(jnp.floor(row), n - 2.0)
    fc, fr = col - c0, row - r0
    c0, r0 = c0.astype(jnp.int32), r0.astype(jnp.int32)
    img = p.image
    top = (1.0 - fc) * img[r0, c0] + fc * img[r0, c0 + 1]
    bottom = (1.0 - fc) * img[r0 + 1, c0] + fc * img[r0 + 1, c0 + 1]
    return (1.0 - fr) * top + fr * bottom


def _project_polyline(p: FieldParams, x: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Nearest point of the polyline to ``(x, y)`` [m]: exact point-to-segment distance,
    smallest over the segments.

    Returns:
        dist_m: distance [m]; v: arc length of the nearest point [m] (of two equally near
        points, the one with the smaller arc length).
    """
    inner = _n_inner(p, x)
    a, b = p.line_xy[:-1], p.line_xy[1:]  # (S, 2, batch) segment ends
    ax, ay = lanes.spread(a[:, 0], inner), lanes.spread(a[:, 1], inner)
    abx, aby = lanes.spread(b[:, 0], inner) - ax, lanes.spread(b[:, 1], inner) - ay
    len2 = abx * abx + aby * aby
    rx, ry = x - ax, y - ay  # (S, *x.shape)
    # Padding segments have length 0: their nearest point is their start.
    t = jnp.clip((rx * abx + ry * aby) / jnp.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    ox, oy = rx - t * abx, ry - t * aby
    d2 = ox * ox + oy * oy
    v = lanes.spread(p.line_s[:-1], inner) + t * jnp.sqrt(len2)
    best = jnp.min(d2, axis=0)
    v_best = jnp.min(jnp.where(d2 == best, v, jnp.inf), axis=0)
    return jnp.sqrt(best), v_best


def _segment_at(p: FieldParams, v: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Index (...,) of the polyline segment that holds arc length ``v`` (clipped to the line)
    and the clipped ``v``."""
    v = jnp.clip(v, p.line_s[0], p.line_s[-1])
    n_seg = p.line_s.shape[-1] - 1
    # Segments that start at or before v, less one; padding segments (length 0, at the end)
    # start at the total length, so v at the very end stays on the last real segment.
    k = jnp.sum(p.line_s[1:-1] <= v[..., None], axis=-1)
    last_real = jnp.sum(p.line_s[1:] < p.line_s[-1])
    return jnp.clip(jnp.minimum(k, last_real), 0, n_seg - 1), v


def _polyline_point(p: FieldParams, v: jax.Array) -> jax.Array:
    k, v = _segment_at(p, v)
    a, b = p.line_xy[k], p.line_xy[k + 1]
    length = p.line_s[k + 1] - p.line_s[k]
    t = (v - p.line_s[k]) / jnp.where(length > 0, length, 1.0)
    return a + t[..., None] * (b - a)


def _polyline_tangent(p: FieldParams, v: jax.Array) -> jax.Array:
    k, _ = _segment_at(p, v)
    d = p.line_xy[k + 1] - p.line_xy[k]
    return d / jnp.linalg.norm(d, axis=-1, keepdims=True)


def _polyline_projection(p: FieldParams, z_fn, x: jax.Array, y: jax.Array):
    dist_m, v = _project_polyline(p, x, y)
    return z_fn(p, x, y), dist_m, v


# ---------------------------------------------------------------------------------------------
# The public functions: each kind present in the field's (static) shapes, selected by kind.


def kinds_present(p: FieldParams) -> tuple[int, ...]:
    """Kinds whose arrays are non-empty in ``p``: the kinds a traced function must compute.
    A static property of the shapes (one field, or a sweep padded to common shapes)."""
    return tuple(k for k, leaf in ((KIND_PAPER, p.coeffs), (KIND_GAUSSIANS, p.g_amp),
                                   (KIND_IMAGE, p.image)) if np.size(leaf) > 0)


def _by_kind(p: FieldParams, branches: dict):
    """Evaluate ``branches[kind]()`` for each kind present and select by ``p.kind``; with one
    kind present, only its branch runs (no selection)."""
    present = [k for k in kinds_present(p) if k in branches]
    out = branches[present[0]]()
    for k in present[1:]:
        out = jax.tree.map(lambda a, b, k=k: jnp.where(p.kind == k, b, a), out, branches[k]())
    return out


def _line_kinds(p: FieldParams, fn) -> dict:
    """The same polyline branch for both kinds that have one."""
    return {KIND_GAUSSIANS: fn, KIND_IMAGE: fn}


def value_at(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """:func:`value` at positions given as x and y [m] of one shape; ``p``'s leaves may
    carry batch axes last (the engine's layout, :mod:`jaxnav.lanes`)."""
    return _by_kind(p, {KIND_PAPER: lambda: _paper_value(p, x, y),
                        KIND_GAUSSIANS: lambda: _gaussians_value(p, x, y),
                        KIND_IMAGE: lambda: _image_value(p, x, y)})


def value_and_projection_at(p: FieldParams, x: jax.Array, y: jax.Array
                            ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """:func:`value_and_projection` at positions given as x and y [m] of one shape (the
    engine's layout, as :func:`value_at`)."""
    return _by_kind(p, {KIND_PAPER: lambda: _paper_projection(p, x, y),
                        KIND_GAUSSIANS: lambda: _polyline_projection(p, _gaussians_value, x, y),
                        KIND_IMAGE: lambda: _polyline_projection(p, _image_value, x, y)})


def value(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Scalar value z [scalar units] at positions ``xy`` (..., 2) [m]."""
    return value_at(p, xy[..., 0], xy[..., 1])


def centerline_distance(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Shortest distance [m] from ``xy`` (..., 2) [m] to the feature's centerline."""
    x, y = xy[..., 0], xy[..., 1]
    return _by_kind(p, {KIND_PAPER: lambda: jnp.sqrt(_project(p, x / p.scale_m, y / p.scale_m)[0])
                        * p.scale_m, **_line_kinds(p, lambda: _project_polyline(p, x, y)[0])})


def value_and_projection(p: FieldParams, xy: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One centerline search for z, distance and nearest-point parameter, at ``xy`` (..., 2).

    Returns:
        z: (...,) [scalar units]; dist_m: (...,) [m]; v: (...,) centerline parameter of the
        nearest point, for progress along the feature (the paper's cubic: its y coordinate
        [field units]; a polyline: its arc length [m]).
    """
    return value_and_projection_at(p, xy[..., 0], xy[..., 1])


def centerline_param(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Centerline parameter (...,) of the point of the centerline nearest ``xy`` (..., 2)."""
    return value_and_projection(p, xy)[2]


def centerline_point(p: FieldParams, v: jax.Array) -> jax.Array:
    """Point [m] (..., 2) of the centerline at parameter ``v`` (a polyline: clipped to it)."""
    return _by_kind(p, {KIND_PAPER: lambda: _cubic_point(p, v),
                        **_line_kinds(p, lambda: _polyline_point(p, v))})


def centerline_tangent(p: FieldParams, v: jax.Array) -> jax.Array:
    """Unit tangent (..., 2) of the centerline at ``v``, pointing towards increasing v."""
    return _by_kind(p, {KIND_PAPER: lambda: _cubic_tangent(p, v),
                        **_line_kinds(p, lambda: _polyline_tangent(p, v))})


def inside(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """True where ``(x, y)`` [m] lies on the printed mat (the engine's layout, as
    :func:`value_at`)."""
    return (jnp.abs(x) <= p.half_size_m) & (jnp.abs(y) <= p.half_size_m)


def on_mat(p: FieldParams, xy: jax.Array) -> jax.Array:
    """True where ``xy`` (..., 2) [m] lies on the printed mat."""
    return jnp.all(jnp.abs(xy) <= p.half_size_m, axis=-1)


def to_grey(p: FieldParams, z: jax.Array) -> jax.Array:
    """Linear grey map of Table 10: z_lo -> grey_min, z_hi -> grey_max (dark = low)."""
    return p.grey_min + (p.grey_max - p.grey_min) * (z - p.z_lo) / (p.z_hi - p.z_lo)


def from_grey(p: FieldParams, g: jax.Array) -> jax.Array:
    """Inverse of :func:`to_grey`: a grey reading in scalar units."""
    return p.z_lo + (g - p.grey_min) * (p.z_hi - p.z_lo) / (p.grey_max - p.grey_min)


def quantize(g: jax.Array, res: jax.Array) -> jax.Array:
    """Round ``g`` to the colormap resolution ``res``; ``res == 0`` leaves it unchanged."""
    safe = jnp.where(res > 0, res, 1.0)
    return jnp.where(res > 0, jnp.round(g / safe) * safe, g)


def print_grey(p: FieldParams, z: jax.Array) -> jax.Array:
    """Grey value printed for scalar ``z``: mapped, quantized, saturated to [0, 1]."""
    return jnp.clip(quantize(to_grey(p, z), p.grey_res), 0.0, 1.0)


def grey_value(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Printed grey value in [0, 1] at ``xy`` (..., 2) [m], without print banding."""
    return print_grey(p, value(p, xy))


# ---------------------------------------------------------------------------------------------
# Critical points: the ground truth for saddle experiments.


class CriticalPoints(NamedTuple):
    """Critical points of a field on the mat (host arrays).

    Attributes:
        xy_m: (K, 2) locations [m]; value: (K,) z there; kind: (K,) 'max', 'min' or 'saddle';
        hess_eig: (K, 2) Hessian eigenvalues [scalar units / m^2], ascending.
    """

    xy_m: np.ndarray
    value: np.ndarray
    kind: np.ndarray
    hess_eig: np.ndarray


def critical_points(
    p: FieldParams, n_seeds: int = 41, n_iter: int = 60, grad_tol: float = 1e-5,
    merge_m: float = 1e-3,
) -> CriticalPoints:
    """Find and classify every critical point of field ``p`` on the mat.

    Newton's method on the autodiff gradient (``jax.grad``) with the autodiff Hessian
    (``jax.hessian``), from an ``n_seeds`` x ``n_seeds`` grid of seeds, with each step limited
    to 0.1 m. Converged points (gradient norm below ``grad_tol`` per metre, times the field's
    height scale, on the mat) are merged within ``merge_m`` and classified by the signs of the
    Hessian's eigenvalues. Flat points (both eigenvalues below ``1e-6`` of the height scale
    per m^2: a Gaussian's tail, where float32 underflows to a constant) are not critical
    points of the field's shape and are dropped.

    An image (kind 2) is piecewise bilinear: its gradient jumps at every pixel, so Newton's
    method does not apply. Its ground truth is the critical points of the image smoothed by a
    Gaussian of ``IMAGE_SMOOTH_PX`` pixels, found on the pixel grid (see
    :func:`image_critical_points`).
    """
    if int(p.kind) == KIND_IMAGE:
        return image_critical_points(p)
    pj = jax.tree.map(jnp.asarray, p)
    f = lambda xy: value(pj, xy)  # noqa: E731
    grad, hess = jax.grad(f), jax.hessian(f)

    def newton(xy, _):
        g, H = grad(xy), hess(xy)
        step = jnp.linalg.solve(H + 1e-12 * jnp.eye(2), g)
        norm = jnp.linalg.norm(step)
        step = jnp.where(jnp.isfinite(norm), step * jnp.minimum(1.0, 0.1 / (norm + 1e-30)), 0.0)
        return xy - step, None

    @jax.jit
    def solve(seeds):
        out = jax.vmap(lambda s: jax.lax.scan(newton, s, None, length=n_iter)[0])(seeds)
        return out, jax.vmap(grad)(out), jax.vmap(hess)(out), jax.vmap(f)(out)

    H = float(p.half_size_m)
    s = np.linspace(-H, H, n_seeds, dtype=np.float32)
    seeds = np.stack(np.meshgrid(s, s, indexing="xy"), -1).reshape(-1, 2)
    xy, g, hs, z = (np.asarray(a, np.float64) for a in solve(jnp.asarray(seeds)))
    scale = max(1.0, float(np.abs(p.h) if int(p.kind) == KIND_PAPER else p.z_hi - p.z_lo))
    finite = np.all(np.isfinite(hs.reshape(len(hs), -1)), axis=1)
    curved = np.abs(np.where(finite[:, None, None], hs, 0.0)).reshape(len(hs), -1).max(
        axis=1) > 1e-6 * scale
    keep = (np.linalg.norm(g, axis=1) < grad_tol * scale) & np.all(
        np.abs(xy) <= H, axis=1) & finite & curved
    xy, hs, z = xy[keep], hs[keep], z[keep]
    order = np.argsort(np.linalg.norm(g[keep], axis=1))
    chosen: list[int] = []
    for i in order:
        if all(np.linalg.norm(xy[i] - xy[j]) > merge_m for j in chosen):
            chosen.append(i)
    chosen.sort(key=lambda i: (xy[i, 0], xy[i, 1]))
    eig = np.array([np.linalg.eigvalsh(hs[i]) for i in chosen]).reshape(-1, 2)
    return CriticalPoints(xy[chosen], z[chosen], _classify(eig), eig)


def _classify(eig: np.ndarray) -> np.ndarray:
    """'max', 'min' or 'saddle' from ascending Hessian eigenvalues (K, 2)."""
    return np.where(eig[:, 1] < 0, "max", np.where(eig[:, 0] > 0, "min", "saddle"))


IMAGE_SMOOTH_PX = 2.0


def image_critical_points(p: FieldParams, smooth_px: float = IMAGE_SMOOTH_PX,
                          curv_tol: float = 1e-3) -> CriticalPoints:
    """Critical points of an image field (kind 2), the ground truth its saddle goals use.

    The image is smoothed by a Gaussian of ``smooth_px`` pixels (``scipy.ndimage``; edges
    replicated), which removes the bilinear kinks and the 8-bit steps. At every interior
    pixel the smoothed image's central differences give a gradient g and Hessian H [per m,
    per m^2]; the pixel holds a critical point where the Newton step ``-H^-1 g`` stays near
    it (each coordinate within 0.75 pixel). Candidates in one 3 x 3 neighbourhood are one
    point (the smallest step wins); flat ones (an eigenvalue below ``curv_tol`` grey / m^2)
    are dropped. Values are the field's (the unsmoothed bilinear image) at the points.
    """
    from scipy import ndimage

    n, H = int(p.image_px), float(p.half_size_m)
    pitch = 2.0 * H / n
    img = ndimage.gaussian_filter(np.asarray(p.image, np.float64)[:n, :n], smooth_px,
                                  mode="nearest")
    # Rows run down (-y), columns right (+x).
    zx = (img[1:-1, 2:] - img[1:-1, :-2]) / (2 * pitch)
    zy = (img[:-2, 1:-1] - img[2:, 1:-1]) / (2 * pitch)  # the row above is +y
    zxx = (img[1:-1, 2:] - 2 * img[1:-1, 1:-1] + img[1:-1, :-2]) / pitch**2
    zyy = (img[:-2, 1:-1] - 2 * img[1:-1, 1:-1] + img[2:, 1:-1]) / pitch**2
    zxy = (img[:-2, 2:] - img[:-2, :-2] - img[2:, 2:] + img[2:, :-2]) / (4 * pitch**2)
    det = zxx * zyy - zxy**2
    safe = np.where(np.abs(det) > 0, det, 1.0)
    dx, dy = -(zyy * zx - zxy * zy) / safe, -(zxx * zy - zxy * zx) / safe
    hess = np.stack([np.stack([zxx, zxy], -1), np.stack([zxy, zyy], -1)], -1)
    eig = np.linalg.eigvalsh(hess)  # (n-2, n-2, 2) ascending
    # Within 0.75 pixel rather than 0.5: a point on a pixel boundary (as a symmetric
    # field's often is) must not fall between both pixels by rounding.
    inside = (np.abs(dx) <= 0.75 * pitch) & (np.abs(dy) <= 0.75 * pitch) & (np.abs(det) > 0)
    cand = inside & (np.abs(eig).min(axis=-1) > curv_tol)
    rows, cols = np.nonzero(cand)
    order = np.argsort(np.hypot(dx[cand], dy[cand]))
    chosen: list[int] = []
    for i in order:
        if all(max(abs(rows[i] - rows[j]), abs(cols[i] - cols[j])) > 1 for j in chosen):
            chosen.append(i)
    r, c = rows[chosen], cols[chosen]
    xy = np.stack([-H + (c + 1.5) * pitch + dx[r, c], H - (r + 1.5) * pitch + dy[r, c]], -1)
    order = np.lexsort((xy[:, 1], xy[:, 0])) if len(xy) else np.zeros(0, int)
    xy, e = xy[order].reshape(-1, 2), eig[r, c][order].reshape(-1, 2)
    z = np.asarray(value(jax.tree.map(jnp.asarray, p), jnp.asarray(xy, jnp.float32)),
                   np.float64)
    return CriticalPoints(xy, z, _classify(e), e)
