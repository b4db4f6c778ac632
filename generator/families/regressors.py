"""Linear parametrizations in the runtime parameters p (seeds 003 and 004: τ = Y(q, q̇, q̈) a).

Every family's links obey the link equation

    M(q; p) q̈ + N(q, q̇; p) = τ_J,

τ_J the torque the joints carry: the motor torque τ of a rigid joint, the spring torque K(θ − q) of an
elastic one, τ_s(θ − q, k) of a vsa joint, −F(s) g(q − p) of an antagonistic pair (the family's
`link_force`). Where the left side is affine in p (link masses, first moments, inertias, joint damping
declared as runtime parameters),

    regressor:             M q̈ + N = Y(q, q̇, q̈) p + τ₀(q, q̇, q̈)     (recursive Newton–Euler),

so a measured τ_J identifies p (`vsagen identify`). Where the family's feedforward motor torque is
affine in p too (constant-stiffness springs, the vsa families),

    feedforward_regressor: τ_d = Y_d(q_d, …, q_d⁽⁴⁾, …) p + τ_d0(…),

the adaptive and the certainty-equivalence laws' parametrization of the inverse dynamics.

Affinity is decided symbolically: Y = ∂e/∂p must not depend on p (∂²e/∂p² = 0); the parameters for
which it does are named in the model's notes, and the function is not generated. The complete design
model's link equation carries the rotors' coupling S(q) θ̈ and gets neither.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..dynamics.rigid_dynamics import rigid_dynamics
from ..spec.outputs import PARAMS
from .model import BuiltModel, GeneratedFunction, make_function

FEEDFORWARD_TORQUE = "tau_d"  # the feedforward's motor torque output, in every family that has one


def affine_part(expr: ca.SX, a: ca.SX, names: tuple[str, ...]) -> tuple[ca.SX, ca.SX] | list[str]:
    """(Y, e₀) with expr = Y a + e₀ when expr is affine in the symbols a, else the `names` of the
    entries of a that Y = ∂expr/∂a still depends on."""
    y = ca.jacobian(expr, a)
    nonlinear = [names[k] for k in range(a.numel()) if ca.depends_on(y, a[k])]
    if nonlinear:
        return nonlinear
    return y, ca.substitute(expr, a, ca.DM.zeros(a.shape))


def link_regressor(model: BuiltModel) -> GeneratedFunction | str:
    """`regressor(q, dq, ddq, params) -> (Y, tau0)`: M q̈ + N = Y p + τ₀, or why it does not exist."""
    rd = rigid_dynamics(model.spec)
    n = rd.n
    q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
    parts = affine_part(rd.inverse(q, dq, ddq), rd.runtime, model.spec.runtime_names)
    if isinstance(parts, list):
        return f"regressor not generated: M ddq + N is not affine in the runtime parameter(s) {', '.join(parts)}"
    y, tau0 = parts
    return make_function("regressor", [("q", q), ("dq", dq), ("ddq", ddq), (PARAMS, rd.runtime)],
                         [("Y", y), ("tau0", tau0)],
                         "M(q) ddq + N(q, dq) = Y(q, dq, ddq) p + tau0(q, dq, ddq): the link equation, = the "
                         "torque the joints carry (rigid tau, elastic K (theta - q), ...)")


def feedforward_regressor(model: BuiltModel) -> GeneratedFunction | str | None:
    """`feedforward_regressor(<the feedforward's inputs>) -> (Y, tau_d0)`: τ_d = Y p + τ_d0 for the
    feedforward's motor torque (its domain guard too), or why it does not exist; None for a family
    without a feedforward motor torque."""
    if not model.has("feedforward"):
        return None
    feedforward = model.function("feedforward")
    if FEEDFORWARD_TORQUE not in feedforward.name_out() or PARAMS not in feedforward.name_in():
        return None
    symbols = feedforward.sx_in()
    names = feedforward.name_in()
    a = symbols[names.index(PARAMS)]
    tau = feedforward.call(symbols)[feedforward.name_out().index(FEEDFORWARD_TORQUE)]
    parts = affine_part(tau, a, model.spec.runtime_names)
    if isinstance(parts, list):
        return (f"feedforward_regressor not generated: tau_d is not affine in the runtime parameter(s) "
                f"{', '.join(parts)}")
    y, tau0 = parts
    generated = make_function("feedforward_regressor", list(zip(names, symbols)), [("Y", y), ("tau_d0", tau0)],
                              "tau_d = Y p + tau_d0 (Y, tau_d0 of the feedforward's inputs): its motor torque")
    source = model.generated("feedforward")  # the same inputs: the same domain
    return dataclasses.replace(generated, guard=source.guard, float_guard=source.float_guard)


def with_regressors(model: BuiltModel) -> BuiltModel:
    """`model` with its regressors, where it declares runtime parameters and they enter affinely; the
    reasons for any not generated join its notes."""
    spec = model.spec
    if not spec.runtime_parameters:
        return model
    if spec.drive.design_model == "complete":
        return dataclasses.replace(model, notes=model.notes + (
            "regressor not generated: the complete model's link equation carries the rotors' coupling S(q) ddtheta",))
    functions, notes = [], []
    for result in (link_regressor(model), feedforward_regressor(model)):
        if isinstance(result, str):
            notes.append(result)
        elif result is not None:
            functions.append(result)
    return dataclasses.replace(model, functions=model.functions + tuple(functions), notes=model.notes + tuple(notes))
