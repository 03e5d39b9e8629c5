"""The paper's fields (Appendix B, Tables 9-10): the formula around a cubic centerline.

    z = h (y_s v + 1) (x_s u + 1 + x_nl(u)) / ((d / d_hv)^2 + 1)

in field units (u, v) = (x, y) / scale, where ``d`` is the shortest distance to the
centerline ``u = a0 + a1 v + a2 v^2 + a3 v^3``; its search is ``project``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model.field._params import FieldParams, with_value_range

# Resolution of the centerline search (see `project`): a static shape, not a parameter.
N_T_GRID = 64
N_NEWTON = 4
# The warm-started search (see `project_near`): grid points either side of the hint's cell;
# the smallest bound L on Q and the float tolerance of the candidates' comparison that its
# certificate asks for; the share of lanes a round of the full search holds (1 in 8).
N_WINDOW = 5
L_MIN = 1e-2
F_TOL = 1e-4
FALLBACK_SHARE = 8


# Table 9 and Table 10, one row per experiment. Centerlines as (a0, a1, a2, a3).
PAPER_TABLE: dict[int, dict[str, Any]] = {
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
    return _best_of(p, X, Y, _candidates(p, X, Y))[:2]


def _candidates(p: FieldParams, X: jax.Array, Y: jax.Array) -> list[jax.Array]:
    """``project``'s candidates: the grid indices (3 int arrays, shape of X) of f's
    sampled local minima (``_local_minima``)."""
    frac = _grid_frac(X.dtype).reshape((N_T_GRID,) + (1,) * X.ndim)
    f = _sampled(p, X, Y, frac)  # (N, *X.shape)
    is_min = jnp.concatenate([f[:1] < f[1:2], _is_min(f[:-2], f[1:-1], f[2:]), f[-1:] <= f[-2:-1]])
    return _local_minima(is_min)


def _best_of(
    p: FieldParams, X: jax.Array, Y: jax.Array, candidates: list[jax.Array]
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Newton from each candidate grid index: the best refined point wins (ties go to the
    first along the curve). Its squared distance, parameter and grid index."""
    cell = (p.t_hi - p.t_lo) / (N_T_GRID - 1)
    first, *rest = candidates
    d2, v = _refine(p, X, Y, first, cell)
    i_best = first
    for i in rest:
        d2_i, v_i = _refine(p, X, Y, i, cell)
        take = d2_i < d2
        d2, v, i_best = (
            jnp.where(take, a, b) for a, b in zip((d2_i, v_i, i), (d2, v, i_best), strict=True)
        )
    return d2, v, i_best


def _grid_frac(dtype) -> jax.Array:
    """(N_T_GRID,) grid points of the search as fractions of [t_lo, t_hi]."""
    return jnp.linspace(0.0, 1.0, N_T_GRID, dtype=dtype)


def _sampled(p: FieldParams, X: jax.Array, Y: jax.Array, frac: jax.Array) -> jax.Array:
    """Squared distance f(v) from ``(X, Y)`` to the centerline points at grid fractions
    ``frac`` (k, ...), broadcast against X: (k, *X.shape).

    f is materialised before it is compared: recomputed inside each comparison, it could
    round differently there and lose a minimum on a tie.
    """
    v_grid = p.t_lo + frac * (p.t_hi - p.t_lo)
    u_grid, _, _ = _poly(p.coeffs, v_grid)
    return jax.lax.optimization_barrier((u_grid - X) ** 2 + (v_grid - Y) ** 2)


def _is_min(left: jax.Array, f: jax.Array, right: jax.Array) -> jax.Array:
    """A sampled local minimum: no higher than its left neighbour, lower than its right."""
    return (f <= left) & (f < right)


