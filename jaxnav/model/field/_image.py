"""Fields of kind 2: a greyscale image printed over the mat, read by bilinear interpolation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model import lanes
from jaxnav.model.field._params import KIND_IMAGE, FieldParams
from jaxnav.model.field._polyline import not_paper


def make_image_field(image: np.ndarray, centerline_m, half_size_m: float = 2.5) -> FieldParams:
    """The greyscale ``image`` (n, n) in [0, 1] printed over the whole mat (kind 2): row 0
    along the top edge (+y), column 0 along the left edge (-x); z = grey."""
    img = np.asarray(image, np.float32)
    if img.ndim != 2 or img.shape[0] != img.shape[1] or img.shape[0] < 2:
        raise ValueError(
            f"make_image_field: image of shape {img.shape}; it must be square, at least 2 x 2"
        )
    return not_paper(
        half_size_m,
        centerline_m,
        kind=np.int32(KIND_IMAGE),
        image=img,
        image_px=np.float32(img.shape[0]),
    )


def value(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
    """Bilinear interpolation of the image at ``(x, y)`` [m]: grey in [0, 1].

    Pixel (row r, column c) of an n x n image covers a square of side 2 H / n; its value sits
    at its centre, x = -H + (c + 1/2) 2H/n, y = H - (r + 1/2) 2H/n. Between the outermost
    centres and the mat's edge the edge pixels' values extend (clamped coordinates).
    """
    if jnp.ndim(p.h) > 0:  # a gather needs each lane's own image: one lane at a time
        return lanes.per_lane(value, jnp.ndim(p.h))(p, x, y)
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
