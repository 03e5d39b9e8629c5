"""jaxnav.analysis.paper: the paper's Tables 1-8 against the distributions of a (tiny) sweep's
trials."""

import itertools
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from jaxnav.analysis import paper, tables

PAPER_TEXT = Path(__file__).resolve().parents[2] / "shared/paper/mcdonald-kitts-neumann-2019.txt"
EXPS = ["exp1", "exp2", "exp3", "exp4"]
FORMATION = ["beta3", "beta4", "beta5", "d2", "d3", "d4", "d5"]
METRIC = {
    "tracking RMS": ("tracking_rms_m", 1e3),
    **{q: (f"rms_{q}_{'rad' if q[0] == 'b' else 'm'}", 1.0) for q in FORMATION},
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One tiny paper sweep shared by every test here: 4 x 2 grid points, 6 trials of 3 s (at
    least five: the paper's tracking mean is ranked among simulated means of five)."""
    from jaxnav.sweep import run_sweep

    out = tmp_path_factory.mktemp("paper_run")
    results, summary = run_sweep(
        ["sweep=paper", "trials=6", "duration_s=3", "record=0"], out_dir=out
    )
    return out, results, summary


def test_paper_values_match_the_paper():
    t = paper.paper_table().set_index(["experiment", "quantity"])
    # Typed here from the paper, independently of paper_values.yaml.
    assert t.loc[("exp1", "tracking RMS"), "paper"] == pytest.approx(448.42 / 5)  # Table 2
    assert t.loc[("exp1", "tracking RMS"), ["paper_min", "paper_max"]].tolist() == [82.14, 108.48]
    assert t.loc[("exp2", "tracking RMS"), ["paper_min", "paper_max"]].tolist() == [80.93, 163.95]
    assert t.loc[("exp3", "tracking RMS"), "paper_max"] == 325.13  # Table 6, trial 5
    # Section IV-D: "The average ridge tracking RMS error was 70.85 mm" (Table 8).
    assert abs(t.loc[("exp4", "tracking RMS"), "paper"] - 70.85) < 0.005
    assert t.loc[("exp1", "d3"), "paper"] == 0.0199  # Table 1
    assert t.loc[("exp2", "beta3"), "paper"] == 0.1803  # Table 3
    assert t.loc[("exp2", "d3"), "paper"] == 0.0617  # Table 3
    assert t.loc[("exp3", "beta5"), "paper"] == 0.3675  # Table 5
    assert t.loc[("exp3", "d2"), "paper"] == 0.0478  # Table 5
    assert t.loc[("exp4", "beta3"), "paper"] == 0.2298  # Table 7
    assert t.loc[("exp4", "d5"), "paper"] == 0.0696  # Table 7
    tab = t["table"].unstack()
    assert tab["tracking RMS"].tolist() == [2, 4, 6, 8]
    assert all(tab[q].tolist() == [1, 3, 5, 7] for q in FORMATION)
    assert t.loc[(slice(None), "tracking RMS"), "paper_trials"].eq(5).all()


@pytest.mark.skipif(not PAPER_TEXT.exists(), reason="the paper's text is not here")
def test_every_paper_value_is_in_the_paper_text():
    """Each value in paper_values.yaml, read back from the table the yaml says it is from."""
    text = PAPER_TEXT.read_text()

    def block(n):
        start = text.index(f"TABLE {n}.")
        ends = [text.find("\n\n\n", start), text.find("TABLE", start + 1), len(text)]
        return text[start : min(e for e in ends if e >= 0)]

    for exp, ref in paper.paper_values().items():
        trials = [float(v) for v in re.findall(r"Trial \d\t([\d.]+)", block(ref["tracking_table"]))]
        assert trials == ref["tracking_rms_mm"], exp
        rows = re.findall(r"(β|d)_(\d) \((rad|m)\)\t([\d.]+)", block(ref["formation_table"]))
        got = {f"{'beta' if s == 'β' else 'd'}{i}_{u}": float(v) for s, i, u, v in rows}
        assert got == ref["formation"], exp


def test_a_row_per_experiment_and_quantity(run):
    _, results, _ = run
    table = paper.comparison(results)
    assert len(table) == 4 * 8
    assert list(zip(table.experiment, table.quantity, strict=True)) == [
        (e, q) for e in EXPS for q in ["tracking RMS", *FORMATION]
    ]
    for label in ("noise=none", "noise=paper"):
        for stat in ("n", "median", "q25", "q75", "percentile"):
            assert f"{label} {stat}" in table
    assert (table["noise=none n"] > 0).all()


def test_distributions_agree_with_numpy(run):
    _, results, _ = run
    table = paper.comparison(results)
    for _, row in table.iterrows():
        column, scale = METRIC[row.quantity]
        for noise in ("none", "paper"):
            sel = results[
                (results.scenario == row.experiment)
                & (results.noise == noise)
                & ~results.diverged
                & ~results.out_of_bounds
            ]
            v = (sel[column] * scale).dropna().to_numpy()
            label = f"noise={noise}"
            assert row[f"{label} n"] == len(v)
            assert row[f"{label} median"] == pytest.approx(np.median(v))
            assert row[f"{label} q25"] == pytest.approx(pd.Series(v).quantile(0.25))
            assert row[f"{label} q75"] == pytest.approx(pd.Series(v).quantile(0.75))
            # Like with like: the mean of five trials among the means of every five.
            k = int(row.paper_trials)
            means = np.array([np.mean(s) for s in itertools.combinations(v, k)])
            below, at = np.sum(means < row.paper), np.sum(means == row.paper)
            want = 100 * (below + at / 2) / len(means) if len(v) >= k else np.nan
            assert row[f"{label} percentile"] == pytest.approx(want, nan_ok=True)
            assert row[f"{label} inside"] == (5 <= want <= 95)


def test_diverged_and_out_of_bounds_trials_are_excluded_and_counted(run):
    _, results, _ = run
    assert not (results.diverged | results.out_of_bounds).any()
    r = results.copy()
    exp1_none = r.index[(r.scenario == "exp1") & (r.noise == "none")]
    r.loc[exp1_none[:2], "diverged"] = True
    r.loc[exp1_none[1:3], "out_of_bounds"] = True
    r.loc[exp1_none[:3], ["tracking_rms_m", "rms_d2_m"]] = 99.0  # would shift every statistic
    table = paper.comparison(r).set_index(["experiment", "quantity"])
    keep = results.loc[exp1_none[3:]]
    row = table.loc[("exp1", "d2")]
    assert row["noise=none n"] == len(keep)
    assert row["noise=none median"] == pytest.approx(np.median(keep.rms_d2_m))
    excl = paper.exclusions(r).set_index(["experiment", "condition"])
    assert excl.loc[
        ("exp1", "noise=none"), ["n_trials", "n_diverged", "n_out_of_bounds", "n_excluded"]
    ].tolist() == [6, 2, 2, 3]
    assert excl.n_excluded.sum() == 3
    assert "3 of 48 simulated trials excluded as diverged or out of bounds" in paper.markdown(r)
    assert "3 of 48 simulated trials excluded" in paper.latex(r)


def test_writes_markdown_and_booktabs_latex(run):
    out, results, _ = run
    paper.main([str(out)])
    md = (out / "paper_comparison.md").read_text()
    tex = (out / "paper_comparison.tex").read_text()
    assert "## Excluded trials" in md and "simulated trials excluded" in md
    assert "| exp1 " in md and "89.7 (82.1-108.5)" in md
    for rule in (r"\toprule", r"\midrule", r"\bottomrule"):
        assert rule in tex
    assert tex.index(r"\toprule") < tex.index(r"\midrule") < tex.index(r"\bottomrule")
    assert r"\multicolumn{2}{c}{noise=none}" in tex and r"\multicolumn{2}{c}{noise=paper}" in tex
    body = tex[tex.index(r"\midrule") : tex.index(r"\bottomrule")]
    rows = [ln for ln in body.splitlines() if ln.endswith(r"\\")]
    assert len(rows) == 32 and all(ln.count(" & ") == 7 for ln in rows)
    assert r"89.7 (82.1--108.5)" in tex and r"$\beta_3$ (rad)" in tex
    assert not re.search(r"(?<![\\$])_(?![0-9])", tex.split(r"\begin{tabular}")[1])
    n_excluded = int((results.diverged | results.out_of_bounds).sum())
    assert f"{n_excluded} of {len(results)} simulated trials excluded" in tex
    assert f"{n_excluded} of {len(results)} simulated trials excluded" in md


def test_without_run_dir_runs_the_paper_sweep(run, monkeypatch, tmp_path):
    _, results, summary = run
    from jaxnav.engine import runner

    calls = []

    def fake_run_sweep(overrides, out_dir=None, progress=False):
        calls.append((overrides, Path(out_dir)))
        Path(out_dir).mkdir(parents=True)
        (Path(out_dir) / "sweep.yaml").write_text("figures: false\n")  # no figures to draw
        return results, summary

    monkeypatch.setattr(runner, "run_sweep", fake_run_sweep)
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # restored afterwards
    monkeypatch.chdir(tmp_path)
    paper.main(["--trials", "7"])
    ((overrides, out_dir),) = calls
    assert overrides == ["sweep=paper", "trials=7"]
    assert out_dir.parts[:2] == ("outputs", "paper")
    assert (tmp_path / out_dir / "paper_comparison.md").exists()
    assert (tmp_path / out_dir / "paper_comparison.tex").exists()
    with pytest.raises(SystemExit):
        paper.main([str(tmp_path), "--trials", "7"])


def test_tables_renders_the_run_summary(run, tmp_path):
    out, _, _ = run
    tables.main(
        [
            str(out / "summary.csv"),
            "--columns",
            "scenario,noise,success_rate,tracking_rms_mean_m",
            "--out",
            str(tmp_path / "t.tex"),
        ]
    )
    tex = (tmp_path / "t.tex").read_text()
    summary = pd.read_csv(out / "summary.csv")
    assert r"tracking\_rms\_mean\_m" in tex
    first = (
        f"{summary.tracking_rms_mean_m[0]:.4g} [{summary.tracking_rms_mean_lo_m[0]:.4g}, "
        f"{summary.tracking_rms_mean_hi_m[0]:.4g}]"
    )
    assert first in tex


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="no pdflatex here")
def test_latex_compiles(run, tmp_path):
    _, results, _ = run
    (tmp_path / "doc.tex").write_text(
        "\\documentclass[twocolumn]{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
        + paper.latex(results, "some_dir")
        + "\\end{document}\n"
    )
    done = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "doc.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout[-2000:]


def _named(text: str, words: str) -> set[tuple[str, str]]:
    """(experiment, quantity) pairs that ``text`` names after ``words``: "Above: d4 (exp1 0,
    exp3 1.5); beta3 (exp2 100)."."""
    if f"{words}: " not in text:
        return set()
    part = text.split(f"{words}: ", 1)[1].split(". ", 1)[0]
    return {
        (item.split()[0], q.strip())
        for q, items in re.findall(r"([\w ]+) \(([^)]*)\)", part)
        for item in items.split(", ")
    }


def test_every_paper_value_outside_is_named_with_its_side(run):
    _, results, _ = run
    text = paper.where_values_fall(results)
    long = paper.distributions(results)
    assert len(text.splitlines()) == 2  # one item per noise condition
    for label, g in long.groupby("condition"):
        (line,) = [ln for ln in text.splitlines() if f"**{label}**" in ln]
        rank = g.percentile
        inside = ((rank >= 5) & (rank <= 95)).sum()
        assert f"{inside} of {len(g)} inside [5, 95]" in line
        held = g[(rank >= 5) & (rank <= 95)].quantity.unique()
        everywhere = [q for q in g.quantity.unique() if q not in held]
        if everywhere:
            assert f"Outside in every experiment: {', '.join(everywhere)}." in line
        else:
            assert "Outside in every experiment" not in line
        for words, sel in (("Above", rank > 95), ("Below", rank < 5), ("Without", rank.isna())):
            want = set(zip(g.experiment[sel], g.quantity[sel], strict=True))
            assert _named(line.replace("Without simulated values", "Without"), words) == want
    row = long[long.percentile.notna()].iloc[0]
    assert f"{row.experiment} {paper._pct(row.percentile, 1)}" in text


def test_the_fidelity_page_is_rewritten_only_inside_its_blocks(run, tmp_path):
    from jaxnav.analysis import blocks, compare, fidelity_docs

    out, results, summary = run
    page = tmp_path / "fidelity.md"
    page.write_text(fidelity_docs.PAGE.read_text())
    fidelity_docs.write_page(out, results, page)
    text = page.read_text()
    assert paper.where_values_fall(results) in text
    assert compare.comparison(summary).to_markdown(index=False) in text
    assert "6 trials each (`python -m jaxnav.sweep sweep=paper trials=6`" in text

    def outside_blocks(s):
        return re.sub(
            r"(<!-- fidelity_docs:(\w+) -->\n).*?(<!-- /fidelity_docs:\2 -->)", "", s, flags=re.S
        )

    assert outside_blocks(text) == outside_blocks(fidelity_docs.PAGE.read_text())
    keys = [k for slash, s, k in blocks.MARKER.findall(text) if s == "fidelity_docs" and not slash]
    assert keys == ["experiments", "ranks", "exp4"]
    (tmp_path / "other.md").write_text("no blocks here\n")
    with pytest.raises(SystemExit, match="no block <!-- fidelity_docs:ranks -->"):
        blocks.replace_block(tmp_path / "other.md", "fidelity_docs", "ranks", "x")
