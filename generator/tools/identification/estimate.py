"""Weighted least squares of the link equation over a log (Gautier's two-step estimate).

Stacking A(x_k, u_k, q̈_k) π = b_k over the samples gives W π = y. Only the base parameters of W
(`base`) are estimable: W π = W₁ π_b. First ordinary least squares, then each joint's rows weighted by
1/σ_j, σ_j the rms of that equation's residual (joints and motor inputs in N m and N, with different
noise, count alike): π̂_b = argmin ‖Ω (W₁ π_b − y)‖, Ω = diag(1/σ_j). Its covariance is
σ̂² (W₁ᵀ Ω² W₁)⁻¹ with σ̂² = ‖Ω r‖² / (rows − r). The condition number reported is that of Ω W₁ with
its columns scaled to unit norm (independent of the parameters' units); above POOR_EXCITATION the
data excite the parameters poorly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import UserError
from ...families.model import BuiltModel
from .base import BaseParameters, base_parameters
from .data import Log
from .regressor import Equations

POOR_EXCITATION = 100.0
POOR_FIT = 0.1  # residual rms over the rms of what the equation explains


@dataclass(frozen=True)
class Estimate:
    base: BaseParameters
    values: np.ndarray  # π̂_b
    std: np.ndarray  # their standard deviations
    condition: float
    equations: int
    residual_rms: np.ndarray  # per equation (`labels`), unweighted
    nominal: np.ndarray  # the model's runtime parameter values
    labels: tuple[str, ...]  # one per equation of a sample
    equation_rms: np.ndarray  # per equation, the rms of its left-hand side (the torque it explains)

    def implausible(self) -> list[str]:
        """Why the estimate is no physical answer, if it is not: a parameter whose sign differs from its
        nominal value's (a negative stiffness or mass), or a fit whose residual keeps more than POOR_FIT
        of what the equations explain, all equations together (a log of another plant, a diverged run;
        one joint of small torques may be noisier than that alone)."""
        out = [f"{name} = {value:.6g} has the opposite sign of its nominal value {nominal:.6g}: not a physical value"
               for (name, value), nominal in zip(self.parameters().items(), self.nominal)
               if nominal != 0 and value * nominal <= 0]
        residual, explained = float(np.sqrt(np.mean(self.residual_rms ** 2))), float(np.sqrt(np.mean(self.equation_rms ** 2)))
        if residual > POOR_FIT * explained:
            out.append(f"the equations keep a residual rms of {residual:.3g}, {residual / explained:.0%} of the rms "
                       f"{explained:.3g} of the torques they explain: the model does not describe this log")
        return out

    def parameters(self) -> dict[str, float]:
        """Runtime parameter values reproducing π̂_b: the dependent ones at their nominal values, each
        independent one π_i = π̂_b,i − β_i π₂,nominal."""
        dependent = self.nominal[list(self.base.dependent)]
        independent = self.values - self.base.beta @ dependent
        out = {name: float(v) for name, v in zip(self.base.names, self.nominal)}
        out |= {self.base.names[j]: float(v) for j, v in zip(self.base.independent, independent)}
        return out

    def lines(self) -> list[str]:
        nominal = self.base.values(self.nominal)
        width = max(len("base parameter"), *(len(self.base.combination(i)) for i in range(len(self.values))))
        out = [f"  condition number {self.condition:.3g} (weighted regressor of the base parameters, columns "
               "scaled to unit norm)",
               f"  {'base parameter'.ljust(width)}  {'nominal':>12}  {'estimate':>12}  {'std':>9}  {'change':>8}"]
        for i, (value, std) in enumerate(zip(self.values, self.std)):
            change = f"{100 * (value / nominal[i] - 1):+.2f} %" if nominal[i] != 0 else "-"
            out.append(f"  {self.base.combination(i).ljust(width)}  {nominal[i]:>12.6g}  {value:>12.6g}  "
                       f"{std:>9.2g}  {change:>8}")
        if self.base.dependent:
            held = [self.base.names[j] for j in self.base.dependent]
            out.append(f"  not identifiable apart from the others, kept at their nominal values: {', '.join(held)}")
        residuals = (f"{label} {v:.3g}" for label, v in zip(self.labels, self.residual_rms))
        out.append(f"  residual rms: {', '.join(residuals)}")
        if self.condition > POOR_EXCITATION:
            out.append(f"warning: poor excitation (condition number {self.condition:.3g} > {POOR_EXCITATION:g}): "
                       "the estimates are sensitive to noise; log a run that moves every joint over its range")
        return out


CHUNK = 4096  # samples per evaluation of the equations (bounds CasADi's copies of the log)
MAX_REGRESSOR_ENTRIES = 20_000_000  # entries of the stacked W (160 MB; the solve holds a few copies)


def stacked_equations(model: BuiltModel, equations: Equations, log: Log) -> tuple[np.ndarray, np.ndarray]:
    """(W, y): the rows of every sample, equation after equation within a sample; the equations are
    evaluated CHUNK samples at a time into W, and a W beyond MAX_REGRESSOR_ENTRIES is refused."""
    samples, rows, n_pi = len(log.t), equations.n_rows, len(model.spec.runtime_parameters)
    if samples * rows * n_pi > MAX_REGRESSOR_ENTRIES:
        fits = MAX_REGRESSOR_ENTRIES // (rows * n_pi)
        raise UserError(f"the log's {samples:,} samples give {samples * rows:,} equations of {n_pi} parameter{'s' if n_pi != 1 else ''}, "
                        f"beyond the budget of {MAX_REGRESSOR_ENTRIES:,} regressor entries (at most {fits:,} samples "
                        "here)", hint="Identify from a shorter log, or from every k-th sample of a finely sampled one.")
    w, y = np.empty((samples * rows, n_pi)), np.empty(samples * rows)
    chunk = equations.function.map(min(CHUNK, samples))
    for start in range(0, samples, CHUNK):
        end = min(start + CHUNK, samples)
        evaluate = chunk if end - start == CHUNK or end - start == samples else equations.function.map(end - start)
        a, b = evaluate(log.x[start:end].T, log.u[start:end].T, log.acc[start:end].T)
        count = end - start  # the map puts A_k side by side: A_k = a[:, k, :]
        w[start * rows:end * rows] = np.array(a).reshape(rows, count, n_pi).transpose(1, 0, 2).reshape(count * rows, n_pi)
        y[start * rows:end * rows] = np.array(b).T.reshape(count * rows)
    return w, y


def identify(model: BuiltModel, equations: Equations, log: Log) -> Estimate:
    """The estimate from `log` with the model's identification `equations` (refused when the stacked
    equations are not finite or have no finite least-squares solution)."""
    w, y = stacked_equations(model, equations, log)
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(y))):
        raise UserError("the identification equations are not finite at some sample of the log (a value far "
                        "outside the model's ranges?)")
    try:
        return _estimate(model, equations, w, y)
    except np.linalg.LinAlgError as exc:
        raise UserError(f"the identification equations have no least-squares solution ({exc})") from None


def _estimate(model: BuiltModel, equations: Equations, w: np.ndarray, y: np.ndarray) -> Estimate:
    """Two-pass weighted least squares on the base columns of the stacked equations (W, y)."""
    n = equations.n_rows
    base = base_parameters(w, model.spec.runtime_names)
    w1 = w[:, list(base.independent)]
    first = np.linalg.lstsq(w1, y, rcond=None)[0]
    residual = (w1 @ first - y).reshape(-1, n)
    rms = np.sqrt(np.mean(residual ** 2, axis=0))
    sigma = np.maximum(rms, 1e-12 * max(float(np.max(np.abs(y))), 1e-300))
    weights = np.tile(1.0 / sigma, len(y) // n)
    ww, wy = w1 * weights[:, None], y * weights
    values = np.linalg.lstsq(ww, wy, rcond=None)[0]
    weighted = ww @ values - wy
    dof = max(len(y) - len(values), 1)
    covariance = float(weighted @ weighted) / dof * np.linalg.inv(ww.T @ ww)
    scaled = ww / np.linalg.norm(ww, axis=0)
    nominal = np.array(model.parameter_defaults, dtype=float)
    return Estimate(base, values, np.sqrt(np.diag(covariance)), float(np.linalg.cond(scaled)), len(y),
                    np.sqrt(np.mean(((w1 @ values - y).reshape(-1, n)) ** 2, axis=0)), nominal, equations.labels,
                    np.sqrt(np.mean(y.reshape(-1, n) ** 2, axis=0)))
