"""Figures for papers from a sweep's output directory: ``python -m analysis.figures RUN_DIR``.

Writes each figure as vector PDF and PNG under ``RUN_DIR/figures/``:

- per grid point, from its first recorded trial: the robots' paths over the greyscale
  field (paper Figs. 5, 10, 12, 14), tracking error (Fig. 6; the level error of a contour,
  the distance to the extremum), controller state s (Fig. 7), each size (d_i; p, q) with its
  setpoint (Fig. 8), the longitudinal differentials raw and after a 50-sample moving average
  (Fig. 16, five robots); and the cluster paths of all its recorded trials (Figs. 9, 11, 13,
  15);
- for designs (``design=``, ``jaxnav.design``), the figures of ``jaxnav.analysis.sensitivity``
  (indices, where the design has them, and response curves) instead of those below;
- for sweeps: success rate against each swept numeric parameter with Wilson 95% error bars
  (one line per value of a second swept parameter), the distribution of tracking RMS per grid
  point, a heat map of success over two-parameter grids, and for sweeps over ``field`` one
  panel per field with the recorded paths of robot 1.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from jaxnav import cli
from jaxnav.analysis import sensitivity, style
from jaxnav.engine import columns, config, rundir
from jaxnav.engine.plan import Plan, column_value, override_key
from jaxnav.model import cluster, field, navigation, scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from omegaconf import DictConfig

    from jaxnav.model.rollout import Params, Static

MAX_POINTS = 12  # grid points that get per-trial figures
MA_SAMPLES = 50  # Fig. 16's moving average


@dataclasses.dataclass
class Run:
    """A sweep's output directory, loaded.

    Attributes:
        dir: the run directory.
        results: its ``results.parquet``, one row per grid point and trial.
        summary: its ``summary.csv``, one row per grid point.
        trajectories: its ``trajectories.parquet`` (one row per recorded trial and step), or
            None when the sweep recorded no trials.
        plan: the sweep's ``Plan``, read back from its ``sweep.yaml``.
    """

    dir: Path
    results: pd.DataFrame
    summary: pd.DataFrame
    trajectories: pd.DataFrame | None
    plan: Plan
    _params: dict = dataclasses.field(default_factory=dict, repr=False)

    @property
    def swept(self) -> list[str]:
        return self.plan.swept

    @functools.cached_property
    def points(self) -> list[dict[str, str]]:
        return self.plan.points()

    def built(self, g: int) -> tuple[Params, Static]:
        """The (Params, Static) of grid point ``g``, rebuilt from the run's overrides.

        The config is composed once per grid point (the run's fixed overrides, then the
        point's swept values) and kept, with the point's ``title``.

        Args:
            g: the grid point's index, 0 to ``len(self.points) - 1``.

        Returns:
            The grid point's ``(Params, Static)``, as ``config.build`` makes them.
        """
        if g not in self._params:
            overrides = self.plan.fixed + [f"{k}={v}" for k, v in self.points[g].items()]
            cfg, choices = config.compose_with_choices(overrides)
            self._params[g] = (*config.build(cfg), title(cfg, choices, self.plan, self.points[g]))
        return self._params[g][:2]

    def params(self, g: int) -> Params:
        """The ``Params`` of grid point ``g`` (``built``).

        Args:
            g: the grid point's index.
        """
        return self.built(g)[0]

    def formation(self, g: int) -> cluster.Formation:
        """The formation of grid point ``g``: its robots' kinematics and the layout of its
        cluster vector (``built``).

        Args:
            g: the grid point's index.
        """
        return self.built(g)[1].cluster

    def label(self, g: int) -> str:
        """What grid point ``g`` changes: its swept values (its ``title`` when nothing is
        swept).

        Args:
            g: the grid point's index.

        Returns:
            ``KEY=VALUE, ...`` of the point's swept values, as ``sweep.yaml`` spells them.
        """
        return ", ".join(f"{k}={v}" for k, v in self.points[g].items()) or self.title(g)

    def title(self, g: int) -> str:
        """Grid point ``g`` by its parameters: ``exp4, noise=paper, cluster_size=0.5 m``.

        Args:
            g: the grid point's index.

        Returns:
            The module's ``title`` of the point's composed config.
        """
        self.built(g)
        return self._params[g][2]

    def slug(self, g: int) -> str:
        """Grid point ``g``'s part of file names: ``p00``, ``p01``, ...

        Args:
            g: the grid point's index.
        """
        return f"p{g:02d}"


def title(cfg: DictConfig, choices: dict[str, str], plan: Plan, point: dict[str, str]) -> str:
    """A grid point named by its parameters: the scenario, the noise preset and every other
    config group the command line chose, the cluster size, then its other swept values, with
    their units (``exp4, noise=paper, cluster_size=0.5 m, noise.latency_s=0.2 s``).

    A field named after the scenario it sets (``field=two_bumps_mission`` with that
    scenario) is named once, as the scenario.

    Args:
        cfg: the grid point's composed config.
        choices: the choice of each config group (``{"scenario": "exp4", ...}``), as
            ``config.compose_with_choices`` returns it.
        plan: the sweep's plan; the groups its fixed overrides set are named.
        point: the grid point's swept values, key -> value string; the groups among them
            are named, and every other key but the cluster size follows the cluster size.

    Returns:
        The title, parts joined by ``", "``.
    """
    named = {override_key(f) for f in plan.fixed} | set(point)
    # A field named after the scenario it sets (field=two_bumps_mission) is said once.
    groups = [
        f"{g}={choices[g]}"
        for g in config.GROUPS[1:]
        if g == "noise"
        or g in named
        and not (g == "field" and choices[g] == str(cfg.scenario.name))
    ]
    size = config.value_label("cluster_size", f"{config.effective(cfg, 'cluster_size'):g}")
    rest = [
        config.value_label(k, v)
        for k, v in point.items()
        if k not in (*config.GROUPS, "cluster_size", "scenario.cluster_size")
    ]
    return ", ".join([str(cfg.scenario.name), *groups, size, *rest])


def load(run_dir: str | Path) -> Run:
    """A sweep's output directory, loaded: its results, summary, recorded trials (where it
    has them) and plan, checked to agree.

    Args:
        run_dir: the sweep's output directory; it must hold ``results.parquet``,
            ``summary.csv`` and ``sweep.yaml`` (``cli.run_dir`` checks the first two with a
            readable error).

    Returns:
        The loaded run.

    Raises:
        ConfigError: if a grid point's rows in ``results.parquet`` hold another value of a
            swept key than its ``sweep.yaml`` gives (the directory holds rows that its
            sweep does not describe).
    """
    d = Path(run_dir)
    traj = d / "trajectories.parquet"
    run = Run(
        d,
        pd.read_parquet(d / "results.parquet"),
        pd.read_csv(d / "summary.csv"),
        pd.read_parquet(traj) if traj.exists() else None,
        rundir.load_plan(d),
    )
    first = run.results.groupby("grid_point").first()
    for g, point in enumerate(run.points):  # the grid points are the rows that ran them
        for k, v in point.items():
            if str(first.loc[g, k]) != v and first.loc[g, k] != column_value(v):
                raise config.ConfigError(
                    f"{d}: grid point {g}'s rows have {k}={first.loc[g, k]}, its sweep.yaml "
                    f"{v}; the directory holds rows it does not describe (run the sweep again "
                    f"into a new hydra.run.dir)"
                )
    return run


def moving_average(x: np.ndarray, n: int = MA_SAMPLES) -> np.ndarray:
    """Trailing n-sample moving average (shorter windows over the first n-1 samples).

    Args:
        x: (T,) the samples.
        n: the window's length in samples (Fig. 16: 50).

    Returns:
        (T,) float64 the mean of each sample and the ``n - 1`` before it (of those there
        are, NaNs left out).
    """
    return pd.Series(np.asarray(x, float)).rolling(n, min_periods=1).mean().to_numpy()


# --------------------------------------------------------------------------------------------
# Per-trial figures.


# The background's field evaluations as one program each: run op by op, a field's search
# compiles dozens of small programs, seconds before the first figure.
_grey_value = jax.jit(field.grey_value)
_value = jax.jit(field.value)
_centerline_point = jax.jit(field.centerline_point)


def _field_background(ax, p) -> None:
    fp = p.field
    h = float(fp.half_size_m)
    xs = np.linspace(-h, h, 300, dtype=np.float32)
    grid = np.stack(np.meshgrid(xs, xs), -1)
    grey = np.asarray(_grey_value(fp, jnp.asarray(grid)))
    ax.imshow(grey, extent=(-h, h, -h, h), origin="lower", cmap="gray", vmin=0, vmax=1)
    v = np.linspace(float(fp.t_lo), float(fp.t_hi), 2000, dtype=np.float32)
    line = np.asarray(_centerline_point(fp, jnp.asarray(v)))
    inside = np.all(np.abs(line) <= h, axis=1)
    ax.plot(
        line[inside, 0],
        line[inside, 1],
        ls="--",
        color=style.PALETTE[6],
        lw=0.8,
        label="centerline",
    )
    legs = scenario.all_legs(p.nav, p.scenario)
    for k in range(len(legs.primitive)):  # every leg's goal (a plain scenario has one leg)
        primitive = int(legs.primitive[k])
        if primitive == navigation.CONTOUR:
            ax.contour(
                xs,
                xs,
                np.asarray(_value(fp, jnp.asarray(grid))),
                [float(legs.level[k])],
                colors=[style.PALETTE[3]],
                linewidths=0.8,
            )
        if float(legs.has_goal[k]) < 0.5:
            continue
        point = float(legs.goal_is_point[k]) > 0.5
        label = ("extremum" if primitive == navigation.EXTREMUM else "saddle") if point else "goal"
        ax.plot(
            *np.asarray(legs.goal_xy_m[k]),
            "X" if point else "*",
            ms=8,
            mec="white",
            mew=0.6,
            zorder=5,
            color=style.PALETTE[3 + k % 3],
            label=f"leg {k + 1}: {label}" if len(legs.primitive) > 1 else label,
        )
    ax.set(xlim=(-h, h), ylim=(-h, h), xlabel="x (m)", ylabel="y (m)", aspect="equal")


def _legend_below(ax, ncols: int) -> None:
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncols=ncols)


def _trial(run: Run, g: int, trial: int | None = None) -> pd.DataFrame:
    t = run.trajectories
    t = t[t.grid_point == g]
    trial = int(t.trial.min()) if trial is None else trial
    return t[t.trial == trial].sort_values("t_s")


def _active(tr: pd.DataFrame) -> pd.DataFrame:
    return tr[tr.active]


def robot_paths(run: Run, g: int) -> Figure:
    """Paths of all robots of one recorded trial over the field (Figs. 5, 10, 12, 14).

    The field's greyscale, centerline and goals are drawn below, and robot 1's start
    marked; only the steps while the trial ran (``active``) are drawn.

    Args:
        run: the loaded run directory; it must hold recorded trials.
        g: the grid point's index; its first recorded trial (lowest trial number) is drawn.

    Returns:
        The figure.
    """
    tr = _active(_trial(run, g))
    fig, ax = style.figure(height_in=style.COLUMN_IN * 1.15)
    _field_background(ax, run.params(g))
    for i in range(run.formation(g).n_robots):
        ax.plot(tr[f"x{i + 1}_m"], tr[f"y{i + 1}_m"], lw=0.8, label=f"robot {i + 1}")
    ax.plot(
        tr.x1_m.iloc[0],
        tr.y1_m.iloc[0],
        "o",
        color="white",
        mec="black",
        ms=4,
        zorder=5,
        label="start",
    )
    _legend_below(ax, ncols=4)
    ax.set_title(run.title(g))
    return fig


def cluster_paths(run: Run, g: int) -> Figure:
    """The cluster's position (robot 1 of five, a triangle's centroid) of every recorded
    trial (Figs. 9, 11, 13, 15).

    Args:
        run: the loaded run directory; it must hold recorded trials.
        g: the grid point's index; all its recorded trials are drawn, each with its start.

    Returns:
        The figure.
    """
    t = run.trajectories
    t = t[(t.grid_point == g) & t.active]
    fig, ax = style.figure(height_in=style.COLUMN_IN * 1.1)
    _field_background(ax, run.params(g))
    for k, (trial, tr) in enumerate(t.groupby("trial")):
        tr = tr.sort_values("t_s")
        ax.plot(tr.x_c_m, tr.y_c_m, lw=0.9, color=style.PALETTE[k % 5], label=f"trial {trial}")
        ax.plot(tr.x_c_m.iloc[0], tr.y_c_m.iloc[0], "o", color=style.PALETTE[k % 5], ms=3, zorder=5)
    _legend_below(ax, ncols=4)
    ax.set_title(run.title(g))
    return fig


def tracking_error(run: Run, g: int) -> Figure:
    """|tracking error| against time (Fig. 6): robot 1's distance to the centerline, the
    cluster's distance to the extremum, or its level error on a contour.

    Distances are shown in mm, the level error in scalar units
    (``columns.BY_PRIMITIVE`` of the point's primitive).

    Args:
        run: the loaded run directory; it must hold recorded trials.
        g: the grid point's index; its first recorded trial (lowest trial number) is drawn.

    Returns:
        The figure.
    """
    tr = _active(_trial(run, g))
    error = columns.BY_PRIMITIVE[int(run.params(g).nav.primitive)]
    fig, ax = style.figure()
    ax.plot(tr.t_s, np.abs(tr.tracking_err_m) * error.scale)
    ax.set(xlabel="time (s)", ylabel=error.sample_label, title=run.title(g))
    return fig


def controller_state(run: Run, g: int) -> Figure:
    """Controller state s against time (Fig. 7).

    Args:
        run: the loaded run directory; it must hold recorded trials.
        g: the grid point's index; its first recorded trial (lowest trial number) is drawn.

    Returns:
        The figure: s (-1, 0 or 1) as a step plot.
    """
    tr = _active(_trial(run, g))
    fig, ax = style.figure(height_in=1.6)
    ax.step(tr.t_s, tr.s, where="post")
    ax.set(xlabel="time (s)", ylabel="state s", yticks=[-1, 0, 1], title=run.title(g))
    return fig


def formation_distances(run: Run, g: int) -> Figure:
    """Each size (d_i of five robots, p and q of three) against time with its setpoint
    (Fig. 8).

    Args:
        run: the loaded run directory; it must hold recorded trials.
        g: the grid point's index; its first recorded trial (lowest trial number) is drawn.

    Returns:
        The figure: each size [m] and the ``cluster_size`` setpoint (dashed).
    """
    tr = _active(_trial(run, g))
    fig, ax = style.figure()
    for name in run.formation(g).size_names:
        ax.plot(
            tr.t_s,
            tr[f"{name}_m"],
            label=f"${name[0]}_{{{name[1:]}}}$" if name[1:] else f"${name}$",
        )
    ax.axhline(
        float(run.params(g).cluster_size), color=style.REFERENCE, ls="--", lw=0.8, label="setpoint"
    )
    ax.set(xlabel="time (s)", ylabel="distance (m)", title=run.title(g))
    ax.legend(ncols=5, loc="lower center", bbox_to_anchor=(0.5, 1.08), borderaxespad=0)
    return fig


def differentials(run: Run, g: int) -> Figure | None:
    """Longitudinal differentials raw and after a 50-sample moving average (Fig. 16); None
    for a cluster without them (three robots).

    Args:
        run: the loaded run directory; it must hold recorded trials.
        g: the grid point's index; its first recorded trial (lowest trial number) is drawn.

    Returns:
        The figure, two panels: z_2 - z_4 and z_3 - z_5 [scalar units], each raw and after
        the ``MA_SAMPLES``-sample moving average; None when the trial has no ``dz24``
        column.
    """
    tr = _active(_trial(run, g))
    if "dz24" not in tr:
        return None
    fig, axes = style.figure(2, 1, height_in=3.2, sharex=True)
    for ax, col, name in zip(axes, ("dz24", "dz35"), ("$z_2 - z_4$", "$z_3 - z_5$"), strict=True):
        ax.plot(tr.t_s, tr[col], lw=0.5, color=style.PALETTE[5], label="unfiltered")
        ax.plot(
            tr.t_s,
            moving_average(tr[col].to_numpy()),
            color=style.PALETTE[0],
            label=f"{MA_SAMPLES}-sample moving average",
        )
        ax.axhline(0.0, color=style.REFERENCE, lw=0.5)
        ax.set(ylabel=f"{name} (scalar units)")
    axes[0].legend(loc="upper right")
    axes[0].set_title(run.title(g))
    axes[1].set(xlabel="time (s)")
    return fig


TRIAL_FIGURES = {
    "robot_paths": robot_paths,
    "cluster_paths": cluster_paths,
    "tracking_error": tracking_error,
    "controller_state": controller_state,
    "formation_distances": formation_distances,
    "differentials": differentials,
}


# --------------------------------------------------------------------------------------------
# Sweep figures.


def _numeric(run: Run, key: str) -> bool:
    return pd.api.types.is_numeric_dtype(run.summary[key])


def success_vs(run: Run, key: str, by: list[str]) -> Figure:
    """Success rate against ``key`` with Wilson 95% bars, one line per combination of the
    values of the keys ``by`` (the other swept keys).

    Args:
        run: the loaded run directory.
        key: a swept key with numeric values (a ``summary.csv`` column): the x axis.
        by: the keys whose values tell the lines apart, and name them in the legend; empty:
            one line, no legend.

    Returns:
        The figure: success rate [%] with its ``success_lo`` / ``success_hi`` interval.
    """
    s = run.summary
    fig, ax = style.figure()
    groups = list(s.groupby(by, sort=False)) if by else [((), s)]
    for k, (vals, grp) in enumerate(groups):
        grp = grp.sort_values(key)
        # (an interval's end can sit a rounding error inside its rate)
        yerr = np.clip(
            np.vstack([grp.success_rate - grp.success_lo, grp.success_hi - grp.success_rate]),
            0.0,
            None,
        )
        label = ", ".join(f"{b}={v}" for b, v in zip(by, vals, strict=True))
        ax.errorbar(
            grp[key],
            100 * grp.success_rate,
            yerr=100 * yerr,
            marker="o",
            capsize=2,
            color=style.PALETTE[k % len(style.PALETTE)],
            label=label or None,
        )
    ax.set(xlabel=style.axis_label(key), ylabel="success rate (%)", ylim=(0, 105))
    if by:
        ax.legend()
    return fig


def tracking_distribution(run: Run) -> Figure:
    """Distribution of each grid point's error (box plots; excluded trials left out): tracking
    RMS, or the level RMS or distance to the extremum of the other primitives, one panel for
    each that the grid holds.

    Excluded trials are those that diverged or left the mat; trials without a value (NaN)
    are left out too. With more than 8 grid points the figure is a page wide and each box
    is ticked with the point's values alone (the keys in the axis label).

    Args:
        run: the loaded run directory.

    Returns:
        The figure.
    """
    r = run.results[~(run.results.diverged | run.results.out_of_bounds)]
    panels: dict[str, list[tuple[int, np.ndarray]]] = {}
    for g in range(len(run.points)):
        rg = r[r.grid_point == g]
        e = next(
            (e for e in columns.PRIMITIVE_ERRORS if e.column in rg and rg[e.column].notna().any()),
            columns.PRIMITIVE_ERRORS[0],
        )
        panels.setdefault(e.label, []).append((g, e.scale * rg[e.column].dropna().to_numpy()))
    many = len(run.points) > 8
    fig, axes = style.figure(
        len(panels), 1, width_in=style.PAGE_IN if many else style.COLUMN_IN, squeeze=False
    )
    for ax, (label, points) in zip(axes[:, 0], panels.items(), strict=True):
        ax.boxplot([x for _, x in points], showfliers=False, widths=0.6)
        # Many points: values only, one per line (the keys go in the axis label).
        ticks = [
            "\n".join(str(v) for v in run.points[g].values())
            if many
            else run.label(g).replace(", ", "\n")
            for g, _ in points
        ]
        ax.set_xticks(range(1, len(points) + 1), ticks, fontsize=6)
        ax.set(ylabel=label)
        if many:
            ax.set_xlabel(" / ".join(run.points[0]))
    return fig


def success_heatmap(run: Run, key_x: str, key_y: str) -> Figure:
    """Success rate over a two-parameter grid.

    Args:
        run: the loaded run directory (a sweep over ``key_x`` and ``key_y``).
        key_x: the swept key along the x axis (columns of cells).
        key_y: the swept key along the y axis (rows of cells).

    Returns:
        The figure: one cell per grid point, coloured by its success rate [%] and labelled
        with it, with a colour bar.
    """
    table = run.summary.pivot_table(
        index=key_y, columns=key_x, values="success_rate", aggfunc="first", sort=False
    )
    fig, ax = style.figure()
    im = ax.imshow(
        100 * table.to_numpy(float), origin="lower", cmap="cividis", vmin=0, vmax=100, aspect="auto"
    )
    ax.set_xticks(range(table.shape[1]), [str(c) for c in table.columns])
    ax.set_yticks(range(table.shape[0]), [str(i) for i in table.index])
    for (i, j), v in np.ndenumerate(100 * table.to_numpy(float)):
        ax.text(
            j,
            i,
            f"{v:.0f}",
            ha="center",
            va="center",
            fontsize=6,
            color="white" if v < 60 else "black",
        )
    ax.set(xlabel=style.axis_label(key_x), ylabel=style.axis_label(key_y))
    fig.colorbar(im, ax=ax, label="success rate (%)")
    return fig


def fields_overview(run: Run) -> Figure:
    """One panel per grid point: its printed field, centerline and goal, the paths of robot 1
    in its recorded trials, and its success rate (for sweeps over ``field``).

    Args:
        run: the loaded run directory; without recorded trials the panels have no paths.

    Returns:
        The figure, a page wide, at most five panels to a row.
    """
    n = len(run.points)
    cols = min(n, 5)
    rows = -(-n // cols)
    panel = style.PAGE_IN / cols
    fig, axes = style.figure(
        rows, cols, width_in=style.PAGE_IN, height_in=panel * rows + 0.4, squeeze=False
    )
    t = run.trajectories
    for g, ax in enumerate(axes.flat):
        if g >= n:
            ax.set_axis_off()
            continue
        _field_background(ax, run.params(g))
        if t is not None:
            for k, (_, tr) in enumerate(t[t.grid_point == g].groupby("trial")):
                tr = tr[tr.active].sort_values("t_s")
                ax.plot(tr.x1_m, tr.y1_m, lw=0.7, color=style.PALETTE[k % 5])
        rate = float(run.summary.success_rate.iloc[g])
        ax.set_title(f"{run.label(g)}\nsuccess {100 * rate:.1f}%", fontsize=7)
        ax.set(xlabel="x (m)", ylabel="y (m)" if g % cols == 0 else "")
    return fig


def make_all(run_dir: str | Path) -> list[Path]:
    """Every figure for a run directory; returns the files written.

    The per-trial figures (``TRIAL_FIGURES``) of the first ``MAX_POINTS`` grid points with
    recorded trials; then, for a design, its indices and response curves
    (``sensitivity.analyze_run``) and their figures, and nothing else; for any other sweep
    the sweep figures that its axes allow, and last ``figures/index.md``, which lists the
    PDFs and names each grid point.

    Args:
        run_dir: the sweep's output directory (``load``); the figures go to its
            ``figures/``.

    Returns:
        The files written, PDF and PNG of each figure (``index.md`` not among them).
    """
    run = load(run_dir)
    out = run.dir / "figures"
    written: list[Path] = []
    if run.trajectories is not None and len(run.trajectories):
        for g in sorted(run.trajectories.grid_point.unique())[:MAX_POINTS]:
            for name, fn in TRIAL_FIGURES.items():
                if (fig := fn(run, int(g))) is not None:
                    written += style.save(fig, out / f"{name}_{run.slug(int(g))}")
    if run.plan.design is not None:  # a design's points: its sensitivity figures instead
        sensitivity.analyze_run(run.dir, figures=False)
        written += sensitivity.make_all(run.dir)
        return written
    swept = run.swept
    for key in swept:
        if _numeric(run, key):
            others = [k for k in swept if k != key]
            written += style.save(
                success_vs(run, key, others), out / f"success_vs_{key.replace('.', '_')}"
            )
    if len(run.points) > 1:
        written += style.save(tracking_distribution(run), out / "tracking_rms_distribution")
    if len(swept) == 2:
        written += style.save(success_heatmap(run, *swept), out / "success_heatmap")
    if "field" in swept:
        written += style.save(fields_overview(run), out / "fields")
    # index.md last, all at once: a figures/ without it was not finished. It is written
    # when no figure is (one grid point, no recorded trials), to say so.
    out.mkdir(parents=True, exist_ok=True)
    rundir.write_atomic(
        out / "index.md",
        "\n".join(
            [f"- `{p.name}`" for p in written if p.suffix == ".pdf"]
            + ["", "Grid points:"]
            + [f"- `p{g:02d}`: {run.title(g)}" for g in range(len(run.points))]
        )
        + "\n",
    )
    return written


def after_run(run_dir: str | Path) -> list[Path]:
    """A finished sweep's last step: every figure (``make_all``), unless it said
    ``figures=false``; returns the files written.

    Args:
        run_dir: the finished sweep's output directory; its ``sweep.yaml`` says whether to
            draw.

    Returns:
        The files written; empty with ``figures=false``.
    """
    out = Path(run_dir)
    if not rundir.read_meta(out)["figures"]:
        return []
    written = make_all(out)
    rundir.log.info("sweep: %d figure files in %s", len(written), out / "figures")
    return written


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.figures RUN_DIR``: every figure of a finished sweep
    (``make_all``), and how many files it wrote. A directory without a finished sweep ends
    the command with exit status 2.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).
    """
    parser = cli.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("run_dir", type=Path, help="a sweep's output directory")
    args = parser.parse_args(argv)
    with cli.cli_errors(__spec__.name):
        cli.run_dir(args.run_dir)
        written = make_all(args.run_dir)
    print(f"{len(written)} files in {args.run_dir / 'figures'}")


if __name__ == "__main__":
    main()
