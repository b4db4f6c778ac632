"""RK4 substeps per sample from the fastest mode of the plant itself.

The plant f(x, u, p, τ_ext) linearized at a state has the poles λ_k = eig(∂f/∂x) (the damped poles
of `families.poles`, of whatever plant is given, at the states given); classical RK4 with step h keeps
a mode of |λ| h ≤ STEP_PHASE = 0.5 (DESIGN 9.4) to a local error of ~(|λ| h)^5 / 120 of its amplitude
(3e-4) and is unstable beyond |λ h| ≈ 2.8. That bound is not enough for a loop that moves: with the
plant of planar2_elastic's controller +10 % heavier (0.2 s, 1 kHz, ω_max dt = 0.16) one substep is
1.4e-6 rad from CVODES, two 7.9e-8, four 4.1e-9 (CVODES' own 1e-11 tolerance). The default keeps
ω_max h ≤ ACCURACY_PHASE = STEP_PHASE / 4 (the RK4 error 256x smaller than at STEP_PHASE):

    S = max(MIN_SUBSTEPS, ⌈ω_max dt / ACCURACY_PHASE⌉),   ω_max = max_k |λ_k|.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import UserError

STEP_PHASE = 0.5
ACCURACY_PHASE = STEP_PHASE / 4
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


def default_substeps(omega_max: float, dt: float, phase: float = ACCURACY_PHASE) -> int:
    """S of the module's docstring (phase: the bound on ω_max h)."""
    return int(min(MAX_SUBSTEPS, max(MIN_SUBSTEPS, np.ceil(omega_max * dt / phase))))


# RK4 steps of the plant a command may take: one run (panda_elastic: 24 dynamics calls of 0.86 µs per
# sample at S = 6, so 1e8 steps are about 6 min), and a robustness study in all.
MAX_RUN_STEPS = 1e8
MAX_STUDY_STEPS = 1e9


def within_budget(samples: int, substeps: int, runs: int = 1) -> None:
    """Refuse (UserError) a run of samples × substeps RK4 steps beyond MAX_RUN_STEPS, or runs of them beyond
    MAX_STUDY_STEPS in all, before they run: a stiff plant's substeps (ω_max h ≤ ACCURACY_PHASE) multiply
    the samples' cost."""
    for count, limit in ((1, MAX_RUN_STEPS), (runs, MAX_STUDY_STEPS)):
        total = float(count) * samples * substeps
        if total > limit:
            each = f"{count} runs x " if count > 1 else ""
            raise UserError(f"{each}{samples} samples x {substeps} RK4 substeps = {total:.3g} steps of the plant, "
                            f"beyond the budget of {limit:g}", hint="A shorter experiment, fewer runs, or fewer "
                            "substeps (they follow from the plant's fastest mode: a stiffer spring or a lighter motor "
                            "needs more).")
