"""Safe YAML reading that keeps, for every value, the file, line, column and field path.

Only the YAML core schema is accepted (mappings, sequences, strings, numbers, booleans, null);
any other tag (``!!python/object`` and friends) is rejected before anything is constructed.
Duplicate keys are an error, not a silent overwrite.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..errors import Location, UserError
from .expressions import DECIMAL_LITERAL, MAX_MAGNITUDE
from .files import read_input

MAX_FILE_BYTES = 1 << 20
SHOWN = 16  # characters of a scalar quoted in a message (the rest of a line of unknown text stays unprinted)
# Every number of a model is 0 or has a magnitude in [MIN_MAGNITUDE, MAX_MAGNITUDE]: beyond that,
# products of a few model quantities (M⁻¹ K B⁻¹, the fourth power of a pole) leave the range of
# a double, and below it values are round-off, denormals, or unit mistakes.
MIN_MAGNITUDE = 1e-15  # (MAX_MAGNITUDE is expressions', which holds a formula's intermediates to it too)

_CORE = "tag:yaml.org,2002:"
_SCALAR_TAGS = {_CORE + t for t in ("str", "int", "float", "bool", "null")}
_MAP_TAG = _CORE + "map"
# YAML 1.2 core decimal numbers without leading zeros: 8, -0.5, .5, 1e-14, 2.5E+3. Not YAML 1.1's
# octal 010 / 0o10, binary 0b11, hexadecimal 0x1f, sexagesimal 1:30, 1_000, or .inf / .nan.
_DECIMAL = re.compile(r"[-+]?" + DECIMAL_LITERAL.pattern)
_INTEGER = re.compile(r"[-+]?(0|[1-9][0-9]*)")
_NUMERIC_TAGS = {_CORE + "int", _CORE + "float"}
_SEQ_TAG = _CORE + "seq"
_IMPLICIT_TAGS = {_CORE + t for t in ("timestamp", "merge", "value")}  # what a plain scalar may resolve to


KEY_SHOWN = 40  # characters of an unknown key in a message and its field path


def _capped(key: str) -> str:
    return key if len(key) <= KEY_SHOWN else key[:KEY_SHOWN] + "…"


def quoted(value) -> str:
    """`value` for a message: a string cut to SHOWN characters (the text of an unknown file is not echoed)."""
    if isinstance(value, str) and len(value) > SHOWN:
        value = value[:SHOWN] + "…"
    return repr(value)


@dataclass(frozen=True)
class Node:
    """One YAML node with where it came from; typed accessors raise `UserError` on mismatch."""

    raw: yaml.Node
    file: str
    path: str

    @property
    def location(self) -> Location:
        mark = self.raw.start_mark
        return Location(self.file, mark.line + 1, mark.column + 1, self.path or None)

    def error(self, message: str, hint: str | None = None) -> UserError:
        return UserError(message, self.location, hint)

    def _child(self, raw: yaml.Node, key: str | int) -> Node:
        if isinstance(key, int):
            path = f"{self.path}[{key}]"
        else:
            path = f"{self.path}.{key}" if self.path else key
        return Node(raw, self.file, path)

    def _kind(self) -> str:
        if isinstance(self.raw, yaml.MappingNode):
            return "a mapping"
        if isinstance(self.raw, yaml.SequenceNode):
            return "a list"
        return f"the scalar {quoted(self.raw.value)}"

    def mapping(self, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict[str, Node]:
        """The mapping's entries; unknown keys get a "did you mean", missing ones are named."""
        if not isinstance(self.raw, yaml.MappingNode):
            raise self.error(f"expected a mapping, found {self._kind()}")
        out: dict[str, Node] = {}
        for key_raw, value_raw in self.raw.value:
            key = Node(key_raw, self.file, self.path).string()
            if key in out:
                raise self._child(key_raw, _capped(key)).error(f"duplicate key '{_capped(key)}'")
            if key not in allowed:
                close = difflib.get_close_matches(key[:KEY_SHOWN], allowed, n=1)
                hint = f"Did you mean '{close[0]}'?" if close else f"Allowed keys: {', '.join(allowed)}."
                raise self._child(key_raw, _capped(key)).error(f"unknown key '{_capped(key)}'", hint)
            out[key] = self._child(value_raw, key)
        missing = [k for k in required if k not in out]
        if missing:
            where = self.location
            raise UserError(f"missing required field '{missing[0]}'",
                            Location(where.file, where.line, where.column, self._child(self.raw, missing[0]).path))
        return out

    def entries(self) -> list[tuple[str, Node]]:
        """A mapping with free-form keys (parameter names), in file order."""
        if not isinstance(self.raw, yaml.MappingNode):
            raise self.error(f"expected a mapping, found {self._kind()}")
        seen: set[str] = set()
        out = []
        for key_raw, value_raw in self.raw.value:
            key = Node(key_raw, self.file, self.path).string()
            if key in seen:
                raise self._child(key_raw, key).error(f"duplicate key '{key}'")
            seen.add(key)
            out.append((key, self._child(value_raw, key)))
        return out

    def sequence(self, length: int | None = None) -> list[Node]:
        if not isinstance(self.raw, yaml.SequenceNode):
            raise self.error(f"expected a list, found {self._kind()}")
        items = [self._child(v, i) for i, v in enumerate(self.raw.value)]
        if length is not None and len(items) != length:
            raise self.error(f"expected a list of {length} entries, found {len(items)}")
        return items

    def scalar(self) -> object:
        if not isinstance(self.raw, yaml.ScalarNode):
            raise self.error(f"expected a single value, found {self._kind()}")
        try:
            return yaml.constructor.SafeConstructor().construct_object(self.raw)
        except (ValueError, KeyError, yaml.YAMLError):
            raise self.error(f"{quoted(self.raw.value)} is not a valid {self.raw.tag.rsplit(':', 1)[-1]}") from None

    def string(self) -> str:
        value = self.scalar()
        if isinstance(value, bool) and isinstance(self.raw, yaml.ScalarNode) and self.raw.style is None:
            raise self.error(f"'{self.raw.value}' reads as the boolean {str(value).lower()} in YAML (1.1's yes, no, on "
                             f"and off too), not as a name", f"Quote it ('{self.raw.value}') or choose another name.")
        if not isinstance(value, str):
            raise self.error(f"expected a string, found {quoted(value)}")
        return value

    def _plain_number(self, form: re.Pattern, what: str) -> None:
        """A plain scalar that YAML 1.1 reads as a number must be in the YAML 1.2 decimal `form`."""
        if isinstance(self.raw, yaml.ScalarNode) and self.raw.style is None and self.raw.tag in _NUMERIC_TAGS \
                and not form.fullmatch(self.raw.value):
            if re.fullmatch(r"[-+]?\.(inf|nan)", self.raw.value, re.IGNORECASE):
                raise self.error(f"expected a finite number, found {self.raw.value}")
            raise self.error(f"'{self.raw.value}' is not a plain decimal {what}: octal (010, 0o10), binary, "
                             "hexadecimal, sexagesimal (1:30) and '_' separators are refused",
                             "Write the number in decimal, e.g. 8 or 0.25.")

    def number(self) -> float:
        self._plain_number(_DECIMAL, "number")
        value = self.scalar()
        if isinstance(value, str) and self.raw.style is None and _DECIMAL.fullmatch(value.strip()) \
                and not _INTEGER.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads 1e-14 (no dot) as a string; it is a number here
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"expected a number, found {quoted(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise self.error("number too large for a double") from None
        if not math.isfinite(value):
            raise self.error(f"expected a finite number, found {quoted(value)}")
        return self.sane(value)

    def sane(self, value: float, what: str = "number") -> float:
        """`value`, refused when neither 0 nor of a magnitude in [MIN_MAGNITUDE, MAX_MAGNITUDE]."""
        if value != 0 and not MIN_MAGNITUDE <= abs(value) <= MAX_MAGNITUDE:
            raise self.error(f"{what} is {value:g}, outside the supported magnitudes: 0 or between "
                             f"{MIN_MAGNITUDE:g} and {MAX_MAGNITUDE:g}", "Check the units.")
        return value

    def integer(self) -> int:
        self._plain_number(_INTEGER, "integer")
        value = self.scalar()
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"expected an integer, found {quoted(value)}")
        return value

    def boolean(self) -> bool:
        """true or false (YAML 1.1's yes/no/on/off are refused: they read as strings elsewhere)."""
        value = self.scalar()
        if not isinstance(value, bool) or self.raw.value.lower() not in ("true", "false"):
            raise self.error(f"expected true or false, found {quoted(self.raw.value)}")
        return value

    def number_or_text(self) -> float | str:
        """A number, or an expression string (parsed later by `expressions`)."""
        self._plain_number(_DECIMAL, "number")
        value = self.scalar()
        if isinstance(value, str):
            return value
        return self.number()

    def is_sequence(self) -> bool:
        return isinstance(self.raw, yaml.SequenceNode)

    def is_mapping(self) -> bool:
        return isinstance(self.raw, yaml.MappingNode)


