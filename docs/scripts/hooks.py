"""MkDocs hooks for the jaxnav site (``hooks:`` in ``mkdocs.yml``).

- ``configuration.md``: the block between ``<!-- config-reference -->`` and
  ``<!-- /config-reference -->`` is replaced, at build time, by tables generated from the
  schema in ``jaxnav/engine/config/schema.py`` (through ``jaxnav.cli.keys_table``, the
  code that writes ``--help``), the shipped config groups in ``conf/`` and the named sweeps
  in ``sweeps/``.
  There is no second, hand-written list of keys to keep in step.

``python docs/scripts/hooks.py`` prints the generated reference (what the page shows).
"""

from __future__ import annotations

from pathlib import Path

BEGIN, END = "<!-- config-reference -->", "<!-- /config-reference -->"


def _cell(text) -> str:
    """Prose for a Markdown table cell (brackets are units and ranges, not links)."""
    text = str(text).replace("|", r"\|").replace("\n", " ").strip()
    return text.replace("[", r"\[").replace("]", r"\]")


def _code(text) -> str:
    """A code span for a Markdown table cell."""
    text = str(text).replace("|", r"\|").replace("\n", " ").strip()
    return f"`{text}`" if text else ""


def _short(value, width: int = 48) -> str:
    import json

    text = (
        "null"
        if value is None
        else (json.dumps(value) if isinstance(value, list | dict) else str(value))
    )
    text = text.lower() if isinstance(value, bool) else text
    return text if len(text) <= width else text[: width - 3] + "..."


def _comment(path: Path) -> str:
    """The leading comment block of a YAML file, without ``# @package`` lines; for a file a
    tool wrote (its header starts with the tool's command), which tool."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        if not line.startswith("# @package"):
            lines.append(line.lstrip("#").strip())
    if lines and lines[0].startswith("python -m "):
        tool = lines[0].split()[2]
        return (
            f"Written by python -m {tool}; the file's header holds the command, the fitted "
            "values and their scores."
        )
    return " ".join(lines)


def _flat(tree, prefix: str = "") -> dict:
    if isinstance(tree, dict):
        out = {}
        for k, v in tree.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: tree}


def _keys_rows(rows: list[list[str]]) -> list[str]:
    out = ["| key | type | unit | allowed | default | meaning |", "|:--|:--|:--|:--|:--|:--|"]
    for key, type_, unit, allowed, value, note in rows:
        out.append(
            f"| `{key}` | {_cell(type_)} | {_cell(unit)} | {_cell(allowed)} | "
            f"{_code(value)} | {_cell(note)} |"
        )
    return out


def config_reference() -> str:
    """The generated part of ``configuration.md``, as Markdown."""
    from omegaconf import OmegaConf

    from jaxnav import calibrate, cli, tune
    from jaxnav.engine import config, plan

    cfg, choices = config.compose_with_choices([])
    default = _flat(OmegaConf.to_container(cfg))
    out = [
        "## Config groups",
        "",
        "`GROUP=NAME` selects one file of `conf/GROUP/` (or of `DIR/GROUP/` with "
        "`--config-dir DIR`); a comma list `GROUP=a,b` makes a sweep axis. The default "
        'choice is marked *(default)*. "Sets" lists the keys whose value differs from '
        "the default composition.",
        "",
    ]
    for group in (*config.GROUPS, *config.RUN_GROUPS):
        out += [f"### `{group}`", "", "| choice | what it is | sets |", "|:--|:--|:--|"]
        for name in config.group_choices(group):
            path = config.CONF_DIR / group / f"{name}.yaml"
            about = _comment(path) if path.exists() else ""
            mark = " *(default)*" if name == choices.get(group) else ""
            diff = _flat(OmegaConf.to_container(config.compose([f"{group}={name}"])))
            sets = [f"`{k}={_short(v)}`" for k, v in diff.items() if default.get(k) != v]
            out.append(f"| `{name}`{mark} | {_cell(about)} | {', '.join(sets)} |")
        out.append("")

    out += [
        "## Named sweeps",
        "",
        "`sweep=NAME` runs `sweeps/NAME.yaml` (`sweep=PATH.yaml` runs any sweep file, "
        "for example the `tuned.yaml` that `jaxnav.tune` writes); overrides on the "
        "command line come after the file's.",
        "",
        "| sweep | what it is | overrides |",
        "|:--|:--|:--|",
    ]
    import yaml

    for name in plan.sweep_names():
        path = config.SWEEPS_DIR / f"{name}.yaml"
        overrides = (yaml.safe_load(path.read_text()) or {}).get("overrides", [])
        out.append(
            f"| `{name}` | {_cell(_comment(path))} | {'<br>'.join(_code(o) for o in overrides)} |"
        )
    out.append("")

    sections = {"": "Runner keys", "sim": "Simulation (`sim.*`)"}
    rows = cli.keys_table(cfg)
    out += [
        "## Keys",
        "",
        "Every key of the schema (`jaxnav/engine/config/schema.py`), with its type, unit, "
        "allowed values and its value in the default composition (`scenario=exp4`, "
        "`noise=paper`, the others `paper` / `omnidrive`); a group's choice changes "
        'the defaults of its keys (see "sets" above). `python -m jaxnav.sweep --help '
        "[overrides]` prints the same table with the values the overrides compose to.",
        "",
    ]
    order = ["", *config.GROUPS, "sim"]
    head = {r[0].split(".")[0] if "." in r[0] else "" for r in rows}
    order += sorted(head - set(order))
    for section in order:
        part = [r for r in rows if (r[0].split(".")[0] if "." in r[0] else "") == section]
        if not part:
            continue
        title = sections.get(section, f"`{section}.*`")
        out += [f"### {title}", "", *_keys_rows(part), ""]

    out += [
        "## Tool keys",
        "",
        "The tools take every override above for the configuration they simulate, and "
        "their own keys as `PREFIX.KEY=value` (defaults from `conf/tune.yaml` and "
        "`conf/calibrate.yaml`); `--help` of each tool prints the same tables.",
        "",
    ]
    tools = [
        (
            "`python -m jaxnav.tune`: `tune.*`",
            tune.TuneConfig,
            "tune",
            OmegaConf.structured(tune.compose_tune([])),
        ),
        (
            "`python -m jaxnav.calibrate`: `calibrate.*`",
            calibrate.CalibrateConfig,
            "calibrate",
            OmegaConf.structured(calibrate.compose_calibrate([])),
        ),
    ]
    for title, schema, prefix, values in tools:
        out += [f"### {title}", "", *_keys_rows(cli.keys_table(values, schema, f"{prefix}.")), ""]
    return "\n".join(out)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if BEGIN not in markdown:
        return markdown
    head, rest = markdown.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + config_reference() + "\n" + tail


if __name__ == "__main__":
    print(config_reference())
