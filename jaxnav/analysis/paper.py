"""The paper's Tables 1-8 against the simulated distributions of a sweep's trials.

``python -m analysis.paper [RUN_DIR] [--trials N]``

With RUN_DIR, reads its ``results.parquet`` (a sweep over ``scenario``, and usually
``noise``: ``python -m jaxnav.sweep sweep=paper``). Without, runs that sweep first
(``sweep=paper trials=N``, N = 200 by default) into ``outputs/paper/DATE/TIME``. Writes
``paper_comparison.md`` and ``paper_comparison.tex`` (a booktabs table) into the run directory.

One row per experiment and reported quantity: the tracking RMS error (the paper's Tables 2, 4,
6, 8: five trials each, in mm; the paper's mean and range) and each formation error (Tables 1,
3, 5, 7: beta3-5 in rad, d2-5 in m, one trial each). Beside it, for each simulated condition
(each noise level, or each combination of the swept parameters other than ``scenario``): the
distribution over trials, as median and interquartile range [q25, q75], and the paper's
value's percentile rank within it, like with like: a formation error (one trial) among the
simulated trials, the tracking mean of five trials among the means of five simulated trials
(``jaxnav.engine.stats.mean_rank``); and which values lie outside the central 90 %
(``jaxnav.engine.stats.INSIDE``). Both are defined once, in the results contract
(``docs/sweeps.md``). Diverged and out-of-bounds trials are left out of the distributions,
and counted; so, for tracking, are trials that never acquired the feature (no tracking RMS).

The paper's values come only from ``paper_values.yaml``.
"""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from jaxnav import cli
from jaxnav.analysis import figures
from jaxnav.analysis.tables import escape
from jaxnav.engine import rundir, runner, stats
from jaxnav.engine.config import ConfigError

PAPER_VALUES = Path(__file__).with_name("paper_values.yaml")
EXPERIMENTS = ("exp1", "exp2", "exp3", "exp4")
FORMATION = ("beta3_rad", "beta4_rad", "beta5_rad", "d2_m", "d3_m", "d4_m", "d5_m")
NOT_CONDITIONS = ("scenario", "grid_point")  # result columns before `trial` that are no axis
DEFAULT_TRIALS = 200
# Where the rank and "inside" are defined, for readers of the written tables.
DEFINITION = 'docs/sweeps.md, "Percentile ranks and inside"'


@dataclasses.dataclass(frozen=True)
class Quantity:
    """One reported quantity: its results column and how the paper reports it."""

    name: str  # as in the tables: "tracking RMS", "beta3", "d2"
    metric: str  # results.parquet column
    unit: str  # the paper's unit
    scale: float  # results unit -> the paper's unit
    fmt: str  # number format in the tables
    tex: str  # LaTeX label


TRACKING = Quantity("tracking RMS", "tracking_rms_m", "mm", 1e3, ".1f", "Tracking RMS (mm)")
TEX_SYMBOL = {"beta": r"\beta", "d": "d"}
QUANTITIES = (
    TRACKING,
    *(
        Quantity(
            name,
            f"rms_{name}_{unit}",
            unit,
            1.0,
            ".4f",
            f"${TEX_SYMBOL[name[:-1]]}_{name[-1]}$ ({unit})",
        )
        for name, unit in (k.split("_") for k in FORMATION)
    ),
)


def paper_values() -> dict:
    """``paper_values.yaml``, checked for shape: per experiment, five tracking values and the
    seven formation errors.

    Returns:
        Experiment (``exp1``..``exp4``) -> its values: ``tracking_rms_mm`` (the five
        trials' tracking RMS [mm]), ``formation`` (``beta3_rad``..``d5_m``), the tables they
        come from (``tracking_table``, ``formation_table``), and the experiment's
        ``feature`` and ``section``.

    Raises:
        ValueError: if an experiment has not five tracking values, or not exactly the seven
            formation errors of ``FORMATION``.
    """
    values = yaml.safe_load(PAPER_VALUES.read_text())
    for exp in EXPERIMENTS:
        ref = values[exp]
        if len(ref["tracking_rms_mm"]) != 5 or set(ref["formation"]) != set(FORMATION):
            raise ValueError(
                f"{PAPER_VALUES}: {exp} needs five tracking values and the "
                f"formation errors {', '.join(FORMATION)}"
            )
    return values


