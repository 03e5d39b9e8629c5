"""A field's parameters: one pytree for every kind, and the limits that bound its shapes."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model.lanes import Leaf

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

    h: Leaf
    x_s: Leaf
    y_s: Leaf
    d_hv: Leaf
    coeffs: Leaf
    nl_amp: Leaf
    nl_shift: Leaf
    nl_cut: Leaf
    scale_m: Leaf
    half_size_m: Leaf
    grey_min: Leaf
    grey_max: Leaf
    grey_res: Leaf
    z_lo: Leaf
    z_hi: Leaf
    t_lo: Leaf
    t_hi: Leaf
    kind: Leaf = np.int32(KIND_PAPER)
    g_amp: Leaf = np.zeros(0, np.float32)
    g_x: Leaf = np.zeros(0, np.float32)
    g_y: Leaf = np.zeros(0, np.float32)
    g_sigma_along: Leaf = np.zeros(0, np.float32)
    g_sigma_across: Leaf = np.zeros(0, np.float32)
    g_angle: Leaf = np.zeros(0, np.float32)
    g_offset: Leaf = np.float32(0.0)
    g_slope: Leaf = np.zeros(2, np.float32)
    image: Leaf = np.zeros((0, 0), np.float32)
    image_px: Leaf = np.float32(2.0)  # 2, not 0, keeps an unused branch finite
    line_xy: Leaf = np.zeros((0, 2), np.float32)
    line_s: Leaf = np.zeros(0, np.float32)


# In the kinds' functions, positions come as two arrays x, y of any one shape, and a field's
# leaves may carry batch axes last (the lanes layout of ``jaxnav.lanes``): a field's
# scalars broadcast against positions (n, ...), its vectors (K, ...) are spread.


def n_inner(p: FieldParams, x: jax.Array) -> int:
    """Axes of the positions ``x`` before the field's batch axes (robots, grid points)."""
    return x.ndim - jnp.ndim(p.h)


@functools.partial(jax.jit, static_argnums=0)
def _values(value, p: FieldParams, xy: jax.Array) -> jax.Array:
    return value(p, xy[:, 0], xy[:, 1])


def with_value_range(p: FieldParams, value, extra_m: np.ndarray) -> FieldParams:
    """``p`` with ``z_lo, z_hi``, the range of its kind's ``value(p, x, y)`` over the mat (on
    the host, once per field): a 501 x 501 grid of the mat and the points ``extra_m`` (k, 2)
    [m] where an extremum may lie between grid points."""
    h = float(p.half_size_m)
    xs = np.linspace(-h, h, 501)
    grid = np.stack(np.meshgrid(xs, xs, indexing="xy"), axis=-1).reshape(-1, 2)
    grid = np.concatenate([grid, np.asarray(extra_m, np.float64).reshape(-1, 2)])
    z = np.asarray(_values(value, jax.tree.map(jnp.asarray, p), jnp.asarray(grid, jnp.float32)))
    return p._replace(z_lo=np.float32(z.min()), z_hi=np.float32(z.max()))
