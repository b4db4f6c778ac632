"""Free text from model files and URDFs, at the door.

Free text is what a user or a URDF writes that is not an identifier, a number or an expression:
a model's `description`, the model file's base name, URDF robot, link and joint names. It is
untrusted (CI runs `vsagen check` on pull requests), so it crosses two gates. This is the first
(`check_description`): whitespace runs become one space; control, format, separator,
private-use and unassigned characters are refused, and so are the sequences that end or start
a comment or expand in a shell or make (`FORBIDDEN`). The second is on output, whatever got in:
`emit.escape` prints free text only through the filter of its target language.
"""

from __future__ import annotations

import re
import unicodedata

from ..errors import spell, unprintable

MAX_DESCRIPTION = 1000
# ends or opens a C, HTML or shell construct, or expands in make, shell or a C99 preprocessor
FORBIDDEN = ("*/", "/*", "<!--", "-->", "$(", "${", "`", "??", "\\")
_WHITESPACE = re.compile(r"[ \t\r\n]+")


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
