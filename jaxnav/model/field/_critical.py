"""Critical points of a field: the ground truth of the saddle experiments.

The finder's Newton program takes seconds to compile, which a sweep of a shipped scenario
would pay before its first trial; so ``critical_points`` first looks the field up in
``critical_points.json`` beside this module, the finder's results for the shipped fields
(keyed by every leaf's bytes and the finder's arguments; written by ``python -m
analysis.critical_table``, and recomputed and compared by the tests). Any other field, or
other arguments, runs the finder.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.model.field._dispatch import value
from jaxnav.model.field._params import KIND_IMAGE, KIND_PAPER, FieldParams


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


TABLE = Path(__file__).with_name("critical_points.json")


def table_key(p: FieldParams, **finder) -> str:
    """The table's key of field ``p`` searched with the finder's arguments ``finder``: a
    hash of every leaf's dtype, shape and bytes, and of the arguments."""
    h = hashlib.sha256(json.dumps(sorted(finder.items())).encode())
    for leaf in p:
        a = np.asarray(leaf)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def to_json(cp: CriticalPoints) -> dict:
    """A table entry: every array as nested lists (float64 repr round-trips exactly)."""
    return {k: np.asarray(v).tolist() for k, v in cp._asdict().items()}


def from_json(entry: dict) -> CriticalPoints:
    return CriticalPoints(
        xy_m=np.asarray(entry["xy_m"], np.float64).reshape(-1, 2),
        value=np.asarray(entry["value"], np.float64),
        kind=np.asarray(entry["kind"], dtype="<U6"),
        hess_eig=np.asarray(entry["hess_eig"], np.float64).reshape(-1, 2),
    )


@functools.cache
def _table() -> dict:
    return json.loads(TABLE.read_text()) if TABLE.exists() else {}


def critical_points(p: FieldParams, **finder) -> CriticalPoints:
    """``find_critical_points`` of ``p`` with the arguments ``finder`` (its keywords,
    defaults ``FINDER``), from the shipped table where it holds them (the module's
    docstring)."""
    finder = {**FINDER, **finder}
    entry = _table().get(table_key(p, **finder))
    return from_json(entry) if entry is not None else find_critical_points(p, **finder)


def find_critical_points(
    p: FieldParams,
    n_seeds: int = 41,
    n_iter: int = 60,
    grad_tol: float = 1e-5,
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
    ``image_critical_points``).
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
    curved = (
        np.abs(np.where(finite[:, None, None], hs, 0.0)).reshape(len(hs), -1).max(axis=1)
        > 1e-6 * scale
    )
    keep = (
        (np.linalg.norm(g, axis=1) < grad_tol * scale)
        & np.all(np.abs(xy) <= H, axis=1)
        & finite
        & curved
    )
    xy, hs, z = xy[keep], hs[keep], z[keep]
    order = np.argsort(np.linalg.norm(g[keep], axis=1))
    chosen: list[int] = []
    for i in order:
        if all(np.linalg.norm(xy[i] - xy[j]) > merge_m for j in chosen):
            chosen.append(i)
    chosen.sort(key=lambda i: (xy[i, 0], xy[i, 1]))
    eig = np.array([np.linalg.eigvalsh(hs[i]) for i in chosen]).reshape(-1, 2)
    return CriticalPoints(xy[chosen], z[chosen], _classify(eig), eig)


# The finder's default arguments, the ones the goals use and the table's keys hold.
FINDER = {
    k: v.default for k, v in inspect.signature(find_critical_points).parameters.items() if k != "p"
}


def _classify(eig: np.ndarray) -> np.ndarray:
    """'max', 'min' or 'saddle' from ascending Hessian eigenvalues (K, 2)."""
    return np.where(eig[:, 1] < 0, "max", np.where(eig[:, 0] > 0, "min", "saddle"))


IMAGE_SMOOTH_PX = 2.0


def image_critical_points(
    p: FieldParams, smooth_px: float = IMAGE_SMOOTH_PX, curv_tol: float = 1e-3
) -> CriticalPoints:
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
    img = ndimage.gaussian_filter(
        np.asarray(p.image, np.float64)[:n, :n], smooth_px, mode="nearest"
    )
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
    z = np.asarray(value(jax.tree.map(jnp.asarray, p), jnp.asarray(xy, jnp.float32)), np.float64)
    return CriticalPoints(xy, z, _classify(e), e)
