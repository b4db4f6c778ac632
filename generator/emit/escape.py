"""Free text on output: printable in a template only through the escaping filter of its target.

Templates receive free text (see `spec.freetext`) only as `FreeText`, which the environment
refuses to print (`refuse_unescaped`) unless it went through the filter of its target language
(`FILTERS`): a C block comment, a `#` comment line of a Makefile or CMakeLists.txt, an HTML
comment, Markdown prose. Each filter spells every character that is unsafe in its target as
the visible text `<U+XXXX>`, so nothing free text holds can end a comment, continue a line, or
start code.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import printable, spell, unprintable


@dataclass(frozen=True)
class FreeText:
    """Untrusted text on its way into a template: printable only through a target's filter."""

    text: str


def _escape(text: str, unsafe: str, pairs: tuple[str, ...]) -> str:
    """Spell unprintable characters, the characters of `unsafe`, and the second character of every
    occurrence of a two-character sequence of `pairs` (left to right, so no pair survives)."""
    out: list[str] = []
    previous = ""
    for ch in text:
        if unprintable(ch) or ch in unsafe or previous + ch in pairs:
            out.append(spell(ch))
            previous = ""
        else:
            out.append(ch)
            previous = ch
    return "".join(out)


def _text(value: FreeText | str) -> str:
    return value.text if isinstance(value, FreeText) else value


def c_comment(value: FreeText | str) -> str:
    """Inside `/* ... */`: no `*/` or `/*`, no trigraph `??`, no backslash (line splice), one line."""
    return _escape(_text(value), "\\", ("*/", "/*", "??"))


def hash_comment(value: FreeText | str) -> str:
    """After `# ` in a Makefile or CMakeLists.txt: one line, no backslash (make continues a comment)."""
    return _escape(_text(value), "\\", ())


def html_comment(value: FreeText | str) -> str:
    """Inside `<!-- ... -->` (the README banner): no `--` (so no `-->`), no `<!`, one line."""
    return _escape(_text(value), "\\", ("--", "<!"))


def markdown(value: FreeText | str) -> str:
    """Markdown prose, one line: HTML characters as entities, inline markup (code, emphasis, links,
    tables, strike-through) and a block marker at the start (heading, list, rule) backslash-escaped."""
    text = printable(_text(value)).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return re.sub(r"^([#+=-])", r"\\\1", re.sub(r"([\\`*_\[\]|~])", r"\\\1", text))


FILTERS = {"c_comment": c_comment, "hash_comment": hash_comment, "html_comment": html_comment,
           "markdown": markdown}


def refuse_unescaped(value: object) -> object:
    """jinja2 `finalize`: a `FreeText` printed without its target's filter is a bug, not output."""
    if isinstance(value, FreeText):
        raise TypeError("free text reached a template without an escaping filter "
                        f"({', '.join(FILTERS)})")
    return value
