"""The shipped image fields: ``python -m analysis.field_images`` writes ``conf/field/images/``.

- ``exp4.png``: the paper's experiment-4 field (Appendix B) as the testbed prints it, its
  grey value (Table 10 map) at the centre of each of 128 x 128 pixels over the +-2.5 m mat,
  16-bit: ``field=image_exp4`` prints it back and must reproduce ``scenario=exp4``.
- ``trench.png``: a new field, an S-shaped trench (a Gaussian groove of width ``TRENCH_SIGMA_M``
  around the polyline ``trench_polyline()``) in a floor that rises towards +y, 8-bit.

It also prints each field's polyline centerline (and the start's arc length) for the YAML
files in ``conf/field/``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np
from PIL import Image

from jaxnav.engine import config
from jaxnav.model import field

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

OUT = config.CONF_DIR / "field" / "images"
N_PX = 128
HALF_M = 2.5
TRENCH_SIGMA_M = 0.3


def pixel_centres(n: int = N_PX, half_m: float = HALF_M) -> np.ndarray:
    """(n, n, 2) [m] the centre of each pixel, row 0 along the top edge (+y).

    Args:
        n: pixels along each side.
        half_m: half the mat's side [m]: the pixels tile [-half_m, half_m] in x and y.

    Returns:
        (n, n, 2) [m] each pixel's centre (x, y): x grows along a row, y falls down the
        rows (the image's own orientation).
    """
    c = -half_m + (np.arange(n) + 0.5) * 2 * half_m / n
    return np.stack(np.meshgrid(c, c[::-1], indexing="xy"), -1)


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced in arc length along the dense polyline ``points`` (k, 2).

    Args:
        points: (k, 2) the polyline's vertices, dense enough that linear interpolation
            between them follows the curve.
        n: how many points to return; the first and last are the polyline's ends.

    Returns:
        (n, 2) the points, in the units of ``points``.
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], -1)


def arc_length_at(line: np.ndarray, xy: ArrayLike) -> float:
    """Arc length [m] of the point of the polyline ``line`` nearest ``xy`` (brute force).

    Args:
        line: (k, 2) [m] the polyline's vertices.
        xy: (2,) [m] the point, e.g. a tuple ``(x, y)``.

    Returns:
        The arc length [m] from ``line``'s first vertex to its point nearest ``xy``, among
        20001 points evenly spaced along it.
    """
    dense = resample(line, 20001)
    s = np.linspace(0.0, np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1)), len(dense))
    return float(s[np.argmin(np.linalg.norm(dense - np.asarray(xy), axis=1))])


def exp4_polyline(n: int = 48) -> np.ndarray:
    """The cubic centerline x = y^3 (field units) of exp 4, on the mat, as ``n`` points [m].

    Args:
        n: how many points, evenly spaced in arc length.

    Returns:
        (n, 2) [m] the centerline's points from y < 0 to y > 0, between the field's edges
        x = -2 and x = +2 units (1.25 m per unit on the +-2.5 m mat).
    """
    v_max = 2.0 ** (1.0 / 3.0)  # where u = v^3 leaves the +-2 unit field
    v = np.linspace(-v_max, v_max, 20001)
    return resample(np.stack([v**3, v], -1) * 1.25, n)


def trench_polyline(n: int = 48) -> np.ndarray:
    """The S-shaped trench x = 0.7 sin(pi y / 2.5) [m] across the whole mat, ``n`` points.

    Args:
        n: how many points, evenly spaced in arc length.

    Returns:
        (n, 2) [m] the trench's points from y = -2.5 m to y = +2.5 m.
    """
    y = np.linspace(-HALF_M, HALF_M, 20001)
    return resample(np.stack([0.7 * np.sin(np.pi * y / HALF_M), y], -1), n)


def trench_grey(xy: np.ndarray) -> np.ndarray:
    """Grey of the trench field at ``xy`` (..., 2) [m]: 0.55 + 0.06 y minus a groove of depth
    0.35 around the polyline (exact point-to-segment distance).

    The groove is a Gaussian of the distance d to ``trench_polyline()``,
    ``0.35 exp(-d^2 / (2 TRENCH_SIGMA_M^2))``.

    Args:
        xy: (..., 2) [m] the points (x, y), e.g. ``pixel_centres()``.

    Returns:
        (...) the grey value at each point (float64), not clipped to [0, 1] (``main`` clips
        it before it writes ``trench.png``).
    """
    fp = field.make_image_field(np.zeros((2, 2)), trench_polyline())
    d = np.asarray(field.centerline_distance(fp, jnp.asarray(xy, jnp.float32)), np.float64)
    return 0.55 + 0.06 * xy[..., 1] - 0.35 * np.exp(-0.5 * (d / TRENCH_SIGMA_M) ** 2)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    xy = pixel_centres()
    grey4 = np.asarray(field.grey_value(field.paper_field(4), jnp.asarray(xy, jnp.float32)))
    Image.fromarray(np.round(grey4 * 65535).astype(np.uint16)).save(OUT / "exp4.png", optimize=True)
    trench = np.clip(trench_grey(xy), 0.0, 1.0)
    Image.fromarray(np.round(trench * 255).astype(np.uint8)).save(OUT / "trench.png", optimize=True)
    for name, line, start in (
        ("exp4", exp4_polyline(), (-0.08, -0.5)),
        ("trench", trench_polyline(), (0.7 * np.sin(-np.pi / 2), -1.25)),
    ):
        pts = ", ".join(f"[{x:.4f}, {y:.4f}]" for x, y in line)
        print(
            f"{name}: centerline: [{pts}]\n  start_v (arc length at {start}): "
            f"{arc_length_at(line, start):.4f}"
        )


if __name__ == "__main__":
    main()
