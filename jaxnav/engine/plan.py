"""A sweep's plan: the command line's overrides parsed into a grid (or a design) of points.

``parse`` turns Hydra overrides into a ``Plan``: the overrides every point shares
(``fixed``), the sweep axes (a comma list, a ``range()``, a list of group choices; all axes
together form a Cartesian grid) or a design's factors (``design=lhs|sobol|saltelli|morris``,
``jaxnav.engine.design``), and the Hydra overrides that say where the sweep writes and
how its shards are launched. ``sweep=NAME`` adds the overrides of ``sweeps/NAME.yaml``
(``named_sweep``) before the command line's, wherever it stands: the command line's win.
``build_grid`` composes, validates and builds every point, before anything compiles.

Nothing here runs or writes anything; ``jaxnav.engine.rundir`` reads a plan back from a
run directory, ``jaxnav.engine.runner`` runs one.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import yaml

from jaxnav.engine import batch, config, design
from jaxnav.engine.config import ConfigError

if TYPE_CHECKING:
    from omegaconf import DictConfig

    from jaxnav.model import rollout

SWEEPS_DIR = config.SWEEPS_DIR
# Keys that take one value: how the sweep runs and what it keeps, never an axis.
NOT_SWEPT = (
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
# Where a sweep writes, or which directory it finishes: not what it is.
RUN_PLACE = ("hydra.run.dir", "hydra.sweep.dir", "resume")
# Keys that change how a sweep runs but none of its rows: a directory's rows may be finished
# with other values of them.
ROW_NEUTRAL = ("chunk_size", "figures", "shards", "shard", *config.RUN_GROUPS)


@dataclasses.dataclass
class Plan:
    """A parsed command line: overrides for every grid point, the sweep axes, and the Hydra
    overrides that say how shards are launched (``hydra/launcher=...``, ``hydra.launcher.*``).

    Attributes:
        fixed: the overrides every grid point shares, ``key=value``.
        axes: the sweep axes, (key, its value strings), in order; for a design each
            factor's key and description.
        run_dir: the run directory given by ``hydra.run.dir=`` or ``hydra.sweep.dir=``, or
            None.
        resume: the directory given by ``resume=``, or None.
        hydra: the Hydra overrides that say how shards are launched.
        design: a design (``jaxnav.design``) instead of a grid: its points are the grid
            points, and its factors the swept keys (``axes`` then holds each factor's
            description); None for a grid.
        design_points: the design's points, key -> value string; None for a grid.
        overrides: the overrides that make this sweep again, named sweeps expanded (the run
            directory's ``sweep.yaml`` keeps them, so that ``sweep=DIR/sweep.yaml`` runs it
            once more).
    """

    fixed: list[str]
    axes: list[tuple[str, list[str]]]
    run_dir: str | None = None
    resume: str | None = None
    hydra: list[str] = dataclasses.field(default_factory=list)
    # A design (jaxnav.design) instead of a grid: its points are the grid points, and its
    # factors the swept keys (``axes`` then holds each factor's description).
    design: design.Design | None = None
    design_points: list[dict[str, str]] | None = None
    # The overrides that make this sweep again, named sweeps expanded (the run directory's
    # sweep.yaml keeps them, so that ``sweep=DIR/sweep.yaml`` runs it once more).
    overrides: list[str] = dataclasses.field(default_factory=list)

    @property
    def launcher(self) -> bool:
        """Whether the command line chose a Hydra launcher."""
        return any(o.startswith("hydra/launcher=") for o in self.hydra)

    @property
    def swept(self) -> list[str]:
        return [k for k, _ in self.axes]

    def points(self) -> list[dict[str, str]]:
        """Cartesian product of the axes, or the design's points: one dict of key -> value
        string per grid point."""
        if self.design_points is not None:
            return self.design_points
        return [
            dict(zip(self.swept, combo, strict=True))
            for combo in itertools.product(*(v for _, v in self.axes))
        ]


def sweeps_dirs(dirs: list[Path] | tuple[Path, ...] = ()) -> list[Path]:
    """Where named sweeps are looked for, first wins: ``DIR/sweeps/`` of each of the user's
    config directories, then the shipped ``sweeps/``.

    Args:
        dirs: the user's config directories (``--config-dir``), in order.

    Returns:
        The directories, in the order they are searched.
    """
    return [*(Path(d) / "sweeps" for d in dirs), SWEEPS_DIR]


def sweep_names(dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The names ``sweep=NAME`` takes, the user's and the shipped ones.

    Args:
        dirs: the user's config directories (``--config-dir``).

    Returns:
        The names, sorted, each once.
    """
    return sorted({p.stem for d in sweeps_dirs(dirs) for p in d.glob("*.yaml")})


