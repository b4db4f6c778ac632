"""Free text from model files and URDFs: the door rule, and the escaping of every emitted target.

Free text is what a user or a URDF writes that is not an identifier, a number or an expression:
a model's `description`, the model file's base name, URDF robot, link and joint names. It is
untrusted (CI runs `vsagen check` on pull requests), so it crosses two gates:

1. At the door (`check_description`): whitespace runs become one space; control, format,
   separator, private-use and unassigned characters are refused, and so are the sequences
   that end or start a comment or expand in a shell or make (`FORBIDDEN`).
2. On output, whatever got in: templates receive free text only as `FreeText`, which the
   environment refuses to print (`refuse_unescaped`) unless it went through the filter of
   its target language (`FILTERS`): a C block comment, a `#` comment line of a Makefile or
   CMakeLists.txt, an HTML comment, Markdown prose. Each filter spells every character that is
   unsafe in its target as the visible text `<U+XXXX>`, so nothing free text holds can end a
   comment, continue a line, or start code.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass

from .errors import UNPRINTABLE

MAX_DESCRIPTION = 1000
# ends or opens a C, HTML or shell construct, or expands in make, shell or a C99 preprocessor
FORBIDDEN = ("*/", "/*", "<!--", "-->", "$(", "${", "`", "??", "\\")
_WHITESPACE = re.compile(r"[ \t\r\n]+")


@dataclass(frozen=True)
class FreeText:
    """Untrusted text on its way into a template: printable only through a target's filter."""

    text: str


def unprintable(ch: str) -> bool:
    """A control, format, line/paragraph separator, surrogate, private-use or unassigned character."""
    return unicodedata.category(ch) in UNPRINTABLE


def spell(ch: str) -> str:
    return f"<U+{ord(ch):04X}>"


def check_description(node) -> str:
    """The `description` field by the door rule: one paragraph of printable text (see module doc)."""
    text = _WHITESPACE.sub(" ", node.string()).strip()
    if len(text) > MAX_DESCRIPTION:
        raise node.error(f"description is {len(text)} characters long, the limit is {MAX_DESCRIPTION}")
    bad = next((ch for ch in text if unprintable(ch)), None)
    if bad is not None:
        raise node.error(f"description holds the unprintable character {spell(bad)} "
                         f"({unicodedata.name(bad, 'unnamed')})", "Write it as plain text.")
    sequence = next((s for s in FORBIDDEN if s in text), None)
    if sequence is not None:
        raise node.error(f"description holds '{sequence}', which is not allowed in free text "
                         f"(none of {' '.join(FORBIDDEN)}): it would end or open a comment or expand in "
                         "generated C, Makefiles or shell", "Rephrase it.")
    return text


def sanitized(text: str) -> str:
    """`text` made to pass the door rule: whitespace runs as one space, everything refused spelled out."""
    text = "".join(spell(ch) if unprintable(ch) and ch not in " \t\r\n" else ch for ch in text)
    text = _WHITESPACE.sub(" ", text).strip()
    for sequence in FORBIDDEN:
        text = text.replace(sequence, "".join(spell(ch) for ch in sequence))
    return text[:MAX_DESCRIPTION]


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


def printable(text: str) -> str:
    """`text` with every unprintable character spelled out: safe to show on a terminal."""
    return _escape(text, "", ())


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
