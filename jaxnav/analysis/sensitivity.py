"""Figures of a sensitivity study (``jaxnav.sensitivity``), as vector PDF and PNG in
``RUN_DIR/figures/``:

- ``sobol_indices``: first-order and total Sobol' indices with their intervals, horizontal
  bars, one panel per output, parameters sorted by total index;
- ``morris``: Morris mu* (with its interval) against sigma, one panel per output;
- ``response_OUTPUT``: the output against each parameter, the others averaged over the
  design, with 95% intervals (one panel per parameter).

``python -m analysis.sensitivity RUN_DIR`` draws them from ``indices.csv`` and
``response.csv``. Before them, ``analyze_run`` computes the indices of a finished design
run (``jaxnav.engine.indices``) and writes those files, and the others of the study,
beside its results.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import yaml
from matplotlib import ticker

from jaxnav import cli
from jaxnav.analysis import style, tables
from jaxnav.engine import indices, rundir
from jaxnav.engine.config import ConfigError

if TYPE_CHECKING:
    from collections.abc import Collection

    from matplotlib.figure import Figure

    from jaxnav.engine.design import Design


def _label(output: str) -> str:
    o = indices.OUTPUTS.get(output)
    return o.label if o else output


def _grid(n: int, cols: int, panel_h: float):
    cols = min(n, cols)
    rows = -(-n // cols)
    fig, axes = style.figure(
        rows,
        cols,
        width_in=style.PAGE_IN if cols > 1 else style.COLUMN_IN,
        height_in=panel_h * rows + 0.3,
        squeeze=False,
    )
    for ax in axes.flat[n:]:
        ax.set_axis_off()
    return fig, axes.flat


def _errors(value, lo, hi, limits) -> np.ndarray:
    """(2, n) error-bar lengths of intervals [lo, hi] around ``value``, an unbounded end
    drawn to the panel's edge ``limits`` and an undefined interval as none."""
    lo = np.clip(np.nan_to_num(lo, nan=value), *limits)
    hi = np.clip(np.nan_to_num(hi, nan=value), *limits)
    return np.clip(np.vstack([value - lo, hi - value]), 0, None)


def sobol_bars(table: pd.DataFrame) -> Figure:
    """S1 and ST with intervals as horizontal bars, one panel per output; an unbounded
    interval runs to the panel's edge (-0.5 or 1.5, or the widest bounded end).

    A panel's x range runs from the lowest finite index or interval end, clipped to
    [-0.5, -0.05], to the highest, clipped to [1.05, 1.5]; an undefined (NaN) end draws no
    error bar on that side, a NaN index a bar of length 0. Parameters are sorted by ST, the
    largest at the top; two panels to a row.

    Args:
        table: a Saltelli design's ``indices.csv`` (``jaxnav.engine.indices.indices``): one
            row per output and parameter, with ``S1``, ``ST`` and their ``*_lo`` / ``*_hi``.

    Returns:
        The figure.
    """
    outputs = list(dict.fromkeys(table.output))
    n_par = table.parameter.nunique()
    fig, axes = _grid(len(outputs), 2, 0.25 * n_par + 0.7)
    for ax, out in zip(axes, outputs, strict=False):
        t = table[table.output == out].sort_values("ST")
        y = np.arange(len(t))
        ends = t[["S1_lo", "S1_hi", "ST_lo", "ST_hi", "S1", "ST"]].to_numpy(float)
        ends = ends[np.isfinite(ends)]
        limits = (
            min(-0.05, max(ends.min(initial=0), -0.5)),
            max(1.05, min(ends.max(initial=1), 1.5)),
        )
        for k, (col, dy) in enumerate((("S1", -0.2), ("ST", 0.2))):
            value = t[col].to_numpy(float)
            ax.barh(
                y + dy,
                np.nan_to_num(value),
                height=0.38,
                xerr=_errors(np.nan_to_num(value), t[f"{col}_lo"], t[f"{col}_hi"], limits),
                color=style.PALETTE[k],
                error_kw={"lw": 0.7, "capsize": 1.5},
                label="first order" if k == 0 else "total",
            )
        ax.set_xlim(*limits)
        ax.set_yticks(y, [style.axis_label(p) for p in t.parameter], fontsize=6)
        ax.axvline(0, color=style.REFERENCE, lw=0.5)
        ax.set(title=_label(out), xlabel="Sobol' index")
    axes[0].legend(loc="lower right")
    return fig


