"""The front door: Hydra's flags, the help generated from the schema, the user's own config
directory, one-line errors from every entry point, and the progress bar."""

import io
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from jaxnav import cli, sweep
from jaxnav.engine import config
from jaxnav.engine.config import ConfigError
from jaxnav.engine.plan import parse
from jaxnav.engine.runner import progress_bar

ROOT = Path(__file__).resolve().parents[1]

CONF = config.CONF_DIR


def test_hydra_flags_are_split_off_and_config_dirs_become_the_search_path(tmp_path):
    flags, rest = cli.hydra_flags(
        [
            "-m",
            "cluster_size=0.5,0.6",
            "--config-dir",
            str(tmp_path),
            "--cfg",
            "job",
            f"-cd={tmp_path}",
            "--multirun",
        ]
    )
    assert (flags.cfg, flags.help, flags.info) == ("job", False, False)
    assert rest == [
        f"hydra.searchpath=['file://{tmp_path}','file://{tmp_path}']",
        "cluster_size=0.5,0.6",
    ]
    assert config.search_dirs(rest) == [tmp_path, tmp_path]
    assert cli.hydra_flags(["--help"])[0].help and cli.hydra_flags(["--info"])[0].info
    for bad, says in [
        (["--cfg", "hydra"], "--cfg hydra"),
        (["--nope"], "--nope"),
        (["--config-dir", str(tmp_path / "missing")], "no such directory"),
        (["--config-dir"], "--config-dir"),
    ]:
        with pytest.raises(ConfigError, match=re.escape(says)):
            cli.hydra_flags(bad)


def test_units_come_from_suffixes_and_schema_comments():
    assert config.unit_of("noise.latency_s") == "s"
    assert config.unit_of("robot.omega_max_rad_s") == "rad/s"
    assert (
        config.unit_of("controller.v_x", config.schema_comments(config.ControllerConfig)["v_x"])
        == "m/s"
    )
    assert config.unit_of("scenario.then", "[primitive, goal[, level]]") == ""  # no unit
    assert config.value_label("cluster_size", 0.5) == "cluster_size=0.5 m"


def test_help_lists_every_group_choice_and_every_key_with_its_composed_value():
    text = cli.sweep_help("python -m jaxnav.sweep", "doc", ["scenario=exp1", "noise=none"])
    rows = {line.split()[0]: line for line in text.splitlines() if line[:1].isalpha()}
    for key in config.known_keys():
        assert key in rows, key
    for group in config.GROUPS:
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(f"{group}:"))
        assert {p.stem for p in (CONF / group).glob("*.yaml")} <= set(
            re.findall(r"[\w]+", line.split(":", 1)[1])
        )
    assert "[exp1]" in text and "[none]" in text  # the chosen ones are marked
    exp1 = yaml.safe_load((CONF / "scenario" / "exp1.yaml").read_text())
    assert rows["scenario.cluster_size"].split()[-1] == str(float(exp1["cluster_size"]))
    assert rows["scenario.cluster_size"].split()[2:4] == ["m", ">"]
    assert "in [0, 1]" in rows["noise.dropout_prob"]
    assert rows["noise.dropout_prob"].split()[-1] == str(
        float(yaml.safe_load((CONF / "noise" / "none.yaml").read_text())["dropout_prob"])
    )


def test_cfg_job_prints_the_composed_config_of_each_grid_point():
    text = sweep.composed_configs(["cluster_size=0.5,0.6", "noise=none", "trials=7"])
    parts = text.split("# grid point ")[1:]
    assert len(parts) == 2
    none = yaml.safe_load((CONF / "noise" / "none.yaml").read_text())
    for part, size in zip(parts, (0.5, 0.6), strict=True):
        cfg = yaml.safe_load(part.split("\n", 1)[1])
        assert (cfg["cluster_size"], cfg["trials"]) == (size, 7)
        assert cfg["noise"] == {k: none.get(k, v) for k, v in cfg["noise"].items()}


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory):
    """A user's config directory: a field (the shipped ridge, narrower) and a named sweep."""
    d = tmp_path_factory.mktemp("myconf")
    ridge = yaml.safe_load((CONF / "field" / "ridge.yaml").read_text())
    ridge["field"]["components"][0]["sigma_across"] = 0.3
    ridge["scenario"]["name"] = "my_ridge"
    (d / "field").mkdir()
    (d / "field" / "my_ridge.yaml").write_text("# @package _global_\n" + yaml.safe_dump(ridge))
    (d / "sweeps").mkdir()
    (d / "sweeps" / "mine.yaml").write_text(
        yaml.safe_dump({"overrides": ["field=my_ridge", "cluster_size=0.4,0.6"]})
    )
    return d, ridge


def test_a_users_field_and_sweep_from_config_dir(user_dir):
    d, ridge = user_dir
    _, argv = cli.hydra_flags(["--config-dir", str(d), "sweep=mine", "trials=2"])
    plan = parse(argv)
    assert plan.axes == [("cluster_size", ["0.4", "0.6"])]
    cfg, choices = config.compose_with_choices(plan.fixed)
    assert choices["field"] == "my_ridge" and cfg.scenario.name == "my_ridge"
    # The same field written inline on the command line over the shipped ridge.
    comp = ridge["field"]["components"][0]
    inline = config.build(
        config.compose(
            [
                "field=ridge",
                "field.components=[{" + ", ".join(f"{k}: {v}" for k, v in comp.items()) + "}]",
            ]
        )
    )[0].field
    for a, b in zip(config.build(cfg)[0].field, inline, strict=True):
        np.testing.assert_array_equal(a, b)
    assert "my_ridge" in config.group_choices("field", [d])
    with pytest.raises(ConfigError, match="known: .*my_ridge"):
        config.compose([*argv[:1], "field=my_ridg"])
    with pytest.raises(ConfigError, match="no such sweep; known: .*mine"):
        parse([*argv[:1], "sweep=mien"])
    assert "my_ridge" not in config.group_choices("field")  # the shipped ones are untouched


