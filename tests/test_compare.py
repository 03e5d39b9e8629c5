"""The paper-comparison table: the paper's values as the paper prints them."""

import numpy as np
import pandas as pd

from jaxnav.analysis import compare


def test_paper_values_match_the_paper():
    v = compare.paper_values()
    # Section IV-D: "The average ridge tracking RMS error was 70.85 mm" (Table 8).
    assert abs(np.mean(v["exp4"]["tracking_rms_mm"]) - 70.85) < 0.005
    assert v["exp1"]["tracking_rms_mm"][0] == 82.14  # Section IV-A: this trial, 82.14 mm
    assert v["exp3"]["formation"]["beta5_rad"] == 0.3675  # Table 5
    assert [v[e]["tracking_table"] for e in ("exp1", "exp2", "exp3", "exp4")] == [2, 4, 6, 8]


def test_comparison_has_a_paper_row_and_a_row_per_grid_point():
    cols = {c: 0.05 for c in compare.D_COLS + compare.BETA_COLS}
    summary = pd.DataFrame(
        [
            {
                "scenario": e,
                "noise": n,
                "success_rate": 0.5,
                "success_lo": 0.4,
                "success_hi": 0.6,
                "tracking_rms_mean_m": 0.1,
                "tracking_rms_median_m": 0.1,
                "tracking_rms_p95_m": 0.2,
                **cols,
            }
            for e in ("exp1", "exp4")
            for n in ("none", "paper")
        ]
    )
    table = compare.comparison(summary)
    assert list(table.exp).count("exp1") == 3 and list(table.exp).count("exp2") == 1
    assert table.iloc[0]["tracking RMS (mm)"] == "90 (82-108)"
    assert table.iloc[1]["mean d_i RMS (mm)"] == "50"
    assert list(table.source[:3]) == [
        "paper (Tables 2, 1)",
        "jaxnav, noise=none",
        "jaxnav, noise=paper",
    ]
    # Every swept column names its grid points (a user's law beside the paper's).
    summary = summary.rename(columns={"noise": "controller"}).replace({"none": "pi"})
    summary.insert(0, "grid_point", range(len(summary)))
    assert list(compare.comparison(summary).source[1:3]) == [
        "jaxnav, controller=pi",
        "jaxnav, controller=paper",
    ]


def test_compare_and_paper_read_one_paper_values_file():
    from jaxnav.analysis import paper

    assert compare.PAPER_VALUES == paper.PAPER_VALUES
    assert compare.paper_values() == paper.paper_values()
