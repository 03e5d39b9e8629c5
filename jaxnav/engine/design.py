"""Designs beyond grids: space-filling and sensitivity-analysis samples as a sweep's points.

``python -m jaxnav.sweep design=KIND points=N key=interval(lo,hi) ...`` samples the keys given
as ranges (``interval(lo,hi)``, ``log_interval(lo,hi)``, Hydra's ``tag(log,interval(lo,hi))``)
or as lists of values (``noise.quantize=false,true``: each value equally likely) with one of

- ``lhs``: a Latin hypercube of N points (``scipy.stats.qmc.LatinHypercube``);
- ``sobol``: the first N points of a scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``,
  N a power of two);
- ``saltelli``: Saltelli's scheme for Sobol' indices, N base samples (SALib's
  ``sample.sobol``): N (2D + 2) points with second-order indices (``second_order=true``, the
  default), N (D + 2) without;
- ``morris``: N Morris trajectories of D + 1 points each on a ``morris_levels``-level grid
  (default 4; SALib's ``sample.morris``).

Every factor is sampled on the unit interval, then mapped to its values: linearly onto
``[lo, hi]``, logarithmically for ``log_interval``, and onto equal shares of the unit interval
for a list (value ``floor(u k)`` of ``k``). The points are the sweep's grid points: one compiled
program, chunked, sharded, resumable and merged as a grid is, and ``results.parquet`` carries
each point's values in its columns. Designs draw from the sweep's ``seed``.

Only numeric keys of the schema (``jaxnav.config``) can be factors: floats (intervals or
lists), whole numbers and booleans (lists). Bad ranges, unknown keys and non-numeric keys are
refused with a ``jaxnav.config.ConfigError`` before anything is built.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, cast

import numpy as np

from jaxnav.engine.config import Allowed, ConfigError

if TYPE_CHECKING:
    from hydra.core.override_parser.types import Override

KINDS = ("grid", "lhs", "sobol", "saltelli", "morris")
# Command-line keys of a design (never passed to the config).
KEYS = ("design", "points", "second_order", "morris_levels")
DEFAULTS = {"design": "grid", "points": None, "second_order": True, "morris_levels": 4}
# Runner keys that no design may vary (they are not model parameters).
RUNNER_KEYS = (
    "trials",
    "chunk_size",
    "record",
    "record_every",
    "seed",
    "sweep",
    "figures",
    "resume",
    "shards",
    "shard",
)


@dataclasses.dataclass(frozen=True)
class Factor:
    """One sampled key: a range ``[lo, hi]`` (``log``: sampled on a log scale) or listed
    ``levels`` (value strings as given, each equally likely).

    Attributes:
        key: the config key it samples (``noise.sigma``, ...).
        lo: the range's lower end; None for a listed factor.
        hi: the range's upper end; None for a listed factor.
        log: whether the range is sampled on a log scale (``log_interval``).
        levels: the listed values, as given; empty for a range.
    """

    key: str
    lo: float | None = None
    hi: float | None = None
    log: bool = False
    levels: tuple[str, ...] = ()

    def values(self, u: np.ndarray) -> list[str]:
        """The values (as override strings) of unit samples.

        A range maps linearly (or logarithmically) onto ``[lo, hi]``, rounded to float32,
        the precision the model runs at; a list's level ``floor(u k)`` of its ``k``.

        Args:
            u: (n,) unit samples, in [0, 1].

        Returns:
            The n values, as override strings (``repr`` of a float, or a level as given).
        """
        if self.levels:
            k = len(self.levels)
            return [self.levels[i] for i in np.minimum((u * k).astype(int), k - 1)]
        lo, hi = cast(float, self.lo), cast(float, self.hi)  # a range: both ends set
        if self.log:
            x = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
        else:
            x = lo + u * (hi - lo)
        # float32, the precision the model runs at: the rows' columns are what it ran with.
        x = np.clip(x.astype(np.float32).astype(np.float64), lo, hi)
        return [repr(float(v)) for v in x]

    def numeric(self, values: Iterable[str | float | bool]) -> np.ndarray:
        """The factor's values as numbers (a list's levels by their own value, booleans 0 and
        1), for analysis and figures.

        Args:
            values: the factor's values: override strings (``"0.5"``, ``"true"``) or a
                results column's entries.

        Returns:
            (n,) the values as floats.
        """
        return np.array([_as_number(v) for v in values], float)

    def describe(self) -> str:
        if self.levels:
            return ",".join(self.levels)
        return f"{'log_' if self.log else ''}interval({self.lo!r},{self.hi!r})"  # exact


def _as_number(v) -> float:
    text = str(v).strip().lower()
    if text in ("true", "false"):
        return float(text == "true")
    return float(text)


@dataclasses.dataclass(frozen=True)
class Design:
    """A design: its kind, size ``n`` (``points=``), factors and seed.

    Attributes:
        kind: ``lhs``, ``sobol``, ``saltelli`` or ``morris``.
        n: the size, ``points=``: the number of points (``lhs``, ``sobol``), of base samples
            (``saltelli``) or of trajectories (``morris``).
        factors: the sampled keys, in order (the unit samples' columns).
        seed: the sampler's seed, the sweep's ``seed``.
        second_order: for ``saltelli``: whether to sample for second-order indices too.
        morris_levels: for ``morris``: the number of levels of its grid.
    """

    kind: str
    n: int
    factors: tuple[Factor, ...]
    seed: int = 0
    second_order: bool = True
    morris_levels: int = 4

    @property
    def names(self) -> list[str]:
        return [f.key for f in self.factors]

    def problem(self) -> dict:
        """SALib's problem: every factor on the unit interval (values come from
        ``Factor.values``)."""
        return {
            "num_vars": len(self.factors),
            "names": self.names,
            "bounds": [[0.0, 1.0]] * len(self.factors),
        }

    def unit_samples(self) -> np.ndarray:
        """The design's points on the unit hypercube: (n_points, D), rows in run order.

        Raises:
            AssertionError: for a kind that samples no points (``grid``, or one ``make``
                refuses).
        """
        d = len(self.factors)
        if self.kind == "lhs":
            from scipy.stats import qmc

            return qmc.LatinHypercube(d, seed=np.random.default_rng(self.seed)).random(self.n)
        if self.kind == "sobol":
            from scipy.stats import qmc

            return qmc.Sobol(d, scramble=True, seed=np.random.default_rng(self.seed)).random(self.n)
        if self.kind == "saltelli":
            from SALib.sample import sobol

            return sobol.sample(
                self.problem(),
                self.n,
                calc_second_order=self.second_order,
                scramble=True,
                seed=self.seed,
            )
        if self.kind == "morris":
            from SALib.sample import morris

            return morris.sample(
                self.problem(), self.n, num_levels=self.morris_levels, seed=self.seed
            )
        raise AssertionError(self.kind)

    def points(self) -> list[dict[str, str]]:
        """One dict of key -> value string per point, in run order (the sweep's grid
        points)."""
        u = self.unit_samples()
        columns = [f.values(u[:, j]) for j, f in enumerate(self.factors)]
        return [dict(zip(self.names, row, strict=True)) for row in zip(*columns, strict=True)]

    def independent_rows(self) -> np.ndarray:
        """Indices of the points whose values are drawn independently: Saltelli's base
        samples A and B (its other points recombine their values), every point otherwise."""
        if self.kind != "saltelli":
            return np.arange(self.n_points())
        step = self.n_points() // self.n
        return np.sort(np.r_[np.arange(self.n) * step, np.arange(self.n) * step + step - 1])

    def n_points(self) -> int:
        d = len(self.factors)
        return {
            "lhs": self.n,
            "sobol": self.n,
            "morris": self.n * (d + 1),
            "saltelli": self.n * (2 * d + 2 if self.second_order else d + 2),
        }[self.kind]

    def to_dict(self) -> dict:
        """What ``sweep.yaml`` records of the design (``from_dict`` reads it back)."""
        return {
            "kind": self.kind,
            "points": self.n,
            "seed": self.seed,
            "second_order": self.second_order,
            "morris_levels": self.morris_levels,
            "factors": [{f.key: f.describe()} for f in self.factors],
        }


def from_dict(d: dict, key_info: Callable[[str], KeyInfo] | None = None) -> Design:
    """The ``Design`` that ``Design.to_dict`` recorded.

    Args:
        d: what ``Design.to_dict`` returned (``sweep.yaml``'s design).
        key_info: as for ``factor``: what each key takes (default ``schema_key``, the
            config schema).

    Returns:
        The design, its factors checked again (``factor``).
    """
    factors = []
    for item in d["factors"]:
        ((key, text),) = item.items()
        factors.append(factor(key, *_spec(text), key_info=key_info or schema_key))
    return Design(
        d["kind"],
        int(d["points"]),
        tuple(factors),
        int(d["seed"]),
        bool(d["second_order"]),
        int(d["morris_levels"]),
    )


def _spec(text: str) -> tuple[tuple[float, float] | list[str], bool]:
    """A factor's recorded description back to (range or levels, log)."""
    if text.startswith(("interval(", "log_interval(")):
        lo, hi = (float(x) for x in text[text.index("(") + 1 : -1].split(","))
        return (lo, hi), text.startswith("log_")
    return text.split(","), False


# ---------------------------------------------------------------------------------------------
# Keys: which may be factors, and how.


@dataclasses.dataclass(frozen=True)
class KeyInfo:
    """What a key takes.

    Attributes:
        kind: ``"float"``, ``"int"``, ``"bool"`` (numeric) or None (anything else).
        allowed: its allowed values (a ``jaxnav.config.Allowed``), or None.
    """

    kind: str | None
    allowed: Allowed | None = None


def schema_key(key: str) -> KeyInfo:
    """A key of the config schema as a ``KeyInfo``.

    A config group's choice (``controller=...``) takes anything (kind None); a user's law's
    parameter (``controller.params.NAME``) takes a float.

    Args:
        key: the dotted config key, as on the command line.

    Returns:
        What the key takes.

    Raises:
        ConfigError: for a key the schema does not have (naming the nearest one, if any).
    """
    from jaxnav.engine import config

    fields = dict(config.schema_fields())
    groups = {k.split(".")[0] for k in fields if "." in k}
    if key in groups or (key.startswith(tuple(f"{g}/" for g in groups))):
        return KeyInfo(None)  # a config group's choice
    if key.startswith("controller.params.") and key.count(".") == 2:
        # A user's law's parameter: composing the point checks that the file declares it,
        # and its value against the file's controller.ranges.
        return KeyInfo("float")
    if key not in fields:
        near = difflib.get_close_matches(key, list(fields), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]}?" if near else "; see conf/ for the keys"
        raise ConfigError(f"{key}: no such key{hint}")
    f = fields[key]
    kind = str(f.type).replace(" | None", "").replace("Optional[", "").rstrip("]")
    return KeyInfo(kind if kind in ("float", "int", "bool") else None, f.metadata.get("allowed"))


