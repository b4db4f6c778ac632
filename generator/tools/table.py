"""CSV tables of samples (a log of `vsagen simulate`, a reference of jets): notes about the run
(`# …` lines, e.g. `# diverged: …`), a header line of column names, then rows of numbers; read
with numpy's number parser only, size-bounded.

Every value is held to the model file's magnitude rule (finite, |v| ≤ 1e15): a cell of 1e300 would
otherwise reach a least-squares solve as an overflow. Column names are unique and non-empty (two
columns of one name would leave one of them silently unused), a UTF-8 byte-order mark before the
header is dropped, and messages give the file's own 1-based line numbers.
"""

from __future__ import annotations

import io
import re
from collections import Counter
import warnings
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..spec.expressions import MAX_MAGNITUDE
from ..spec.files import read_input

MAX_CSV_BYTES = 64 << 20
MAX_COLUMNS = 4096  # a 32-joint model's log or jets: a few hundred
_NUMPY_ROW = re.compile(r"at row (\d+), column (\d+)")


def _numbers(path: Path, handle, header: list[str], skipped: int) -> np.ndarray:
    """The rows after the header as an array (rows, columns), numpy's errors told in the file's lines."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an empty table is numpy's UserWarning: an error here
            return np.loadtxt(handle, delimiter=",", ndmin=2, comments=None)
    except (ValueError, UserWarning) as exc:
        where = _NUMPY_ROW.search(str(exc))
        if where:
            row, column = int(where.group(1)), int(where.group(2))
            name = header[column - 1] if 0 < column <= len(header) else f"column {column}"
            raise UserError(f"{path}:{row + 2 + skipped}: the value of '{name}' is not a number") from None
        reason = "no rows of numbers after the header" if isinstance(exc, UserWarning) else str(exc)[:120]
        raise UserError(f"{path}: not a table of numbers after the header ({reason})") from None


def read_table(path: Path) -> dict[str, np.ndarray]:
    """The columns by name; `t` must be there, strictly increasing and finite."""
    return read_annotated(path)[0]


def _notes(data: bytes) -> tuple[tuple[str, ...], bytes, int]:
    """The `# …` lines before the header (what the writer noted about the run), the bytes after them,
    and how many lines they took."""
    notes = []
    while data.startswith(b"#"):
        line, _, data = data.partition(b"\n")
        notes.append(line[1:].decode("utf-8", errors="replace").strip())
    return tuple(notes), data, len(notes)


def read_annotated(path: Path) -> tuple[dict[str, np.ndarray], tuple[str, ...]]:
    """`read_table`'s columns and the notes above the header (e.g. simulate's `diverged: …`). The rows
    stay bytes for numpy's parser (a str of them, and a StringIO, would hold 4 bytes per character)."""
    if not path.is_file():
        raise UserError(f"{path}: {'not a regular file (a directory, FIFO or device)' if path.exists() else 'no such file'}")
    data = read_input(path, MAX_CSV_BYTES, "CSV table").removeprefix(b"\xef\xbb\xbf")  # UTF-8's byte-order mark
    notes, data, skipped = _notes(data)
    line, _, rest = data.partition(b"\n")
    first = line.decode("utf-8", errors="replace")
    header = [name.strip() for name in first.split(",")]
    if len(header) > MAX_COLUMNS:
        raise UserError(f"{path}:{1 + skipped}: {len(header)} columns; at most {MAX_COLUMNS}")
    note = 0 if rest.startswith(b"#") else rest.find(b"\n#") + 1
    if rest.startswith(b"#") or note > 0:  # (numpy would skip it as a comment: `# diverged` unread)
        line_number = 2 + skipped + rest.count(b"\n", 0, note)
        raise UserError(f"{path}:{line_number}: a note line (# ...) after the header; notes about the run go before it")
    data = _numbers(path, io.BytesIO(rest), header, skipped)
    duplicate = sorted(name for name, count in Counter(header).items() if count > 1)
    if duplicate or "" in header:
        what = f"the column name '{duplicate[0][:40]}' twice" if duplicate else "an empty column name"
        raise UserError(f"{path}:{1 + skipped}: the header has {what}; every column needs a name of its own")
    if data.shape[1] != len(header) or "t" not in header:
        raise UserError(f"{path}: {data.shape[1]} columns of numbers for {len(header)} names in the header, "
                        "which must start with 't'")
    beyond = np.argwhere(~(np.abs(data) <= MAX_MAGNITUDE))
    if len(beyond):
        row, column = beyond[0]
        raise UserError(f"{path}:{row + 2 + skipped}: the value of '{header[column][:40]}' is {data[row, column]:g}; values must "
                        f"be finite and at most {MAX_MAGNITUDE:g} in magnitude")
    columns = {name: data[:, k] for k, name in enumerate(header)}
    t = columns["t"]
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise UserError(f"{path}: the times must increase strictly")
    return columns, notes


def stacked(path: Path, columns: dict[str, np.ndarray], names: list[str], what: str) -> np.ndarray:
    """The named columns side by side, (samples, len(names)); a missing one is refused."""
    missing = [name for name in names if name not in columns]
    if missing:
        raise UserError(f"{path}: missing the column(s) {', '.join(missing[:4])}{' …' if len(missing) > 4 else ''} "
                        f"({what})")
    return np.column_stack([columns[name] for name in names])


def table_text(columns: dict[str, np.ndarray], fmt: str, notes: tuple[str, ...] = ()) -> str:
    """The CSV text of `columns` (name -> samples): a `# note` line per note (single lines), the header
    line, then one row per sample."""
    text = io.StringIO()
    for note in notes:
        text.write(f"# {' '.join(note.split())}\n")
    np.savetxt(text, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns), comments="",
               fmt=fmt)
    return text.getvalue()


_NUMBERED = re.compile(r"(.+?)(\d+)")


def beyond_ranges(columns: dict[str, np.ndarray], ranges: dict[str, tuple[tuple[float, float], ...]]) -> list[str]:
    """Where a column of a declared range (`q3`, `dq_d2`, …: the range's name, `_d` for a reference,
    the 1-based entry) leaves it: its worst value, the time, the range: values the C was never
    checked at (`vsagen check` samples inside the ranges)."""
    found = []
    for name, values in columns.items():
        numbered = _NUMBERED.fullmatch(name)
        if not numbered:
            continue
        base, index = numbered.group(1), int(numbered.group(2)) - 1
        per_entry = ranges.get(base.removesuffix("_d"))
        if per_entry is None or not 0 <= index < len(per_entry):
            continue
        lo, hi = per_entry[index]
        excess = np.maximum(lo - values, values - hi)
        k = int(np.argmax(excess))
        if excess[k] > 0:
            found.append(f"{name} reaches {values[k]:.6g} at t = {columns['t'][k]:.6g} s, outside its declared range "
                         f"[{lo:.6g}, {hi:.6g}] ({int(np.sum(excess > 0))} samples)")
    return found