def paper_table() -> pd.DataFrame:
    """The paper's side: one row per experiment and quantity (tracking first, then the
    formation errors in the paper's order). ``paper`` is the value to compare (the mean of the
    five trials for tracking), ``paper_min`` / ``paper_max`` the range (tracking only)."""
    rows = []
    for exp, ref in paper_values().items():
        track = np.asarray(ref["tracking_rms_mm"], float)
        rows.append(
            {
                "experiment": exp,
                "quantity": TRACKING.name,
                "unit": TRACKING.unit,
                "table": int(ref["tracking_table"]),
                "paper_trials": len(track),
                "paper": float(track.mean()),
                "paper_min": float(track.min()),
                "paper_max": float(track.max()),
            }
        )
        for q, k in zip(QUANTITIES[1:], FORMATION, strict=True):
            rows.append(
                {
                    "experiment": exp,
                    "quantity": q.name,
                    "unit": q.unit,
                    "table": int(ref["formation_table"]),
                    "paper_trials": 1,
                    "paper": float(ref["formation"][k]),
                    "paper_min": np.nan,
                    "paper_max": np.nan,
                }
            )
    return pd.DataFrame(rows)


def condition_columns(results: pd.DataFrame) -> list[str]:
    """The swept parameters other than ``scenario``: the columns before ``trial``.

    Args:
        results: a sweep's ``results.parquet``; without a ``trial`` column, its ``noise``
            column if it has one.

    Returns:
        The condition columns, in order, without ``scenario`` and ``grid_point``.
    """
    cols = list(results.columns)
    swept = cols[: cols.index("trial")] if "trial" in cols else [c for c in cols if c == "noise"]
    return [c for c in swept if c not in NOT_CONDITIONS]


