"""Figures: each one from a tiny real run; moving average and intervals against independent
computations."""

import numpy as np
import pytest

from jaxnav import sweep
from jaxnav.analysis import figures, style
from jaxnav.engine import stats
from jaxnav.engine.config import ConfigError


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    sweep.run_sweep(
        [
            "scenario=exp4",
            "cluster_size=0.5,0.6",
            "noise.dropout_prob=0,0.2",
            "duration_s=3",
            "trials=4",
            "record=2",
            "figures=false",
        ],
        out_dir=out,
    )
    return figures.load(out)


def _nonempty(paths):
    assert {p.suffix for p in paths} == {".pdf", ".png"}
    for p in paths:
        assert p.stat().st_size > 1000, p


@pytest.mark.parametrize("name", list(figures.TRIAL_FIGURES))
def test_each_trial_figure_writes_pdf_and_png(run, name, tmp_path):
    _nonempty(style.save(figures.TRIAL_FIGURES[name](run, 1), tmp_path / name))


@pytest.mark.slow
def test_sweep_figures_and_make_all(run):
    written = figures.make_all(run.dir)
    names = {p.stem for p in written}
    assert {
        "success_vs_cluster_size",
        "success_vs_noise_dropout_prob",
        "success_heatmap",
        "tracking_rms_distribution",
    } <= names
    assert {f"robot_paths_p{g:02d}" for g in range(4)} <= names
    _nonempty(written)


def test_a_sweep_with_nothing_to_draw_writes_an_index_of_no_figures(tmp_path):
    # One grid point, no recorded trials: no figure, and the sweep still finishes.
    sweep.run_sweep(["scenario=exp4", "duration_s=3", "trials=2", "record=0"], out_dir=tmp_path)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["index.md"]
    index = (tmp_path / "figures" / "index.md").read_text()
    assert ".pdf" not in index and "- `p00`: " in index


def test_grid_points_are_labelled_with_the_values_they_ran(run):
    first = run.results.groupby("grid_point").first()
    for g in range(4):
        assert run.label(g) == (
            f"cluster_size={first.loc[g, 'cluster_size']:g}, "
            f"noise.dropout_prob={first.loc[g, 'noise.dropout_prob']:g}"
        )
        assert float(run.params(g).cluster_size) == pytest.approx(first.loc[g, "cluster_size"])


def test_titles_and_the_index_name_each_grid_point_by_its_parameters(run):
    first = run.results.groupby("grid_point").first()
    index = run.dir / "figures" / "index.md"
    if not index.exists():  # when this test runs alone
        figures.make_all(run.dir)
    for g in range(4):
        title = (
            f"exp4, noise=paper, cluster_size={first.loc[g, 'cluster_size']:g} m, "
            f"noise.dropout_prob={first.loc[g, 'noise.dropout_prob']:g}"
        )
        assert run.title(g) == title
        assert f"- `p{g:02d}`: {title}" in index.read_text()
    assert "default" not in index.read_text()


def test_an_animation_has_one_frame_per_stride_of_recorded_steps(run, tmp_path):
    import imageio_ffmpeg
    from PIL import Image

    from jaxnav.analysis import animate

    n_steps = int(run.trajectories.query("grid_point == 1 and trial == 0").shape[0])
    mp4, gif = animate.animate(run, 1, trials=2, stride=4, out_dir=tmp_path)
    frames = len(range(0, n_steps, 4))
    assert imageio_ffmpeg.count_frames_and_secs(str(mp4))[0] == frames
    with Image.open(gif) as im:
        assert im.n_frames == frames
    with pytest.raises(ConfigError, match="--point 9: no such grid point"):
        animate.animate(run, 9, out_dir=tmp_path)


def test_moving_average_matches_numpy_convolution():
    x = np.random.default_rng(0).normal(size=300)
    ma = figures.moving_average(x, 50)
    full = np.convolve(x, np.ones(50) / 50, mode="valid")  # windows that are complete
    np.testing.assert_allclose(ma[49:], full, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ma[:49], np.cumsum(x[:49]) / np.arange(1, 50))


def test_wilson_interval_matches_its_closed_form():
    for k, n in [(0, 10), (3, 10), (97, 100), (1000, 1000)]:
        p, z = k / n, 1.959963984540054
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        assert stats.wilson(k, n) == pytest.approx((centre - half, centre + half), abs=1e-12)


def test_axis_labels_carry_units():
    assert style.axis_label("cluster_size") == "cluster size $d_i$ (m)"
    assert style.axis_label("controller.v_x") == "v x"
    assert style.axis_label("robot.v_max_m_s") == "v max (m/s)"
    assert style.axis_label("noise.latency_jitter_s") == "latency jitter (s)"


def test_a_field_named_after_its_scenario_is_named_once_in_titles():
    """``field=two_bumps_mission`` sets the scenario two_bumps_mission: its grid point's title
    says the name once (a one-column figure's title has room for little more)."""
    from jaxnav.engine import config
    from jaxnav.engine.plan import parse

    overrides = ["field=two_bumps_mission", "noise=paper"]
    cfg, choices = config.compose_with_choices(overrides)
    got = figures.title(cfg, choices, parse(overrides), {})
    assert got == f"two_bumps_mission, noise=paper, cluster_size={cfg.scenario.cluster_size:g} m"
    other = ["scenario=exp4", "field=paper"]  # a field of another name is still said
    cfg, choices = config.compose_with_choices(other)
    assert figures.title(cfg, choices, parse(other), {}).startswith("exp4, field=paper, ")


def test_rows_that_do_not_match_their_sweep_are_one_line_exit_2(run, tmp_path, capsys):
    """A run directory whose results were edited (a grid point's swept value changed) is
    refused in one line with status 2, not with a traceback."""
    import shutil

    import pandas as pd

    bad = tmp_path / "edited"
    shutil.copytree(run.dir, bad)
    res = pd.read_parquet(bad / "results.parquet")
    res.loc[res.grid_point == 1, "cluster_size"] = 0.9
    res.to_parquet(bad / "results.parquet")
    with pytest.raises(SystemExit) as end:
        figures.main([str(bad)])
    assert end.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "does not describe" in err, err
