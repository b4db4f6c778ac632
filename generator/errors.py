"""User-facing errors: one exception type carrying where in which file what went wrong; and the
interruption (SIGTERM, SIGINT) that ends a command, kept for where native code swallowed it.

May import: nothing.
"""

from __future__ import annotations

from contextlib import contextmanager

import unicodedata
from dataclasses import dataclass

# control, format, separator, surrogate, private-use and unassigned characters: never printed raw
UNPRINTABLE = frozenset({"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"})


def unprintable(ch: str) -> bool:
    """A control, format, line/paragraph separator, surrogate, private-use or unassigned character."""
    return unicodedata.category(ch) in UNPRINTABLE


def spell(ch: str) -> str:
    return f"<U+{ord(ch):04X}>"


def printable(text: str) -> str:
    """`text` with every unprintable character spelled out: safe to show on a terminal."""
    return "".join(spell(ch) if unprintable(ch) else ch for ch in text)


@dataclass(frozen=True)
class Location:
    """A place in an input file: 1-based line and column, and the dotted field path."""

    file: str
    line: int | None = None
    column: int | None = None
    field: str | None = None

    def describe(self) -> str:
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        if self.field:
            where += f": field '{self.field}'"
        return where


class UserError(Exception):
    """Bad input from the user. The CLI prints it as one paragraph and exits with code 2."""

    def __init__(self, message: str, location: Location | None = None, hint: str | None = None):
        super().__init__(message)
        self.message = message
        self.location = location
        self.hint = hint

    def __str__(self) -> str:
        text = self.message
        if self.location is not None:
            text = f"{self.location.describe()}: {text}"
        if self.hint:
            text += ("" if text.endswith((".", "?", "!")) else ".") + f" {self.hint}"
        text = text.replace("\r", "\\r").replace("\n", "\\n")  # one paragraph, whatever the input held
        return printable(text)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, to unwind as an interrupt does."""


_received: list[type[KeyboardInterrupt]] = []  # the interruption a signal handler raised, until re-raised
_deferring = [0]  # the depth of `deferred_interruptions` blocks


def interruption(kind: type[KeyboardInterrupt]) -> KeyboardInterrupt | None:
    """A `kind` to raise from a signal handler (`cli.run`'s), recorded: native code that calls back into
    Python catches what the handler raises there and reports a failure instead (CasADi's CVODES: "rhs
    failed: KeyboardInterrupt"), and `reraise_interruption` raises it again from that failure. None (raise
    nothing) inside `deferred_interruptions`, which raises it at its end."""
    _received.append(kind)
    return None if _deferring[0] else kind()


@contextmanager
def deferred_interruptions():
    """The block runs to its end whatever SIGINT or SIGTERM arrives meanwhile (a run's outputs written as one
    set, not the new CSV beside the old summary), and the interruption is raised after it."""
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
    if not _deferring[0]:
        reraise_interruption()


def pending_interruption() -> type[KeyboardInterrupt] | None:
    """The interruption a signal handler raised that nothing has raised again yet (None: none)."""
    return _received[-1] if _received else None


def reraise_interruption() -> None:
    """Raise again (and forget) the interruption a signal handler raised, if any: called where a native
    call failed, whose failure may be that interruption swallowed."""
    if _received:
        kind = _received[-1]
        _received.clear()
        raise kind()
