"""A user's controller by config alone (docs/own-controller.md): the page's example law and
its YAML, run as the page shows them, beside the paper's law in one sweep, over its own
parameters in grids, designs and the tuner; bad input refused in one line before anything
compiles; an edited law is another sweep."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from jaxnav import config, sweep
from jaxnav.engine import plan, rundir
from jaxnav.engine.config import ConfigError
from jaxnav.tune import settings as tune_settings

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "own-controller"
PAGE = ROOT / "docs" / "own-controller.md"
SHORT = ["duration_s=8", "record=0", "figures=false"]


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A directory holding only the example's mylaws.py and myconf/, as the working
    directory."""
    shutil.copy(EXAMPLE / "mylaws.py", tmp_path)
    shutil.copytree(EXAMPLE / "myconf", tmp_path / "myconf")
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    sys.modules.pop("mylaws", None)
    sys.path[:] = [p for p in sys.path if p != str(tmp_path)]


def searchpath(d: Path) -> str:
    return f"hydra.searchpath=[file://{d / 'myconf'}]"


def test_the_page_shows_the_example_files_as_they_are():
    page = PAGE.read_text()
    for name in ("mylaws.py", "myconf/controller/pi.yaml"):
        text = (EXAMPLE / name).read_text()
        assert f"```{'python' if name.endswith('.py') else 'yaml'}\n{text}```" in page, name


@pytest.mark.slow
def test_the_example_runs_beside_the_papers_law_as_the_page_shows_it(here, tmp_path):
    """The page's command (shortened), then the paper's law alone: its rows are the same
    bit for bit, so a user's law beside it changes nothing of the paper's."""
    both, summary = sweep.run_sweep(
        [searchpath(here), "controller=pi,paper", "trials=8", *SHORT], out_dir=tmp_path / "both"
    )
    assert list(summary.controller) == ["pi", "paper"]
    paper, _ = sweep.run_sweep(["trials=8", *SHORT], out_dir=tmp_path / "paper")
    theirs = both[both.controller == "paper"].drop(columns=["controller", "grid_point"])
    cols = [c for c in paper.columns if c != "grid_point"]
    pd.testing.assert_frame_equal(
        theirs.reset_index(drop=True)[cols], paper[cols], check_exact=True
    )
    mine = both[both.controller == "pi"]
    assert mine.acquired.all() and not mine.diverged.any()
    assert not np.array_equal(mine.tracking_rms_m, theirs.tracking_rms_m)
    held = (tmp_path / "both" / "config.yaml").read_text()
    assert "mylaws:pi_ridge" in held


def test_a_grid_and_a_design_over_the_laws_parameters(here, tmp_path):
    grid, _ = sweep.run_sweep(
        [searchpath(here), "controller=pi", "controller.params.k_lat=0.2,2.0", "trials=4", *SHORT],
        out_dir=tmp_path / "grid",
    )
    assert sorted(set(grid["controller.params.k_lat"])) == [0.2, 2.0]
    by = grid.groupby("controller.params.k_lat").tracking_rms_m.mean()
    assert by[0.2] != by[2.0]  # the parameter reaches the law
    design, _ = sweep.run_sweep(
        [
            searchpath(here),
            "controller=pi",
            "design=sobol",
            "points=4",
            "trials=2",
            "controller.params.k_lat=interval(0.5,1.5)",
            *SHORT,
        ],
        out_dir=tmp_path / "design",
    )
    k = design["controller.params.k_lat"]
    assert k.between(0.5, 1.5).all() and k.nunique() == 4