def factor(
    key: str,
    values: tuple[float, float] | list[str],
    log: bool = False,
    key_info: Callable[[str], KeyInfo] = schema_key,
) -> Factor:
    """A checked ``Factor``.

    Args:
        key: the config key to sample.
        values: a (lo, hi) range (a float key only), or a list of value strings (at least
            two distinct ones).
        log: for a range: sample it on a log scale (then lo > 0).
        key_info: what each key takes (default ``schema_key``, the config schema).

    Returns:
        The factor.

    Raises:
        ConfigError: naming the key, the value and what is allowed: for a runner key, a
            non-numeric key, a listed value that is not a number (or a boolean, or a whole
            number, as the key takes), fewer than two distinct levels, a range for a key
            that is not a float or takes a list of choices, a range that is not finite with
            lo < hi (or lo > 0 on a log scale), or a value the key does not allow.
    """
    info = key_info(key)
    if key in RUNNER_KEYS:
        raise ConfigError(
            f"{key}: a runner key, not a model parameter; a design varies model "
            f"parameters (numeric keys of conf/)"
        )
    if info.kind is None:
        shown = f"{key}={','.join(values)}" if isinstance(values, list) else f"{key}=interval(...)"
        raise ConfigError(
            f"{shown}: {key} is not a numeric key; a design varies numbers "
            f"(interval(lo,hi), log_interval(lo,hi) or a list of numbers or "
            f"booleans); run the values of {key} as separate sweeps"
        )
    if isinstance(values, list):
        levels = tuple(str(v) for v in values)
        for v in levels:
            try:
                number = _as_number(v)
            except ValueError:
                raise ConfigError(f"{key}={v}: not a number; {key} takes {_takes(info)}") from None
            if info.kind == "bool" and v.lower() not in ("true", "false", "0", "1"):
                raise ConfigError(f"{key}={v}: not allowed; {key} takes true or false")
            if info.kind == "int" and not float(number).is_integer():
                raise ConfigError(f"{key}={v}: not a whole number; {key} takes whole numbers")
            _check_allowed(key, v, number, info)
        if len(set(levels)) < 2:
            raise ConfigError(
                f"{key}={','.join(levels)}: a listed factor needs at least two distinct values"
            )
        return Factor(key, levels=levels)
    lo, hi = values
    what = f"{key}={'log_' if log else ''}interval({lo:g},{hi:g})"
    if info.kind != "float":
        raise ConfigError(
            f"{what}: {key} takes {_takes(info)}, not a range; list its values ({key}=a,b)"
        )
    if getattr(info.allowed, "choices", ()):
        raise ConfigError(f"{what}: {key} must be {info.allowed}; list them instead")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"{what}: not a range; write interval(lo,hi) with finite lo < hi")
    if log and lo <= 0:
        raise ConfigError(f"{what}: a log range needs lo > 0")
    for end in (lo, hi):
        _check_allowed(key, f"{end:g}", end, info, what)
    return Factor(key, float(lo), float(hi), log)


