"""The numerical linear algebra of the LQ law (`laws.lqr`), in numpy: the zero-order-hold discretization
of ẋ = A x + B u and the discrete algebraic Riccati equation.

    [A_d B_d; 0 I] = exp([A B; 0 0] T)                                       (ZOH over the period T)
    P = A_dᵀ P A_d − A_dᵀ P B_d (R + B_dᵀ P B_d)⁻¹ B_dᵀ P A_d + Q,   K = (R + B_dᵀ P B_d)⁻¹ B_dᵀ P A_d

exp by scaling and squaring of its Taylor series; P by the structured doubling algorithm (Chu, Fan,
Lin 2005: A_{k+1} = A_k (I + G_k H_k)⁻¹ A_k, G_{k+1} = G_k + A_k (I + G_k H_k)⁻¹ G_k A_kᵀ,
H_{k+1} = H_k + A_kᵀ H_k (I + G_k H_k)⁻¹ A_k from A_d, B_d R⁻¹ B_dᵀ, Q; H_k → P quadratically).
"""

from __future__ import annotations

import numpy as np

TAYLOR_TERMS = 18  # of exp(M / 2^s) with ‖M / 2^s‖ ≤ 1/2: a remainder below 1e-22
MAX_DOUBLINGS = 60


def expm(m: np.ndarray) -> np.ndarray:
    """exp(m) by scaling and squaring."""
    norm = np.linalg.norm(m, 1)
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = m / 2.0 ** squarings
    term, total = np.eye(len(m)), np.eye(len(m))
    for k in range(1, TAYLOR_TERMS):
        term = term @ scaled / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


def zoh(a: np.ndarray, b: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) of ẋ = A x + B u with u held over `period`."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = expm(block * period)
    return e[:n, :n], e[:n, n:]


def dare(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The stabilizing solution P of the discrete Riccati equation (ValueError when the doubling does not
    converge: (A, B) not stabilizable or (Q, A) not detectable)."""
    g, h, ak = b @ np.linalg.solve(r, b.T), q.copy(), a.copy()
    eye = np.eye(len(a))
    for _ in range(MAX_DOUBLINGS):
        w = np.linalg.solve(eye + g @ h, np.hstack([ak, g]))
        w_a, w_g = w[:, :len(a)], w[:, len(a):]
        h_next = h + ak.T @ h @ w_a
        g, ak = g + ak @ w_g @ ak.T, ak @ w_a
        if np.linalg.norm(h_next - h, 1) <= 1e-13 * np.linalg.norm(h_next, 1):
            return 0.5 * (h_next + h_next.T)
        h = h_next
    raise ValueError("the discrete Riccati equation's doubling did not converge")


def dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """K of u = −K x minimizing Σ xᵀ Q x + uᵀ R u for x⁺ = A x + B u."""
    p = dare(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
