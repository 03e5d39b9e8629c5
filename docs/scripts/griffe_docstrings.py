"""A griffe extension for the API reference: jaxnav's docstrings are prose, not Markdown.

- Sphinx roles (``:func:`name```, ``:class:`~a.B```) become code spans (``name``).
- Square brackets outside code spans are escaped: they hold units and ranges (``[m]``,
  ``[0, 1]``), which Markdown would otherwise read as reference links.
- A section (``Arguments:``, ``Returns:``, ``Attributes:``, ...) gets a bold title and its
  entries become a list: an entry starts at a line of the section's first indentation that
  opens with ``name:`` or ``name, name:``; the lines up to the next entry continue it.

The docstrings are rendered as written (``docstring_style: null`` in ``mkdocs.yml``): their
sections list several names per line (``x, y: ...; z: ...``), which a Google-style parser
would misread as parameter names.
"""

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|obj|exc|const):`~?([^`]+)`")
CODE = re.compile(r"(``.+?``|`[^`\n]+`)", re.S)
SECTION = re.compile(
    r"(Arguments|Args|Parameters|Returns|Yields|Raises|Attributes|Notes?|"
    r"Examples?):"
)

ENTRY = re.compile(r"[A-Za-z_*][\w.*]*(, ?[A-Za-z_*][\w.*]*)*:\s")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def sections(text: str) -> str:
    """Each section as a bold title and a list of its entries (one entry: a paragraph)."""
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        line = lines[i]
        if not SECTION.fullmatch(line.strip()):
            out.append(line)
            i += 1
            continue
        base, body, i = _indent(line), [], i + 1
        while i < len(lines) and (not lines[i].strip() or _indent(lines[i]) > base):
            body.append(lines[i])
            i += 1
        while body and not body[-1].strip():
            trailing = body.pop()
            lines.insert(i, trailing)
        first = min((_indent(b) for b in body if b.strip()), default=0)
        entries: list[str] = []
        for b in body:
            if not b.strip():
                continue
            if not entries or (_indent(b) == first and ENTRY.match(b.strip())):
                entries.append(b.strip())
            else:
                entries[-1] += " " + b.strip()
        out += [f"{' ' * base}**{line.strip()}**", ""]
        if len(entries) == 1:
            out.append(" " * base + entries[0])
        else:
            out += [f"{' ' * base}- {e}" for e in entries]
        out.append("")
    return "\n".join(out)


def plain(text: str) -> str:
    """``text`` (a docstring) as Markdown that renders it as written."""
    text = ROLE.sub(r"``\1``", sections(text))
    parts = CODE.split(text)
    for i in range(0, len(parts), 2):  # the text between code spans
        parts[i] = parts[i].replace("[", r"\[").replace("]", r"\]")
    return "".join(parts)


class PlainDocstrings(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain(obj.docstring.value)
