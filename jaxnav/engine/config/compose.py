"""Composing ``conf/`` with Hydra and command-line overrides, and explaining a bad override
in one line that names the key, the value and what is allowed."""

from __future__ import annotations

import dataclasses
import difflib
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, cast

from omegaconf import DictConfig, OmegaConf

from jaxnav.engine.config import laws
from jaxnav.engine.config.keys import known_keys
from jaxnav.engine.config.schema import CONF_DIR, Config, ConfigError
from jaxnav.engine.config.validate import validate

if TYPE_CHECKING:
    from hydra.core.config_search_path import ConfigSearchPath


def compose(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """The composed, type-checked and validated config of ``conf/jaxnav.yaml`` with Hydra
    overrides.

    Args:
        overrides: Hydra overrides (``key=value``, ``group=choice``, ``+key=value``);
            ``hydra.searchpath=[DIR, ...]`` adds the config groups of the user's
            directories, whose files win over shipped ones of the same name.

    Returns:
        The config, typed by the schema (``typed``), without its ``hydra`` key.

    Raises:
        ConfigError: for a bad override or value, in one line (``compose_with_choices``).
    """
    return compose_with_choices(overrides)[0]


# Hydra's primary config: conf/jaxnav.yaml. Not "config": the user's directories come first
# in the search path, and a run directory given as --config-dir holds a config.yaml.
PRIMARY = "jaxnav"


def search_path(dirs: list[Path] | tuple[Path, ...] = ()) -> ConfigSearchPath:
    """Hydra's config search path: its own configs, then the user's directories ``dirs`` in
    order, then the shipped ``conf/``. The first match wins, so a user's ``noise/paper.yaml``
    is the ``noise=paper`` that composes (Hydra puts ``hydra.searchpath`` after the primary
    config's directory).

    Args:
        dirs: the user's config directories (``search_dirs``), first the one that wins.

    Returns:
        Hydra's ``ConfigSearchPath``, for ``Hydra.create_main_hydra2``.
    """
    from hydra._internal.utils import create_config_search_path

    csp = create_config_search_path(None)  # Hydra's own, plugins', then "schema", last
    for d in [*dirs, CONF_DIR]:
        csp.prepend("main" if d == CONF_DIR else "jaxnav-user", f"file://{d}", anchor="schema")
    return csp


def _raw_compose(overrides) -> DictConfig:
    """Hydra's composition of ``conf/jaxnav.yaml`` with ``overrides``, its ``hydra`` key
    kept; not typed, not checked."""
    from hydra import compose as hydra_compose
    from hydra import version
    from hydra._internal.hydra import Hydra
    from hydra.core.global_hydra import GlobalHydra

    version.setbase("1.3")
    GlobalHydra.instance().clear()
    Hydra.create_main_hydra2(
        task_name="jaxnav", config_search_path=search_path(search_dirs(overrides))
    )
    try:
        return hydra_compose(
            config_name=PRIMARY, overrides=list(overrides), return_hydra_config=True
        )
    finally:
        GlobalHydra.instance().clear()


def compose_with_choices(
    overrides: list[str] | tuple[str, ...] = (),
) -> tuple[DictConfig, dict[str, str]]:
    """``compose``, and the choice of each config group (``{"scenario": "exp4", ...}``).

    With ``HYDRA_FULL_ERROR=1`` Hydra's and OmegaConf's errors pass through as they are;
    an error that is not bad input (``input_errors``) passes through as the bug it is.

    Args:
        overrides: Hydra overrides, as for ``compose``.

    Returns:
        (config, choices): the config as ``compose`` gives it, and group -> its choice for
        each of ``GROUPS``.

    Raises:
        ConfigError: in one line (``explain``), for an override or a config file that
            Hydra, OmegaConf or the YAML parser refuse, a bad ``hydra.searchpath``
            (``search_dirs``), a group given several choices (``group=a,b``), a top-level
            key no schema has, a law's parameter its controller file does not declare,
            parameters without a law, a missing array file, or a value ``validate``
            refuses.
    """
    try:
        try:
            raw = _raw_compose(overrides)
        except ValueError as err:
            # OmegaConf applying an override raises the builtin for a sub-key of a list
            # (scenario.then.x=1: its int("x")); anywhere else a ValueError is a bug.
            if isinstance(err, ConfigError) or os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            raise explain(err, overrides) from err
        choices = {g: raw.hydra.runtime.choices.get(g) for g in (*GROUPS, *RUN_GROUPS)}
        for g, c in choices.items():
            if c is None:  # Hydra's list of choices ([a, b]): several files at once
                raise ConfigError(
                    f"{g}={_given(g, overrides)}: a group takes one choice; "
                    f"a comma list ({g}=a,b) makes a sweep axis"
                )
        _refuse_unknown_top_keys(raw, choices, search_dirs(overrides))
        cfg = typed(raw)  # drops the hydra key
        _own_law(cfg, choices["controller"], search_dirs(overrides))
    except input_errors() as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1" or isinstance(err, ConfigError):
            raise
        raise explain(err, overrides) from err
    validate(cfg)
    return cfg, choices


GROUPS = ("scenario", "field", "noise", "robot", "controller")
# Groups of how a run is kept, not of what it computes: none of their keys is in a sweep's
# identity, and none is a sweep axis.
RUN_GROUPS = ("tracker",)


def input_errors() -> tuple[type[Exception], ...]:
    """The exceptions that mean bad input rather than a bug of jaxnav: ours
    (``ConfigError``), Hydra's, OmegaConf's and a YAML file's. ``except
    input_errors()`` turns those into one line for the user and lets any other error
    surface as the bug it is."""
    import yaml
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return (ConfigError, HydraException, OmegaConfBaseException, yaml.YAMLError)


def search_dirs(overrides: list[str] | tuple[str, ...]) -> list[Path]:
    """The user's config directories that the last ``hydra.searchpath=[...]`` override names
    (``file://`` or plain paths; ``pkg://`` entries are Hydra's alone), in order.

    Args:
        overrides: Hydra overrides; only ``hydra.searchpath=`` ones count (also with ``+``
            or ``~``).

    Returns:
        The directories (empty if no override names any).

    Raises:
        ConfigError: if the override does not parse or is not a list of strings, or a
            directory holds a ``jaxnav.yaml`` (the primary config's name) or does not exist.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    given = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") == "hydra.searchpath"]
    if not given:
        return []
    try:
        value = OverridesParser.create().parse_override(given[-1]).value()
    except input_errors() as err:
        raise ConfigError(
            f"{given[-1]}: cannot parse it; write hydra.searchpath=[DIR, ...] (or --config-dir DIR)"
        ) from err
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(
            f"{given[-1]}: not a list of directories; write "
            f"hydra.searchpath=[DIR, ...] (or --config-dir DIR)"
        )
    dirs = [Path(v.removeprefix("file://")) for v in value if not v.startswith("pkg://")]
    for d in dirs:
        if (d / f"{PRIMARY}.yaml").is_file():
            raise ConfigError(
                f"hydra.searchpath: {d / PRIMARY}.yaml: the name of jaxnav's own primary "
                f"config; rename that file (a directory of yours holds group files: field/, "
                f"scenario/, noise/, robot/, controller/, sweeps/)"
            )
        if not d.is_dir():
            raise ConfigError(
                f"hydra.searchpath: {d}: no such directory; give directories "
                f"that hold field/, scenario/, noise/, robot/, controller/ or "
                f"sweeps/ files"
            )
    return dirs


def group_choices(group: str, dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The choices of a config group: the shipped ``conf/GROUP/*.yaml`` and those of the
    user's directories ``dirs``, sorted.

    Args:
        group: the config group (``scenario``, ``field``, ``noise``, ...).
        dirs: the user's config directories (``search_dirs``).

    Returns:
        The choices' names (file stems), each once.
    """
    return sorted({p.stem for d in [*dirs, CONF_DIR] for p in (d / group).glob("*.yaml")})


OVERRIDE_FORMS = (
    "write key=value, a comma list (key=a,b) or a range (key='range(0,1,0.1)'), with no empty items"
)


def explain(err: Exception, overrides: list[str] | tuple[str, ...] = ()) -> ConfigError:
    """A Hydra or OmegaConf error as one ``ConfigError`` line for the user, who gave
    ``overrides`` (their ``hydra.searchpath`` names the user's config directories).

    It names the place of a YAML error; the known choices of a missing group file; for an
    unknown key, a law's parameter the controller file does not declare, the choices of
    the group that set the key, or the nearest known key; the type a key takes; the forms
    of an override.

    Args:
        err: the error (Hydra's, OmegaConf's, a YAML parser's, or another).
        overrides: the overrides the user gave.

    Returns:
        The ``ConfigError`` to raise (at least the error's first line, where none of those
        applies).
    """
    import yaml
    from hydra.errors import (
        ConfigCompositionException,
        MissingConfigException,
        OverrideParseException,
    )
    from omegaconf.errors import ConfigKeyError, ValidationError

    msg = str(err)
    dirs = search_dirs(overrides)
    if isinstance(err, yaml.MarkedYAMLError) and err.problem_mark is not None:
        mark = err.problem_mark
        where = f"{mark.name}, line {mark.line + 1}, column {mark.column + 1}"
        return ConfigError(f"{where}: not valid YAML ({err.problem or err.context})")
    if isinstance(err, MissingConfigException) and (
        m := re.search(r"Could not find '(\w+)/([^']*)'", msg)
    ):
        group, choice = m.groups()
        known = group_choices(group, dirs)
        return ConfigError(f"{group}={choice}: no such {group}; known: {', '.join(known)}")
    if isinstance(err, ConfigCompositionException | ConfigKeyError) and (
        m := re.search(r"(?:override|Key) '([^']+)'", msg)
    ):
        key = m.group(1)
        if key.startswith("controller.params."):
            choice = _given("controller", overrides)
            choice = default_choice("controller") if choice == "?" else choice
            return laws.undeclared(key.split(".", 2)[2], choice, declared_params(choice, dirs))
        if key in known_keys() and key.split(".")[0] in GROUPS:
            return _key_of_other_choices(key, overrides, dirs)
        near = difflib.get_close_matches(key, known_keys(), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]}?" if near else "; see conf/ for the keys"
        return ConfigError(f"{key}: no such key{hint}")
    if isinstance(err, ValidationError) and (m := re.search(r"full_key: (\S+)", msg)):
        key = m.group(1)
        given = re.search(r"Value '(.*)' (?:of type|is not)", msg)
        value = given.group(1) if given else _given(key, overrides)
        found = re.search(r"converted to (\w+)|not a valid (\w+)|not a (ListConfig)", msg)
        kind = {
            "Float": "a number",
            "float": "a number",
            "Integer": "a whole number",
            "int": "a whole number",
            "Boolean": "true or false",
            "bool": "true or false",
            "ListConfig": "a list [a, b, ...]",
        }.get(next((k for k in found.groups() if k), "") if found else "", "another type")
        return ConfigError(f"{key}={value!r}: not a valid value; {key} takes {kind}")
    if isinstance(err, OverrideParseException):
        return ConfigError(f"{msg.splitlines()[0]}: {OVERRIDE_FORMS}")
    line = msg.splitlines()[0] if msg else type(err).__name__
    # Hydra names no key when an override indexes into a list (scenario.then.x=1): name the
    # first override whose key is neither a schema key nor a group nor Hydra's.
    odd = [
        o
        for o in overrides
        if (k := o.split("=", 1)[0].lstrip("+~")) not in known_keys()
        and k not in GROUPS
        and not k.startswith("hydra")
    ]
    if odd:
        return ConfigError(
            f"{odd[0]}: cannot apply it ({line}); a list key takes a whole list, key=[a, b]"
        )
    return ConfigError(line)


