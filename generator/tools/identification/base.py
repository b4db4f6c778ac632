"""Base parameters: the combinations of the parameters a stacked regressor can identify.

For a stacked observation matrix W (rows: equations at many states; columns: parameters π), the
numerical QR decomposition W = Q R without pivoting (Gautier, "Numerical calculation of the base
inertial parameters of robots", 1990) marks column j dependent on the columns before it where
|R_jj| ≤ RANK_TOLERANCE · max_i |R_ii|. With the independent columns W₁ and the dependent ones W₂ = W₁ β
(β by least squares), W π = W₁ (π₁ + β π₂): the base parameters are π_b = π₁ + β π₂, one per independent
column, and a parameter whose column is zero does not enter the equations at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RANK_TOLERANCE = 1e-8  # of max |R_ii|: at double precision, well above the rounding of a regressor
BETA_ZERO = 1e-10  # a coefficient of β below this (relative to the largest) is printed as absent


@dataclass(frozen=True)
class BaseParameters:
    names: tuple[str, ...]  # every parameter, in the regressor's column order
    independent: tuple[int, ...]  # the columns of W₁
    beta: np.ndarray  # (len(independent), len(dependent)): π_b = π₁ + β π₂
    absent: tuple[int, ...]  # parameters whose column is zero

    @property
    def dependent(self) -> tuple[int, ...]:
        return tuple(j for j in range(len(self.names)) if j not in self.independent)

    def combination(self, i: int) -> str:
        """The i-th base parameter as text, e.g. `m5 + 0.42 m6`."""
        terms = [self.names[self.independent[i]]]
        largest = float(np.max(np.abs(self.beta), initial=0.0))
        for coefficient, j in zip(self.beta[i], self.dependent):
            if j not in self.absent and abs(coefficient) > BETA_ZERO * max(largest, 1.0):
                terms.append(f"{'-' if coefficient < 0 else '+'} {abs(coefficient):.6g} {self.names[j]}")
        return " ".join(terms)

    def values(self, pi: np.ndarray) -> np.ndarray:
        """π_b of a full parameter vector π."""
        return pi[list(self.independent)] + self.beta @ pi[list(self.dependent)]

    def lines(self) -> list[str]:
        """What `info` prints."""
        n, r = len(self.names), len(self.independent)
        head = (f"all {n} identifiable" if r == n and not self.absent
                else f"{r} base parameter{'s' if r != 1 else ''} of {n}")
        out = [f"  base parameters ({head}; numerical QR of the stacked regressor):"]
        out += [f"    {self.combination(i)}" for i in range(r)]
        if self.absent:
            out.append(f"    in no identification equation: {', '.join(self.names[j] for j in self.absent)}")
        return out


def base_parameters(w: np.ndarray, names: tuple[str, ...]) -> BaseParameters:
    """The base parameters of the stacked observation matrix `w` (any shape: with fewer rows than columns at most
    as many are independent)."""
    r = np.linalg.qr(w, mode="r")
    diagonal = np.zeros(w.shape[1])  # (fewer rows than columns: the columns past the rank are dependent)
    diagonal[:min(r.shape)] = np.abs(np.diag(r))
    scale = float(np.max(diagonal, initial=0.0))
    norms = np.linalg.norm(w, axis=0)
    absent = tuple(j for j in range(w.shape[1]) if norms[j] <= RANK_TOLERANCE * max(float(np.max(norms)), 1e-300))
    independent = tuple(j for j in range(w.shape[1]) if diagonal[j] > RANK_TOLERANCE * scale and j not in absent)
    dependent = [j for j in range(w.shape[1]) if j not in independent]
    beta = np.zeros((len(independent), len(dependent)))
    if independent and dependent:  # W₂ = W₁ β, by least squares on W itself (exact where W₂ is dependent)
        beta = np.linalg.lstsq(w[:, list(independent)], w[:, dependent], rcond=None)[0]
    return BaseParameters(names, independent, beta, absent)
