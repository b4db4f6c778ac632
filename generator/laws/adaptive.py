"""The Slotine–Li adaptive law for rigid arms (Slotine and Li, "On the adaptive control of robot
manipulators", 1987; seed 004: u = Y(q, q̇, v, a) θ̂ + K r, dθ̂/dt = −Γ⁻¹ Yᵀ r).

With e = q − q_d, the sliding variable s = ė + Λ e, the reference velocity q̇_r = q̇_d − Λ e and
acceleration q̈_r = q̈_d − Λ ė:

    τ = M(q) q̈_r + C(q, q̇) q̇_r + f(q̇) + g(q) − K_D s = Y(q, q̇, q̇_r, q̈_r) π̂ + τ₀ − K_D s,
    dπ̂/dt = −Γ Yᵀ s,

C the Christoffel matrix (Ṁ − 2C skew), f the joint friction at the measured q̇. Since q̇_r = q̇ − s, the
model part is RNEA at q̈_r minus C(q, q̇) s: M q̈_r + N(q, q̇) − C(q, q̇) s. With π̃ = π̂ − π the closed
loop M ṡ + C s + K_D s = Y π̃ and V = ½ sᵀ M s + ½ π̃ᵀ Γ⁻¹ π̃ give V̇ = −sᵀ K_D s ≤ 0: s → 0 and π̂ stays
bounded (Barbalat). `adaptive_step` evaluates τ at π̂ and advances π̂ by one explicit Euler step over
the sample period dt, as a firmware loop integrates it: π̂⁺ = π̂ − dt Γ Yᵀ s.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..dynamics.rigid_dynamics import rigid_dynamics
from ..spec.outputs import PARAMS
from ..spec.schema import ModelSpec
from ..families.model import BuiltModel, GeneratedFunction, make_function
from ..families.regressors import affine_part

ESTIMATE = "params_hat"  # what a run records of the estimate


def adaptive_step(spec: ModelSpec) -> GeneratedFunction | str:
    """`adaptive_step(q, dq, q_d, dq_d, ddq_d, dt, params) -> (tau, params_next)`, or why not: its runtime
    parameters are the estimate π̂ (the last input, as in every function), and it returns the next one."""
    rd, gains, n = rigid_dynamics(spec), spec.adaptive, spec.n
    q, dq, q_d, dq_d, ddq_d = (ca.SX.sym(name, n) for name in ("q", "dq", "q_d", "dq_d", "ddq_d"))
    estimate, dt = ca.SX.sym(PARAMS, rd.runtime.numel()), ca.SX.sym("dt")
    lam, kd, gamma = (ca.DM(values) for values in (gains.lam, gains.kd, gains.gamma))
    s = (dq - dq_d) + lam * (q - q_d)
    reference_acceleration = ddq_d - lam * (dq - dq_d)
    model = rd.inverse(q, dq, reference_acceleration) - rd.coriolis(q, dq) @ s
    parts = affine_part(model, rd.runtime, spec.runtime_names)
    if isinstance(parts, list):
        return ("adaptive_step not generated: the dynamics are not affine in the runtime parameter(s) "
                + ", ".join(parts))
    y, tau0 = parts
    return make_function("adaptive_step", [("q", q), ("dq", dq), ("q_d", q_d), ("dq_d", dq_d), ("ddq_d", ddq_d),
                                           ("dt", dt), (PARAMS, estimate)],
                         [("tau", y @ estimate + tau0 - kd * s), ("params_next", estimate - dt * gamma * (y.T @ s))],
                         "Slotine-Li: s = de + Lambda e, tau = Y(q, dq, dq_r, ddq_r) params - Kd s, params_next = "
                         "params - dt Gamma Y^T s (params: the estimate; e = q - q_d, dq_r = dq_d - Lambda e, "
                         "ddq_r = ddq_d - Lambda de)")


def with_adaptive(model: BuiltModel) -> BuiltModel:
    """`model` with `adaptive_step` where the model declares `control.adaptive` (its reason in the notes
    where the dynamics are not affine in the parameters)."""
    if model.spec.adaptive is None:
        return model
    result = adaptive_step(model.spec)
    if isinstance(result, str):
        return dataclasses.replace(model, notes=model.notes + (result,))
    # after the regressors it is built from, before the kinematics and the observer (the manifest's order)
    names = [g.name for g in model.functions]
    at = max((k + 1 for k, name in enumerate(names) if name.endswith("regressor")), default=len(names))
    return dataclasses.replace(model, functions=model.functions[:at] + (result,) + model.functions[at:])