def _given(key: str, overrides) -> str:
    """The value the last override of ``key`` gives, as written ("?" if none does)."""
    given = [o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0].lstrip("+~") == key]
    return given[-1] if given else "?"


def _key_of_other_choices(key: str, overrides, dirs) -> ConfigError:
    """A schema key that the chosen group file does not set (``field.components`` under
    ``field=paper``): which choices of that group set it (each composed, so that a file's
    own defaults count)."""
    group = key.split(".")[0]
    absent = object()
    having, kinds = [], set()
    for c in group_choices(group, dirs):
        raw = _raw_compose([*_searchpath(overrides), f"{group}={c}"])
        if OmegaConf.select(raw, key, default=absent) is not absent:
            having.append(c)
            kinds.add(str(raw.field.kind) if group == "field" else "")
    chosen = _given(group, overrides)
    chosen = f"{group}={default_choice(group) if chosen == '?' else chosen}"
    if group == "field":
        chosen += f" (kind {_raw_compose([*_searchpath(overrides), chosen]).field.kind})"
        which = f"a key of field kind {' and '.join(sorted(kinds))}"
    else:
        which = "a key of other choices"
    if not having:
        return ConfigError(f"{key}: not a key of {chosen}, nor of any other {group}= choice")
    return ConfigError(
        f"{key}: not a key of {chosen}; {key} is {which} "
        f"({group}={', '.join(having)}): choose one of those with {group}=NAME"
    )


