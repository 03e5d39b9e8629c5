"""What a user configures is what composes: presets, their order, user files, named sweeps.

The expected values are merged here from the files themselves, in the order that
docs/configuration.md ("Which value wins") states, independently of Hydra's defaults list.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from jaxnav.engine import config, plan
from jaxnav.engine.config import ConfigError

ORDER = ("robot", "controller", "scenario", "noise", "field")  # the documented order
DEFAULTS = {
    "robot": "omnidrive",
    "controller": "paper",
    "scenario": "exp4",
    "noise": "paper",
    "field": "paper",
}


def file_values(group: str, choice: str, dirs=()) -> dict:
    """The values ``group=choice`` sets, as a dict from the config's root: its own defaults
    (files of the same group) first, then its body, under its package."""
    path = config.group_file(group, choice, dirs)
    text = path.read_text()
    body = yaml.safe_load(text) or {}
    own = body.pop("defaults", [])
    out: dict = {}
    for entry in own:
        if entry != "_self_":
            merge(out, file_values(group, entry, dirs))
    glob = text.startswith("# @package _global_")
    merge(out, body if glob else {group: body})
    return out


def merge(into: dict, new: dict) -> dict:
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            merge(into[k], v)
        else:
            into[k] = v
    return into


def leaves(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def expected(choices: dict[str, str], dirs=()) -> dict:
    out: dict = {}
    for g in ORDER:
        merge(out, file_values(g, choices[g], dirs))
    return out


def check_composes(overrides: list[str], choices: dict[str, str], dirs=()) -> None:
    cfg = config.compose(overrides)
    chosen = {**DEFAULTS, **choices}
    for key, value in leaves(expected(chosen, dirs)):
        got = OmegaConf.select(cfg, key)
        got = OmegaConf.to_container(got) if OmegaConf.is_config(got) else got
        if key.startswith("controller.params.") and str(value).endswith((".npy", ".npz")):
            # A law's array file composes to its path, beside the controller file.
            beside = config.group_file("controller", chosen["controller"], dirs).parent
            value = str((beside / value).resolve())
        assert got == value, f"{' '.join(overrides)}: {key} composes to {got!r}, not {value!r}"


PRESETS = [
    (g, c) for g in ("noise", "controller", "scenario", "robot") for c in config.group_choices(g)
]


@pytest.mark.parametrize("group, choice", PRESETS)
def test_every_shipped_preset_composes_to_its_values_alone_and_with_each_field(group, choice):
    # noise=calibrated once composed before robot and controller: its fitted v_max and gains
    # were replaced by the defaults' (0.3 m/s, 1.0).
    check_composes([f"{group}={choice}"], {group: choice})
    for f in config.group_choices("field"):
        check_composes([f"{group}={choice}", f"field={f}"], {group: choice, "field": f})


def test_the_calibrated_preset_is_the_fitted_model_and_a_field_keeps_its_start():
    cfg = config.compose(["noise=calibrated"])
    fitted = file_values("noise", "calibrated")
    assert cfg.robot.v_max_m_s == fitted["robot"]["v_max_m_s"] != 0.3
    assert cfg.controller.k_d == fitted["controller"]["k_d"] != 1.0
    assert cfg.scenario.start_heading_rad == fitted["scenario"]["start_heading_rad"]
    top = config.compose(["field=hill_top", "noise=calibrated"])
    assert top.scenario.start_heading_rad == 3.14  # the field's, not the preset's 0.61


@pytest.fixture
def shadow(tmp_path: Path) -> Path:
    """A user's directory with files of the shipped names noise/paper, noise/harsh and
    controller/proportional, each changing one value."""
    for group, name, key, value in [
        ("noise", "paper", "sensor_sigma", 0.0123),
        ("noise", "harsh", "dropout_prob", 0.77),
        ("controller", "proportional", "band", 0.33),
    ]:
        src = yaml.safe_load(config.group_file(group, name).read_text())
        src[key] = value
        (tmp_path / group).mkdir(exist_ok=True)
        (tmp_path / group / f"{name}.yaml").write_text(yaml.safe_dump(src))
    return tmp_path


def test_a_user_file_with_a_shipped_name_wins(shadow):
    search = f"hydra.searchpath=[file://{shadow}]"
    assert config.compose([search]).noise.sensor_sigma == 0.0123
    assert config.compose([search, "noise=harsh"]).noise.dropout_prob == 0.77
    assert config.compose([search, "controller=proportional"]).controller.band == 0.33
    check_composes([search, "noise=harsh"], {"noise": "harsh"}, [shadow])
    assert config.compose([]).noise.sensor_sigma == 0.003  # the shipped one, without


def test_a_user_directory_holding_the_primary_configs_name_is_refused(tmp_path):
    (tmp_path / "jaxnav.yaml").write_text("seed: 1\n")
    with pytest.raises(ConfigError, match="jaxnav.yaml: the name of jaxnav's own primary"):
        config.compose([f"hydra.searchpath=[file://{tmp_path}]"])


def test_the_command_line_wins_over_a_named_sweep_wherever_it_stands():
    for argv in (["trials=100", "sweep=missions"], ["sweep=missions", "trials=100"]):
        p = plan.parse(argv)
        assert "trials=100" in p.fixed and "trials=500" not in p.fixed, argv
    p = plan.parse(["noise=paper", "sweep=paper"])
    assert p.swept == ["scenario"] and "noise=paper" in p.fixed


def test_a_misspelled_top_level_key_in_a_users_file_is_refused_with_the_file(tmp_path):
    (tmp_path / "field").mkdir()
    typo = tmp_path / "field" / "typo.yaml"
    typo.write_text("# @package _global_\nscenaro:\n  duration_s: 3.0\n")
    with pytest.raises(ConfigError) as err:
        config.compose([f"hydra.searchpath=[file://{tmp_path}]", "field=typo"])
    assert str(err.value) == f"scenaro: no such key (set in {typo}); did you mean scenario?"


def test_the_usage_pages_help_excerpt_is_the_commands_output():
    page = (Path(__file__).parents[1] / "docs" / "usage.md").read_text()
    excerpt = page.split("An excerpt of `--help`")[1].split("```text\n")[1].split("```")[0]
    out = subprocess.run(
        [sys.executable, "-m", "jaxnav.sweep", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    shown = [line for line in excerpt.splitlines() if line.strip() != "..."]
    assert len(shown) > 5
    for line in shown:
        assert line.rstrip() in [o.rstrip() for o in out], line


def test_no_config_file_cites_a_readme_section():
    # conf/tune.yaml once pointed at README sections that had moved to docs/tuning.md.
    root = Path(__file__).parents[1] / "conf"
    for f in root.rglob("*.yaml"):
        assert "README" not in f.read_text(), f


@pytest.mark.parametrize(
    "schema, group, choice",
    [
        (config.RobotConfig, "robot", "omnidrive"),
        (config.ControllerConfig, "controller", "paper"),
        (config.ScenarioConfig, "scenario", "exp4"),
    ],
)
def test_the_schemas_defaults_are_the_default_files_values(schema, group, choice):
    # The defaults are written twice (the schema and the group's default file): held equal.
    import dataclasses

    values = file_values(group, choice)[group]
    defaults = {f.name: getattr(schema(), f.name) for f in dataclasses.fields(schema)}
    assert set(values) == set(defaults)
    assert {k: v for k, v in values.items() if defaults[k] != v} == {}


def _parse_and_compose(overrides):
    """What a sweep does first with its overrides: its grid's points, then their config
    (an override that does not parse is refused by the first, a bad file or choice by the
    second)."""
    plan.parse(overrides).points()
    config.compose(overrides)


def test_bad_input_is_one_config_error_and_a_bug_is_itself(tmp_path, monkeypatch):
    """A broken YAML file of the user's, a group choice that does not exist and an override
    that does not parse each become a ConfigError (one line, exit 2); an error of jaxnav's
    own code in the same composition surfaces as itself, not as "bad config"."""
    (tmp_path / "scenario").mkdir()
    (tmp_path / "scenario" / "broken.yaml").write_text("foo: [1, 2\n")
    for overrides, says in [
        ([f"hydra.searchpath=[{tmp_path}]", "scenario=broken"], "broken.yaml"),
        (["scenario=nope"], "no such scenario"),
        (["cluster_size=[1"], "cannot parse"),
    ]:
        with pytest.raises(ConfigError, match=says):
            _parse_and_compose(overrides)
    compose_module = sys.modules["jaxnav.engine.config.compose"]

    def bug(*args, **kwargs):
        raise TypeError("a bug in jaxnav")

    monkeypatch.setattr(compose_module, "typed", bug)
    with pytest.raises(TypeError, match="a bug in jaxnav"):
        config.compose(["scenario=exp1"])
