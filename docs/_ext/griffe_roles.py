"""Griffe extension of the docs build: the package's reST idioms, read as mkdocstrings renders Markdown.

The source files are not touched; only the docstrings griffe loaded for the build are rewritten:

* Sphinx roles, ``:class:`lathe_env.envs.env.TurningEnv```, ``:func:`~lathe_env.evaluation.evaluate```,
  ``:data:`RL_OPTIONS_V0```, become inline code wrapped in an *optional* autorefs reference: a link when the
  target is rendered somewhere in the docs, plain code (and no warning) when it is not. Unqualified names are
  resolved in the docstring's own scope (its module's imports included).
* ``#:`` comments above an attribute (Sphinx's attribute docs: the env options of ``EnvConfig``, the ``V1_*``
  constants) become that attribute's docstring when it has none.
* reST simple tables (``====  ====`` borders) become Markdown tables, and a paragraph's closing ``::`` (a reST
  literal block follows, which Markdown renders from its indentation) a ``:``.
"""

from __future__ import annotations

import functools
import html
import re
from typing import Any

import griffe

# :role:`target`, :role:`~target`, :role:`title <target>`, :py:role:`target`
_ROLE = re.compile(r":(?:py:)?(?P<role>[a-z]+):`(?P<body>[^`]+)`")
_BORDER = re.compile(r"^ *=+(?: +=+)+ *$")
_LITERAL = re.compile(r"(?<=\S)::(?=\n\n)")


def _resolve(obj: griffe.Object, name: str) -> str:
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            return scope.resolve(name)
        except Exception:  # not resolvable in this scope (NameResolutionError, or an alias that does not resolve)
            scope = scope.parent
    return name


def _role(obj: griffe.Object, match: re.Match[str]) -> str:
    body = match["body"].strip()
    explicit = re.fullmatch(r"(?P<title>.+?)\s*<(?P<target>[^>]+)>", body)
    if explicit:
        title, target = explicit["title"], explicit["target"]
    else:
        target = body.lstrip("~")
        title = target.rsplit(".", 1)[-1] if body.startswith("~") else target
    target = target.lstrip(".")
    if match["role"] in ("func", "meth") and not title.endswith(")"):
        title += "()"
    identifier = html.escape(_resolve(obj, target), quote=True)
    return f'<autoref identifier="{identifier}" optional><code>{html.escape(title)}</code></autoref>'


def _titles(text: str) -> str:
    """Roles in a numpy section title (a line over a ``---`` underline) as plain code: the title is also a CSS
    class of the rendered section, where a link's HTML does not belong."""
    lines = text.split("\n")
    for k in range(len(lines) - 1):
        if re.fullmatch(r" *-{3,} *", lines[k + 1]):
            lines[k] = _ROLE.sub(lambda m: "`" + m["body"].strip().lstrip("~") + "`", lines[k])
    return "\n".join(lines)


def _tables(text: str) -> str:
    """reST simple tables (border, header, border, rows, border) as Markdown pipe tables."""
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        if not _BORDER.match(lines[i]):
            out.append(lines[i])
            i += 1
            continue
        border = lines[i]
        ends = [i + 1 + j for j, line in enumerate(lines[i + 1 :]) if line.strip() and _BORDER.match(line)]
        if len(ends) < 2:
            out.append(lines[i])
            i += 1
            continue
        spans = [(m.start(), m.end()) for m in re.finditer(r"=+", border)]

        def cells(line: str, spans: list[tuple[int, int]] = spans) -> list[str]:
            starts = [s for s, _ in spans] + [None]
            return [line[starts[k] : starts[k + 1]].strip().replace("|", "\\|") for k in range(len(spans))]

        header = [cells(line) for line in lines[i + 1 : ends[0]]]
        body = [cells(line) for line in lines[ends[0] + 1 : ends[1]] if line.strip()]
        indent = border[: len(border) - len(border.lstrip())]
        head = [" ".join(c[k] for c in header).strip() for k in range(len(spans))]
        out.append(indent + "| " + " | ".join(head) + " |")
        out.append(indent + "|" + "---|" * len(spans))
        out.extend(indent + "| " + " | ".join(row) + " |" for row in body)
        i = ends[1] + 1
    return "\n".join(out)


def _comment_doc(attr: griffe.Object) -> str | None:
    """The ``#:`` comment lines right above an attribute, or None."""
    if attr.lineno is None:
        return None
    try:
        source = attr.module.lines
    except Exception:  # no source (a compiled module)
        return None
    block: list[str] = []
    k = attr.lineno - 2
    while k >= 0 and source[k].lstrip().startswith("#:"):
        block.insert(0, source[k].lstrip()[2:].removeprefix(" "))
        k -= 1
    return "\n".join(block) if block else None


class SphinxRoles(griffe.Extension):
    """Rewrite the reST idioms of every docstring of a loaded package (module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        seen: set[int] = set()
        stack: list[griffe.Object] = [pkg]
        while stack:
            obj = stack.pop()
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            if obj.docstring is None and obj.is_attribute:
                text = _comment_doc(obj)
                if text:
                    obj.docstring = griffe.Docstring(text, lineno=obj.lineno, parent=obj)
            if obj.docstring is not None:
                value = _ROLE.sub(functools.partial(_role, obj), _titles(obj.docstring.value))
                obj.docstring.value = _LITERAL.sub(":", _tables(value))
            stack.extend(m for m in obj.members.values() if isinstance(m, griffe.Object))

    # griffe < 2 names the hook so
    on_package_loaded = on_package