MAINS = [
    "jaxnav.sweep",
    "jaxnav.tune",
    "jaxnav.merge",
    "jaxnav.bench",
    "jaxnav.analysis.figures",
    "jaxnav.analysis.tables",
    "jaxnav.analysis.paper",
    "jaxnav.analysis.compare",
    "jaxnav.analysis.animate",
    "jaxnav.calibrate",
    "jaxnav.analysis.calibration_docs",
    "jaxnav.analysis.fidelity_docs",
    "jaxnav.sensitivity",
    "jaxnav.analysis.sensitivity",
    "jaxnav.analysis.tuning_docs",
    "jaxnav.analysis.sensitivity_docs",
    "jaxnav.runs",
    "jaxnav.analysis.runs_docs",
]


def _exit_status(call) -> int:
    """The status ``call`` exits with: a SystemExit's code, else 0."""
    try:
        call()
    except SystemExit as end:
        return end.code or 0
    return 0


def _main(module):
    import importlib

    return importlib.import_module(module).main


@pytest.mark.parametrize("module", MAINS)
def test_every_entry_point_has_help_and_refuses_bad_arguments_in_one_line(module, capsys, tmp_path):
    assert _exit_status(lambda: _main(module)(["--help"])) == 0
    assert "usage:" in capsys.readouterr().out
    with pytest.raises(SystemExit) as end:
        _main(module)(["--no-such-flag", str(tmp_path)])
    assert end.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--no-such-flag" in err, err


@pytest.mark.parametrize(
    "module",
    [
        "jaxnav.analysis.figures",
        "jaxnav.analysis.compare",
        "jaxnav.analysis.animate",
        "jaxnav.merge",
    ],
)
def test_a_directory_without_a_sweep_is_refused_in_one_line(module, capsys, tmp_path):
    with pytest.raises(SystemExit) as end:
        _main(module)([str(tmp_path)])
    assert end.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(tmp_path) in err, err


def test_progress_in_a_file_is_one_line_per_refresh():
    out = io.StringIO()
    with progress_bar(3, file=out, mininterval=0) as bar:
        for _ in range(3):
            bar.update()
    text = out.getvalue()
    assert "\r" not in text and text.endswith("\n")
    assert text.splitlines()[-1].count("3/3") == 1
    assert all("sweep" in line for line in text.splitlines())


def test_the_short_module_names_are_the_moved_modules_themselves():
    """``jaxnav.field`` (the documented path) is ``jaxnav.model.field``, one module object,
    whether reached by import or as an attribute; likewise every module of both parts."""
    import importlib

    import jaxnav

    for name in jaxnav._MODEL + jaxnav._ENGINE:
        part = "model" if name in jaxnav._MODEL else "engine"
        real = importlib.import_module(f"jaxnav.{part}.{name}")
        assert importlib.import_module(f"jaxnav.{name}") is real, name
        assert getattr(jaxnav, name) is real, name
    from jaxnav.field import value_and_projection

    model_field = importlib.import_module("jaxnav.model.field")
    assert value_and_projection is model_field.value_and_projection


def test_the_clones_analysis_is_jaxnav_analysis():
    """From a clone, ``analysis.X`` is the module ``jaxnav.analysis.X`` itself, and
    ``python -m analysis.figures`` runs it under the name it was called by; an ``analysis``
    module that does not exist is not found."""
    import importlib
    import subprocess
    import sys

    import analysis.tables

    from jaxnav.analysis import tables

    assert analysis.tables is tables
    assert importlib.util.find_spec("analysis.no_such_module") is None
    # python -m sets sys.argv[0] to the spec's origin (JAX reads sys.argv): the real file
    assert importlib.util.find_spec("analysis.tables").origin == tables.__file__
    out = subprocess.run(
        [sys.executable, "-m", "analysis.figures", str(ROOT / "no-such-run")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith("analysis.figures: error: "), out.stderr


def test_import_jaxnav_loads_its_names_on_use():
    """``import jaxnav`` imports neither JAX nor the statistics and table libraries; the
    first use of a name imports what it needs."""
    import subprocess
    import sys

    code = (
        "import sys, jaxnav; heavy = ('jax', 'scipy', 'statsmodels', 'pandas', 'matplotlib');"
        "print(sorted(m for m in heavy if m in sys.modules));"
        "jaxnav.simulate; print('jax' in sys.modules, 'jaxnav.field' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["[]", "True False"], out.stdout


@pytest.mark.parametrize("module", ["jaxnav.sweep", "jaxnav.tune"])
def test_help_into_a_closed_pipe_ends_without_a_traceback(module):
    """``python -m jaxnav.sweep --help | head``: the reader may be gone before the help is
    written; the command then stops quietly rather than with a BrokenPipeError traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", module, "--help"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()  # before the help is composed (about a second): every write fails
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 1 and "Traceback" not in err and "BrokenPipe" not in err, err
