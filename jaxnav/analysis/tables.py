"""Any sweep summary as a LaTeX booktabs table.

``python -m analysis.tables SUMMARY_CSV [--columns a,b,c] [--out FILE.tex]``

A chosen column that has interval partners in the summary (``success_rate`` with
``success_lo`` / ``success_hi``, ``acquired_rate`` with ``acquired_lo`` / ``acquired_hi``,
``tracking_rms_mean_m`` with ``tracking_rms_mean_lo_m`` / ``tracking_rms_mean_hi_m``: the names
``jaxnav.stats`` writes) becomes one cell ``value [lo, hi]``. Without ``--columns`` every
column is shown, the partners folded into their values. The table is pandas'
``DataFrame.to_markdown`` in tabulate's ``latex_booktabs`` format, which escapes LaTeX's
special characters in headers and cells (pandas' own ``to_latex`` needs jinja2, which is not
a dependency here). The document needs ``\\usepackage{booktabs}``.
"""

from __future__ import annotations

import numbers
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from collections.abc import Iterable

MISSING = "--"  # a NaN cell (an en dash in LaTeX)
# The characters tabulate's latex_booktabs escapes, for text that bypasses it.
_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\^{}",
    "<": r"\ensuremath{<}",
    ">": r"\ensuremath{>}",
}


def escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped (as tabulate's latex formats do).

    Args:
        text: the text (anything else is turned into its ``str`` first).

    Returns:
        The text with each of ``\\ & % $ # _ { } ~ ^ < >`` replaced by its LaTeX form.
    """
    return "".join(_ESCAPES.get(ch, ch) for ch in str(text))


def interval_partners(column: str, columns: Iterable[str]) -> tuple[str, str] | None:
    """The (lo, hi) columns of ``column``'s interval among ``columns``, or None.

    ``x_rate`` pairs with ``x_lo``/``x_hi``; ``x_UNIT`` with ``x_lo_UNIT``/``x_hi_UNIT``;
    anything ``x`` with ``x_lo``/``x_hi``. The first of these pairs (in this order) of which
    both columns exist wins.

    Args:
        column: the column whose interval is looked for (``success_rate``,
            ``tracking_rms_mean_m``).
        columns: every column there is (a summary's ``columns``).

    Returns:
        The ``(lo, hi)`` column names, or None when ``columns`` lacks either of every pair.
    """
    columns = set(columns)
    candidates = []
    if column.endswith("_rate"):
        base = column.removesuffix("_rate")
        candidates.append((f"{base}_lo", f"{base}_hi"))
    stem, sep, unit = column.rpartition("_")
    if sep:
        candidates.append((f"{stem}_lo_{unit}", f"{stem}_hi_{unit}"))
    candidates.append((f"{column}_lo", f"{column}_hi"))
    for lo, hi in candidates:
        if lo in columns and hi in columns:
            return lo, hi
    return None


def default_columns(summary: pd.DataFrame) -> list[str]:
    """Every column, less those that are another column's interval bounds.

    Args:
        summary: the table (a sweep's ``summary.csv``).

    Returns:
        Its column names in order, without the ``lo`` / ``hi`` partners
        (``interval_partners``) of any of its columns.
    """
    partners = {p for c in summary.columns for p in (interval_partners(c, summary.columns) or ())}
    return [c for c in summary.columns if c not in partners]


def format_value(v: object, floatfmt: str = ".4g") -> str:
    """One cell: integers as integers, floats with ``floatfmt``, NaN as ``--``.

    Args:
        v: the cell's value, of any type: None and NaN become ``MISSING``, booleans
            ``True`` / ``False``, other numbers as above, anything else its ``str``.
        floatfmt: the ``format`` spec of a float (``".4g"``, ``".3f"``).

    Returns:
        The cell's text (not escaped for LaTeX).
    """
    if v is None or (
        isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_) and np.isnan(v)
    ):
        return MISSING
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return format(float(v), floatfmt)
    return str(v)


def format_interval(v: object, lo: object, hi: object, floatfmt: str = ".4g") -> str:
    """``value [lo, hi]``; just the value where the interval is missing.

    Args:
        v: the value, formatted as ``format_value`` does.
        lo: the interval's lower end; None or NaN: no interval.
        hi: the interval's upper end; None or NaN: no interval.
        floatfmt: the ``format`` spec of the floats.

    Returns:
        ``value [lo, hi]``; just ``value`` when either end is missing, and ``--`` when the
        value is.
    """
    cell = format_value(v, floatfmt)
    if cell == MISSING or pd.isna(lo) or pd.isna(hi):
        return cell
    return f"{cell} [{format_value(lo, floatfmt)}, {format_value(hi, floatfmt)}]"


def success_cell(row: pd.Series) -> str:
    """A summary row's success rate with its Wilson 95 % interval, in percent, one decimal:
    ``97.7% [96.6, 98.5]``.

    Args:
        row: one row of a sweep's ``summary.csv``, with ``success_rate``, ``success_lo`` and
            ``success_hi`` as fractions in [0, 1].

    Returns:
        The cell's text.
    """
    rate, lo, hi = (100 * row[k] for k in ("success_rate", "success_lo", "success_hi"))
    return f"{rate:.1f}% [{lo:.1f}, {hi:.1f}]"


def cells(
    summary: pd.DataFrame, columns: list[str] | None = None, floatfmt: str = ".4g"
) -> pd.DataFrame:
    """The table's cells as strings, one column per chosen column (intervals folded in).

    A ``floatfmt`` that is no format spec raises ``ValueError`` (from ``format``) at the
    first float.

    Args:
        summary: the table (a sweep's ``summary.csv``).
        columns: which columns, in order; default ``default_columns(summary)``. A column
            with interval partners (``interval_partners``) becomes ``value [lo, hi]`` cells.
        floatfmt: the ``format`` spec of floats.

    Returns:
        The cells (``format_value``, ``format_interval``), ``summary``'s index, the chosen
        columns' names.

    Raises:
        KeyError: if a chosen column is not in ``summary``; the message names the missing
            ones and the columns there are.
    """
    columns = default_columns(summary) if columns is None else list(columns)
    unknown = [c for c in columns if c not in summary.columns]
    if unknown:
        raise KeyError(
            f"no column(s) {', '.join(unknown)} in the summary; it has: "
            f"{', '.join(map(str, summary.columns))}"
        )
    out = {}
    for c in columns:
        partners = interval_partners(c, summary.columns)
        if partners:
            lo, hi = partners
            out[c] = [
                format_interval(v, a, b, floatfmt)
                for v, a, b in zip(summary[c], summary[lo], summary[hi], strict=True)
            ]
        else:
            out[c] = [format_value(v, floatfmt) for v in summary[c]]
    return pd.DataFrame(out, index=summary.index, columns=columns)


def to_latex(
    summary: pd.DataFrame,
    columns: list[str] | None = None,
    *,
    floatfmt: str = ".4g",
    headers: dict[str, str] | None = None,
    caption: str | None = None,
    label: str | None = None,
) -> str:
    """``summary`` (e.g. a sweep's summary.csv) as a LaTeX booktabs ``tabular``.

    Numeric columns are right-aligned, the rest (booleans included) left-aligned. ``cells``
    raises ``KeyError`` for a column not in ``summary``, and ``ValueError`` for a
    ``floatfmt`` that is no format spec.

    Args:
        summary: the table (a sweep's ``summary.csv``).
        columns: which, in order (default: all, interval bounds folded into their values).
        floatfmt: the ``format`` spec of floats (``".4g"``).
        headers: new names for some columns, old name -> new (escaped like the rest).
        caption: wrap the tabular in a ``table`` environment with this caption (escaped).
        label: wrap the tabular in a ``table`` environment with this ``\\label`` (used as
            given, not escaped).

    Returns:
        The LaTeX text, ending in a newline: the ``tabular`` alone without ``caption`` and
        ``label``, else the ``table`` environment around it.
    """
    frame = cells(summary, columns, floatfmt)
    numeric = [
        pd.api.types.is_numeric_dtype(summary[c]) and not pd.api.types.is_bool_dtype(summary[c])
        for c in frame.columns
    ]
    frame = frame.rename(columns=headers or {})
    tabular = frame.to_markdown(
        index=False,
        tablefmt="latex_booktabs",
        disable_numparse=True,
        colalign=["right" if n else "left" for n in numeric],
    )
    if caption is None and label is None:
        return tabular + "\n"
    lines = [r"\begin{table}[tbp]", r"\centering"]
    if caption is not None:
        lines.append(rf"\caption{{{escape(caption)}}}")
    if label is not None:
        lines.append(rf"\label{{{label}}}")
    return "\n".join([*lines, tabular, r"\end{table}"]) + "\n"


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.tables SUMMARY_CSV [--columns a,b,c] [--out FILE.tex]
    [--floatfmt F] [--caption TEXT] [--label KEY]``: write the table (``to_latex``) to
    ``--out`` (and print its path) or to stdout.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).

    Raises:
        ConfigError: when ``SUMMARY_CSV`` is not a CSV table; ``cli.cli_errors`` answers it
            with one line and exit status 2 (``SystemExit``), unless ``HYDRA_FULL_ERROR=1``.
            A ``SUMMARY_CSV`` that is no file, a ``--columns`` entry not in it and a
            ``--floatfmt`` that is no format end the command with exit status 2 too
            (``SystemExit``, from the parser).
    """
    from jaxnav import cli
    from jaxnav.engine.config import ConfigError

    parser = cli.ArgumentParser(
        prog=f"python -m {__spec__.name}",
        description="Write a sweep's summary.csv as a LaTeX booktabs table; columns with "
        "lo/hi partners become 'value [lo, hi]' cells.",
    )
    parser.add_argument("summary_csv", type=Path, help="a summary.csv (or any CSV)")
    parser.add_argument("--columns", help="comma-separated columns, in order (default: all)")
    parser.add_argument("--out", type=Path, help="write the table here (default: stdout)")
    parser.add_argument("--floatfmt", default=".4g", help="format of floats (default .4g)")
    parser.add_argument("--caption", help="wrap in a table environment with this caption")
    parser.add_argument("--label", help="wrap in a table environment with this label")
    args = parser.parse_args(argv)
    if not args.summary_csv.is_file():
        parser.error(f"{args.summary_csv}: no such file; give a sweep's summary.csv")
    with cli.cli_errors(__spec__.name):
        try:
            summary = pd.read_csv(args.summary_csv)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
            raise ConfigError(f"{args.summary_csv}: not a CSV table ({err})") from None
    columns = [c.strip() for c in args.columns.split(",") if c.strip()] if args.columns else None
    try:
        tex = to_latex(
            summary, columns, floatfmt=args.floatfmt, caption=args.caption, label=args.label
        )
    except KeyError as e:
        parser.error(e.args[0])
    except ValueError as e:  # a --floatfmt that is no format
        parser.error(f"--floatfmt {args.floatfmt}: not a float format ({e})")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(tex)
        print(args.out)
    else:
        print(tex, end="")


if __name__ == "__main__":
    main()
