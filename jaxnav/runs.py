"""``python -m jaxnav.runs``: find run directories again, and compare two.

``list [ROOT] [KEY=VALUE ...]`` prints the run directories under ROOT (default ``outputs``,
where every command writes), one line each: the directory, its date, the command that wrote
it, its grid axes, its trials, its headline numbers and whether it finished. Filters keep
the runs with that value at one grid point at least: ``scenario=exp3 noise=calibrated``
(a group choice, as on the command line), ``noise.latency_s=0.2`` (a key), ``command=tune``.

``compare A B`` prints the config keys whose values differ, then the two summaries side by
side, grid point by grid point (matched by their swept values), with B - A; where both are
sweeps of the same seed, the paired differences on the trials they share (common random
numbers: trial k is the same draw in both): the success difference with the exact McNemar
test and the mean tracking-RMS difference with its 95% t interval.

No tracker is needed: everything is read from the run directories
(``jaxnav.engine.catalog``).
"""

from __future__ import annotations

import datetime
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from jaxnav import cli
from jaxnav.engine import catalog, columns, config, rundir, stats
from jaxnav.engine.config import ConfigError

# A sweep summary's columns ``compare`` shows (and, with ``--all``, every one).
COMPARED = (
    "n",
    "success_rate",
    "success_lo",
    "success_hi",
    *(f"{e.stem}_{q}{e.unit}" for e in columns.PRIMITIVE_ERRORS for q in ("mean", "median", "p95")),
    "t_acquire_median_s",
    "t_goal_median_s",
    "n_excluded",
)


def _number(v) -> str:
    """A value as a table shows it: numbers to 4 significant digits, a missing one empty."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    return str(v)


def _span(v) -> str:
    """A headline value: a number, or a grid's range ``lo-hi``."""
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, float | int) for x in v):
        return f"{_number(v[0])}-{_number(v[1])}"
    if isinstance(v, list):
        return "; ".join(str(x) for x in v)
    if isinstance(v, dict):
        return ", ".join(f"{k}: {x}" for k, x in v.items())
    return _number(v)


def grid_text(run: catalog.Run) -> str:
    """A run's grid as one phrase: ``scenario(2) x noise(3)``, ``sobol: 3 factors, 256
    points``, ``one point``; a tool's: ``-``.

    Args:
        run: the run.
    """
    if run.command not in ("sweep", "sensitivity"):
        return "-"
    meta = rundir.read_meta(run.path)
    if "design" in meta["grid"]:
        kind = meta["grid"]["design"].get("kind", "design")
        return f"{kind}: {len(run.axes)} factors, {len(run.points)} points"
    if not run.axes:
        return "one point"
    return " x ".join(f"{k}({len(v)})" for k, v in run.axes.items())


def headline_text(run: catalog.Run) -> str:
    """A run's headline numbers in a phrase (a sweep's success rate and median tracking
    RMS, a tool's verdict or summary).

    Args:
        run: the run.
    """
    h = run.headline
    if run.command == "sweep":
        parts = []
        if "success_rate" in h:
            parts.append(f"success {_span(h['success_rate'])}")
        if "tracking_rms_median_m" in h:
            parts.append(f"tracking median {_span(h['tracking_rms_median_m'])} m")
        return ", ".join(parts)
    if "summary" in h:  # a calibration's lines: the fitted model's, first
        lines = [str(x) for x in h["summary"]]
        return next((x for x in lines if x.startswith("calibrated:")), "; ".join(lines))
    for key in ("verdict", "largest"):
        if key in h:
            return _span(h[key])
    return ""


def _date(text: str | None) -> str:
    if not text:
        return ""
    try:
        return datetime.datetime.fromisoformat(str(text)).strftime("%Y-%m-%d %H:%M")
    except ValueError:
        return str(text)


def list_table(root: str | Path, filters: list[str]) -> pd.DataFrame:
    """The run directories under ``root`` that pass every filter, one row each.

    Args:
        root: where to look (``jaxnav.engine.catalog.find``).
        filters: ``key=value`` each (``jaxnav.engine.catalog.matches``).

    Returns:
        Columns ``dir`` (relative to ``root``), ``date``, ``command``, ``grid``,
        ``trials`` (in all), ``headline`` and ``finished``, oldest first.

    Raises:
        ConfigError: for a root that is no directory or a filter that is not ``key=value``.
    """
    root = Path(root)
    rows = []
    for path in catalog.find(root):
        run = catalog.read(path)
        if not catalog.matches(run, filters):
            continue
        rows.append(
            {
                "dir": str(path.relative_to(root)) if path != root else str(path),
                "date": _date(run.date),
                "command": run.command,
                "grid": grid_text(run),
                "trials": _number(run.n_trials) if run.n_trials is not None else "",
                "headline": headline_text(run),
                "finished": "yes" if run.finished else "no",
            }
        )
    table = pd.DataFrame(
        rows, columns=["dir", "date", "command", "grid", "trials", "headline", "finished"]
    )
    return table.sort_values(["date", "dir"], kind="stable").reset_index(drop=True)


