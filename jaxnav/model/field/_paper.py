"""The paper's fields (Appendix B, Tables 9-10): the formula around a cubic centerline.

    z = h (y_s v + 1) (x_s u + 1 + x_nl(u)) / ((d / d_hv)^2 + 1)

in field units (u, v) = (x, y) / scale, where ``d`` is the shortest distance to the
centerline ``u = a0 + a1 v + a2 v^2 + a3 v^3``; its search is :func:`project`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model.field._params import FieldParams, with_value_range

# Resolution of the centerline search (see `project`): a static shape, not a parameter.
N_T_GRID = 64
N_NEWTON = 4


# Table 9 and Table 10, one row per experiment. Centerlines as (a0, a1, a2, a3).
PAPER_TABLE = {
    1: dict(
        h=-8.0,
        x_s=0.0,
        y_s=-0.125,
        d_hv=0.7,
        coeffs=(0.0, -1.0, 0.0, 0.0),
        nl_amp=0.0,
        grey_min=0.1,
        grey_max=1.0,
        grey_res=0.0001,
    ),
    2: dict(
        h=-5.0,
        x_s=0.0,
        y_s=0.2,
        d_hv=0.7,
        coeffs=(0.5, -1.0, -0.5, 0.0),
        nl_amp=0.0,
        grey_min=0.2,
        grey_max=0.95,
        grey_res=0.001,
    ),
    3: dict(
        h=1.0,
        x_s=-0.075,
        y_s=-0.075,
        d_hv=1.5,
        coeffs=(0.0, 0.0, 0.0, 1.0),
        nl_amp=0.0,
        grey_min=0.05,
        grey_max=1.0,
        grey_res=0.0001,
    ),
    4: dict(
        h=1.0,
        x_s=-0.075,
        y_s=-0.075,
        d_hv=0.5,
        coeffs=(0.0, 0.0, 0.0, 1.0),
        nl_amp=0.25,
        grey_min=0.05,
        grey_max=1.0,
        grey_res=0.001,
    ),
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
        h=f32(h),
        x_s=f32(x_s),
        y_s=f32(y_s),
        d_hv=f32(d_hv),
        coeffs=np.asarray(coeffs, f32),
        nl_amp=f32(nl_amp),
        nl_shift=f32(nl_shift),
        nl_cut=f32(nl_cut),
        scale_m=f32(scale_m),
        half_size_m=f32(half_size_m),
        grey_min=f32(grey_min),
        grey_max=f32(grey_max),
        grey_res=f32(grey_res),
        z_lo=f32(0.0),
        z_hi=f32(1.0),
        t_lo=f32(0.0),
        t_hi=f32(0.0),
    )
    t_lo, t_hi = _search_interval(base)
    base = base._replace(t_lo=f32(t_lo), t_hi=f32(t_hi))
    # The sup may sit on the nonlinearity's cliff (exp 4), which no grid row hits: add the
    # line just before it.
    x_cut = np.nextafter(np.float32(nl_cut * scale_m), np.float32(-np.inf))
    cliff = np.zeros((0, 2))
    if nl_amp != 0 and abs(x_cut) <= half_size_m:
        ys = np.linspace(-half_size_m, half_size_m, 5001)
        cliff = np.stack([np.full_like(ys, x_cut), ys], -1)
    return with_value_range(base, value, cliff)


def paper_field(n: int) -> FieldParams:
    """Field parameters of the paper's experiment ``n`` (1..4), Tables 9-10."""
    if n not in PAPER_TABLE:
        raise ValueError(f"paper_field: n={n!r} is not an experiment; allowed: 1, 2, 3, 4")
    return make_field(**PAPER_TABLE[n])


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
    R = max(
        float(np.sqrt(((c[:, :1] - un) ** 2 + (c[:, 1:] - vn) ** 2).min(axis=1)).max())
        for c in np.array_split(pts, 16)
    ) + step / np.sqrt(2.0)  # chunks: bounded memory
    ok = (np.abs(v) <= H + R) & (np.abs(u) <= H + R)
    return float(v[ok].min()), float(v[ok].max())


def _poly(c: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Centerline u(v) and its first two derivatives (Horner), for ``c = (a0, a1, a2, a3)``."""
    u = c[0] + v * (c[1] + v * (c[2] + v * c[3]))
    du = c[1] + v * (2.0 * c[2] + v * 3.0 * c[3])
    ddu = 2.0 * c[2] + v * 6.0 * c[3]
    return u, du, ddu


def project(p: FieldParams, X: jax.Array, Y: jax.Array) -> tuple[jax.Array, jax.Array]:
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
    is_min = jnp.concatenate(
        [f[:1] < f[1:2], (f[1:-1] <= f[:-2]) & (f[1:-1] < f[2:]), f[-1:] <= f[-2:-1]]
    )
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


def value(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    u, v = x / p.scale_m, y / p.scale_m
    d2, _ = project(p, u, v)
    return _value_units(p, u, v, d2)


def projection(
    p: FieldParams, x: jax.Array, y: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    u, v = x / p.scale_m, y / p.scale_m
    d2, t = project(p, u, v)
    return _value_units(p, u, v, d2), jnp.sqrt(d2) * p.scale_m, t


def distance(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """Shortest distance [m] from ``(x, y)`` [m] to the centerline."""
    return jnp.sqrt(project(p, x / p.scale_m, y / p.scale_m)[0]) * p.scale_m


def point(p: FieldParams, v: jax.Array) -> jax.Array:
    u, _, _ = _poly(p.coeffs, v)
    return jnp.stack([u, v], axis=-1) * p.scale_m


def tangent(p: FieldParams, v: jax.Array) -> jax.Array:
    _, du, _ = _poly(p.coeffs, v)
    t = jnp.stack([du, jnp.ones_like(du)], axis=-1)
    return t / jnp.linalg.norm(t, axis=-1, keepdims=True)
