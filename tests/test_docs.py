"""The README and the documentation pages (docs/, built by ``mkdocs build --strict`` in CI):
what they promise exists. The README keeps the install and test commands that ``.ci/run``
follows; every link resolves; every ``python -m`` command and every ``jaxnav.*`` name they
mention exists; the configuration reference lists every key of the schema; the results
contract lists every column a trial writes."""

import importlib
import importlib.util
import re
from pathlib import Path

import pytest

from jaxnav.engine import config

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
PAGES = [README, *sorted(DOCS.glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
MODULE_COMMAND = re.compile(r"python -m ([\w.]+)")
NAME = re.compile(r"`(jaxnav(?:\.\w+)+)`")
EXTERNAL = {"build"}  # python -m build: the wheel's builder, not part of jaxnav


def test_the_readme_is_short_and_keeps_the_commands_ci_follows():
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    assert 'pip install -e ".[dev]"' in text  # .ci/run: "install the project as the README says"
    assert re.search(r"^pytest -q\b", text, re.M)  # .ci/run: "the README's test command"
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -q -e ".[dev]"' in ci and re.search(r"^pytest -q$", ci, re.M)
    assert "mkdocs build --strict" in ci


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_resolves(page):
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = target.split("#", 1)[0]
        if page.parent == DOCS and path.startswith("reference/"):
            continue  # the API reference, generated when the site is built
        assert (page.parent / path).exists(), f"{page.name}: {target}"


def test_every_documented_command_and_name_exists():
    commands, names = set(), set()
    for page in PAGES:
        text = page.read_text()
        commands |= set(MODULE_COMMAND.findall(text)) - EXTERNAL
        names |= set(NAME.findall(text))
    assert "jaxnav.sweep" in commands and len(commands) > 10
    for module in sorted(commands):
        assert importlib.util.find_spec(module) is not None, f"python -m {module}"
    for name in sorted(names):
        parts = name.split(".")
        for i in range(len(parts), 0, -1):  # the longest importable prefix, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ModuleNotFoundError:
                continue
            for attr in parts[i:]:
                assert hasattr(obj, attr), name
                obj = getattr(obj, attr)
            break
        else:
            raise AssertionError(name)


def test_every_generated_block_is_closed_and_names_a_script_that_writes_it():
    """The blocks a script rewrites (jaxnav.analysis.blocks): each opened, then closed, once, and
    named after a module of ``analysis`` that exists."""
    from jaxnav.analysis import blocks

    owners = {}
    for page in PAGES:
        marks = blocks.MARKER.findall(page.read_text())
        opened = [(script, key) for slash, script, key in marks if not slash]
        assert [(s, k) for slash, s, k in marks] == [m for m in opened for _ in (0, 1)], page
        assert len(set(opened)) == len(opened), page
        for script, _ in opened:
            module = importlib.import_module(f"jaxnav.analysis.{script}")
            # the page it rewrites is this one (a script's paths follow the package's place)
            assert getattr(module, "PAGE", page) in PAGES or page in module.MAIN_PAGES, script
            owners.setdefault(script, set()).add(page.name)
    assert owners["fidelity_docs"] == {"fidelity.md"}
    assert owners["calibration_docs"] == {"calibration.md"}
    assert owners["tuning_docs"] == {"tuning.md"}
    assert owners["sensitivity_docs"] == {"sensitivity.md"}


def test_the_configuration_reference_lists_every_key_group_choice_and_sweep():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "scripts" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = (DOCS / "configuration.md").read_text()
    assert hooks.BEGIN in page and hooks.END in page
    text = hooks.config_reference()
    for key in config.known_keys():
        assert f"| `{key}` |" in text, key
    for group in config.GROUPS:
        for choice in config.group_choices(group):
            assert f"| `{choice}`" in text, (group, choice)
    from jaxnav.engine.plan import sweep_names

    for name in sweep_names():
        assert f"| `{name}` |" in text, name
    assert "| `tune.method` |" in text and "| `calibrate.generations` |" in text


def test_the_results_contract_lists_every_column_of_a_trial():
    import jax

    import jaxnav

    params, static = jaxnav.paper_params(4, noise="paper")
    results = jax.eval_shape(
        lambda p, k: jaxnav.simulate(p, k, static)[0],
        jaxnav.batch.broadcast(params, 2),
        jaxnav.trial_keys(0, range(2)),
    )
    page = (DOCS / "sweeps.md").read_text()
    contract = page.split("## `results.parquet`", 1)[1].split("\n## ", 1)[0]
    for column in results:
        assert f"`{column}`" in contract, column


def test_the_results_contract_states_the_ranks_the_code_computes():
    from jaxnav.engine import stats

    page = (DOCS / "sweeps.md").read_text()
    section = page.split("## Percentile ranks and inside", 1)[1].split("\n## ", 1)[0]
    lo, hi = stats.INSIDE
    assert f"a rank in [{lo:g}, {hi:g}]" in section and f"{hi - lo:g} %" in section
    assert f"at most {stats.MEAN_RANK_DRAWS:,} of them" in section
    assert f'kind "{stats.RANK_KIND}"' in section
    for page in ("fidelity.md", "calibration.md"):
        assert "sweeps.md#percentile-ranks-and-inside" in (DOCS / page).read_text(), page


def test_the_import_contracts_hold_and_cover_every_module():
    """`lint-imports` (the contracts in pyproject.toml: commands over analysis over the engine
    over the model; the engine's parts; the model's layers in Fig. 1's order) passes, and
    every module of the top level, of ``analysis``, of the engine and of the model is named in
    a layer, so a new one cannot slip past."""
    import subprocess
    import sys
    import tomllib

    # In a process of its own: import-linter reconfigures logging, which would silence
    # jaxnav's loggers for the tests that follow.
    check = (
        "import sys; from importlinter.cli import lint_imports; "
        f"sys.exit(lint_imports(config_filename={str(ROOT / 'pyproject.toml')!r}, "
        "no_cache=True))"
    )
    run = subprocess.run([sys.executable, "-c", check], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    named = {
        m.strip()
        for c in contracts["contracts"]
        if not c.get("containers")
        for layer in c["layers"]
        for m in layer.replace(":", "|").split("|")
    }
    modules = {
        f"{pkg}.{p.stem}"
        for pkg in ("jaxnav", "jaxnav.analysis")
        for p in ROOT.joinpath(*pkg.split(".")).iterdir()
        if not p.stem.startswith("_") and (p.suffix == ".py" or (p / "__init__.py").is_file())
    } - {"jaxnav.analysis"}  # a package of parts, each named
    assert modules <= named, sorted(modules - named)
    for contract in contracts["contracts"]:
        for container in contract.get("containers", []):
            folder = ROOT.joinpath(*container.split("."))
            children = {
                p.stem
                for p in folder.iterdir()
                if not p.stem.startswith("_")
                and (p.suffix == ".py" or (p / "__init__.py").is_file())
            }
            layered = {m.strip() for layer in contract["layers"] for m in layer.split("|")}
            assert children == layered, (container, sorted(children ^ layered))
