"""Fields of kind 1: a plane plus a sum of anisotropic Gaussians (bumps and ridges)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model.field._params import KIND_GAUSSIANS, FieldParams, with_value_range
from jaxnav.model.field._polyline import not_paper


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
    components: list[Gaussian],
    centerline_m,
    offset: float = 0.0,
    slope: tuple[float, float] = (0.0, 0.0),
    half_size_m: float = 2.5,
    grey_min: float = 0.0,
    grey_max: float = 1.0,
    grey_res: float = 0.0,
) -> FieldParams:
    """A plane ``offset + slope . xy`` plus Gaussian ``components`` (kind 1), with a polyline
    centerline ``centerline_m`` (M, 2) [m]; the grey map takes the range of z over the mat
    onto [grey_min, grey_max] as for the paper's fields."""
    f32 = np.float32
    comps = list(components) or [Gaussian(0.0, 0.0, 0.0, 1.0, 1.0)]  # K >= 1: kind shows
    col = {name: np.array([getattr(c, name) for c in comps], f32) for name in Gaussian._fields}
    base = not_paper(
        half_size_m,
        centerline_m,
        kind=np.int32(KIND_GAUSSIANS),
        g_amp=col["amp"],
        g_x=col["x"],
        g_y=col["y"],
        g_sigma_along=col["sigma_along"],
        g_sigma_across=col["sigma_across"],
        g_angle=col["angle"],
        g_offset=f32(offset),
        g_slope=np.asarray(slope, f32),
    )
    base = base._replace(grey_min=f32(grey_min), grey_max=f32(grey_max), grey_res=f32(grey_res))
    # A component's extremum lies near its centre, between grid points: add the centres.
    centres = np.clip(np.stack([col["x"], col["y"]], -1), -half_size_m, half_size_m)
    return with_value_range(base, value, centres)


def value(p: FieldParams, x: jax.Array, y: jax.Array) -> jax.Array:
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
        z = z + p.g_amp[k] * jnp.exp(
            -0.5 * ((along / p.g_sigma_along[k]) ** 2 + (across / p.g_sigma_across[k]) ** 2)
        )
    return z
