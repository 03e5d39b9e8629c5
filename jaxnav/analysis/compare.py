"""The paper's Tables 1-8 beside a sweep's summary: ``python -m analysis.compare RUN_DIR``.

RUN_DIR is the output of a sweep over ``scenario`` (and optionally ``noise``), for example
``python -m jaxnav.sweep sweep=paper``. Prints a Markdown table: per experiment, the paper's
mean tracking RMS (range over its five trials) and mean formation errors, and each simulated
grid point's (named by its other swept values: noise, controller, ...) success rate,
tracking RMS and formation errors: means of the summary.csv.
For the distributions over trials (median, quartiles, the paper's percentile rank) per table
and quantity, see ``python -m analysis.paper RUN_DIR``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from jaxnav import cli
from jaxnav.analysis.paper import PAPER_VALUES, paper_values
from jaxnav.engine.config import ConfigError

__all__ = ["PAPER_VALUES", "comparison", "main", "paper_values"]
D_COLS = ["rms_d2_mean_m", "rms_d3_mean_m", "rms_d4_mean_m", "rms_d5_mean_m"]
BETA_COLS = ["rms_beta3_mean_rad", "rms_beta4_mean_rad", "rms_beta5_mean_rad"]


def comparison(summary: pd.DataFrame) -> pd.DataFrame:
    """One row for the paper and one per simulated grid point, per experiment.

    Args:
        summary: a sweep's ``summary.csv`` (one row per grid point) over ``scenario``; the
            columns before its statistics (before ``n``, or ``success_rate`` when it has no
            ``n``), other than ``scenario`` and ``grid_point``, name each grid point.

    Returns:
        Columns ``exp``, ``source`` (the paper's tables, or ``jaxnav, KEY=VALUE, ...``),
        ``success [Wilson 95%]`` (in percent; the paper's row: how many real trials),
        ``tracking RMS (mm)`` (the paper's mean of five trials and their range; the
        simulated mean with its median and 95th percentile), ``mean d_i RMS (mm)`` (over
        d2-d5) and ``mean beta_i RMS (rad)`` (over beta3-beta5), as formatted strings.

    Raises:
        ConfigError: if ``summary`` has no ``scenario`` column (the run did not sweep it).
    """
    if "scenario" not in summary:
        raise ConfigError(
            "the run did not sweep scenario; compare the output of e.g. "
            "`python -m jaxnav.sweep sweep=paper`"
        )
    # The grid point's other swept values (noise, controller, ...): the columns before the
    # statistics (summary.csv's first is n).
    first = list(summary.columns).index("n" if "n" in summary else "success_rate")
    swept = [c for c in summary.columns[:first] if c not in ("scenario", "grid_point")]
    rows = []
    for exp, ref in paper_values().items():
        track, form = np.asarray(ref["tracking_rms_mm"]), ref["formation"]
        rows.append(
            {
                "exp": exp,
                "source": f"paper (Tables {ref['tracking_table']}, {ref['formation_table']})",
                "success [Wilson 95%]": f"{len(track)} real trials",
                "tracking RMS (mm)": f"{track.mean():.0f} ({track.min():.0f}-{track.max():.0f})",
                "mean d_i RMS (mm)": (
                    f"{1e3 * np.mean([form[f'd{i}_m'] for i in (2, 3, 4, 5)]):.0f}"
                ),
                "mean beta_i RMS (rad)": (
                    f"{np.mean([form[f'beta{i}_rad'] for i in (3, 4, 5)]):.3f}"
                ),
            }
        )
        for _, r in summary[summary.scenario == exp].iterrows():
            label = ", ".join(["jaxnav", *(f"{c}={r[c]}" for c in swept)])
            rows.append(
                {
                    "exp": exp,
                    "source": label,
                    "success [Wilson 95%]": (
                        f"{100 * r.success_rate:.1f}% [{100 * r.success_lo:.1f}, "
                        f"{100 * r.success_hi:.1f}]"
                    ),
                    "tracking RMS (mm)": f"{1e3 * r.tracking_rms_mean_m:.0f} (median "
                    f"{1e3 * r.tracking_rms_median_m:.0f}, p95 "
                    f"{1e3 * r.tracking_rms_p95_m:.0f})",
                    "mean d_i RMS (mm)": f"{1e3 * np.mean([r[c] for c in D_COLS]):.0f}",
                    "mean beta_i RMS (rad)": f"{np.mean([r[c] for c in BETA_COLS]):.3f}",
                }
            )
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.compare RUN_DIR``: print ``comparison`` of the run's
    ``summary.csv`` as a Markdown table. A directory without a finished sweep, or one that
    did not sweep ``scenario``, ends the command with exit status 2 (``cli.cli_errors``).

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).
    """
    parser = cli.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("run_dir", type=Path, help="the output directory of sweep=paper")
    args = parser.parse_args(argv)
    with cli.cli_errors(__spec__.name):
        summary = pd.read_csv(cli.run_dir(args.run_dir) / "summary.csv")
        table = comparison(summary)
    print(table.to_markdown(index=False))


if __name__ == "__main__":
    main()