def differing_keys(a: catalog.Run, b: catalog.Run) -> pd.DataFrame:
    """The config keys whose values differ between ``a`` and ``b`` (their ``config.yaml``,
    a sweep's first grid point's; not the tracker's, which say how a run was kept), then
    their grid axes where those differ.

    Args:
        a: the first run.
        b: the second.

    Returns:
        Columns ``key``, ``A``, ``B`` (a value missing in one: empty).
    """
    rows = [
        {"key": k, "A": catalog.text(a.config.get(k, "")), "B": catalog.text(b.config.get(k, ""))}
        for k in config.differing(a.config, b.config, config.RUN_GROUPS)
    ]
    for k in sorted(set(a.axes) | set(b.axes)):
        if a.axes.get(k) != b.axes.get(k):
            rows.append(
                {
                    "key": f"axis {k}",
                    "A": ",".join(a.axes.get(k, [])),
                    "B": ",".join(b.axes.get(k, [])),
                }
            )
    return pd.DataFrame(rows, columns=["key", "A", "B"])


def side_by_side(a: catalog.Run, b: catalog.Run, every: bool = False) -> pd.DataFrame:
    """The two runs' summaries, row matched to row, each compared value on its own line.

    Rows are matched on the key columns both summaries have (``Run.summary_keys``: a
    sweep's swept values, a tuner's candidate, a learner's scenario and law), else by
    position (a sweep's grid point).

    Args:
        a: the first run.
        b: the second run.
        every: every numeric column; False: a sweep's ``COMPARED`` ones that have values
            (a tool's table: all of its numeric columns).

    Returns:
        The key columns, ``value``, ``A``, ``B`` and ``B - A`` (formatted strings).

    Raises:
        ConfigError: if either run has no summary yet.
    """
    ta, tb = a.summary(), b.summary()
    for run, t in ((a, ta), (b, tb)):
        if t is None:
            raise ConfigError(
                f"{run.path}: no {catalog.SUMMARY_FILE[run.command]} yet (not finished); "
                f"finish it first"
            )
    assert ta is not None and tb is not None
    keys = [k for k in a.summary_keys(ta) if k in b.summary_keys(tb)]
    if not keys:
        ta, tb = ta.assign(row=range(len(ta))), tb.assign(row=range(len(tb)))
        keys = ["row"]
    ta, tb = ta.astype({k: str for k in keys}), tb.astype({k: str for k in keys})
    merged = ta.merge(tb, on=keys, how="outer", suffixes=(" A", " B"), sort=False)
    numeric = [
        c
        for c in ta.columns
        if c in tb.columns and c not in keys and pd.api.types.is_numeric_dtype(ta[c])
    ]
    if not every and a.command == "sweep":
        numeric = [c for c in numeric if c in COMPARED or c.startswith("rms_")]
    numeric = [c for c in numeric if merged[[f"{c} A", f"{c} B"]].notna().any().any()]
    rows = []
    for _, r in merged.iterrows():
        for c in numeric:
            va, vb = r[f"{c} A"], r[f"{c} B"]
            diff = float(vb) - float(va) if pd.notna(va) and pd.notna(vb) else np.nan
            rows.append(
                {
                    **{k: r[k] for k in keys},
                    "value": c,
                    "A": _number(va),
                    "B": _number(vb),
                    "B - A": _number(diff),
                }
            )
    return pd.DataFrame(rows, columns=[*keys, "value", "A", "B", "B - A"])


