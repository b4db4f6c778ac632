"""A logged run as the identification equations need it: x, u and the accelerations a at uniformly
spaced samples.

The columns are the model's state and input entries as `vsagen simulate` writes them (`q1`, `dq1`,
`theta1`, …, `tau1`, …). a holds q̈ and the motor accelerations the motor equations need (θ̈, …): the
log's `ddq<i>`, `ddtheta<i>`, … where it has all of them; otherwise every signal goes through the same
zero-phase Savitzky–Golay filter (Savitzky & Golay 1964): on a window of 2m + 1
samples a least-squares polynomial of degree POLYNOMIAL_DEGREE is fitted around each sample, and the
signal, or its derivative, is that polynomial's value, or derivative, at the centre. The window is
symmetric, so the filter has no phase lag; q̈ is the derivative of the filtered q̇ (θ̈ of θ̇, …), and x is
smoothed by the same polynomial fit so that every term of an equation sees the same filtering. The m samples at
each end, where the window does not fit, are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial
from pathlib import Path

import numpy as np

from ...errors import UserError
from ...families.model import BuiltModel
from ..table import beyond_ranges, read_annotated, stacked
from .columns import column_names, held_states
from .regressor import Equations

POLYNOMIAL_DEGREE = 3
DEFAULT_WINDOW = 7  # samples: small enough for noise-free logs at 1 kHz (error ~ h⁴ q^(5) · const)
UNIFORM_TOLERANCE = 1e-6  # relative spread of the sample intervals


@dataclass(frozen=True)
class Log:
    t: np.ndarray  # (N,)
    x: np.ndarray  # (N, nx)
    u: np.ndarray  # (N, nu)
    acc: np.ndarray | None  # (N, len(rates)): from the log's columns, or the filter's (None before it)
    filtered: bool  # a from the filter
    held: tuple[int, ...] = ()  # the x entries logged from a held input (`columns.held_states`)
    beyond: tuple[str, ...] = ()  # the columns that leave the model's declared ranges (`table.beyond_ranges`)


def savitzky_golay(y: np.ndarray, h: float, window: int, derivative: int = 0) -> np.ndarray:
    """The (derivative-th derivative of the) local cubic fit at every sample whose window fits: rows
    m … N − m − 1 of y (N, k), m = window // 2."""
    m = window // 2
    offsets = np.arange(-m, m + 1) * h
    vandermonde = np.vander(offsets, POLYNOMIAL_DEGREE + 1, increasing=True)
    weights = factorial(derivative) * np.linalg.pinv(vandermonde)[derivative]  # the centre's coefficient
    rows = len(y) - 2 * m
    return sum(weights[j] * y[j:j + rows] for j in range(window))


def read_log(model: BuiltModel, path: Path, equations: Equations) -> Log:
    """The state and input entries the equations use (the others zero) and the accelerations where
    the log has them all (else `acc` is None), from the CSV at `path`."""
    columns, notes = read_annotated(path)
    diverged = next((note for note in notes if note.startswith("diverged")), None)
    if diverged:
        reason = diverged.partition(":")[2].strip()[:160]
        raise UserError(f"{path}:1: the log of a diverged run ({reason}); identification needs a run that "
                        "stayed bounded", hint="Identify from a run that tracked (simulate exit 0).")
    t = columns["t"]
    steps = np.diff(t)
    h = float(np.mean(steps))
    if np.max(np.abs(steps - h)) > UNIFORM_TOLERANCE * h:
        raise UserError(f"{path}: the samples are not uniformly spaced (intervals {np.min(steps):.6g} to "
                        f"{np.max(steps):.6g} s); resample the log first")
    nx, nu = equations.function.size1_in(0), equations.function.size1_in(1)
    names, inputs = column_names(model, "x")[:nx], column_names(model, "u")[:nu]
    x, u = np.zeros((len(t), nx)), np.zeros((len(t), nu))
    x[:, list(equations.entries)] = stacked(path, columns, [names[i] for i in equations.entries], "the model's state")
    if equations.inputs:
        used = [inputs[i] for i in equations.inputs]
        u[:, list(equations.inputs)] = stacked(path, columns, used, "the model's input")
    logged = [f"d{names[i]}" for i in equations.rates]
    acc = stacked(path, columns, logged, "accelerations") if all(name in columns for name in logged) else None
    return Log(t, x, u, acc, False, held_states(model), tuple(beyond_ranges(columns, dict(model.spec.ranges))))


def differentiated(log: Log, rates: tuple[int, ...], window: int | None) -> Log:
    """`log` with the accelerations by the filter where it has none: x smoothed, a = d/dt of the
    smoothed rates (x's entries `rates`), the held inputs (u and x's `held` entries) weighted as the
    derivative filter sees them (`held_input`); the window's ends dropped."""
    if log.acc is not None:
        return log
    window = DEFAULT_WINDOW if window is None else window
    if window < POLYNOMIAL_DEGREE + 2 or window % 2 == 0:
        raise UserError(f"option --window: an odd number of samples >= {POLYNOMIAL_DEGREE + 2}, found {window}")
    if len(log.t) < window + 10:
        raise UserError(f"the log has {len(log.t)} samples, too few for a filter window of {window}")
    m, h, count = window // 2, float(np.mean(np.diff(log.t))), len(log.t)
    x = savitzky_golay(log.x, h, window)
    x[:, list(log.held)] = held_input(log.x[:, list(log.held)], h, window)
    return Log(log.t[m:count - m], x, held_input(log.u, h, window),
               savitzky_golay(log.x[:, list(rates)], h, window, 1), True, log.held)


def held_input(u: np.ndarray, h: float, window: int) -> np.ndarray:
    """The input as the filtered accelerations see it, rows m … N − m − 1 of u (N, k), u_i held over
    [t_i, t_i+1). The derivative filter D_k = Σ_j d_j v_k+j (Σ d_j = 0) is, summed by parts, a weighted
    sum of the increments, D_k = Σ_{i=−m}^{m−1} e_i (v_k+i+1 − v_k+i) with e_i = Σ_{j>i} d_j; with
    B v̇ + g = u over each interval, B D_k = h Σ_i e_i u_k+i − Σ_i e_i ∫ g: the held input enters as
    ū_k = h Σ_i e_i u_k+i exactly (Σ_i h e_i = 1), and the smooth g as g(t_k) to the filter's order."""
    m = window // 2
    d = savitzky_golay(np.eye(window), h, window, 1)[0]  # the derivative weights d_−m … d_m
    e = h * np.cumsum(d[::-1])[::-1][1:]  # h e_i, i = −m … m − 1
    rows = len(u) - 2 * m
    return sum(e[i] * u[i:i + rows] for i in range(2 * m))
