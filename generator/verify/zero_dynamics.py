"""The zero dynamics a model reports (`linearize.zero_dynamics`), recomputed from its compiled C.

At each reported equilibrium x_e, with the outputs' tracking law v = Σ_j P_j (z_j(x_e) − z_j(x))
(reference held at x_e's outputs) the closed loop ẋ = dynamics(x, linearizing_control(x, v(x)))
linearizes to J_cl (central differences, Richardson, of the compiled functions), and Ψ to D = ∂Ψ/∂x.
In normal form J_cl is block triangular:

- the outputs' part: D J_cl = A_c D, A_c the tracking law's companion matrix (each output component
  a chain ż_j = z_{j+1}, ż_{r−1} = −Σ_j P_j z_j, whose eigenvalues are the roots of
  s^r + P_{r−1} s^{r−1} + … + P_0), checked as the residual of D J_cl = A_c D rather than by
  eigenvalues: a tracking pole of multiplicity m (a Jordan block) is split by ε^(1/m) under an
  FD error ε, so for m = 3 no eigenvalue comparison reaches 1e-6;
- the zero dynamics: with N an orthonormal basis of ker D, A₀ = Nᵀ J_cl N, whose eigenvalues are
  matched, nearest first, with the reported ones (a repeated value by the mean of as many computed
  ones: `matched_error`).
"""

from __future__ import annotations

import numpy as np

from ..families.model import BuiltModel, tracking_gains
from .ccompile import Library
from .consistency import caller, richardson
from .results import measured

EIGENVALUE_TOLERANCE = 1e-6  # relative to max(1, |λ|) and to max(1, |J_cl|): FD of entries up to K/B ~ 1e4
SPREAD_MAX = 1e-2  # a repeated eigenvalue's computed ones all this close (relative), else a mismatch


def companion(model: BuiltModel) -> np.ndarray:
    """A_c on the rows of z (`z_map`): d/dt z_(i,j) = z_(i,j+1) below the top, −Σ_j P_j z_(i,j) at it."""
    gains = tracking_gains(model)
    rows = {(e["output"], e["component"], e["order"]): k for k, e in enumerate(model.z_map)}
    a = np.zeros((len(rows), len(rows)))
    for (name, i, j), k in rows.items():
        if (name, i, j + 1) in rows:
            a[k, rows[(name, i, j + 1)]] = 1.0
        else:
            for order in range(j + 1):
                a[k, rows[(name, i, order)]] = -gains[name][order][i]
    return a


def closed_loop_jacobians(lib: Library, model: BuiltModel, x_e: np.ndarray, p) -> tuple[np.ndarray, np.ndarray]:
    """J_cl = ∂/∂x dynamics(x, linearizing_control(x, v(x))) and D = ∂Ψ/∂x at x_e (FD of the compiled C)."""
    call = caller(lib, model)
    gains = tracking_gains(model)
    rows = [(e["output"], e["component"], e["order"]) for e in model.z_map]
    top_rows = {(t["output"], t["component"]): r for r, t in enumerate(model.top_map)}
    z_e = call("psi", x_e, p=p)[0]

    def field(x):
        error = z_e - call("psi", x, p=p)[0]
        v = np.zeros(len(model.top_map))
        for k, (name, i, j) in enumerate(rows):
            v[top_rows[(name, i)]] += gains[name][j][i] * error[k]
        return call("dynamics", x, call("linearizing_control", x, v, p=p)[0], p=p)[0]

    directions = np.eye(len(x_e))
    j_cl = np.column_stack([richardson(lambda t, e=e: field(x_e + t * e), 1e-5) for e in directions])
    d_psi = np.column_stack([richardson(lambda t, e=e: call("psi", x_e + t * e, p=p)[0], 1e-5) for e in directions])
    return j_cl, d_psi


def tracking_residual(j_cl: np.ndarray, d_psi: np.ndarray, a_c: np.ndarray) -> float:
    """max_i |(D J_cl − A_c D)_i| / max(1, |(D J_cl)_i|) over the rows i of z: zero when the outputs' chains
    close with the tracking poles (row-wise: a top row's entries reach K/B · gains ~ 1e5, the others 1)."""
    rates = d_psi @ j_cl
    scale = np.maximum(1.0, np.max(np.abs(rates), axis=1))
    return float(np.max(np.abs(rates - a_c @ d_psi) / scale[:, None]))


def zero_dynamics_eigenvalues(j_cl: np.ndarray, d_psi: np.ndarray) -> np.ndarray:
    """Eigenvalues of A₀ = Nᵀ J_cl N, N an orthonormal basis of ker D: D (dim z × dim x) has full row rank
    (Ψ's outputs are independent), so N is the last dim x − dim z rows of Vᵀ, D = U Σ Vᵀ."""
    basis = np.linalg.svd(d_psi)[2][d_psi.shape[0]:].T
    return np.linalg.eigvals(basis.T @ j_cl @ basis)


def matched_error(expected: list[complex], computed: np.ndarray) -> float:
    """max over the distinct expected eigenvalues λ (multiplicity m) of |mean of the m nearest unmatched
    computed ones − λ| / max(1, |λ|). The mean: a repeated eigenvalue may be a Jordan block, whose
    eigenvalues a perturbation ε splits by ε^(1/m) around it, while their mean (a trace) moves by O(ε)."""
    left, error = list(computed), 0.0
    if len(left) != len(expected):
        return float("inf")
    distinct: list[list[complex]] = []
    for value in sorted(expected, key=abs):
        group = next((g for g in distinct if abs(g[0] - value) <= 1e-9 * max(1.0, abs(value))), None)
        group.append(value) if group is not None else distinct.append([value])
    for group in distinct:
        picked = [left.pop(int(np.argmin([abs(c - group[0]) for c in left]))) for _ in group]
        scale = max(1.0, abs(group[0]))
        spread = max(abs(c - group[0]) for c in picked) / scale  # ε^(1/m): far below SPREAD_MAX for FD's ε
        error = max(error, abs(np.mean(picked) - group[0]) / scale, spread if spread > SPREAD_MAX else 0.0)
    return error


def zero_dynamics(lib: Library, model: BuiltModel) -> list:
    """One result: at every reported equilibrium the outputs close with the tracking poles and the zero
    dynamics have the reported eigenvalues."""
    zd, runtime, a_c = model.zero_dynamics, len(model.spec.runtime_parameters), companion(model)
    error = 0.0
    for k, x in enumerate(zd.states):
        j_cl, d_psi = closed_loop_jacobians(lib, model, np.array(x), np.array(zd.parameters[k][:runtime]))
        error = max(error, tracking_residual(j_cl, d_psi, a_c),
                    matched_error(list(zd.eigenvalues[k]), zero_dynamics_eigenvalues(j_cl, d_psi)))
    return [measured(f"zero dynamics: reported eigenvalues and tracking poles = closed loop's at {len(zd.states)} "
                     "equilibria (FD)", error, EIGENVALUE_TOLERANCE)]