def _searchpath(overrides) -> list[str]:
    return [o for o in overrides if o.split("=", 1)[0].lstrip("+~") == "hydra.searchpath"][-1:]


def default_choice(group: str) -> str:
    """The group's choice in ``conf/jaxnav.yaml``'s defaults list (``?`` if it has none).

    Args:
        group: a config group (``noise``, ``tracker``).
    """
    for entry in OmegaConf.load(CONF_DIR / f"{PRIMARY}.yaml").defaults:
        if isinstance(entry, Mapping) and group in entry:
            return str(entry[group])
    return "?"


def group_file(group: str, choice: str, dirs: list[Path] | tuple[Path, ...] = ()) -> Path:
    """The file ``group=choice`` composes: the first ``GROUP/CHOICE.yaml`` of the user's
    directories ``dirs``, else the shipped one.

    Args:
        group: the config group.
        choice: the choice's name.
        dirs: the user's config directories (``search_dirs``).

    Returns:
        The file's path (the shipped one's, which need not exist, when none is found).
    """
    found = [Path(d) / group / f"{choice}.yaml" for d in [*dirs, CONF_DIR]]
    return next((p for p in found if p.is_file()), found[-1])


def file_keys(group: str, choice: str, dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The dotted keys, from the config's root, that ``group=choice`` sets: its own and those
    of the files of its group its defaults list names (``controller=proportional`` sets every
    key of ``controller=paper``), under its package (``# @package _global_``, or the group).

    Args:
        group: the config group.
        choice: the choice's name.
        dirs: the user's config directories (``search_dirs``).

    Returns:
        The keys, each once, those of the defaults list first.
    """
    path = group_file(group, choice, dirs)
    body = cast(DictConfig, OmegaConf.load(path))  # a group's file is a mapping
    keys = []
    for entry in cast(list, body.pop("defaults", [])):
        if entry != "_self_":
            keys += file_keys(group, str(entry), dirs)
    root = "" if path.read_text().startswith("# @package _global_") else f"{group}."

    def leaves(node, prefix):
        for k, v in node.items():
            if OmegaConf.is_dict(v):
                yield from leaves(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}"

    return list(dict.fromkeys([*keys, *leaves(body, root)]))


def declared_params(choice: str, dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The names of the law's parameters that ``controller=choice`` declares (its
    ``params:``, and those of the files its defaults list names).

    Args:
        choice: the controller file's name.
        dirs: the user's config directories (``search_dirs``).

    Returns:
        The parameters' names (NAME of ``controller.params.NAME``).
    """
    prefix = "controller.params."
    return [
        k.removeprefix(prefix)
        for k in file_keys("controller", choice, dirs)
        if k.startswith(prefix)
    ]


def _own_law(cfg: DictConfig, choice: str, dirs) -> None:
    """A law of the user's: only the parameters its file declares, array files resolved
    beside that file."""
    laws.check_declared(cfg, choice, declared_params(choice, dirs))
    laws.resolve_files(cfg, group_file("controller", choice, dirs).parent)


def _refuse_unknown_top_keys(raw: DictConfig, choices: dict[str, str], dirs) -> None:
    """A top-level key no schema has (``scenaro:`` in a ``@package _global_`` file) is a
    mistake that would vanish in ``typed``: name it, the file that sets it and the key
    it may mean."""
    schema = [f.name for f in dataclasses.fields(Config)]  # no structured config to build
    odd = [k for k in raw if k not in schema and k != "hydra"]
    if not odd:
        return
    key = str(odd[0])
    files = [group_file(g, c, dirs) for g, c in choices.items() if c]
    setting = [f for f in files if f.is_file() and key in (OmegaConf.load(f) or {})]
    where = f" (set in {setting[0]})" if setting else ""
    near = difflib.get_close_matches(key, schema, n=1, cutoff=0.6)
    hint = f"did you mean {near[0]}?" if near else f"the top-level keys are {', '.join(schema)}"
    raise ConfigError(f"{key}: no such key{where}; {hint}")


def typed(cfg: DictConfig) -> DictConfig:
    """Merge ``cfg`` into the structured schema, which checks every key and type.

    Top-level keys the schema lacks (``hydra``) are dropped.

    Args:
        cfg: the composed config, untyped (Hydra's composition).

    Returns:
        The config typed by ``Config``.
    """
    schema = OmegaConf.structured(Config)
    known = {k: cfg[k] for k in cfg if k in schema}
    return cast(DictConfig, OmegaConf.merge(schema, known))