def morris_scatter(table: pd.DataFrame) -> Figure:
    """Morris mu* (with its interval) against sigma, one panel per output.

    The three parameters of largest mu* are named in each panel; three panels to a row.

    Args:
        table: a Morris design's ``indices.csv`` (``jaxnav.engine.indices.indices``): one
            row per output and parameter, with ``mu_star``, ``mu_star_lo``, ``mu_star_hi``
            and ``sigma``.

    Returns:
        The figure.
    """
    outputs = list(dict.fromkeys(table.output))
    fig, axes = _grid(len(outputs), 3, 2.0)
    for ax, out in zip(axes, outputs, strict=False):
        t = table[table.output == out]
        top_end = np.nanmax(np.where(np.isfinite(t.mu_star_hi), t.mu_star_hi, t.mu_star)) * 1.1
        limits = (0.0, top_end if top_end > 0 else 1.0)
        err = _errors(t.mu_star.to_numpy(float), t.mu_star_lo, t.mu_star_hi, limits)
        ax.errorbar(t.mu_star, t.sigma, xerr=err, fmt="o", ms=3, capsize=1.5, lw=0.7)
        top = t.nlargest(3, "mu_star")
        for _, r in top.iterrows():
            ax.annotate(
                style.axis_label(r.parameter),
                (r.mu_star, r.sigma),
                fontsize=5,
                xytext=(2, 2),
                textcoords="offset points",
            )
        ax.set(title=_label(out), xlabel=r"$\mu^*$ (over the whole range)", ylabel=r"$\sigma$")
    return fig


def response_curves(
    curves: pd.DataFrame,
    output: str,
    log_keys: Collection[str] = (),
    level_keys: Collection[str] = (),
) -> Figure:
    """``output`` against each parameter (the others averaged), with 95% intervals;
    ``log_keys`` on log axes, ``level_keys`` (listed factors) ticked at their levels.

    Args:
        curves: a design's ``response.csv`` (``jaxnav.engine.indices.response``): one row
            per output, parameter and bin, with ``x``, ``mean``, ``mean_lo`` and
            ``mean_hi``.
        output: the output to draw (a value of ``curves.output``).
        log_keys: the parameters drawn on a log x axis (factors sampled on a log scale).
        level_keys: the parameters ticked at each bin's ``x``, its level (factors with
            listed levels); a parameter in both is drawn on a log axis.

    Returns:
        The figure, one panel per parameter, three to a row.
    """
    c = curves[curves.output == output]
    params = list(dict.fromkeys(c.parameter))
    fig, axes = _grid(len(params), 3, 1.6)
    for ax, key in zip(axes, params, strict=False):
        t = c[c.parameter == key].sort_values("x")
        ax.fill_between(t.x, t.mean_lo, t.mean_hi, color=style.PALETTE[0], alpha=0.25, lw=0)
        ax.plot(t.x, t["mean"], marker="o", ms=2.5, color=style.PALETTE[0])
        if key in log_keys:
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        elif key in level_keys:
            ax.set_xticks(t.x)
        else:
            ax.xaxis.set_major_locator(ticker.MaxNLocator(4))
        ax.set_xlabel(style.axis_label(key), fontsize=6)
    axes[0].set_ylabel(_label(output))
    return fig


def make_all(
    run_dir: str | Path,
    table: pd.DataFrame | None = None,
    curves: pd.DataFrame | None = None,
    design: Design | None = None,
) -> list[Path]:
    """Every sensitivity figure of a run directory; returns the files written.

    ``sobol_indices`` when the indices have ``ST``, ``morris`` when they have ``mu_star``,
    and ``response_OUTPUT`` for each output of the response curves, into
    ``run_dir/figures/``.

    Args:
        run_dir: the design run's directory.
        table: the indices; default its ``indices.csv``, or none where it has none (designs
            other than Saltelli and Morris).
        curves: the response curves; default its ``response.csv``.
        design: the run's design, whose factors say which axes are logarithmic and which
            are ticked at their levels; default the one its ``sweep.yaml`` records.

    Returns:
        The files written, PDF and PNG of each figure.
    """
    d = Path(run_dir)
    if table is None and (d / "indices.csv").exists():
        table = pd.read_csv(d / "indices.csv")
    curves = pd.read_csv(d / "response.csv") if curves is None else curves
    design = rundir.load_plan(d).design if design is None else design
    out = d / "figures"
    written: list[Path] = []
    if table is not None and "ST" in table:
        written += style.save(sobol_bars(table), out / "sobol_indices")
    if table is not None and "mu_star" in table:
        written += style.save(morris_scatter(table), out / "morris")
    logs = {f.key for f in design.factors if f.log}
    levels = {f.key for f in design.factors if f.levels}
    for output in dict.fromkeys(curves.output):
        written += style.save(
            response_curves(curves, output, logs, levels), out / f"response_{output}"
        )
    return written