def _takes(info: KeyInfo) -> str:
    return {"float": "a number", "int": "whole numbers", "bool": "true or false"}.get(
        info.kind or "", "other values"
    )


def _check_allowed(key: str, text: str, number: float, info: KeyInfo, what: str = "") -> None:
    if info.allowed is not None and info.kind != "bool" and not info.allowed.admits(number):
        raise ConfigError(
            f"{what or f'{key}={text}'}: {key}={text} not allowed; {key} must be {info.allowed}"
        )


def make(
    kind: str,
    n: int | str | None,
    factors: list[Factor],
    seed: int = 0,
    second_order: bool | str = True,
    morris_levels: int | str = 4,
) -> Design:
    """A checked ``Design``.

    Args:
        kind: the design: ``lhs``, ``sobol``, ``saltelli`` or ``morris``.
        n: ``points=``, as given (a string from the command line): the number of points,
            base samples (``saltelli``) or trajectories (``morris``); at least 2, a power
            of two for ``sobol`` and ``saltelli``.
        factors: the sampled keys (``factor``), at least one, each key once.
        seed: the sampler's seed.
        second_order: ``second_order=``, for ``saltelli``: true or false (a bool or its
            string).
        morris_levels: ``morris_levels=``, for ``morris``: an even number >= 2.

    Returns:
        The design.

    Raises:
        ConfigError: for a bad kind or size, no factors, a key given twice, or a bad
            ``second_order`` or ``morris_levels``.
    """
    if kind not in KINDS or kind == "grid":
        raise ConfigError(f"design={kind}: not allowed; design must be one of {', '.join(KINDS)}")
    if not factors:
        raise ConfigError(
            f"design={kind}: no factors; give at least one key as "
            f"interval(lo,hi), log_interval(lo,hi) or a list of values"
        )
    if n is None:
        what = {"morris": "trajectories", "saltelli": "base samples"}.get(kind, "points")
        raise ConfigError(f"design={kind}: needs points=N (the number of {what})")
    try:
        n = int(n)
    except ValueError:
        raise ConfigError(f"points={n}: not a whole number; points must be >= 2") from None
    if n < 2:
        raise ConfigError(f"points={n}: not allowed; points must be >= 2")
    if kind in ("sobol", "saltelli") and n & (n - 1):
        raise ConfigError(
            f"points={n}: a Sobol' sequence keeps its balance only at powers of "
            f"two; points must be a power of two for design={kind} (e.g. "
            f"{1 << (n.bit_length() - 1)} or {1 << n.bit_length()})"
        )
    if str(second_order).lower() not in ("true", "false"):
        raise ConfigError(f"second_order={second_order}: not allowed; true or false")
    try:
        levels = int(morris_levels)
    except ValueError:
        levels = 0
    if levels < 2 or levels % 2:
        raise ConfigError(f"morris_levels={morris_levels}: not allowed; an even number >= 2")
    keys = [f.key for f in factors]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"design={kind}: a key given twice among {', '.join(keys)}")
    return Design(kind, n, tuple(factors), int(seed), str(second_order).lower() == "true", levels)


def override_parser():
    """Hydra's override parser, with ``log_interval(lo,hi)`` (Hydra's own
    ``tag(log,interval(lo,hi))``) beside its ``interval(lo,hi)``."""
    import functools

    from hydra._internal.grammar import grammar_functions
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()

    @functools.wraps(grammar_functions.interval)  # Hydra checks arguments by its signature
    def log_interval(start, end):
        return grammar_functions.tag("log", grammar_functions.interval(start, end))

    parser.functions.register(name="log_interval", func=log_interval)
    return parser


def interval_of(override: Override) -> tuple[float, float, bool] | None:
    """(lo, hi, log) of a parsed override whose value is an interval, else None.

    Args:
        override: one override, parsed by ``override_parser``.

    Returns:
        The interval's ends and whether it is tagged ``log`` (``log_interval``), or None
            when the value is no interval.
    """
    from hydra.core.override_parser.types import IntervalSweep

    value = override.value() if override.is_sweep_override() else None
    if isinstance(value, IntervalSweep):
        start, end = cast(float, value.start), cast(float, value.end)  # an interval's ends
        return float(start), float(end), "log" in (value.tags or ())
    return None