def _refine(
    p: FieldParams, X: jax.Array, Y: jax.Array, i: jax.Array, cell: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Newton's method on f'(v) = 0 from grid point ``i`` (int, shape of X), kept inside the
    cells either side of it: squared distance and parameter of the refined point."""
    v0 = jax.lax.stop_gradient(p.t_lo + i * cell)
    v = v0
    for _ in range(N_NEWTON):
        u, du, ddu = _poly(p.coeffs, v)
        g = (u - X) * du + (v - Y)  # f'/2
        gp = du * du + (u - X) * ddu + 1.0  # f''/2
        v = jnp.clip(v - g / jnp.where(gp > 1e-6, gp, 1e-6), v0 - cell, v0 + cell)
    u, _, _ = _poly(p.coeffs, v)
    return (u - X) ** 2 + (v - Y) ** 2, v


def project_near(
    p: FieldParams, X: jax.Array, Y: jax.Array, v_hint: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """``project``'s answer, bit for bit, searched near ``v_hint`` (the parameters of
    the last nearest points, shape of X) where that can be proved to give it.

    The warm search samples f at the ``2 N_WINDOW + 1`` grid points around the hint's
    cell, takes the one sampled local minimum there and refines it by the same Newton
    steps as ``project`` (``_refine``), so its answer is the full search's candidate
    of that grid point. The full search keeps that candidate when every other candidate
    is farther from the point, which ``_certified`` proves from a lower bound on
    f(v) - f(v*) over the whole line. Points without that proof (the first step, a jump
    between two local minima of f, as near the exp 3 cubic's inflection, a point far off
    the concave side) get the full search (``_full_search_where``).
    """
    i, ok = _warm(p, X, Y, v_hint)
    i = _full_search_where(p, X, Y, i, ~ok)
    return _refine(p, X, Y, i, (p.t_hi - p.t_lo) / (N_T_GRID - 1))


def _warm(
    p: FieldParams, X: jax.Array, Y: jax.Array, v_hint: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """The warm search of ``project_near``: the grid index (int) of the candidate it
    refines, and whether that candidate is proved to be ``project``'s winner (both of
    X's shape)."""
    cell = (p.t_hi - p.t_lo) / (N_T_GRID - 1)
    w = N_WINDOW
    c = jnp.round((v_hint - p.t_lo) / cell)
    c = jnp.clip(jnp.where(jnp.isfinite(c), c, w), w, N_T_GRID - 1 - w).astype(jnp.int32)
    offset = jnp.arange(-w, w + 1).reshape((2 * w + 1,) + (1,) * X.ndim)
    # The grid's fractions j / (N - 1) as the full search's linspace has them (a test checks).
    f = _sampled(p, X, Y, (c + offset).astype(X.dtype) / (N_T_GRID - 1))  # (2w + 1, *X.shape)
    # Sampled minima at offsets -w + 1 .. w - 1, one array each: sums of a few arrays, not
    # reductions over a short leading axis, which XLA runs slowly on a CPU.
    flag = [_is_min(f[j - 1], f[j], f[j + 1]) for j in range(1, 2 * w)]
    count = sum(fl.astype(jnp.int32) for fl in flag)
    # One sampled minimum, at least two grid points inside the window's flags: then the
    # next grid points on either side are no candidates (see `_certified`).
    central = sum(fl.astype(jnp.int32) for fl in flag[2:-2])
    ok = (count == 1) & (central == 1)
    i = c + sum(jnp.where(fl, j + 1 - w, 0) for j, fl in enumerate(flag))
    d2, v = _refine(p, X, Y, i, cell)
    return i, ok & _certified(p, X, Y, d2, v, cell)


