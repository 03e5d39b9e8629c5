"""Scalar fields: the paper's (Appendix B, Tables 9-10), sums of Gaussians, and images.

A field is one of three kinds, told apart by the ``kind`` leaf of ``FieldParams``:

- ``KIND_PAPER`` (0): the Appendix-B formula around a cubic centerline (below);
- ``KIND_GAUSSIANS`` (1): a plane plus a sum of anisotropic Gaussians (bumps and ridges),
  ``z = offset + slope . xy + sum_k amp_k exp(-(a_k^2 / sa_k^2 + c_k^2 / sc_k^2) / 2)`` with
  ``(a_k, c_k)`` the position along and across component k's axis [m];
- ``KIND_IMAGE`` (2): a greyscale image printed over the mat, read back by bilinear
  interpolation between pixel centres; its scalar value *is* its grey value (z = grey, the
  grey map the identity), so the sensors read exactly the interpolated image.

Kinds 1 and 2 have a polyline centerline (metres; its parameter ``v`` is arc length [m]),
kind 0 the paper's cubic. A kind's arrays are empty (size 0) in a field of another kind, and
``pad_to_common`` pads the fields of a sweep to common shapes, so fields of every kind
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

Every coefficient is an array leaf of ``FieldParams``, so fields can be swept and
``vmap``-ed like any other parameter. Positions are in metres, shape ``(..., 2)``; the
engine's step calls the ``*_at`` forms with x and y apart and the field's leaves carrying the
batch axes last (``jaxnav.model.lanes``).

Each kind is a module of its own behind this one dispatch: ``_paper`` (the Appendix-B
formula and its centerline search), ``_gaussians``, ``_image`` and ``_polyline`` (the
polyline centerline of kinds 1 and 2); ``_dispatch`` selects by kind, ``_critical`` finds
critical points (the shipped fields' from a table beside it).
"""

from jaxnav.model.field._critical import (
    IMAGE_SMOOTH_PX,
    CriticalPoints,
    critical_points,
    find_critical_points,
    image_critical_points,
)
from jaxnav.model.field._dispatch import (
    centerline_distance,
    centerline_param,
    centerline_point,
    centerline_tangent,
    from_grey,
    grey_value,
    inside,
    kinds_present,
    on_mat,
    pad_to_common,
    print_grey,
    quantize,
    to_grey,
    value,
    value_and_projection,
    value_and_projection_at,
    value_at,
)
from jaxnav.model.field._gaussians import Gaussian, make_gaussian_field
from jaxnav.model.field._image import make_image_field
from jaxnav.model.field._paper import N_NEWTON, N_T_GRID, PAPER_TABLE, make_field, paper_field
from jaxnav.model.field._params import (
    KIND_GAUSSIANS,
    KIND_IMAGE,
    KIND_PAPER,
    KINDS,
    MAX_COMPONENTS,
    MAX_IMAGE_PX,
    MAX_POLYLINE,
    SEGMENT_LANES,
    FieldParams,
)

__all__ = [
    "IMAGE_SMOOTH_PX",
    "KINDS",
    "KIND_GAUSSIANS",
    "KIND_IMAGE",
    "KIND_PAPER",
    "MAX_COMPONENTS",
    "MAX_IMAGE_PX",
    "MAX_POLYLINE",
    "N_NEWTON",
    "N_T_GRID",
    "PAPER_TABLE",
    "SEGMENT_LANES",
    "CriticalPoints",
    "FieldParams",
    "Gaussian",
    "centerline_distance",
    "centerline_param",
    "centerline_point",
    "centerline_tangent",
    "critical_points",
    "find_critical_points",
    "from_grey",
    "grey_value",
    "image_critical_points",
    "inside",
    "kinds_present",
    "make_field",
    "make_gaussian_field",
    "make_image_field",
    "on_mat",
    "pad_to_common",
    "paper_field",
    "print_grey",
    "quantize",
    "to_grey",
    "value",
    "value_and_projection",
    "value_and_projection_at",
    "value_at",
]