def paired(a: catalog.Run, b: catalog.Run) -> tuple[pd.DataFrame | None, str]:
    """The paired differences of two finished sweeps on the trials they share (same seed:
    trial k is the same draw in both), grid point by grid point (matched by the swept
    values both have, else by position): ``jaxnav.engine.stats.paired_tests``.

    Args:
        a: the first run.
        b: the second.

    Returns:
        (table, why): the table (the key columns, ``pairs``, ``success B - A``, ``wins``,
        ``losses``, ``McNemar p``, ``tracking_rms B - A [m]``, its 95% interval, ``t-test
        p``) and an empty string; or None and the reason there is none.
    """
    if a.command != "sweep" or b.command != "sweep":
        return None, "paired differences are for two sweeps"
    if not (a.finished and b.finished):
        return None, "paired differences need both sweeps finished (results.parquet)"
    if a.seed != b.seed:
        return None, (
            f"not paired: the seeds differ (A seed={a.seed}, B seed={b.seed}), so trial k is "
            f"another draw in each; run B with seed={a.seed} for common random numbers"
        )
    ra = pd.read_parquet(a.path / "results.parquet")
    rb = pd.read_parquet(b.path / "results.parquet")
    keys = [k for k in a.axes if k in b.axes]
    groups_a = dict(list(ra.groupby(keys or ["grid_point"], sort=False)))
    groups_b = dict(list(rb.groupby(keys or ["grid_point"], sort=False)))
    rows = []
    for key, ga in groups_a.items():
        gb = groups_b.get(key)
        if gb is None:
            continue
        both = ga.merge(gb, on="trial", suffixes=("_a", "_b"))
        cols = ["success", "tracking_rms_m", "diverged", "out_of_bounds"]
        sa = both[[f"{c}_a" for c in cols]].set_axis(cols, axis=1)
        sb = both[[f"{c}_b" for c in cols]].set_axis(cols, axis=1)
        t = stats.paired_tests(sa, sb)
        key = key if isinstance(key, tuple) else (key,)
        rows.append(
            {
                **dict(zip(keys or ["grid_point"], key, strict=True)),
                "pairs": len(both),
                "success B - A": _number(t["success_diff"]),
                "wins": t["wins"],
                "losses": t["losses"],
                "McNemar p": _number(t["mcnemar_p"]),
                "tracking_rms B - A [m]": _number(t["tracking_diff_mean_m"]),
                "95% interval [m]": (
                    f"[{_number(t['tracking_diff_lo_m'])}, {_number(t['tracking_diff_hi_m'])}]"
                    if np.isfinite(t["tracking_diff_lo_m"])
                    else ""
                ),
                "t-test p": _number(t["tracking_p"]),
            }
        )
    if not rows:
        return None, "not paired: the two sweeps share no grid point"
    return pd.DataFrame(rows), ""


def compare_text(dir_a: str | Path, dir_b: str | Path, every: bool = False) -> str:
    """What ``compare A B`` prints: the two runs, the keys that differ, the summaries side
    by side and the paired differences.

    Args:
        dir_a: the first run directory (A).
        dir_b: the second (B).
        every: every numeric summary column (``side_by_side``).

    Raises:
        ConfigError: for a directory that is no run, or a run without its summary yet.
    """
    a, b = catalog.read(dir_a), catalog.read(dir_b)

    def about(tag, run):
        done = "finished" if run.finished else "not finished"
        return f"{tag}: {run.path} ({run.command}, {_date(run.date)}, {done})"

    diff = differing_keys(a, b)
    parts = [
        f"- {about('A', a)}",
        f"- {about('B', b)}",
        "",
        "config keys that differ:" if len(diff) else "no config key differs",
    ]
    if len(diff):
        parts += ["", diff.to_markdown(index=False)]
    parts += ["", "summaries:", "", side_by_side(a, b, every).to_markdown(index=False)]
    table, why = paired(a, b)
    parts.append("")
    if table is None:
        parts.append(why)
    else:
        parts += [
            f"paired differences on the same trials (seed={a.seed}; trial k is the same draw "
            f"in both):",
            "",
            table.to_markdown(index=False),
        ]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> None:
    """``python -m jaxnav.runs list [ROOT] [KEY=VALUE ...]`` or ``compare A B [--all]``
    (see the module's docstring); bad input is one line and exit status 2
    (``jaxnav.cli.cli_errors``).

    Args:
        argv: the command line after the program's name; None: ``sys.argv[1:]``.
    """
    head, _, _ = __doc__.partition("\n\n")
    parser = cli.ArgumentParser(prog="python -m jaxnav.runs", description=head.replace("``", ""))
    sub = parser.add_subparsers(dest="what", required=True)
    ls = sub.add_parser("list", help="the run directories under ROOT, filtered")
    ls.add_argument(
        "args",
        nargs="*",
        metavar="[ROOT] [KEY=VALUE]",
        help="where to look (default: outputs), then filters (scenario=exp3 command=tune)",
    )
    cmp = sub.add_parser("compare", help="two run directories: their keys and summaries")
    cmp.add_argument("a", type=Path, help="the first run directory (A)")
    cmp.add_argument("b", type=Path, help="the second run directory (B)")
    cmp.add_argument("--all", action="store_true", help="every numeric summary column")
    argv = sys.argv[1:] if argv is None else argv
    if odd := [a for a in argv if a.startswith("-") and a not in ("-h", "--help", "--all")]:
        parser.error(f"unrecognized arguments: {' '.join(odd)}")  # before a subcommand's error
    args = parser.parse_args(argv)
    with cli.cli_errors("jaxnav.runs"):
        if args.what == "compare":
            print(compare_text(args.a, args.b, args.all))
            return
        given = list(args.args)
        root = given.pop(0) if given and "=" not in given[0] else str(rundir.OUTPUTS)
        table = list_table(root, given)
        if table.empty:
            print(f"no run directories under {root}" + (" that match" if given else ""))
            return
        with pd.option_context("display.width", 250, "display.max_colwidth", 60):
            print(table.to_string(index=False))


if __name__ == "__main__":
    main()
