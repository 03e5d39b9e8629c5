"""What a calibration fits: the paper's Tables 1-8, or a lab's own trials from a CSV file."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from jaxnav.analysis import paper
from jaxnav.calibrate.settings import FORMATION, METRICS
from jaxnav.engine import config
from jaxnav.engine.config import ConfigError


def paper_targets() -> pd.DataFrame:
    """The paper's Tables 1-8 (and exp 4's time to its saddle) as targets, from
    ``jaxnav/analysis/paper_values.yaml``: one row per measured value (scenario, metric, value in
    the results' units, table)."""
    values = paper.paper_values()
    rows = []
    for scn in paper.EXPERIMENTS:
        ref = values[scn]
        rows += [
            {
                "scenario": scn,
                "metric": "tracking_rms_m",
                "value": v / 1e3,
                "table": int(ref["tracking_table"]),
            }
            for v in ref["tracking_rms_mm"]
        ]
        rows += [
            {
                "scenario": scn,
                "metric": f"rms_{k}",
                "value": float(ref["formation"][k]),
                "table": int(ref["formation_table"]),
            }
            for k in FORMATION
        ]
        if "saddle_reached_s" in ref:
            rows.append(
                {
                    "scenario": scn,
                    "metric": "t_reach_s",
                    "value": float(ref["saddle_reached_s"]),
                    "table": int(ref["formation_table"]),
                }
            )
    return pd.DataFrame(rows)


def csv_targets(path: str | Path) -> pd.DataFrame:
    """A lab's trials as targets: a CSV with one row per trial, a ``scenario`` column (a
    ``conf/scenario`` choice) and metric columns among ``METRICS`` (empty cells: not
    measured). Refused, naming the problem, when it is not such a file.

    Args:
        path: the CSV file.

    Returns:
        one row per measured value: ``scenario``, ``metric``, ``value`` (the results'
        units), ``table`` (0).

    Raises:
        ConfigError: if ``path`` is no file or no CSV file, has no ``scenario`` column, has
            a column that is not a metric of ``METRICS``, names a scenario that is not in
            ``conf/scenario``, has cells but no numeric value, or holds a negative value.
    """
    path = Path(path)
    name = f"targets={path}"
    if not path.is_file():
        raise ConfigError(f"{name}: no such file; targets is 'paper' or a CSV of trials")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ConfigError(f"{name}: not a CSV file ({type(err).__name__})") from err
    if "scenario" not in table:
        raise ConfigError(
            f"{name}: no 'scenario' column; the file needs one naming each "
            f"trial's conf/scenario choice"
        )
    unknown = [c for c in table.columns if c != "scenario" and c not in METRICS]
    if unknown:
        raise ConfigError(
            f"{name}: unknown column(s) {', '.join(unknown)}; metric columns "
            f"are among {', '.join(METRICS)}"
        )
    known = {p.stem for p in (config.CONF_DIR / "scenario").glob("*.yaml")}
    bad = sorted(set(table["scenario"].astype(str)) - known)
    if bad:
        raise ConfigError(
            f"{name}: scenario(s) {', '.join(bad)} not in conf/scenario; known: "
            f"{', '.join(sorted(known))}"
        )
    long = table.melt(id_vars="scenario", var_name="metric", value_name="value")
    long["value"] = pd.to_numeric(long["value"], errors="coerce")
    if long["value"].isna().all() and len(long):
        raise ConfigError(f"{name}: no numeric metric value in the file")
    long = long.dropna(subset=["value"])
    if (long["value"] < 0).any():
        row = long[long["value"] < 0].iloc[0]
        raise ConfigError(
            f"{name}: {row.metric}={row.value:g} in a {row.scenario} trial; "
            f"errors and times are >= 0"
        )
    return long.assign(scenario=long["scenario"].astype(str), table=0).reset_index(drop=True)


def load_targets(spec: str) -> pd.DataFrame:
    """The targets that ``targets=`` names (``ConfigError`` for a CSV file refused by
    ``csv_targets``).

    Args:
        spec: ``paper`` (``paper_targets``) or the path of a lab's CSV (``csv_targets``).

    Returns:
        one row per measured value (``scenario``, ``metric``, ``value``, ``table``).
    """
    return paper_targets() if spec == "paper" else csv_targets(spec)