def _duration_s(run_dir: Path) -> float:
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    return float(
        cfg["duration_s"] if cfg.get("duration_s") is not None else cfg["scenario"]["duration_s"]
    )


def output_values(run_dir: str | Path, outputs: list[str]) -> dict[str, np.ndarray]:
    """Output name -> (points, trials) per-trial values
    (``jaxnav.engine.indices.trial_matrix``) of a finished design run, its
    ``results.parquet`` read once.

    Args:
        run_dir: the finished design run's directory (``results.parquet``, ``sweep.yaml``
            and ``config.yaml``, whose duration [s] the per-trial values may need).
        outputs: names of ``indices.OUTPUTS``.

    Returns:
        Each output's (n_points, trials) values, rows in the design's point order.
    """
    out = Path(run_dir)
    results = pd.read_parquet(out / "results.parquet")
    n_points, duration = rundir.load_plan(out).design.n_points(), _duration_s(out)
    return {
        o: indices.trial_matrix(results, indices.OUTPUTS[o].per_trial, n_points, duration)
        for o in outputs
    }


def analyze_run(
    run_dir: str | Path,
    outputs: list[str] | None = None,
    figures: bool = True,
) -> pd.DataFrame | None:
    """Indices, response curves and figures of a finished design run in ``run_dir``; writes
    them there and returns the indices.

    Writes ``response.csv``; for a Saltelli or Morris design also ``indices.csv``,
    ``indices.md`` and ``indices.tex`` (S1 and ST, or mu* and sigma), and where the design
    has second-order indices (Saltelli) ``indices_s2.csv``; then, with ``figures``,
    ``make_all``'s figures.

    Args:
        run_dir: the finished design run's directory.
        outputs: the outputs to analyse, names of ``indices.OUTPUTS`` (an unknown one:
            ``ConfigError`` from ``indices.check_outputs``); default
            ``indices.DEFAULT_OUTPUTS``.
        figures: whether to draw the figures too.

    Returns:
        The indices (``indices.csv``), or None for a design without them (``lhs``,
        ``sobol``: response curves only).

    Raises:
        ConfigError: if the run is no design run (its ``sweep.yaml`` has no design), or if
            its design, sampled again, does not give the points that ran (another SALib or
            SciPy version).
    """
    out = Path(run_dir)
    plan = rundir.load_plan(out)
    if plan.design is None:
        raise ConfigError(f"analyze={out}: not a design run (its sweep.yaml has no design)")
    dsg = plan.design
    outputs = indices.check_outputs(outputs or indices.DEFAULT_OUTPUTS)
    points = plan.points()
    # The design sampled again must give the points that ran (else another SALib version).
    if dsg.points() != points:
        raise ConfigError(
            f"analyze={out}: the design sampled again differs from the points "
            f"that ran (another SALib or SciPy version?)"
        )
    values = output_values(out, outputs)
    table, second = (
        indices.indices(dsg, values) if dsg.kind in ("saltelli", "morris") else (None, None)
    )
    curves = indices.response(dsg, points, values)
    rundir.write_atomic(out / "response.csv", curves)
    if table is not None:
        rundir.write_atomic(out / "indices.csv", table)
        rundir.write_atomic(
            out / "indices.md", table.to_markdown(index=False, floatfmt=".3g") + "\n"
        )
        shown = [
            "output",
            "parameter",
            *(["S1", "ST"] if dsg.kind == "saltelli" else ["mu_star", "sigma"]),
        ]
        rundir.write_atomic(out / "indices.tex", tables.to_latex(table, shown, floatfmt=".3f"))
    if second is not None:
        rundir.write_atomic(out / "indices_s2.csv", second)
    if figures:
        make_all(out, table, curves, dsg)
    return table


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.sensitivity RUN_DIR``: draw the figures of an analysed design run
    from its ``indices.csv`` and ``response.csv`` (``make_all``), and say how many files it
    wrote. A directory without a finished sweep ends the command with exit status 2.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).
    """
    parser = cli.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("run_dir", help="a finished run of python -m jaxnav.sensitivity")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    with cli.cli_errors(__spec__.name):
        out = cli.run_dir(args.run_dir)
        written = make_all(out)
    print(f"{len(written)} files in {out / 'figures'}")


if __name__ == "__main__":
    main()