def _check_tags(raw: yaml.Node, file: str) -> None:
    """Reject non-core tags, in file order; aliases are visited once (no hang on cycles or alias bombs)."""
    stack: list[tuple[yaml.Node, str]] = [(raw, "")]
    seen: set[int] = set()
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        allowed = _SCALAR_TAGS if isinstance(node, yaml.ScalarNode) else (
            {_MAP_TAG} if isinstance(node, yaml.MappingNode) else {_SEQ_TAG})
        if node.tag not in allowed:
            mark = node.start_mark
            hint = "Quote the value if it is meant as text." if node.tag in _IMPLICIT_TAGS else None
            raise UserError(
                f"YAML tag '{node.tag}' is not allowed; model files may only hold plain mappings, "
                "lists, strings and numbers", Location(file, mark.line + 1, mark.column + 1, path or None), hint)
        children: list[tuple[yaml.Node, str]] = []
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else "?"
                children += [(key, path), (value, f"{path}.{name}" if path else name)]
        elif isinstance(node, yaml.SequenceNode):
            children = [(value, f"{path}[{i}]") for i, value in enumerate(node.value)]
        stack.extend(reversed(children))


def load_text(text: str, file: str) -> Node:
    """Compose `text` (never construct arbitrary objects) and return the root node."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise UserError(f"file is larger than the limit of {MAX_FILE_BYTES} bytes", Location(file))
    try:
        raw = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        column = mark.column + 1 if mark else None
        what = ", ".join(part for part in (exc.context, exc.problem) if part)
        raise UserError(f"not valid YAML: {what}", Location(file, line, column)) from None
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        column = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        raise UserError(f"not valid YAML: character U+{exc.character:04X} is not allowed ({exc.reason})",
                        Location(file, line, column)) from None
    except yaml.YAMLError as exc:
        raise UserError(f"not valid YAML: {' '.join(str(exc).split())}", Location(file)) from None
    except RecursionError:
        raise UserError("YAML nesting is too deep", Location(file)) from None
    if raw is None:
        raise UserError("the file is empty; expected a model description (a mapping with 'name', 'family', ...)",
                        Location(file, 1, 1))
    _check_tags(raw, file)
    return Node(raw, file, "")


def load_bytes(data: bytes, file: str) -> Node:
    """Decode `data` (UTF-8 only) and compose it (see `load_text`)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise UserError(f"the file is not UTF-8 text (byte {exc.start}: {data[exc.start:exc.end]!r})",
                        Location(file, line, column)) from None
    return load_text(text, file)


def load_file(path: Path) -> Node:
    return load_bytes(read_input(path, MAX_FILE_BYTES), str(path))