def named_sweep(name: str, dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The overrides of ``sweeps/NAME.yaml`` (the first found in the user's config
    directories, then the shipped ones), or of the file ``NAME`` itself when it ends in
    ``.yaml`` (such as the ``tuned.yaml`` that ``python -m jaxnav.tune`` writes).

    A run directory's ``sweep.yaml`` is a sweep file too (one written before it kept its
    overrides gives its grid).

    Args:
        name: the value of ``sweep=``: a sweep's name, or a path ending in ``.yaml`` or
            ``.yml``.
        dirs: the user's config directories (``--config-dir``), searched first.

    Returns:
        The overrides, as strings.

    Raises:
        ConfigError: for no such sweep or file, a file that is not a sweep file, or one
            without a list under the key ``overrides``.
    """
    is_file = name.endswith((".yaml", ".yml"))
    found = [d / f"{name}.yaml" for d in sweeps_dirs(dirs) if (d / f"{name}.yaml").is_file()]
    path = Path(name) if is_file else (found or [SWEEPS_DIR / f"{name}.yaml"])[0]
    if not path.is_file():
        what = "no such file" if is_file else "no such sweep"
        raise ConfigError(
            f"sweep={name}: {what}; known: {', '.join(sweep_names(dirs))} (or a file PATH.yaml)"
        )
    try:
        held = yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        overrides = (held or {}).get("overrides")
        if overrides is None and "identity" in held and "design" not in held["identity"]:
            # A run directory's sweep.yaml written before it kept its overrides: its grid.
            axes = [
                f"{k}={','.join(map(str, v))}"
                for ax in held["identity"]["axes"]
                for k, v in ax.items()
            ]
            overrides = [f for f in held["fixed"] if _remade(override_key(f))] + axes
    except (yaml.YAMLError, AttributeError, KeyError, TypeError) as err:
        raise ConfigError(
            f"sweep={name}: not a sweep file ({type(err).__name__}); it must "
            f"hold a list under the key overrides"
        ) from err
    if not isinstance(overrides, list):
        raise ConfigError(
            f"sweep={name}: no list under the key overrides; a sweep file holds "
            f"overrides: [key=value, ...]"
        )
    return [str(o) for o in overrides]


def parse(argv: list[str]) -> Plan:
    """Parse Hydra overrides into a ``Plan``. ``sweep=NAME`` adds the named sweep's
    overrides before all of the command line's, wherever it stands, so that the command
    line's own win (``trials=100 sweep=missions`` runs 100 trials).

    Args:
        argv: the command line's overrides, ``key=value`` each.

    Returns:
        The plan: a grid's, or a design's (``design=``).

    Raises:
        ConfigError: for an override that does not parse or has no key, a list or range
            that is not a list of values or is empty, a list of a key that takes one value
            (``NOT_SWEPT``, the design's keys, a path with a comma), an interval without a
            design, a design key without a design, and a design's bad factors or settings
            (``jaxnav.engine.design.factor``, ``make``); a named sweep's errors
            (``named_sweep``).
    """
    dirs = config.search_dirs(argv)
    named = [o for a in argv if a.startswith("sweep=") for o in named_sweep(a[6:], dirs)]
    expanded = [*named, *argv]
    plan = Plan([], [])
    plan.overrides = [o for o in expanded if _remade(override_key(o).lstrip("+~"))]
    latest: dict[str, list[str] | tuple] = {}  # later overrides of a key win
    design_args = dict(design.DEFAULTS)
    parser, overrides = design.override_parser(), []
    for text in expanded:
        try:
            overrides += parser.parse_overrides([text])
        except config.input_errors() as err:
            raise ConfigError(f"{text}: cannot parse it; {config.OVERRIDE_FORMS}") from err
    for ov in overrides:
        key = ov.key_or_group
        if not key:
            raise ConfigError(f"{ov.input_line}: no key; {config.OVERRIDE_FORMS}")
        if key in design.KEYS:
            if ov.is_sweep_override():
                raise ConfigError(f"{ov.input_line}: {key} takes one value, not a list")
            design_args[key] = ov.get_value_element_as_str()
            continue
        if (interval := design.interval_of(ov)) is not None:
            latest.pop(key, None)
            latest[key] = interval  # a design's range
            continue
        not_a_list: tuple[type[Exception], ...] = (ValueError, *config.input_errors())
        try:
            values = (
                list(ov.sweep_string_iterator())
                if ov.is_sweep_override()
                else [ov.get_value_element_as_str()]
            )
        except not_a_list as err:  # range(0,1,0), glob(): no list
            why = f" ({err})" if isinstance(err, ValueError) else ""
            raise ConfigError(
                f"{ov.input_line}: not a list of values{why}; a sweep axis is a "
                f"comma list (a,b), range(start,stop,step) with step != 0, or "
                f"choice(a,b); a design's factor is interval(lo,hi)"
            ) from err
        if not values:
            raise ConfigError(f"{ov.input_line}: the list of values is empty")
        if key in RUN_PLACE:
            if ov.is_sweep_override():  # Hydra splits a path at its commas
                raise ConfigError(
                    f"{ov.input_line}: a comma makes it a list of paths; quote a path that "
                    f"holds one ({key}='{','.join(values)}'), or choose one without"
                )
            path = str(ov.value())
            plan.run_dir, plan.resume = (
                (path, plan.resume) if key != "resume" else (plan.run_dir, path)
            )
            continue
        if key.startswith(("hydra.", "hydra/")) and key != "hydra.searchpath":
            plan.hydra.append(ov.input_line)  # how to launch; the search path makes the rows
            continue
        if len(values) > 1 and (key in NOT_SWEPT or key.split(".")[0] in config.RUN_GROUPS):
            raise ConfigError(f"{key}={','.join(values)}: {key} takes one value, not a list")
        latest.pop(key, None)
        latest[key] = values
    if design_args["design"] != "grid":
        return _design_plan(plan, latest, design_args)
    for key, vals in latest.items():
        if isinstance(vals, tuple):
            raise ConfigError(
                f"{key}=interval({vals[0]:g},{vals[1]:g}): a range needs a "
                f"design; add design=lhs, sobol, saltelli or morris and points=N"
            )
        if len(vals) > 1:
            plan.axes.append((key, vals))
        else:
            plan.fixed.append(f"{key}={vals[0]}")
    if given := [k for k in design.KEYS if design_args[k] != design.DEFAULTS[k]]:
        raise ConfigError(
            f"{given[0]}={design_args[given[0]]}: only for a design; add "
            f"design=lhs, sobol, saltelli or morris"
        )
    return plan


def _remade(key: str) -> bool:
    """Whether an override of ``key`` belongs to the overrides that make a sweep again: not
    where it writes, not how it is launched, not a named sweep (it is expanded)."""
    if key.startswith(("hydra.", "hydra/")):
        return key == "hydra.searchpath"
    return key not in (*RUN_PLACE, "sweep", "shard")


def _design_plan(plan: Plan, latest: dict, args: dict) -> Plan:
    """The plan of a design: ranges and lists become its factors, its points the grid
    points; everything else is fixed. A design records no trajectories unless ``record=``
    says so (the first trials of every point would be thousands)."""
    factors = []
    for key, values in latest.items():
        if isinstance(values, tuple):
            factors.append(design.factor(key, values[:2], log=values[2]))
        elif len(values) > 1:
            factors.append(design.factor(key, values))
        else:
            plan.fixed.append(f"{key}={values[0]}")
    seed = int(latest["seed"][0]) if "seed" in latest else config.Config.seed
    plan.design = design.make(
        args["design"], args["points"], factors, seed, args["second_order"], args["morris_levels"]
    )
    plan.design_points = plan.design.points()
    plan.axes = [(f.key, [f.describe()]) for f in plan.design.factors]
    if "record" not in latest:
        plan.fixed.append("record=0")
    return plan


def column_value(v: str) -> float | str:
    """A point's value string as a results column holds it: a float where it is a number.

    Args:
        v: the value string, as in a point's dict.

    Returns:
        ``float(v)``, or ``v`` itself where that fails.
    """
    try:
        return float(v)
    except ValueError:
        return v


def override_key(override: str) -> str:
    """The key of ``key=value``.

    Args:
        override: the override, ``key=value`` (the whole string if it has no ``=``).

    Returns:
        The text before the first ``=``, prefixes such as ``+`` kept.
    """
    return override.split("=", 1)[0]


class Grid(NamedTuple):
    """A sweep's grid points, built.

    Attributes:
        points: one dict of key -> value string per grid point.
        cfgs: their composed configs; a design keeps its first point's only.
        params: the points' Params stacked along a grid axis.
        static: the Static that serves them all.
        programs: ``jaxnav.engine.batch.programs``: the programs that run them, and the
            program of each point.
    """

    points: list[dict[str, str]]
    cfgs: list[DictConfig]
    params: rollout.Params
    static: rollout.Static
    programs: tuple[list, np.ndarray]


def build_grid(plan: Plan) -> Grid:
    """Compose, validate and build every grid point.

    Args:
        plan: the sweep's plan (``parse``).

    Returns:
        The grid points, built.

    Raises:
        ConfigError: from composing, validating or building a point (a design's naming the
            point), or from stacking them (``jaxnav.engine.batch.stack_grid``: points that
            differ in a shape-setting key).
    """
    points = plan.points()
    if plan.design is not None:
        cfgs, built = _design_configs(plan.fixed, points, plan.design.factors)
    else:
        cfgs = [config.compose(plan.fixed + [f"{k}={v}" for k, v in pt.items()]) for pt in points]
        built = [config.build(c) for c in cfgs]
    params, static = batch.stack_grid(built)
    return Grid(points, cfgs, params, static, batch.programs(built, static))


def _design_configs(fixed: list[str], points: list[dict[str, str]], factors=()):
    """([config of the first point], (Params, Static) of every point) of a design.

    Composing thousands of points with Hydra takes a tenth of a second each, so only the
    first is composed; every other point sets its factors' values on a copy of it (numeric
    leaves of the schema, which converts them as Hydra does) and is validated as a composed
    config is. Only the first config is kept: the others differ from it only in the factors.
    """
    from omegaconf import OmegaConf

    def named(g: int, err: ConfigError) -> ConfigError:
        where = ", ".join(f"{k}={v}" for k, v in points[g].items())
        return ConfigError(f"design point {g} ({where}): {err}")

    _law_factors_in_ranges(factors, fixed)
    try:
        first = config.compose(fixed + [f"{k}={v}" for k, v in points[0].items()])
    except ConfigError as err:
        raise named(0, err) from None
    work = first.copy()

    def each_point(fn):
        for g, pt in enumerate(points):
            for k, v in pt.items():
                # A law's parameters are untyped in the schema: a number, as Hydra parses it.
                own = k.startswith("controller.params.")
                OmegaConf.update(work, k, column_value(v) if own else v, merge=False)
            try:
                yield fn(work)
            except ConfigError as err:
                raise named(g, err) from None

    # Every point checked before any is built; the factors' ranges were checked at their
    # ends (jaxnav.design.factor), the rules between keys are checked here.
    for _ in each_point(lambda cfg: config.validate(cfg, ranges=False)):
        pass
    return [first], list(each_point(config.build))


def _law_factors_in_ranges(factors, fixed: list[str]) -> None:
    """A design's range of a user's law's parameter inside the file's ``controller.ranges``
    (the schema's keys are checked at both ends by ``jaxnav.engine.design.factor``), the
    file composed with the design's ``fixed`` overrides."""
    own = [f for f in factors if f.key.startswith("controller.params.") and f.lo is not None]
    if not own:
        return
    cfg = config.compose(fixed)
    for f in own:
        name = f.key.removeprefix("controller.params.")
        if name not in cfg.controller.ranges:
            continue
        lo, hi = (float(x) for x in cfg.controller.ranges[name])
        if not lo <= f.lo <= f.hi <= hi:
            raise ConfigError(
                f"{f.key}=interval({f.lo:g},{f.hi:g}): outside controller.ranges.{name}; "
                f"{f.key} must be in [{lo:g}, {hi:g}]"
            )