def _certified(
    p: FieldParams, X: jax.Array, Y: jax.Array, d2: jax.Array, v: jax.Array, cell: jax.Array
) -> jax.Array:
    """Whether ``project`` would return the refined point ``v`` (distance ``d2``) of a
    sampled minimum with no other sampled minimum within two grid points.

    With e = u(v*) - X, g = f'(v*)/2 and the cubic's divided difference w(v),

        f(v) - f(v*) = 2 g (v - v*) + (v - v*)^2 Q(v),   Q = w(v)^2 + 1 + 2 e s(v),

    s(v) = a2 + a3 (v + 2 v*). Every other candidate is refined inside cells of its own,
    at least one cell from v*; with Q >= L > 0 everywhere, f there exceeds f(v*) by at
    least cell (L cell - 2|g|), which must beat the float error of the comparison
    (``F_TOL (1 + d2)``) with L at least ``L_MIN``. L: for a3 = 0, 1 + 2 e a2; for a cubic
    with w = a3 t^2 + k (t about w's vertex) and a3 k >= 0, the minimum over t of
    k^2 + 1 + 2 e h + a3^2 t^4 - 2|e a3| |t| (h = s at w's vertex); otherwise no bound (the
    full search decides).
    """
    a1, a2, a3 = p.coeffs[1], p.coeffs[2], p.coeffs[3]
    u, du, _ = _poly(p.coeffs, v)
    e, g = u - X, (u - X) * du + (v - Y)
    # The smallest L that gives the margin.
    need = jnp.maximum(L_MIN, (F_TOL * (1.0 + d2) / cell + 2.0 * jnp.abs(g)) / cell)
    cubic = a3 != 0.0
    a3_ = jnp.where(cubic, a3, 1.0)
    b = a2 + a3 * v
    k = a1 + b * v - b * b / (4.0 * a3_)
    h = 0.5 * (a2 + 3.0 * a3 * v)
    # L = rest - 1.5 |e a3| (|e| / (2 |a3|))^(1/3) > need, without a cube root: both sides
    # cubed.
    rest = k * k + 1.0 + 2.0 * e * h - need
    cubic_ok = (a3 * k >= 0.0) & (rest > 0.0) & (rest**3 > 1.6875 * e**4 * a3**2)
    return jnp.where(cubic, cubic_ok, 1.0 + 2.0 * e * a2 > need)


def _full_search_where(
    p: FieldParams, X: jax.Array, Y: jax.Array, i: jax.Array, redo: jax.Array
) -> jax.Array:
    """Grid indices ``i`` (int, shape of X) with ``project``'s winning candidate's where
    ``redo``: the full search of the lanes (X's last axis, the batch's in the engine's
    layout) that hold such a point, ``lanes // FALLBACK_SHARE`` of them at a time, as many
    rounds as they need (none when no point needs it; one, as a rule).

    Only indices leave the loop: the refinement after it is one computation for every
    point, which XLA fuses and rounds as in the full search (the loop's own operations it
    fuses differently, and their last bits may differ), whichever round a lane's search ran
    in. Whole lanes, so that a leaf of ``p`` with the batch's axes keeps them and one
    without stays as it is. One loop, not a branch per case: the full search is compiled
    once.
    """
    if X.ndim == 0:
        return _full_search_where(p, X[None], Y[None], i[None], redo[None])[0]
    lanes = X.shape[-1]
    capacity = max(1, lanes // FALLBACK_SHARE)

    def take(a, at, ndim=0):  # ndim: the leaf's own axes, before any batch axes
        batched = jnp.ndim(a) > ndim and jnp.shape(a)[-1] == lanes
        return jnp.take(a, at, axis=-1, mode="clip") if batched else a

    def round_(carry):
        i, todo = carry
        at = jnp.nonzero(todo, size=capacity, fill_value=lanes)[0]
        sub = p._replace(coeffs=take(p.coeffs, at, 1), t_lo=take(p.t_lo, at), t_hi=take(p.t_hi, at))
        X_s, Y_s = take(X, at), take(Y, at)
        winner = _best_of(sub, X_s, Y_s, _candidates(sub, X_s, Y_s))[2]
        return i.at[..., at].set(winner, mode="drop"), todo.at[at].set(False, mode="drop")

    todo = jnp.any(redo.reshape(-1, lanes), axis=0)
    return jax.lax.while_loop(lambda c: jnp.any(c[1]), round_, (i, todo))[0]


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
    p: FieldParams, x: jax.Array, y: jax.Array, v_hint: jax.Array | None = None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    u, v = x / p.scale_m, y / p.scale_m
    d2, t = project(p, u, v) if v_hint is None else project_near(p, u, v, v_hint)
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
