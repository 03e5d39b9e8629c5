"""Fields from ``conf/field/``: checked and reduced to a plain spec (a JSON string, the
cache key of the built field), and the field built from it."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from jaxnav.engine.config.schema import CONF_DIR, ConfigError, plain
from jaxnav.model import field

_BUMP_KEYS, _RIDGE_KEYS = (
    {"amp", "x", "y", "sigma"},
    {"amp", "x", "y", "sigma_along", "sigma_across", "angle_deg"},
)


def _number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key}={value!r}: not a finite number; {key} must be one")
    return float(value)


def _positive(key: str, value) -> float:
    if _number(key, value) <= 0:
        raise ConfigError(f"{key}={value!r}: not allowed; {key} must be > 0")
    return float(value)


def _components(fc) -> list[field.Gaussian]:
    comps = plain(fc.components)
    if not 1 <= len(comps) <= field.MAX_COMPONENTS:
        raise ConfigError(
            f"field.components: {len(comps)} components; a gaussians field has "
            f"1 to {field.MAX_COMPONENTS}"
        )
    out = []
    for i, c in enumerate(comps):
        key = f"field.components[{i}]"
        if not isinstance(c, dict) or set(c) not in (_BUMP_KEYS, _RIDGE_KEYS):
            raise ConfigError(
                f"{key}={c!r}: not a component; write {{{', '.join(sorted(_BUMP_KEYS))}}} (a "
                f"bump) or {{{', '.join(sorted(_RIDGE_KEYS))}}} (a ridge)"
            )
        amp, x, y = (_number(f"{key}.{k}", c[k]) for k in ("amp", "x", "y"))
        if "sigma" in c:
            sa = sc = _positive(f"{key}.sigma", c["sigma"])
            angle = 0.0
        else:
            sa, sc = (_positive(f"{key}.{k}", c[k]) for k in ("sigma_along", "sigma_across"))
            angle = math.radians(_number(f"{key}.angle_deg", c["angle_deg"]))
        out.append(field.Gaussian(amp, x, y, sa, sc, angle))
    return out


def _polyline(key: str, points) -> list[list[float]]:
    pts = plain(points)
    if not isinstance(pts, list) or not all(
        isinstance(q, list | tuple) and len(q) == 2 for q in pts
    ):
        raise ConfigError(f"{key}={pts!r}: not a polyline; write [[x0, y0], [x1, y1], ...] [m]")
    if not 2 <= len(pts) <= field.MAX_POLYLINE:
        raise ConfigError(
            f"{key}: {len(pts)} points; a polyline centerline has 2 to {field.MAX_POLYLINE} points"
        )
    pts = [[_number(f"{key}[{i}]", a), _number(f"{key}[{i}]", b)] for i, (a, b) in enumerate(pts)]
    for i in range(1, len(pts)):
        if pts[i] == pts[i - 1]:
            raise ConfigError(
                f"{key}[{i}]={pts[i]}: repeats the point before it; consecutive points must differ"
            )
    return pts


def _axis_in_mat(g: field.Gaussian, half_m: float) -> list[list[float]]:
    """The component's axis line clipped to the mat square: the centerline of a ridge."""
    c, d = np.array([g.x, g.y]), np.array([math.cos(g.angle), math.sin(g.angle)])
    with np.errstate(divide="ignore"):
        ends = np.sort(
            np.concatenate([(-half_m - c) / d, (half_m - c) / d]).reshape(2, 2), axis=0
        )  # per axis the entry and exit parameter
    lo, hi = float(np.max(ends[0])), float(np.min(ends[1]))
    if not lo < hi:
        raise ConfigError(
            f"field.centerline_axis: component ({g.x:g}, {g.y:g}) has an axis "
            f"that misses the mat; give field.centerline instead"
        )
    return [list(map(float, c + lo * d)), list(map(float, c + hi * d))]


def resolve_image(path: str) -> Path:
    """An image path as given (absolute, or relative to the cwd), else in ``conf/field/``.

    Args:
        path: the image's path as the config gives it (``~`` expanded).

    Returns:
        The path itself if it is absolute or exists relative to the cwd, else
        ``conf/field/PATH`` (which need not exist).
    """
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        return p
    return CONF_DIR / "field" / p


