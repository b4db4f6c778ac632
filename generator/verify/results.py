"""One check's outcome, and the relative error every numeric check uses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CheckResult:
    name: str
    passed: bool
    error: float | None = None
    tolerance: float | None = None
    detail: str = ""


def relative_error(a, b, scale=None) -> float:
    """max|a − b| / max(1, max|b|, max|scale|); inf when the shapes differ or anything is not finite.

    `scale` is for finite differences of a sum: they are only as exact as its largest term.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    if a.size == 0:
        return 0.0
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return float("inf")
    size = max(1.0, float(np.max(np.abs(b))))
    if scale is not None:
        size = max(size, float(np.max(np.abs(np.asarray(scale, dtype=float)))))
    return float(np.max(np.abs(a - b)) / size)


def worst(errors) -> float:
    """The largest error; a NaN makes it inf (max() would drop a NaN that is not first)."""
    out = 0.0
    for error in errors:
        if error != error:
            return float("inf")
        out = max(out, float(error))
    return out


def measured(name: str, error: float, tolerance: float, detail: str = "") -> CheckResult:
    return CheckResult(name, bool(error <= tolerance), float(error), tolerance, detail)
