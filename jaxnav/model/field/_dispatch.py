"""The public point functions of every field kind: each kind present in the field's (static)
shapes is computed and selected by ``kind``; and the stacking of fields of several kinds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model.field import _gaussians, _image, _paper, _polyline
from jaxnav.model.field._params import KIND_GAUSSIANS, KIND_IMAGE, KIND_PAPER, FieldParams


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
        pad_k = dict(
            g_amp=0.0, g_x=0.0, g_y=0.0, g_sigma_along=1.0, g_sigma_across=1.0, g_angle=0.0
        )
        rep = {
            name: np.pad(np.asarray(getattr(f, name), f32), (0, K - k), constant_values=fill)
            for name, fill in pad_k.items()
        }
        line_xy, line_s = np.asarray(f.line_xy, f32), np.asarray(f.line_s, f32)
        if M and not m:  # a paper field among polyline fields: any finite line will do
            line_xy, line_s = _polyline.polyline([[0.0, 0.0], [1.0, 0.0]])
            m = len(line_xy)
        rep["line_xy"] = np.pad(line_xy, ((0, M - m), (0, 0)), mode="edge") if M else line_xy
        rep["line_s"] = np.pad(line_s, (0, M - m), mode="edge") if M else line_s
        rep["image"] = np.pad(np.asarray(f.image, f32), ((0, N - n), (0, N - n)))
        rep["coeffs"] = np.pad(np.asarray(f.coeffs, f32), (0, C - np.shape(f.coeffs)[-1]))
        out.append(f._replace(**rep))
    return out


def kinds_present(p: FieldParams) -> tuple[int, ...]:
    """Kinds whose arrays are non-empty in ``p``: the kinds a traced function must compute.
    A static property of the shapes (one field, or a sweep padded to common shapes)."""
    return tuple(
        k
        for k, leaf in ((KIND_PAPER, p.coeffs), (KIND_GAUSSIANS, p.g_amp), (KIND_IMAGE, p.image))
        if np.size(leaf) > 0
    )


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
    """``value`` at positions given as x and y [m] of one shape; ``p``'s leaves may
    carry batch axes last (the engine's layout, ``jaxnav.lanes``)."""
    return _by_kind(
        p,
        {
            KIND_PAPER: lambda: _paper.value(p, x, y),
            KIND_GAUSSIANS: lambda: _gaussians.value(p, x, y),
            KIND_IMAGE: lambda: _image.value(p, x, y),
        },
    )


def value_and_projection_at(
    p: FieldParams, x: jax.Array, y: jax.Array, v_hint: jax.Array | None = None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``value_and_projection`` at positions given as x and y [m] of one shape (the
    engine's layout, as ``value_at``).

    ``v_hint`` (x's shape): the nearest points' parameters of positions close by (the last
    servo step's), from which the paper's kind searches first (``_paper.project_near``);
    the answer is the same, bit for bit, with or without it.
    """
    return _by_kind(
        p,
        {
            KIND_PAPER: lambda: _paper.projection(p, x, y, v_hint),
            KIND_GAUSSIANS: lambda: _polyline.projection(p, _gaussians.value, x, y),
            KIND_IMAGE: lambda: _polyline.projection(p, _image.value, x, y),
        },
    )


def value(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Scalar value z [scalar units] at positions ``xy`` (..., 2) [m]."""
    return value_at(p, xy[..., 0], xy[..., 1])


def centerline_distance(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Shortest distance [m] from ``xy`` (..., 2) [m] to the feature's centerline."""
    x, y = xy[..., 0], xy[..., 1]
    return _by_kind(
        p,
        {
            KIND_PAPER: lambda: _paper.distance(p, x, y),
            **_line_kinds(p, lambda: _polyline.project(p, x, y)[0]),
        },
    )


def value_and_projection(p: FieldParams, xy: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One centerline search for z, distance and nearest-point parameter, at ``xy`` (..., 2).

    Returns:
        ``z`` the value [scalar units], ``dist_m`` the distance to the centerline [m] and
            ``v`` the centerline parameter of the nearest point, for progress
            along the feature (the paper's cubic: its y coordinate [field units]; a
            polyline: its arc length [m]), each (...,).
    """
    return value_and_projection_at(p, xy[..., 0], xy[..., 1])


def centerline_param(p: FieldParams, xy: jax.Array) -> jax.Array:
    """Centerline parameter (...,) of the point of the centerline nearest ``xy`` (..., 2)."""
    return value_and_projection(p, xy)[2]


def centerline_point(p: FieldParams, v: jax.Array) -> jax.Array:
    """Point [m] (..., 2) of the centerline at parameter ``v`` (a polyline: clipped to it)."""
    return _by_kind(
        p, {KIND_PAPER: lambda: _paper.point(p, v), **_line_kinds(p, lambda: _polyline.point(p, v))}
    )


def centerline_tangent(p: FieldParams, v: jax.Array) -> jax.Array:
    """Unit tangent (..., 2) of the centerline at ``v``, pointing towards increasing v."""
    return _by_kind(
        p,
        {
            KIND_PAPER: lambda: _paper.tangent(p, v),
            **_line_kinds(p, lambda: _polyline.tangent(p, v)),
        },
    )


def inside(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """True where ``(x, y)`` [m] lies on the printed mat (the engine's layout, as
    ``value_at``)."""
    return (jnp.abs(x) <= p.half_size_m) & (jnp.abs(y) <= p.half_size_m)


def on_mat(p: FieldParams, xy: jax.Array) -> jax.Array:
    """True where ``xy`` (..., 2) [m] lies on the printed mat."""
    return jnp.all(jnp.abs(xy) <= p.half_size_m, axis=-1)


def to_grey(p: FieldParams, z: jax.Array) -> jax.Array:
    """Linear grey map of Table 10: z_lo -> grey_min, z_hi -> grey_max (dark = low)."""
    return p.grey_min + (p.grey_max - p.grey_min) * (z - p.z_lo) / (p.z_hi - p.z_lo)


def from_grey(p: FieldParams, g: jax.Array) -> jax.Array:
    """Inverse of ``to_grey``: a grey reading in scalar units."""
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