def _show(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def conditions(results: pd.DataFrame) -> list[tuple[str, pd.Series | np.ndarray]]:
    """(label, row mask) per simulated condition, in order of appearance, e.g.
    ("noise=none", ...); one ("jaxnav", all rows) when nothing but the scenario was swept.

    Args:
        results: a sweep's ``results.parquet``; its conditions are the combinations of
            ``condition_columns`` that occur (NaN a value of its own).

    Returns:
        ``(label, mask)`` per condition: the label ``KEY=VALUE, ...``, the mask a boolean
        array over ``results``' rows (a ``pd.Series`` on its index for the single
        ``"jaxnav"`` condition).
    """
    cols = condition_columns(results)
    if not cols:
        return [("jaxnav", pd.Series(True, index=results.index))]
    out = []
    for key, g in results.groupby(cols, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        label = ", ".join(f"{c}={_show(v)}" for c, v in zip(cols, key, strict=True))
        out.append((label, results.index.isin(g.index)))
    return out


def distributions(results: pd.DataFrame) -> pd.DataFrame:
    """Long table: one row per experiment, quantity and condition, with the trial counts, the
    simulated median and quartiles (in the paper's unit), the paper value's rank among
    simulated values of as many trials as it has (``paper_trials``: the tracking mean among
    means of five, a formation error among single trials) and whether it is inside.

    Diverged and out-of-bounds trials are left out of every distribution, and trials
    without a finite value (``n_missing``) out of that quantity's.

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).

    Returns:
        Columns ``experiment``, ``quantity``, ``condition``, ``n_trials``, ``n_diverged``,
        ``n_out_of_bounds``, ``n_excluded``, ``n_missing``, ``n`` (values in the
        distribution), ``median``, ``q25``, ``q75`` (NaN without values), ``percentile``
        (``stats.mean_rank``; NaN with fewer values than ``paper_trials``) and ``inside``
        (``stats.inside``).

    Raises:
        ConfigError: if ``results`` has no ``scenario`` column.
    """
    if "scenario" not in results:
        raise ConfigError(
            "the run has no scenario column; compare the output of e.g. "
            "`python -m jaxnav.sweep sweep=paper`"
        )
    paper = paper_table()
    bad_all = results["diverged"].astype(bool) | results["out_of_bounds"].astype(bool)
    rows = []
    for label, mask in conditions(results):
        for exp in EXPERIMENTS:
            g = results[mask & (results["scenario"] == exp)]
            bad = bad_all[g.index]
            counts = {
                "n_trials": len(g),
                "n_diverged": int(g["diverged"].astype(bool).sum()),
                "n_out_of_bounds": int(g["out_of_bounds"].astype(bool).sum()),
                "n_excluded": int(bad.sum()),
            }
            for q in QUANTITIES:
                ref = paper[(paper.experiment == exp) & (paper.quantity == q.name)].iloc[0]
                v = g.loc[~bad, q.metric].to_numpy(float) * q.scale
                finite = np.isfinite(v)
                v = v[finite]
                q25, med, q75 = (
                    np.percentile(v, [25, 50, 75]) if len(v) else (np.nan, np.nan, np.nan)
                )
                # Like with like: the paper's mean of five tracking trials among simulated
                # means of five, a formation error (one trial) among single trials.
                rank = stats.mean_rank(v, ref["paper"], int(ref["paper_trials"]))
                rows.append(
                    {
                        "experiment": exp,
                        "quantity": q.name,
                        "condition": label,
                        **counts,
                        "n_missing": int((~finite).sum()),
                        "n": len(v),
                        "median": float(med),
                        "q25": float(q25),
                        "q75": float(q75),
                        "percentile": rank,
                        "inside": bool(stats.inside(rank)),
                    }
                )
    return pd.DataFrame(rows)


STATS = ("n", "median", "q25", "q75", "percentile", "inside")


def comparison(results: pd.DataFrame) -> pd.DataFrame:
    """Wide table: one row per experiment and quantity (4 x 8), the paper's columns, then per
    condition ``"{condition} n"``, ``... median``, ``... q25``, ``... q75``,
    ``... percentile``, ``... inside``.

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).

    Returns:
        ``paper_table()`` with each condition's columns of ``distributions`` joined on.
    """
    long = distributions(results)
    table = paper_table()
    for label in long["condition"].unique():
        part = long[long.condition == label].set_index(["experiment", "quantity"])[list(STATS)]
        part.columns = [f"{label} {s}" for s in STATS]
        table = table.join(part, on=["experiment", "quantity"])
    return table


def exclusions(results: pd.DataFrame) -> pd.DataFrame:
    """Per experiment and condition: trials, how many diverged or left the mat (excluded from
    every distribution) and how many never acquired the feature (no tracking RMS).

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).

    Returns:
        Columns ``experiment``, ``condition``, ``n_trials``, ``n_diverged``,
        ``n_out_of_bounds``, ``n_excluded`` and ``n_no_tracking`` (excluded trials not
        counted).
    """
    long = distributions(results)
    track = long[long.quantity == TRACKING.name]
    return (
        track[
            [
                "experiment",
                "condition",
                "n_trials",
                "n_diverged",
                "n_out_of_bounds",
                "n_excluded",
                "n_missing",
            ]
        ]
        .rename(columns={"n_missing": "n_no_tracking"})
        .reset_index(drop=True)
    )


def placement(results: pd.DataFrame) -> pd.DataFrame:
    """Where each paper value falls: the long table's ``experiment``, ``quantity``,
    ``condition`` and ``percentile``, with ``side``: "inside" ``stats.INSIDE``, "above" or
    "below" it, or "none" (no simulated values to rank it among).

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).

    Returns:
        One row per experiment, quantity and condition, in ``distributions``' order.
    """
    long = distributions(results)
    lo, hi = stats.INSIDE
    rank = long["percentile"]
    side = np.select(
        [long["inside"], rank < lo, rank > hi], ["inside", "below", "above"], default="none"
    )
    return long[["experiment", "quantity", "condition", "percentile"]].assign(side=side)


SIDES = {"above": "Above", "below": "Below", "none": "Without simulated values"}


def where_values_fall(results: pd.DataFrame) -> str:
    """Markdown, one item per condition: how many of the paper's values are inside, the
    quantities outside in every experiment, and every value that is not inside, above or
    below, by quantity and experiment, with its rank.

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).

    Returns:
        The Markdown list, one line per condition (no trailing newline).
    """
    lo, hi = stats.INSIDE
    items = []
    for label, g in placement(results).groupby("condition", sort=False):
        inside = g.side == "inside"
        parts = [f"**{label}**: {int(inside.sum())} of {len(g)} inside [{lo:g}, {hi:g}]"]
        everywhere = [q.name for q in QUANTITIES if not inside[g.quantity == q.name].any()]
        if everywhere:
            parts.append(f"Outside in every experiment: {', '.join(everywhere)}")
        for side, words in SIDES.items():
            if (g.side == side).any():
                parts.append(f"{words}: {_named(g[g.side == side])}")
        items.append("- " + ". ".join(parts) + ".")
    return "\n".join(items)


def _named(place: pd.DataFrame) -> str:
    """``placement`` rows as "tracking RMS (exp1 99.3, exp4 95.8); d4 (exp1 0)", quantities
    in the tables' order."""
    order = {q.name: i for i, q in enumerate(QUANTITIES)}
    by_quantity = sorted(place.groupby("quantity"), key=lambda qg: order[qg[0]])
    return "; ".join(
        f"{q} ({', '.join(f'{r.experiment} {_pct(r.percentile, 1)}' for r in g.itertuples())})"
        for q, g in by_quantity
    )


# --- writing --------------------------------------------------------------------------------


def _num(v: float, fmt: str) -> str:
    return "--" if pd.isna(v) else format(v, fmt)


def _pct(p: float, digits: int = 0) -> str:
    """Percentile rank to ``digits`` decimals, without rounding a rank strictly between 0
    and 100 to either: a value among the simulated ones is not shown as beyond them all."""
    if pd.isna(p):
        return "--"
    step = 10.0**-digits
    if 0 < p < step:
        return f"<{step:g}"
    if 100 - step < p < 100:
        return f">{100 - step:g}"
    if p in (0, 100):
        return f"{p:.0f}"
    return f"{p:.{digits}f}"


def _paper_cell(r, fmt: str, dash: str) -> str:
    if pd.isna(r["paper_min"]):
        return format(r["paper"], fmt)
    return f"{r['paper']:{fmt}} ({r['paper_min']:{fmt}}{dash}{r['paper_max']:{fmt}})"


def _sim_cell(r, label: str, fmt: str) -> str:
    med = r[f"{label} median"]
    if pd.isna(med):
        return "--"
    return f"{med:{fmt}} [{r[f'{label} q25']:{fmt}}, {r[f'{label} q75']:{fmt}}]"


def _fmt(quantity: str) -> str:
    return next(q for q in QUANTITIES if q.name == quantity).fmt


def _labels(table: pd.DataFrame) -> list[str]:
    return [c.removesuffix(" median") for c in table.columns if c.endswith(" median")]


def _excluded_sentence(excl: pd.DataFrame) -> str:
    k, n = int(excl.n_excluded.sum()), int(excl.n_trials.sum())
    return (
        f"{k} of {n} simulated trials excluded as diverged or out of bounds "
        f"(diverged: {int(excl.n_diverged.sum())}, out of bounds: "
        f"{int(excl.n_out_of_bounds.sum())})"
    )


def markdown(results: pd.DataFrame, source: str = "") -> str:
    """The comparison as a Markdown document.

    Its parts: a legend, the experiments, the wide table (``comparison``), where the
    paper's values fall (``where_values_fall``) and the excluded trials (``exclusions``).

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).
        source: the simulated run (its directory), named in the document's first line
            after ``simulated run:``; empty: not named.

    Returns:
        The document, ending in a newline.
    """
    table, excl = comparison(results), exclusions(results)
    labels = _labels(table)
    rows = []
    for _, r in table.iterrows():
        fmt = _fmt(r["quantity"])
        row = {
            "experiment": r["experiment"],
            "quantity": f"{r['quantity']} ({r['unit']})",
            "table": r["table"],
            "paper": _paper_cell(r, fmt, "-"),
        }
        for label in labels:
            row[f"{label}: n"] = int(r[f"{label} n"])
            row[f"{label}: median [q25, q75]"] = _sim_cell(r, label, fmt)
            row[f"{label}: paper's pct"] = _pct(r[f"{label} percentile"])
        rows.append(row)
    excl_md = excl.rename(
        columns={
            "n_trials": "trials",
            "n_diverged": "diverged",
            "n_out_of_bounds": "out of bounds",
            "n_excluded": "excluded",
            "n_no_tracking": "never acquired (no tracking RMS)",
        }
    )
    refs = paper_values()
    return "\n".join(
        [
            "# jaxnav beside the paper's Tables 1-8",
            "",
            "McDonald, Kitts & Neumann, IEEE Access 2019, Section IV"
            + (f"; simulated run: `{source}`" if source else "")
            + ".",
            "",
            "- **paper**: tracking RMS (Tables 2, 4, 6, 8) is the mean of five real trials "
            "(range in parentheses), in mm; each formation error (Tables 1, 3, 5, 7: beta_i in "
            "rad, d_i in m) is from one trial.",
            "- **median [q25, q75]**: the simulated distribution over trials, by condition.",
            "- **paper's pct**: the percentile rank of the paper's value, like with like: a "
            "formation error among the simulated trials, the tracking mean of five trials among "
            "the means of five simulated trials; the percentage below it (ties count half). 0 "
            "or 100: beyond every simulated value. Inside: a rank in "
            f"[{stats.INSIDE[0]:g}, {stats.INSIDE[1]:g}]. Definitions: {DEFINITION}.",
            "- **n**: trials in the distribution.",
            "",
            "Experiments: "
            + "; ".join(
                f"{e} = {refs[e]['feature']} (Section {refs[e]['section']})" for e in EXPERIMENTS
            )
            + ".",
            "",
            pd.DataFrame(rows).to_markdown(index=False, disable_numparse=True),
            "",
            "## Where the paper's values fall",
            "",
            where_values_fall(results),
            "",
            "## Excluded trials",
            "",
            _excluded_sentence(excl) + ". Excluded trials are left out of every distribution "
            "above; trials that never acquired the feature have no tracking RMS and are left out "
            "of the tracking rows only.",
            "",
            excl_md.to_markdown(index=False),
            "",
        ]
    )


def latex(results: pd.DataFrame, source: str = "") -> str:
    """The comparison as a LaTeX ``table*`` (both columns of a two-column page, as in the
    paper's journal) around a booktabs ``tabular``; needs ``\\usepackage{booktabs}``.

    One row per experiment and quantity, the paper's value and, per condition, the median
    [interquartile range] and the paper value's percentile rank; the caption counts the
    excluded trials.

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).
        source: the simulated run (its directory), named in the leading ``%`` comment
            (``from SOURCE``); empty: not named.

    Returns:
        The LaTeX text, ending in a newline; its label is ``tab:paper-comparison``.
    """
    table, excl = comparison(results), exclusions(results)
    labels = _labels(table)
    refs = paper_values()
    ncol = 4 + 2 * len(labels)
    lines = [
        "% Generated by python -m analysis.paper"
        + (f" from {source}" if source else "")
        + "; needs \\usepackage{booktabs}.",
        r"\begin{table*}[tbp]",
        r"\centering",
        r"\footnotesize",
        r"\setlength{\tabcolsep}{4pt}",
        r"\caption{Errors reported by McDonald, Kitts and Neumann (2019) beside their "
        r"simulated distributions. Paper: tracking RMS is the mean (range) of five trials "
        r"(Tables 2, 4, 6, 8); each formation error is from one trial (Tables 1, 3, 5, 7). "
        r"Simulated: median [interquartile range] over trials; pct.: percentile rank of the "
        r"paper's value among simulated values of as many trials (for tracking, its mean of "
        r"five among simulated means of five). "
        + escape(_excluded_sentence(excl))
        + r"; tracking rows also leave out the "
        + str(int(excl.n_no_tracking.sum()))
        + r" trial(s) that never acquired the feature. "
        r"Experiments: "
        + "; ".join(f"{e[-1]}, {escape(refs[e]['feature'])}" for e in EXPERIMENTS)
        + ".}",
        r"\label{tab:paper-comparison}",
        r"\begin{tabular}{llcr" + "rr" * len(labels) + "}",
        r"\toprule",
        " & & & & "
        + " & ".join(rf"\multicolumn{{2}}{{c}}{{{escape(lab)}}}" for lab in labels)
        + r" \\",
        " ".join(rf"\cmidrule(lr){{{5 + 2 * i}-{6 + 2 * i}}}" for i in range(len(labels))),
        "Exp. & Quantity & Table & Paper & "
        + " & ".join(["Median [IQR] & Pct."] * len(labels))
        + r" \\",
        r"\midrule",
    ]
    tex_label = {q.name: q.tex for q in QUANTITIES}
    for i, exp in enumerate(EXPERIMENTS):
        if i:
            lines.append(r"\midrule")
        for j, (_, r) in enumerate(table[table.experiment == exp].iterrows()):
            fmt = _fmt(r["quantity"])
            cells = [
                exp[-1] if j == 0 else "",
                tex_label[r["quantity"]],
                str(r["table"]),
                _paper_cell(r, fmt, "--"),
            ]
            for label in labels:
                pct = _pct(r[f"{label} percentile"]).replace("<", "$<$").replace(">", "$>$")
                cells += [_sim_cell(r, label, fmt), pct]
            assert len(cells) == ncol
            lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table*}", ""]
    return "\n".join(lines)


def write(results: pd.DataFrame, run_dir: str | Path) -> tuple[Path, Path]:
    """Write ``paper_comparison.md`` and ``paper_comparison.tex`` into ``run_dir``.

    Args:
        results: a sweep's ``results.parquet`` (one row per grid point and trial) with a
            ``scenario`` column (``load``).
        run_dir: the directory to write to (it must exist), also named in both files as
            their source.

    Returns:
        The two files written, ``(markdown, latex)``.
    """
    run_dir = Path(run_dir)
    md, tex = run_dir / "paper_comparison.md", run_dir / "paper_comparison.tex"
    md.write_text(markdown(results, str(run_dir)))
    tex.write_text(latex(results, str(run_dir)))
    return md, tex


def load(run_dir: str | Path) -> pd.DataFrame:
    """A run's results.parquet; a run that did not sweep ``scenario`` gets its scenario from
    its config.yaml.

    Args:
        run_dir: the sweep's output directory.

    Returns:
        The results, with a ``scenario`` column first where the run did not sweep it and
        its ``config.yaml`` exists (else without one: ``distributions`` then refuses it).

    Raises:
        ConfigError: if ``run_dir`` holds no ``results.parquet``.
    """
    run_dir = Path(run_dir)
    path = run_dir / "results.parquet"
    if not path.exists():
        raise ConfigError(f"{run_dir}: no results.parquet there; give a sweep's output directory")
    results = pd.read_parquet(path)
    cfg = run_dir / "config.yaml"
    if "scenario" not in results and cfg.exists():
        results.insert(0, "scenario", yaml.safe_load(cfg.read_text())["scenario"]["name"])
    return results


def run_paper_sweep(trials: int, out_dir: str | Path | None = None) -> tuple[pd.DataFrame, Path]:
    """Run ``sweep=paper trials=N`` into ``out_dir`` (default ``outputs/paper/DATE/TIME``) as
    ``python -m jaxnav.sweep`` does, figures included.

    It uses every CPU core (``runner.use_all_cpu_cores``) and shows its progress.

    Args:
        trials: trials per grid point, the ``N`` of ``trials=N`` (``main``'s default
            ``DEFAULT_TRIALS``).
        out_dir: the run directory; default ``outputs/paper/YYYY-MM-DD/HH-MM-SS`` under the
            working directory, at the time of the call.

    Returns:
        ``(results, out_dir)``: the sweep's results (as its ``results.parquet``) and where
        they are.
    """
    runner.use_all_cpu_cores()
    out = Path(
        out_dir or Path("outputs") / "paper" / datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
    )
    results, _ = runner.run_sweep(["sweep=paper", f"trials={trials}"], out_dir=out, progress=True)
    with rundir.logging_to(out):
        figures.after_run(out)
    return results, out


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.paper [RUN_DIR] [--trials N]``: write ``paper_comparison.md`` and
    ``paper_comparison.tex`` into RUN_DIR (or into a ``sweep=paper trials=N`` run made
    first, without it), print the Markdown and both paths. ``--trials`` with RUN_DIR, a
    ``--trials`` below 1, or a RUN_DIR without results end the command with exit status 2.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).
    """
    parser = cli.ArgumentParser(
        prog=f"python -m {__spec__.name}",
        description="The paper's Tables 1-8 beside a sweep's simulated distributions; writes "
        "paper_comparison.md and paper_comparison.tex into the run directory.",
    )
    parser.add_argument(
        "run_dir",
        nargs="?",
        type=Path,
        help="a sweep's output directory (default: run sweep=paper first)",
    )
    parser.add_argument(
        "--trials",
        type=int,
        help=f"trials per grid point of the sweep run without RUN_DIR (default {DEFAULT_TRIALS})",
    )
    args = parser.parse_args(argv)
    if args.run_dir is not None and args.trials is not None:
        parser.error("--trials applies only without RUN_DIR (when the sweep runs here)")
    if args.trials is not None and args.trials < 1:
        parser.error(f"--trials {args.trials}: not allowed; --trials must be >= 1")
    with cli.cli_errors(__spec__.name):
        if args.run_dir is not None:
            run_dir, results = args.run_dir, load(args.run_dir)
        else:
            results, run_dir = run_paper_sweep(args.trials or DEFAULT_TRIALS)
        md, tex = write(results, run_dir)
    print(md.read_text())
    print(md)
    print(tex)


if __name__ == "__main__":
    main()
