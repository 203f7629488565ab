"""Griffe extension for the API pages: reStructuredText roles of the docstrings -> Markdown.

The package's docstrings are Google style with a few reST constructs (they read
well in ``help()`` and in an editor). Before mkdocstrings renders them:

* ``:math:`x``` -> ``$x$`` and a ``.. math::`` block -> ``$$ ... $$``
  (typeset by ``pymdownx.arithmatex``);
* ``:class:`~a.b.C```, ``:func:``, ``:meth:``, ``:data:``, ``:mod:``,
  ``:attr:``, ``:exc:`` -> inline code (the last path component when ``~``);
* ``.. code-block:: LANG`` -> a fenced code block.

Loaded by ``mkdocs.yml`` (``extensions: [docs/griffe_rst.py]``); it changes
only the rendered text, never the package.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_MATH = re.compile(r":math:`([^`]+)`")
_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|data|mod|attr|exc|obj|const):`(~?)([^`]+)`")
_DIRECTIVE = re.compile(r"^(?P<indent>[ \t]*)\.\. (?P<kind>math|code-block|code)::[ \t]*(?P<arg>\S*)[ \t]*$")


def _role(match: re.Match[str]) -> str:
    tilde, target = match.group(1), match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def _blocks(text: str) -> str:
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = _DIRECTIVE.match(lines[i])
        if match is None:
            out.append(lines[i])
            i += 1
            continue
        indent = match.group("indent")
        body: list[str] = []
        i += 1
        while i < len(lines) and (not lines[i].strip() or len(lines[i]) - len(lines[i].lstrip()) > len(indent)):
            body.append(lines[i])
            i += 1
        while body and not body[-1].strip():
            body.pop()
        while body and not body[0].strip():
            body.pop(0)
        depth = min((len(b) - len(b.lstrip()) for b in body if b.strip()), default=0)
        content = [indent + b[depth:] if b.strip() else "" for b in body]
        if match.group("kind") == "math":
            out += ["", indent + "$$", *content, indent + "$$", ""]
        else:
            out += ["", f"{indent}```{match.group('arg')}", *content, indent + "```", ""]
    return "\n".join(out)


def convert(text: str) -> str:
    """The Markdown form of a docstring written with the reST constructs above."""
    return _ROLE.sub(_role, _MATH.sub(lambda m: f"${m.group(1)}$", _blocks(text)))


class RestRoles(griffe.Extension):
    """Rewrite every docstring once, when its object is loaded."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = convert(obj.docstring.value)
