"""RK4 substeps per sample from the fastest mode of the plant itself.

The plant f(x, u, p, τ_ext) linearized at a state has the poles λ_k = eig(∂f/∂x) (the damped poles
of `families.poles`, of whatever plant is given, at the states given); classical RK4 with step h keeps
a mode of |λ| h ≤ STEP_PHASE to a local error of ~(|λ| h)^5 / 120 of its amplitude (3e-4 at 0.5) and
is unstable beyond |λ h| ≈ 2.8. The substeps per sample of length dt are

    S = max(MIN_SUBSTEPS, ⌈ω_max dt / STEP_PHASE⌉),   ω_max = max_k |λ_k|.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

STEP_PHASE = 0.5
MIN_SUBSTEPS = 1
MAX_SUBSTEPS = 100000


def fastest_mode(plant: ca.Function, states, u, p) -> float:
    """ω_max = max |eig(∂f/∂x)| over `states` (rad/s), at the input u and the plant parameters p."""
    x = ca.SX.sym("x", plant.size1_in(0))
    inputs = [x, ca.DM(np.asarray(u, float)), ca.DM(np.asarray(p, float)), ca.DM.zeros(plant.size1_in(3), 1)]
    jacobian = ca.Function("jacobian", [x], [ca.jacobian(plant.call(inputs)[0], x)])
    omega = 0.0
    for state in states:
        values = np.linalg.eigvals(np.array(jacobian(np.asarray(state, float))))
        omega = max(omega, float(np.max(np.abs(values), initial=0.0)))
    return omega


def default_substeps(omega_max: float, dt: float, phase: float = STEP_PHASE) -> int:
    """S of the module's docstring (phase: the bound on ω_max h)."""
    return int(min(MAX_SUBSTEPS, max(MIN_SUBSTEPS, np.ceil(omega_max * dt / phase))))
