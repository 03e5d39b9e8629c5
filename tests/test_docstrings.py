"""The API reference's docstrings, read as mkdocstrings reads them (Google style, griffe):
every public function and method of a public module documents each of its arguments in one
entry of its own, names no argument it does not have, gives each a type (its annotation), and
has a ``Raises:`` section where its own body raises.
"""

import ast
import logging
import textwrap
from pathlib import Path

import griffe
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = griffe.load(
    "jaxnav",
    search_paths=[str(ROOT)],
    docstring_parser="google",
    allow_inspection=False,
)


def _modules(module):
    yield module
    for member in module.modules.values():
        if not member.is_alias and not member.name.startswith("_"):
            yield from _modules(member)


def _functions(module):
    for member in module.members.values():
        if member.is_alias or member.name.startswith("_"):
            continue
        if member.is_function:
            yield member
        elif member.is_class:
            yield from (
                m
                for m in member.members.values()
                if not m.is_alias and m.is_function and not m.name.startswith("_")
            )


def _catches_all(node: ast.Try) -> bool:
    names = {ast.unparse(h.type) if h.type else "" for h in node.handlers}
    return bool(names & {"", "Exception", "BaseException"})


def _raises(function) -> bool:
    """Whether the function's own body (not a function defined inside it) raises an
    exception of its own to its caller (a bare ``raise`` passes one on; a raise inside a
    ``try`` that catches every exception stays inside)."""
    tree = ast.parse(textwrap.dedent(function.source))
    todo = list(tree.body[0].body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Raise) and node.exc is not None:
            return True
        if isinstance(node, ast.Try) and _catches_all(node):
            todo.extend([*node.handlers, *node.orelse, *node.finalbody])
        elif not isinstance(
            node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda | ast.ClassDef
        ):
            todo.extend(ast.iter_child_nodes(node))
    return False


class _Warnings(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def _problems(function) -> list[str]:
    arguments = [p.name for p in function.parameters if p.name not in ("self", "cls")]
    raises = _raises(function)
    if not arguments and not raises:
        return []
    if function.docstring is None:
        return ["no docstring"]
    handler = _Warnings()
    logger = logging.getLogger("griffe")
    logger.addHandler(handler)
    try:
        sections = function.docstring.parse("google")
    finally:
        logger.removeHandler(handler)
    kinds = {griffe.DocstringSectionKind.parameters, griffe.DocstringSectionKind.other_parameters}
    documented = [p.name.lstrip("*") for s in sections if s.kind in kinds for p in s.value]
    problems = [m.split(": ", 1)[-1] for m in handler.messages]
    if missing := [a for a in arguments if a not in documented]:
        problems.append(f"arguments not documented: {', '.join(missing)}")
    if repeated := sorted({d for d in documented if documented.count(d) > 1}):
        problems.append(f"documented twice: {', '.join(repeated)}")
    if raises and not any(s.kind is griffe.DocstringSectionKind.raises for s in sections):
        problems.append("raises, and has no Raises: section")
    return problems


MODULES = sorted(_modules(PACKAGE), key=lambda m: m.path)


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.path)
def test_every_argument_and_raise_is_documented(module):
    found = {
        f"{f.filepath.relative_to(ROOT)}:{f.lineno} {f.name}: {p}"
        for f in _functions(module)
        for p in _problems(f)
    }
    assert not found, "\n" + "\n".join(sorted(found))


def test_the_check_finds_what_it_looks_for(tmp_path):
    """The check itself, on a module written for it: each kind of problem is found, and a
    function documented as asked passes."""
    source = textwrap.dedent('''
        def good(x: int, *, y: int = 1):
            """Good.

            Args:
                x: one.
                y: two.

            Raises:
                ValueError: when x is bad.
            """
            if x:
                raise ValueError(x)

        def two_on_a_line(x: int, y: int):
            """Two on a line.

            Args:
                x, y: both.
            """

        def forgets_one(x: int, y: int):
            """Forgets y.

            Args:
                x: one.
            """

        def raises_quietly(x: int):
            """Raises and does not say.

            Args:
                x: one.
            """
            def inner():
                raise KeyError  # a function of its own: not counted
            try:
                raise TypeError  # caught here: not counted
            except Exception:
                pass
            raise ValueError(x)

        def keeps_it_inside(x: int):
            """Catches what it raises.

            Args:
                x: one.
            """
            try:
                raise ValueError(x)
            except Exception:
                pass
        ''')
    (tmp_path / "probe.py").write_text(source)
    module = griffe.load("probe", search_paths=[str(tmp_path)], docstring_parser="google")
    problems = {f.name: _problems(f) for f in _functions(module)}
    assert problems["good"] == []
    assert any("does not appear in the function signature" in p for p in problems["two_on_a_line"])
    assert "arguments not documented: x, y" in problems["two_on_a_line"]
    assert problems["forgets_one"] == ["arguments not documented: y"]
    assert problems["raises_quietly"] == ["raises, and has no Raises: section"]
    assert problems["keeps_it_inside"] == []
