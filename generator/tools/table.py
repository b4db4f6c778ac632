"""CSV tables of samples (a log of `vsagen simulate`, a reference of jets): a header line of column
names, then rows of numbers; read with numpy's number parser only, size-bounded."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError

MAX_CSV_BYTES = 64 << 20


def read_table(path: Path) -> dict[str, np.ndarray]:
    """The columns by name; `t` must be there, strictly increasing and finite."""
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    if path.stat().st_size > MAX_CSV_BYTES:
        raise UserError(f"{path}: larger than {MAX_CSV_BYTES >> 20} MB")
    with open(path, encoding="utf-8", errors="replace") as handle:
        header = [name.strip() for name in handle.readline().split(",")]
        try:
            data = np.loadtxt(handle, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise UserError(f"{path}: not a table of numbers after the header ({exc})") from None
    if data.shape[1] != len(header) or "t" not in header:
        raise UserError(f"{path}: {data.shape[1]} columns of numbers for {len(header)} names in the header, "
                        "which must start with 't'")
    columns = {name: data[:, k] for k, name in enumerate(header)}
    t = columns["t"]
    if len(t) < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise UserError(f"{path}: the times must increase strictly")
    return columns


def stacked(path: Path, columns: dict[str, np.ndarray], names: list[str], what: str) -> np.ndarray:
    """The named columns side by side, (samples, len(names)); a missing or non-finite one is refused."""
    missing = [name for name in names if name not in columns]
    if missing:
        raise UserError(f"{path}: missing the column(s) {', '.join(missing[:4])}{' …' if len(missing) > 4 else ''} "
                        f"({what})")
    values = np.column_stack([columns[name] for name in names])
    if not np.all(np.isfinite(values)):
        raise UserError(f"{path}: a value of {', '.join(names[:4])}{' …' if len(names) > 4 else ''} is not finite")
    return values