def read_image(path: str) -> np.ndarray:
    """A square 8- or 16-bit greyscale PNG as (n, n) grey in [0, 1] (row 0 at the top).

    Args:
        path: the image's path (``resolve_image``).

    Returns:
        (n, n) float64 grey in [0, 1]: the pixel values over 255 (8-bit) or 65535 (16-bit).

    Raises:
        ConfigError: if there is no such file, it is not an image, its mode is not 8- or
            16-bit greyscale (L, I;16, I;16B, I), or it is not square with 2 to
            ``field.MAX_IMAGE_PX`` pixels a side.
    """
    from PIL import Image, UnidentifiedImageError

    where = resolve_image(path)
    try:
        with Image.open(where) as im:
            mode, size = im.mode, im.size
            data = np.asarray(im)
    except FileNotFoundError:
        raise ConfigError(
            f"field.image={path}: no such file (looked for {where}); give a "
            f"greyscale PNG, absolute or relative to the cwd or conf/field/"
        ) from None
    except (UnidentifiedImageError, OSError) as err:
        raise ConfigError(
            f"field.image={path}: not an image ({err}); give a greyscale PNG"
        ) from None
    full = {"L": 255.0, "I;16": 65535.0, "I;16B": 65535.0, "I": 65535.0}
    if mode not in full:
        raise ConfigError(
            f"field.image={path}: image mode {mode}, not greyscale; allowed: "
            f"8- or 16-bit greyscale (modes L, I;16)"
        )
    if size[0] != size[1] or not 2 <= size[0] <= field.MAX_IMAGE_PX:
        raise ConfigError(
            f"field.image={path}: {size[0]} x {size[1]} pixels; allowed: square, "
            f"2 x 2 to {field.MAX_IMAGE_PX} x {field.MAX_IMAGE_PX}"
        )
    return data.astype(np.float64) / full[mode]


def field_spec(cfg: DictConfig) -> str:
    """The checked field of ``cfg`` as a JSON string (the cache key of its FieldParams).

    An image field's spec holds the image's absolute path and its modification time, so
    that an edited image is another field.

    Args:
        cfg: the composed config (its ``field``, and ``scenario.field_preset`` for a paper
            field whose ``preset`` is null).

    Returns:
        The spec: JSON, keys sorted (a paper field's: its kind and preset).

    Raises:
        ConfigError: naming the bad key: a component, the slope, the grey map, the
            centerline (a polyline, or ``centerline_axis``), or the image.
    """
    fc = cfg.field
    if fc.kind == "paper":
        preset = cfg.scenario.field_preset if fc.preset is None else fc.preset
        return json.dumps({"kind": "paper", "preset": int(preset)})
    half = float(fc.half_size_m)
    spec: dict = {"kind": fc.kind, "half_size_m": half}
    if fc.kind == "gaussians":
        comps = _components(fc)
        slope = [_number(f"field.slope[{i}]", s) for i, s in enumerate(fc.slope)]
        if len(slope) != 2:
            raise ConfigError(f"field.slope={slope}: {len(slope)} numbers; write [dz/dx, dz/dy]")
        if fc.grey_min >= fc.grey_max:
            raise ConfigError(
                f"field.grey_min={fc.grey_min:g}: not below grey_max="
                f"{fc.grey_max:g}; grey_min must be < grey_max"
            )
        spec.update(
            components=[c._asdict() for c in comps],
            offset=float(fc.offset),
            slope=slope,
            grey=[fc.grey_min, fc.grey_max, fc.grey_res],
        )
        if (fc.centerline is None) == (fc.centerline_axis is None):
            raise ConfigError(
                "field.centerline: a gaussians field needs one of "
                "field.centerline (a polyline) or field.centerline_axis"
            )
        if fc.centerline_axis is not None:
            if not 0 <= fc.centerline_axis < len(comps):
                raise ConfigError(
                    f"field.centerline_axis={fc.centerline_axis}: no such "
                    f"component; allowed: 0 to {len(comps) - 1}"
                )
            spec["centerline"] = _axis_in_mat(comps[fc.centerline_axis], half)
    else:  # image
        if fc.image is None:
            raise ConfigError("field.image=null: an image field needs field.image (a PNG)")
        read_image(fc.image)  # checks it
        where = resolve_image(fc.image).resolve()
        spec.update(image=str(where), mtime=where.stat().st_mtime_ns)
        if fc.centerline is None:
            raise ConfigError(
                "field.centerline=null: an image field needs field.centerline "
                "(a polyline [[x0, y0], [x1, y1], ...] [m])"
            )
    if "centerline" not in spec:
        spec["centerline"] = _polyline("field.centerline", fc.centerline)
    return json.dumps(spec, sort_keys=True)


@functools.lru_cache(maxsize=64)
def from_spec(spec: str) -> field.FieldParams:
    """The field a spec describes, built (cached: the 64 specs used last).

    Args:
        spec: a field's spec (``field_spec``), a JSON string.

    Returns:
        The field's ``FieldParams``: the paper's preset, a sum of Gaussians or an image.
    """
    s = json.loads(spec)
    if s["kind"] == "paper":
        return field.paper_field(s["preset"])
    if s["kind"] == "gaussians":
        lo, hi, res = s["grey"]
        return field.make_gaussian_field(
            [field.Gaussian(**c) for c in s["components"]],
            s["centerline"],
            s["offset"],
            tuple(s["slope"]),
            s["half_size_m"],
            lo,
            hi,
            res,
        )
    return field.make_image_field(read_image(s["image"]), s["centerline"], s["half_size_m"])