def test_parameters_from_an_array_file_beside_the_controller_file(here, tmp_path):
    """A .npy parameter, resolved beside its YAML, reaches the law as an array."""
    (here / "gains.py").write_text(
        "import jax.numpy as jnp\nimport jaxnav\n\n"
        "def weighted(params, obs):\n"
        "    return jaxnav.Action(v=params['w'] @ obs.z[:3])\n"
    )
    w = np.zeros((3, 3), np.float32)
    w[0, 0] = 0.1  # drive along the formation at 0.1 x robot 1's reading
    np.save(here / "myconf" / "controller" / "w.npy", w)
    (here / "myconf" / "controller" / "weighted.yaml").write_text(
        "law: gains:weighted\nparams:\n  w: w.npy\n"
    )
    cfg = config.compose([searchpath(here), "controller=weighted"])
    assert Path(cfg.controller.params.w) == here / "myconf" / "controller" / "w.npy"
    params, static = config.build(cfg)
    np.testing.assert_array_equal(params.law["gains:weighted"]["w"], w)
    rows, _ = sweep.run_sweep(
        [searchpath(here), "controller=weighted", "trials=2", *SHORT], out_dir=tmp_path / "w"
    )
    assert not rows.diverged.any()
    sys.modules.pop("gains", None)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["controller.law=nomodule_t29:pi"], "module nomodule_t29 does not import: Module"),
        (["controller.law=mylaws:nothing"], "module mylaws has no nothing"),
        (["controller.law=mylaws:straddles"], "fails on one trial's observation"),
        (["controller.params.k_lat=abc"], "controller.params.k_lat='abc': not allowed"),
        (["controller.params.k_lat=9"], r"must be in \[0, 4\] \(controller.ranges.k_lat\)"),
        (
            ["controller.params.k_bad=1"],
            "controller.params.k_bad: not a parameter of controller=pi",
        ),
        (["+controller.params.k_bad=1"], "controller.params.k_bad: not a parameter of controller"),
        (["controller.params.k_lat=[1, true]"], "not allowed; a law's parameter is a finite"),
        (["controller.ranges.k_lat=[2, 1]"], r"controller.ranges.k_lat=\[2, 1\]: not a range"),
        (["controller.params.i_max=w.npy"], "controller.params.i_max=w.npy: no such file"),
    ],
)
def test_bad_input_is_refused_in_one_line(here, overrides, message):
    with pytest.raises(ConfigError, match=message) as err:
        config.build(config.compose([searchpath(here), "controller=pi", *overrides]))
    assert "\n" not in str(err.value)


def test_a_parameter_of_the_papers_law_or_without_a_law_is_refused(here):
    with pytest.raises(ConfigError, match="not a parameter of controller=paper; it declares none"):
        config.compose([searchpath(here), "controller.params.k_lat=1"])


def test_a_law_with_outputs_of_the_wrong_shape_is_refused_with_exit_status_2(here):
    (here / "badlaws.py").write_text(
        "import jax.numpy as jnp\nimport jaxnav\n\n"
        "def two(params, obs):\n    return jaxnav.Action(v=jnp.zeros(2))\n"
    )
    (here / "myconf" / "controller" / "two.yaml").write_text("law: badlaws:two\n")
    out = subprocess.run(
        [sys.executable, "-m", "jaxnav.sweep", "--config-dir", "myconf", "controller=two"],
        capture_output=True,
        text=True,
        cwd=here,
    )
    assert out.returncode == 2, out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert "controller.law=badlaws:two: Action.v is float32[2]; it must be floats" in line
    assert not list(here.glob("outputs/*/*/chunks/*"))  # nothing ran


def test_a_law_whose_commands_turn_non_finite_marks_its_trials_diverged(here, tmp_path):
    (here / "nanlaws.py").write_text(
        "import jax.numpy as jnp\nimport jaxnav\n\n"
        "def late(params, obs):\n"
        "    bad = jnp.where(obs.t_s > 1.0, jnp.nan, 0.05)\n"
        "    return jaxnav.Action(v=jnp.stack([bad, 0.0, 0.0]))\n"
    )
    (here / "myconf" / "controller" / "late.yaml").write_text("law: nanlaws:late\n")
    rows, summary = sweep.run_sweep(
        [searchpath(here), "controller=late", "trials=3", *SHORT], out_dir=tmp_path / "nan"
    )
    assert rows.diverged.all() and len(summary) == 1
    sys.modules.pop("nanlaws", None)


