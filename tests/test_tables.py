"""jaxnav.analysis.tables: any summary.csv as a LaTeX booktabs table with `value [lo, hi]` cells.

The summary here is jaxnav.stats.summarize of synthetic trials (the code that writes every
summary.csv), through a CSV round trip; tests/test_paper.py renders a real sweep's."""

import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from jaxnav.analysis import tables
from jaxnav.engine import stats

SHOWN = [
    "scenario",
    "noise",
    "n",
    "success_rate",
    "acquired_rate",
    "tracking_rms_mean_m",
    "rms_beta3_mean_rad",
]


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    rng = np.random.default_rng(0)
    rows = []
    for scenario in ("exp1", "exp4"):
        for noise in ("none", "paper"):
            n = 40
            r = pd.DataFrame(
                {
                    "scenario": scenario,
                    "noise": noise,
                    "trial": np.arange(n),
                    "seed": 0,
                    "success": rng.random(n) < 0.8,
                    "acquired": rng.random(n) < 0.9,
                    "diverged": False,
                    "out_of_bounds": rng.random(n) < 0.05,
                    "tracking_rms_m": rng.gamma(4, 0.02, n),
                    "t_acquire_s": rng.random(n),
                    "t_goal_s": np.where(rng.random(n) < 0.8, 30 + rng.random(n), np.nan),
                }
            )
            for c in [
                "rms_d2_m",
                "rms_d3_m",
                "rms_d4_m",
                "rms_d5_m",
                "rms_beta3_rad",
                "rms_beta4_rad",
                "rms_beta5_rad",
            ]:
                r[c] = rng.gamma(3, 0.01, n)
            rows.append(r)
    csv = tmp_path_factory.mktemp("tables") / "summary.csv"
    stats.summarize(pd.concat(rows, ignore_index=True), ["scenario", "noise"]).to_csv(
        csv, index=False
    )
    return pd.read_csv(csv)


def body_rows(tex: str) -> list[list[str]]:
    """The data rows of a tabular, as lists of stripped cells."""
    body = tex[tex.index(r"\midrule") + len(r"\midrule") : tex.index(r"\bottomrule")]
    return [split(ln) for ln in body.splitlines() if ln.strip()]


def split(line: str) -> list[str]:
    """A tabular row's cells (an escaped ``\\&`` is no separator)."""
    return [c.strip() for c in re.split(r"(?<!\\)&", line.strip().removesuffix(r"\\"))]


def header_cells(tex: str) -> list[str]:
    head = tex[tex.index(r"\toprule") + len(r"\toprule") : tex.index(r"\midrule")]
    return split(head)


def test_booktabs_rules_and_escaped_headers(summary):
    tex = tables.to_latex(summary, SHOWN)
    assert tex.startswith(r"\begin{tabular}{llrrrrr}")
    assert tex.rstrip().endswith(r"\end{tabular}")
    assert tex.index(r"\toprule") < tex.index(r"\midrule") < tex.index(r"\bottomrule")
    assert header_cells(tex) == [c.replace("_", r"\_") for c in SHOWN]
    assert not re.search(r"(?<!\\)_", tex)  # no bare underscore anywhere


def test_interval_cells_equal_the_summary(summary):
    interval = re.compile(r"^(\S+) \[(\S+), (\S+)\]$")
    for fmt in (".4g", ".12g"):
        rows = body_rows(tables.to_latex(summary, SHOWN, floatfmt=fmt))
        assert len(rows) == len(summary)
        for row, (_, s) in zip(rows, summary.iterrows(), strict=True):
            cell = dict(zip(SHOWN, row, strict=True))
            assert cell["scenario"] == s.scenario and cell["n"] == str(s.n)
            for col, lo, hi in [
                ("success_rate", "success_lo", "success_hi"),
                ("acquired_rate", "acquired_lo", "acquired_hi"),
                ("tracking_rms_mean_m", "tracking_rms_mean_lo_m", "tracking_rms_mean_hi_m"),
            ]:
                m = interval.match(cell[col])
                assert m, cell[col]
                assert list(m.groups()) == [format(s[c], fmt) for c in (col, lo, hi)]
                if fmt == ".12g":
                    np.testing.assert_allclose(
                        [float(g) for g in m.groups()], [s[col], s[lo], s[hi]], rtol=1e-11
                    )
            assert cell["rms_beta3_mean_rad"] == format(s.rms_beta3_mean_rad, fmt)  # no partners


def test_default_columns_fold_the_interval_bounds(summary):
    heads = header_cells(tables.to_latex(summary))
    bounds = [
        "success_lo",
        "success_hi",
        "acquired_lo",
        "acquired_hi",
        "tracking_rms_mean_lo_m",
        "tracking_rms_mean_hi_m",
    ]
    assert heads == [c.replace("_", r"\_") for c in summary.columns if c not in bounds]


def test_interval_partners():
    cols = [
        "success_rate",
        "success_lo",
        "success_hi",
        "tracking_rms_mean_m",
        "tracking_rms_mean_lo_m",
        "tracking_rms_mean_hi_m",
        "x",
        "x_lo",
        "x_hi",
        "y_m",
        "y_lo",
    ]
    assert tables.interval_partners("success_rate", cols) == ("success_lo", "success_hi")
    assert tables.interval_partners("tracking_rms_mean_m", cols) == (
        "tracking_rms_mean_lo_m",
        "tracking_rms_mean_hi_m",
    )
    assert tables.interval_partners("x", cols) == ("x_lo", "x_hi")
    assert tables.interval_partners("y_m", cols) is None  # no hi
    assert tables.interval_partners("success_lo", cols) is None


def test_special_characters_and_missing_values():
    frame = pd.DataFrame(
        {
            "a_b%": [1.5, np.nan],
            "c&d": ["x_y", "50%"],
            "v": [1.0, 2.0],
            "v_lo": [0.5, np.nan],
            "v_hi": [1.5, np.nan],
        }
    )
    tex = tables.to_latex(frame)
    assert header_cells(tex) == [r"a\_b\%", r"c\&d", "v"]
    assert body_rows(tex) == [["1.5", r"x\_y", "1 [0.5, 1.5]"], ["--", r"50\%", "2"]]


def test_caption_label_and_headers(summary):
    tex = tables.to_latex(
        summary,
        ["scenario", "success_rate"],
        headers={"success_rate": "success"},
        caption="Success, 95% Wilson",
        label="tab:success",
    )
    assert tex.startswith(r"\begin{table}") and tex.rstrip().endswith(r"\end{table}")
    assert r"\caption{Success, 95\% Wilson}" in tex and r"\label{tab:success}" in tex
    assert header_cells(tex[tex.index(r"\begin{tabular}") :]) == ["scenario", "success"]


def test_cli(summary, tmp_path, capsys):
    csv = tmp_path / "summary.csv"
    summary.to_csv(csv, index=False)
    out = tmp_path / "tab" / "t.tex"
    tables.main([str(csv), "--columns", "scenario, success_rate", "--out", str(out)])
    assert out.read_text() == tables.to_latex(summary, ["scenario", "success_rate"])
    tables.main([str(csv), "--columns", "noise"])
    assert capsys.readouterr().out.endswith(tables.to_latex(summary, ["noise"]))
    with pytest.raises(SystemExit):
        tables.main([str(csv), "--columns", "no_such_column"])


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="no pdflatex here")
def test_compiles(summary, tmp_path):
    (tmp_path / "t.tex").write_text(
        "\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
        + tables.to_latex(summary, SHOWN, caption="A summary_csv", label="tab:x")
        + "\\end{document}\n"
    )
    done = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "t.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout[-2000:]
