"""Polyline centerlines (fields of kinds 1 and 2): arc-length parameter, exact distances."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import lanes
from jaxnav.model.field._params import SEGMENT_LANES, FieldParams, n_inner


def polyline(points_m) -> tuple[np.ndarray, np.ndarray]:
    """(m, 2) points [m] -> (points, cumulative arc length [m]), float32, padded (the last
    point repeated) to a whole multiple of ``SEGMENT_LANES`` segments."""
    pts = np.asarray(points_m, np.float64).reshape(-1, 2)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    n_seg = SEGMENT_LANES * -(-(len(pts) - 1) // SEGMENT_LANES)
    pad = n_seg + 1 - len(pts)
    return (
        np.pad(pts, ((0, pad), (0, 0)), mode="edge").astype(np.float32),
        np.pad(s, (0, pad), mode="edge").astype(np.float32),
    )


def not_paper(half_size_m: float, centerline_m, **leaves) -> FieldParams:
    """A field of kind 1 or 2: the paper's leaves neutral (and finite, so that a mixed
    sweep's unselected paper branch stays finite), field units = metres."""
    f32 = np.float32
    line_xy, line_s = polyline(centerline_m)
    return FieldParams(
        h=f32(0.0),
        x_s=f32(0.0),
        y_s=f32(0.0),
        d_hv=f32(1.0),
        coeffs=np.zeros(0, f32),
        nl_amp=f32(0.0),
        nl_shift=f32(1.0),
        nl_cut=f32(1.0),
        scale_m=f32(1.0),
        half_size_m=f32(half_size_m),
        grey_min=f32(0.0),
        grey_max=f32(1.0),
        grey_res=f32(0.0),
        z_lo=f32(0.0),
        z_hi=f32(1.0),
        t_lo=f32(0.0),
        t_hi=line_s[-1],
        line_xy=line_xy,
        line_s=line_s,
        **leaves,
    )


def project(p: FieldParams, x: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Nearest point of the polyline to ``(x, y)`` [m]: exact point-to-segment distance,
    smallest over the segments.

    Returns:
        ``dist_m`` the distance [m] and ``v`` the arc length of the nearest point [m] (of
            two equally near points, the one with the smaller arc length).
    """
    inner = n_inner(p, x)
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


def point(p: FieldParams, v: jax.Array) -> jax.Array:
    k, v = _segment_at(p, v)
    a, b = p.line_xy[k], p.line_xy[k + 1]
    length = p.line_s[k + 1] - p.line_s[k]
    t = (v - p.line_s[k]) / jnp.where(length > 0, length, 1.0)
    return a + t[..., None] * (b - a)


def tangent(p: FieldParams, v: jax.Array) -> jax.Array:
    k, _ = _segment_at(p, v)
    d = p.line_xy[k + 1] - p.line_xy[k]
    return d / jnp.linalg.norm(d, axis=-1, keepdims=True)


def projection(p: FieldParams, z_fn, x: jax.Array, y: jax.Array):
    dist_m, v = project(p, x, y)
    return z_fn(p, x, y), dist_m, v
