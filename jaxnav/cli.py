"""What every command line shares: Hydra's flags, a help generated from the schema, and
argument errors in one line.

``hydra_flags`` splits the flags a Hydra user types (``--help``, ``--cfg job``, ``-m``,
``--config-dir DIR``, ``--info``) off a list of overrides; ``--config-dir DIR`` becomes the
override ``hydra.searchpath=[file://DIR]``, which adds the user's config files to the shipped
ones. ``keys_table`` lists every key of a schema dataclass of ``jaxnav.config`` with
its type, unit, allowed range and value, so ``--help`` is never a second hand-written list.
``ArgumentParser`` is argparse's, except that a bad argument is answered in one line
(and exit status 2); ``cli_errors`` answers bad input and unfinished sweeps the same
way (exit status 2 and 1).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import json
import os
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

from omegaconf import OmegaConf

from jaxnav.engine import config, plan, rundir, runner
from jaxnav.engine.config import ConfigError, laws
from jaxnav.engine.rundir import IncompleteSweep

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Iterator, Sequence
    from types import FrameType
    from typing import Any

    from omegaconf import DictConfig

MULTIRUN = ("-m", "--multirun")
HELP = ("-h", "--help", "--hydra-help")
CFG_CHOICES = ("job", "all")
# Hydra's --info takes an optional topic; every topic prints the same short report here.
INFO_TOPICS = ("all", "config", "defaults", "defaults-tree", "plugins", "searchpath")
FLAGS = "--help, --cfg job, -m/--multirun, --config-dir DIR (-cd DIR), --info"


@dataclasses.dataclass
class Flags:
    """Hydra's flags of one command line.

    Attributes:
        help: ``--help`` (``-h``, ``--hydra-help``) was given.
        cfg: ``--cfg job`` (or ``all``, the same here): print the composed config instead of
            running; None without the flag.
        info: ``--info`` (with or without a topic) was given.
        config_dirs: the ``--config-dir DIR`` (``-cd DIR``) directories, absolute, in the
            order given.
    """

    help: bool = False
    cfg: str | None = None  # --cfg job: print the composed config instead of running
    info: bool = False
    config_dirs: list[Path] = dataclasses.field(default_factory=list)


def hydra_flags(argv: list[str]) -> tuple[Flags, list[str]]:
    """Split Hydra's flags off ``argv``.

    Each ``--config-dir DIR`` (``-cd DIR``, ``--config-dir=DIR``) becomes part of one
    ``hydra.searchpath=[file:///abs/DIR, ...]`` override in front of the others (a later
    ``hydra.searchpath=`` override wins over it). ``-m``/``--multirun`` is accepted and
    dropped: every grid is a multirun here. ``--info`` may be followed by one of Hydra's
    topics (``INFO_TOPICS``), which is dropped too.

    Args:
        argv: the command line after the program's name: flags and ``key=value`` overrides.

    Returns:
        The flags, and the overrides (``hydra.searchpath=[...]`` first when a
        ``--config-dir`` was given).

    Raises:
        ConfigError: for ``--cfg`` with a value other than ``job`` or ``all``, for
            ``--config-dir`` without a value or naming no directory, and for any other
            argument that starts with ``-``.
    """
    flags, rest = Flags(), []
    args = list(argv)
    while args:
        a = args.pop(0)
        name, eq, value = a.partition("=")
        if a in HELP:
            flags.help = True
        elif a in MULTIRUN:
            continue
        elif name in ("--cfg", "-c"):
            value = value if eq else (args.pop(0) if args else "")
            if value not in CFG_CHOICES:
                raise ConfigError(
                    f"--cfg {value}: not allowed; --cfg must be job (the "
                    f"composed config of each grid point; all is the same here)"
                )
            flags.cfg = value
        elif name == "--info":
            if not eq and args and args[0] in INFO_TOPICS:
                args.pop(0)
            flags.info = True
        elif name in ("--config-dir", "-cd"):
            value = value if eq else (args.pop(0) if args else "")
            where = Path(value).expanduser()
            if not value or not where.is_dir():
                raise ConfigError(
                    f"--config-dir {value}: no such directory; give a directory "
                    f"that holds field/, scenario/, noise/, robot/, controller/ "
                    f"or sweeps/ files"
                )
            flags.config_dirs.append(where.resolve())
        elif a.startswith("-"):
            raise ConfigError(f"{a}: unknown flag; allowed: {FLAGS}, then key=value overrides")
        else:
            rest.append(a)
    if flags.config_dirs:
        urls = ",".join(f"'file://{d}'" for d in flags.config_dirs)
        rest.insert(0, f"hydra.searchpath=[{urls}]")
    return flags, rest


# ---------------------------------------------------------------------------------------------
# The help, from the schema.


def _type_name(annotation) -> str:
    text = (
        annotation
        if isinstance(annotation, str)
        else getattr(annotation, "__name__", str(annotation))
    )
    text = text.replace("list[Any]", "list").replace("typing.", "")
    return text.replace(" | None", " or null")


def _value_text(value, width: int = 28) -> str:
    text = (
        "null"
        if value is None
        else (json.dumps(value) if isinstance(value, list | dict) else str(value))
    )
    text = text.lower() if isinstance(value, bool) else text
    return text if len(text) <= width else text[: width - 3] + "..."


def keys_table(
    values: DictConfig, schema: type = config.Config, prefix: str = ""
) -> list[list[str]]:
    """One row per key of ``schema``: key, type, unit, allowed values, the value in
    ``values``, and the key's comment in the schema.

    Args:
        values: a composed config of that schema, whose values the table shows.
        schema: the schema dataclass (default: the simulated configuration's,
            ``jaxnav.config.Config``).
        prefix: put in front of each key in the table (a tool's ``PREFIX.``).

    Returns:
        One row of six strings per key: ``prefix`` + dotted key, type, unit, allowed values,
        value (shortened to 28 characters), comment.
    """
    from omegaconf import OmegaConf

    rows = []
    for key, f in config.schema_fields(schema):
        owner = config.schema_owner(key, schema)
        note = config.schema_comments(owner).get(f.name, "")
        allowed = f.metadata.get("allowed")
        value = OmegaConf.select(values, key)
        value = OmegaConf.to_container(value) if OmegaConf.is_config(value) else value
        rows.append(
            [
                prefix + key,
                _type_name(f.type),
                config.unit_of(key, note),
                str(allowed) if allowed else "",
                _value_text(value),
                note,
            ]
        )
    return rows


def format_table(rows: list[list[str]], header: list[str], width: int = 96) -> str:
    """Rows as aligned columns, each row's last column (its note) wrapped on the lines below
    it.

    Args:
        rows: the table's rows, each with as many strings as ``header`` (the last one the
            note, wrapped below its row when not empty).
        header: the columns' names; the last one (the notes') is not printed.
        width: the notes' wrapping width [characters], their indent of 4 included.

    Returns:
        The table as lines of text, header first.
    """
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header) - 1)]
    out = []
    for row in [header[:-1], *rows]:
        out.append("  ".join(f"{c:<{w}}" for c, w in zip(row, widths, strict=False)).rstrip())
        if len(row) == len(header) and row[-1]:
            out += textwrap.wrap(row[-1], width, initial_indent="    ", subsequent_indent="    ")
    return "\n".join(out)


def sweep_help(prog: str, doc: str, overrides: list[str]) -> str:
    """``--help`` of the sweep command: usage, flags, config groups and their choices (the
    user's from ``--config-dir`` included), named sweeps, and every key with type, unit,
    allowed values and the value it takes with ``overrides``.

    Args:
        prog: the command, as the usage line names it.
        doc: the command's description (its module's docstring), printed after the usage.
        overrides: the command line's overrides, Hydra's flags split off (``hydra_flags``);
            the keys show the values of the first grid point they make.

    Returns:
        The help text.
    """
    parsed = plan.parse(overrides)
    point = parsed.points()[0]
    cfg, choices = config.compose_with_choices(
        parsed.fixed + [f"{k}={v}" for k, v in point.items()]
    )
    dirs = config.search_dirs(overrides)
    groups = [
        f"  {g + ':':<12}"
        + ", ".join(f"[{c}]" if c == choices.get(g) else c for c in config.group_choices(g, dirs))
        for g in (*config.GROUPS, *config.RUN_GROUPS)
    ]
    sweeps = ", ".join(plan.sweep_names(dirs))
    keys = format_table(keys_table(cfg), ["key", "type", "unit", "allowed", "value", ""])
    return "\n".join(
        [
            f"usage: {prog} [--help] [--cfg job] [-m] [--config-dir DIR] [--info] [key=value ...]",
            "",
            doc.strip(),
            "",
            "flags:",
            "  --help             this help (with overrides: the values they compose to)",
            "  --cfg job          print the composed config of each grid point, run nothing",
            "  -m, --multirun     accepted: a comma list or range always makes a grid here",
            "  --config-dir DIR   add DIR's field/, scenario/, noise/, robot/, controller/ and",
            "                     sweeps/ files to the shipped ones (hydra.searchpath=[DIR])",
            "  --info             where configs and sweeps are looked for",
            "",
            "config groups (GROUP=NAME; [the one chosen]):",
            *groups,
            "",
            f"named sweeps (sweep=NAME): {sweeps}",
            "",
            "keys (key=value; a comma list a,b or range(start,stop,step) makes a sweep axis):",
            keys,
            "",
        ]
    )


def info_text(overrides: list[str]) -> str:
    """``--info``: where config groups and named sweeps are looked for, in order.

    Args:
        overrides: the command line's overrides; their ``hydra.searchpath`` (from
            ``--config-dir``) comes before the shipped configs.

    Returns:
        The report, one directory a line.
    """
    dirs = config.search_dirs(overrides)
    return "\n".join(
        [
            "config search path (first wins):",
            *[f"  {d}" for d in [*dirs, config.CONF_DIR]],
            "named sweeps (first wins):",
            *[f"  {d}" for d in plan.sweeps_dirs(dirs)],
            "",
        ]
    )


def split_tool_args(
    argv: list[str], prefix: str, bare: tuple[str, ...] = ()
) -> tuple[list[str], list[str], str | None]:
    """A tool's command line on top of the model (``jaxnav.tune``, ``jaxnav.calibrate``).

    The tool's keys are ``PREFIX.KEY=value``, or ``KEY=value`` for the keys in ``bare``.

    Args:
        argv: the overrides, Hydra's flags split off (``hydra_flags``).
        prefix: the tool's key prefix (``tune``), without the dot.
        bare: the tool's keys that are also given without ``PREFIX.`` (``params``).

    Returns:
        (overrides of the simulated model, the tool's own dotlist with ``PREFIX.`` removed,
        ``hydra.run.dir``'s value or None).

    Raises:
        ConfigError: for an argument that is not ``key=value``.
    """
    model, own, out = [], [], None
    for a in argv:
        key, eq, value = a.partition("=")
        if not eq:
            raise ConfigError(f"{a}: not an override; {config.OVERRIDE_FORMS}")
        if key in bare:
            own.append(a)
        elif key.startswith(f"{prefix}."):
            own.append(a[len(prefix) + 1 :])
        elif key == "hydra.run.dir":
            out = value
        else:
            model.append(a)
    return model, own, out


def tool_config(schema: type, yaml_path: Path, dotlist: list[str], prefix: str) -> Any:
    """A tool's settings: ``yaml_path`` over the ``schema`` dataclass, then ``dotlist``,
    every value checked against its ``jaxnav.config.Allowed``.

    Args:
        schema: the tool's settings dataclass (``jaxnav.tune.TuneConfig``).
        yaml_path: the tool's shipped defaults (``conf/tune.yaml``).
        dotlist: the tool's own ``KEY=value`` overrides, without ``PREFIX.``.
        prefix: the tool's key prefix, to name a bad key as ``PREFIX.KEY``.

    Returns:
        The ``schema`` dataclass instance.

    Raises:
        ConfigError: when the YAML file does not parse, or it or a dotlist entry does not
            merge (an unknown key, a value of the wrong type), the key named as
            ``PREFIX.KEY``; ``check_allowed`` raises it too for a value it does not allow.
    """
    try:
        cfg = OmegaConf.merge(
            OmegaConf.structured(schema), OmegaConf.load(yaml_path), OmegaConf.from_dotlist(dotlist)
        )
    except config.input_errors() as err:
        e = str(config.explain(err))
        raise ConfigError(e if e.startswith(f"{prefix}.") else f"{prefix}.{e}") from err
    config.check_allowed(cfg, schema, f"{prefix}.")
    return OmegaConf.to_object(cfg)


def check_params(
    names: Sequence[str], known: Collection[str], nothing: str, unknown: Callable[[str], str]
) -> None:
    """A tool's ``params=[...]``: at least one, none twice, each ``known`` or a parameter of
    a user's law (``controller.params.NAME``).

    Args:
        names: the parameters given.
        known: the parameters the tool takes besides a law's.
        nothing: what to say when there are none.
        unknown: what to say of a name that is neither known nor a law's.

    Raises:
        ConfigError: for no parameter, one named twice, or one not taken.
    """
    if not names:
        raise ConfigError(f"params=[]: {nothing}")
    if len(set(names)) < len(names):
        raise ConfigError(f"params={','.join(names)}: a parameter named twice")
    for n in names:
        if n not in known and not laws.is_param(n):
            raise ConfigError(f"params={n}: {unknown(n)}")


def check_seeds(prefix: str, seed: int, validation_seed: int) -> None:
    """A tool's held-out trials on a seed of their own.

    Args:
        prefix: the tool's key prefix (``tune``), to name the key.
        seed: the training trials' seed.
        validation_seed: the held-out trials' seed.

    Raises:
        ConfigError: if the two seeds are equal.
    """
    if validation_seed == seed:
        raise ConfigError(
            f"{prefix}.validation_seed={validation_seed}: the training seed; the held-out "
            "trials need another seed"
        )


def tool_output(out_dir: str | Path | None, run_dir: str | None, tool: str) -> Path:
    """A tool's output directory, made: ``out_dir``, else ``hydra.run.dir``, else
    ``outputs/TOOL/DATE/TIME``.

    Args:
        out_dir: the directory the caller asks for; None (or empty): the next choice.
        run_dir: the command line's ``hydra.run.dir`` (``split_tool_args``); None (or
            empty): ``outputs/TOOL/DATE/TIME``.
        tool: the tool's name, for the default directory.

    Returns:
        The directory, created with its parents if needed.
    """
    out = Path(out_dir or run_dir or rundir.timestamped(rundir.OUTPUTS / tool))
    out.mkdir(parents=True, exist_ok=True)
    return out


def tool_help(
    usage: str,
    doc: str,
    values: DictConfig,
    schema: type,
    prefix: str,
    extra: tuple[str, ...] = (),
) -> str:
    """``--help`` of a tool: usage, its docstring's summary, ``extra`` lines, and its own keys
    (``PREFIX.KEY``, from the schema dataclass) with the values ``values`` gives them.

    Args:
        usage: the usage line, after ``usage:``.
        doc: the tool's description (a paragraph of its docstring).
        values: the tool's composed settings (``OmegaConf.structured`` of the dataclass),
            whose values the keys table shows.
        schema: the tool's settings dataclass.
        prefix: the tool's key prefix, without the dot.
        extra: lines printed between the description and the keys.

    Returns:
        The help text.
    """
    rows = keys_table(values, schema, f"{prefix}.")
    return "\n".join(
        [
            f"usage: {usage}",
            "",
            doc.strip(),
            "",
            *extra,
            f"the tool's keys ({prefix}.KEY=value):",
            format_table(rows, ["key", "type", "unit", "allowed", "value", ""]),
            "",
            "the simulated configuration's groups and keys: python -m jaxnav.sweep --help",
            "",
        ]
    )


def tool_main(
    prog: str,
    argv: list[str],
    help_text: Callable[[list[str]], str],
    cfg_text: Callable[[list[str]], str],
    run: Callable[[list[str]], Any],
) -> Any:
    """A tool's command line: Hydra's flags first (``--help`` prints ``help_text(argv)``,
    ``--cfg job`` ``cfg_text(argv)``, ``--info`` the search path), else ``run(argv)``; bad
    input is one line and exit status 2 (``cli_errors``). Uses every CPU core and the
    compilation cache.

    Args:
        prog: the tool's name, in front of its error messages.
        argv: the command line after the program's name.
        help_text: the ``--help`` text of the overrides (Hydra's flags split off).
        cfg_text: the ``--cfg job`` text of the overrides.
        run: runs the tool on the overrides.

    Returns:
        What ``run`` returns; None when a flag printed something instead.
    """
    runner.use_all_cpu_cores()
    runner.use_compilation_cache()
    with cli_errors(prog):
        flags, argv = hydra_flags(argv)
        if flags.help or flags.info or flags.cfg:
            print(
                help_text(argv) if flags.help else info_text(argv) if flags.info else cfg_text(argv)
            )
            return None
        return run(argv)


@contextlib.contextmanager
def cli_errors(prog: str) -> Iterator[None]:
    """A command line's errors as one line on stderr: bad input exits with status 2, a sweep
    with rows missing with status 1, a file system that refuses a write (full, read-only)
    with status 3 (``HYDRA_FULL_ERROR=1`` shows the traceback); output into a pipe whose
    reader has gone (``--help | head``) ends the command quietly, status 1. Any other error
    passes through.

    Args:
        prog: the command's name, in front of each message (``PROG: error: ...``).

    Raises:
        SystemExit: with status 2 for a ``ConfigError``, 1 for an ``IncompleteSweep`` or a
            broken pipe, ``EXIT_STORAGE`` (3) for an ``OSError`` that ``storage_advice``
            knows; with ``HYDRA_FULL_ERROR=1`` the first and the last are raised as they are
            instead.
    """
    try:
        yield
    except (ConfigError, IncompleteSweep) as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"{prog}: error: {err}", file=sys.stderr)
        sys.exit(2 if isinstance(err, ConfigError) else 1)
    except BrokenPipeError:  # the reader went away (``--help | head``): stop, no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # for the exit's flush
        sys.exit(1)
    except OSError as err:
        advice = storage_advice(err)
        if advice is None or os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        where = f": {err.filename}" if err.filename else ""
        print(f"{prog}: error: {err.strerror or err}{where}; {advice}", file=sys.stderr)
        sys.exit(EXIT_STORAGE)


# Exit statuses: 0 done, 1 rows missing (resume or merge later), 2 bad input, EXIT_STORAGE a
# file system that refused a write or read, 130 interrupted (docs/usage.md).
EXIT_STORAGE = 3
_STORAGE = {
    errno.ENOSPC: "free some space",
    errno.EDQUOT: "free some of your quota",
    errno.EROFS: "choose a writable hydra.run.dir",
    errno.EACCES: "choose a directory you may write to (hydra.run.dir=DIR)",
    errno.EPERM: "choose a directory you may write to (hydra.run.dir=DIR)",
    errno.EIO: "check the disk",
}


def storage_advice(err: OSError) -> str | None:
    """What to do about an operating system's refusal to store or read a file (a full disk,
    a read-only mount), or None when ``err`` is not one (then it is a bug to show).

    Args:
        err: the error, known by its ``errno`` or, without one (pyarrow's), by the system's
            message in its text.

    Returns:
        The advice, ending with "then run the same command again: finished chunks are
        kept"; None for any other error.
    """
    what = _STORAGE.get(err.errno)
    if what is None:  # pyarrow's errors carry no errno, only the system's words
        text = str(err)
        what = next((a for e, a in _STORAGE.items() if os.strerror(e) in text), None)
    if what is None:
        return None
    return f"{what}, then run the same command again: finished chunks are kept"


def interrupt(signum: int, frame: FrameType | None):
    """A SIGTERM handler: a sweep ends as with Ctrl-C (finished chunks are kept).

    Args:
        signum: the signal's number (unused).
        frame: the interrupted stack frame (unused).

    Raises:
        KeyboardInterrupt: always.
    """
    raise KeyboardInterrupt


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser, whose errors are one line, ``PROG: error: ...``, with exit status
    2."""

    def error(self, message: str):
        """Print ``PROG: error: MESSAGE (see --help)`` on stderr and exit.

        Args:
            message: argparse's description of the bad argument.

        Raises:
            SystemExit: with status 2, always.
        """
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def run_dir(path: Path | str) -> Path:
    """``path`` if it holds a finished sweep (its ``summary.csv`` and ``results.parquet``).

    Args:
        path: a sweep's output directory.

    Returns:
        ``path`` as a ``Path``.

    Raises:
        ConfigError: when either file is missing, saying whether the directory exists.
    """
    path = Path(path)
    if not (path / "results.parquet").is_file() or not (path / "summary.csv").is_file():
        what = "no such directory" if not path.is_dir() else "no finished sweep there"
        raise ConfigError(
            f"{path}: {what} (no results.parquet and summary.csv); give a sweep's output directory"
        )
    return path
