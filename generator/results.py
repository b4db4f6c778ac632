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


def relative_error(a, b) -> float:
    """max|a − b| / max(1, max|b|); shapes must agree."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    if a.size == 0:
        return 0.0
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def measured(name: str, error: float, tolerance: float, detail: str = "") -> CheckResult:
    return CheckResult(name, bool(error <= tolerance), float(error), tolerance, detail)
