"""A logged run as the identification equations need it: x, u and q̈ at uniformly spaced samples.

The columns are the model's state and input entries as `vsagen simulate` writes them (`q1`, `dq1`,
`theta1`, …, `tau1`, …). q̈ is the log's `ddq<i>` where it has them; otherwise every signal goes
through the same zero-phase Savitzky–Golay filter (Savitzky & Golay 1964): on a window of 2m + 1
samples a least-squares polynomial of degree POLYNOMIAL_DEGREE is fitted around each sample, and the
signal, or its derivative, is that polynomial's value, or derivative, at the centre. The window is
symmetric, so the filter has no phase lag; q̈ is the derivative of the filtered q̇, and x is smoothed by
the same polynomial fit so that every term of an equation sees the same filtering. The m samples at
each end, where the window does not fit, are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial
from pathlib import Path

import numpy as np

from ...errors import UserError
from ...families.model import BuiltModel
from ..table import read_table, stacked

POLYNOMIAL_DEGREE = 3
DEFAULT_WINDOW = 7  # samples: small enough for noise-free logs at 1 kHz (error ~ h⁴ q^(5) · const)
UNIFORM_TOLERANCE = 1e-6  # relative spread of the sample intervals


@dataclass(frozen=True)
class Log:
    t: np.ndarray  # (N,)
    x: np.ndarray  # (N, nx)
    u: np.ndarray  # (N, nu)
    ddq: np.ndarray | None  # (N, n): from the log's ddq columns, or the filter's (None before it)
    filtered: bool  # q̈ from the filter


def savitzky_golay(y: np.ndarray, h: float, window: int, derivative: int = 0) -> np.ndarray:
    """The (derivative-th derivative of the) local cubic fit at every sample whose window fits: rows
    m … N − m − 1 of y (N, k), m = window // 2."""
    m = window // 2
    offsets = np.arange(-m, m + 1) * h
    vandermonde = np.vander(offsets, POLYNOMIAL_DEGREE + 1, increasing=True)
    weights = factorial(derivative) * np.linalg.pinv(vandermonde)[derivative]  # the centre's coefficient
    rows = len(y) - 2 * m
    return sum(weights[j] * y[j:j + rows] for j in range(window))


def _names(model: BuiltModel, key: str, size: int) -> list[str]:
    """The log's column of each entry: `<block><i>` as simulate writes them; a mixed arm's compensator
    states tau_r (its rigid joints' torques) are what the plant receives, its input `tau<joint>`."""
    rigid = model.spec.joints("rigid") if model.spec.transmissions else ()
    return [f"tau{rigid[j] + 1}" if b.name == "tau_r" else f"{b.name}{j + 1}"
            for b in dict(model.layout)[key] for j in range(b.size)][:size]


def read_log(model: BuiltModel, path: Path, entries: tuple[int, ...], nx: int, nu: int, needs_u: bool) -> Log:
    """The state entries `entries` (of nx; the others zero) and the `nu` inputs (where the link force
    depends on them, else zero) of the model from the CSV at `path`, and q̈ where the log has it (else
    `ddq` is None)."""
    columns = read_table(path)
    t, n = columns["t"], model.spec.n
    steps = np.diff(t)
    h = float(np.mean(steps))
    if np.max(np.abs(steps - h)) > UNIFORM_TOLERANCE * h:
        raise UserError(f"{path}: the samples are not uniformly spaced (intervals {np.min(steps):.6g} to "
                        f"{np.max(steps):.6g} s); resample the log first")
    names = _names(model, "x", nx)
    x = np.zeros((len(t), nx))
    x[:, list(entries)] = stacked(path, columns, [names[i] for i in entries], "the model's state")
    u = stacked(path, columns, _names(model, "u", nu), "the model's input") if needs_u else np.zeros((len(t), nu))
    logged = [f"ddq{j + 1}" for j in range(n)]
    ddq = stacked(path, columns, logged, "accelerations") if all(name in columns for name in logged) else None
    return Log(t, x, u, ddq, False)


def differentiated(log: Log, n: int, window: int | None) -> Log:
    """`log` with q̈ by the filter where it has none: x smoothed, q̈ = d/dt of the smoothed q̇, a held
    input averaged over the intervals either side of each sample; the window's ends dropped."""
    if log.ddq is not None:
        return log
    window = DEFAULT_WINDOW if window is None else window
    if window < POLYNOMIAL_DEGREE + 2 or window % 2 == 0:
        raise UserError(f"option --window: an odd number of samples >= {POLYNOMIAL_DEGREE + 2}, found {window}")
    if len(log.t) < window + 10:
        raise UserError(f"the log has {len(log.t)} samples, too few for a filter window of {window}")
    m, h, count = window // 2, float(np.mean(np.diff(log.t))), len(log.t)
    held = np.vstack([log.u[:1], 0.5 * (log.u[1:] + log.u[:-1])])
    return Log(log.t[m:count - m], savitzky_golay(log.x, h, window), held[m:count - m],
               savitzky_golay(log.x[:, n:2 * n], h, window, 1), True)