def test_an_edited_law_is_another_sweep(here):
    """The run's identity holds the law's source: the same overrides with an edited
    mylaws.py do not finish an old run's rows."""
    overrides = [searchpath(here), "controller=pi", "trials=2", *SHORT]

    def content():
        p = plan.parse(overrides)
        g = plan.build_grid(p)
        return rundir.content_hash(g.cfgs, g.points, False)

    before = content()
    src = (here / "mylaws.py").read_text()
    (here / "mylaws.py").write_text(src.replace("as the paper", "as the paper does"))
    assert content() != before


def test_the_tuner_takes_a_laws_parameters_in_their_ranges(here):
    tc = tune_settings.compose_tune(["params=[controller.params.k_lat,controller.params.k_int]"])
    cfg = config.compose([searchpath(here), "controller=pi"])
    (lat, integral) = (tune_settings.interval(cfg, tc, n) for n in tc.params)
    assert (lat.lo, lat.hi, integral.lo, integral.hi) == (0.0, 4.0, 0.0, 2.0)
    assert tune_settings.start_value(cfg, "controller.params.k_lat") == 1.0
    with pytest.raises(ConfigError, match=r"no controller.ranges.i_max in the controller file"):
        tune_settings.interval(cfg, tc, "controller.params.i_max")
    params, static = config.build(cfg)
    from jaxnav.tune.objective import with_values

    moved = with_values(params, ("controller.params.k_lat",), np.array([0.5], np.float32), 0.0)
    assert float(moved.law["mylaws:pi_ridge"]["k_lat"]) == 0.5


def test_a_run_directory_imports_its_law_from_anywhere(here, tmp_path, monkeypatch):
    """A run of a user's law, read again from another working directory (figures, tables,
    resume=DIR): its sweep.yaml says where the law imports from."""
    run = tmp_path / "run"
    sweep.run_sweep([searchpath(here), "controller=pi", "trials=2", *SHORT], out_dir=run)
    assert rundir.read_meta(run)["law_dirs"] == [str(here.resolve())]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    sys.modules.pop("mylaws", None)
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != here.resolve()]
    grid = plan.build_grid(rundir.load_plan(run))
    assert grid.static.law.name == "mylaws:pi_ridge"
    again, _ = sweep.run_sweep([f"resume={run}"])  # every row there: nothing runs
    pd.testing.assert_frame_equal(again, pd.read_parquet(run / "results.parquet"))


def test_a_run_of_the_shipped_laws_records_no_import_directories(tmp_path):
    sweep.run_sweep(["trials=2", *SHORT], out_dir=tmp_path)
    assert "law_dirs" not in rundir.read_meta(tmp_path)


@pytest.mark.parametrize(
    ("spec", "files"),
    [
        ("mylaw_a:pi", {"mylaw_a.py"}),
        ("pkg_b.laws:pi", {"pkg_b/__init__.py", "pkg_b/laws.py"}),
        ("pkg_c:pi", {"pkg_c/__init__.py"}),
        ("pkg_d.sub:pi", {"pkg_d/__init__.py", "pkg_d/sub/__init__.py"}),
    ],
)
def test_a_laws_import_root_is_where_its_top_package_imports_from(spec, files, tmp_path):
    """``laws.import_root``: the directory on whose path the law's top-level module or
    package is found, for a module, a package's module, a package and a subpackage."""
    from jaxnav.engine.config import laws

    for name in files:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("")
    sys.path.insert(0, str(tmp_path))
    try:
        assert laws.import_root(spec) == str(tmp_path.resolve())
    finally:
        sys.path.remove(str(tmp_path))
        for mod in [m for m in sys.modules if m.split(".")[0] == spec.split(".")[0].split(":")[0]]:
            del sys.modules[mod]
