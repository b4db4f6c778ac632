"""The motor-side PD laws of seed 004 and seed 002, on the motor reference of `motor_side`:

    feedforward_pd (tracking):   u = sat(τ_d + K_P (θ_d − θ) + K_D (θ̇_d − θ̇))
    motor_pd (regulation):       u = sat(τ̄_d + K_P (θ̄_d − θ) − K_D θ̇)

θ_d, θ̇_d, τ_d the feedforward of the reference jets (q_d, …), θ̄_d = q_d + K⁻¹ g(q_d) and τ̄_d = g(q_d)
its static solution at q_d (Tomei's PD with constant gravity compensation: the closed loop's
equilibrium is q = q_d, θ = θ̄_d, asymptotically stable for K_P > 0, K_D > 0 when K and K_P dominate
the gravity gradient). K_P, K_D diagonal (`gains`); sat clips each entry to the actuator's limit
(`law.saturated`). Each law is a composition (`families.model.compose`): its C calls the generated
feedforward (inverse_dynamics on a rigid arm) and adds the PD term, so the feedforward's code is
printed once.
"""

from __future__ import annotations

import casadi as ca

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel, GeneratedFunction, Step, compose
from ..spec.outputs import PARAMS
from .law import saturated, torque_bound
from .motor_side import MotorSide

EQUATIONS = {"feedforward_pd": "u = sat(tau_d + K_P (theta_d - theta) + K_D (dtheta_d - dtheta)), theta_d, "
                               "dtheta_d, tau_d = feedforward(q_d, ...)",
             "motor_pd": "u = sat(tau_bar + K_P (theta_bar - theta) - K_D dtheta), theta_bar = q_d + K^-1 g(q_d), "
                         "tau_bar = g(q_d): the feedforward at rest"}


def _pd_step(model: BuiltModel, side: MotorSide, kp: tuple[float, ...], kd: tuple[float, ...],
             results: tuple[str, str, str]) -> Step:
    """u = sat(u_d + K_P (θ_d − θ) + K_D (θ̇_d − θ̇)) of x and the named motor reference `results`."""
    n = model.spec.n
    x = ca.SX.sym("x", model.function("dynamics").size1_in(0))
    theta_d, dtheta_d, u_d = (ca.SX.sym(name, n) for name in ("theta_d", "dtheta_d", "u_d"))
    theta, dtheta = x[side.motor:side.motor + n], x[side.rate:side.rate + n]
    u = saturated(u_d + ca.DM(kp) * (theta_d - theta) + ca.DM(kd) * (dtheta_d - dtheta), torque_bound(model.spec))
    function = ca.Function("motor_pd_term", [x, theta_d, dtheta_d, u_d], [u], {"cse": True})
    return Step(function, ("x",) + results, (side.input_name,))


def _reference_guards(reference: GeneratedFunction, arguments: tuple[str, ...]):
    """The composed law's domain conditions: its reference's, at the values it is called with."""
    def guards(values: dict) -> list:
        if reference.guard is None:
            return []
        at = [values[a] for a in arguments]
        double = reference.guard.call(at)
        if reference.float_guard is None:
            return [(reference.guard.name_out(k), e) for k, e in enumerate(double)]
        single = reference.float_guard.call(at)
        return [(reference.guard.name_out(k), {"double": d, "float": f}) for k, (d, f) in enumerate(zip(double, single))]
    return guards


def pd_law(model: BuiltModel, side: MotorSide, law: str, kp: tuple[float, ...], kd: tuple[float, ...]
           ) -> GeneratedFunction:
    """`controller_<law>` for feedforward_pd or motor_pd."""
    n = model.spec.n
    reference = side.reference
    sizes = {name: rows for name, rows, _ in reference.inputs}
    x = ca.SX.sym("x", model.function("dynamics").size1_in(0))
    jets = side.jets if law == "feedforward_pd" else side.jets[:1]
    extra = ((LOAD_INPUT,) if side.load else ()) + ((PARAMS,) if PARAMS in side.arguments else ())
    inputs = [("x", x)] + [(name, ca.SX.sym(name, sizes.get(name, n))) for name in jets + extra]
    named = tuple(f"ref_{name}" if name else None for name in side.outputs)
    steps = []
    arguments = side.arguments
    if law == "motor_pd":  # the feedforward at rest at q_d: every higher jet zero
        rest = side.jets[1:]
        steps.append(Step(ca.Function("rest_jets", [ca.SX.sym("q_d", n)], [ca.SX.zeros(n)] * len(rest)), ("q_d",),
                          tuple(f"rest_{name}" for name in rest)))
        arguments = tuple(f"rest_{name}" if name in rest else name for name in side.arguments)
    reference_outputs = [name for name, _, _ in reference.outputs]
    results = tuple(named[side.outputs.index(o)] if o in side.outputs else f"unused_{o}" for o in reference_outputs)
    steps.append(Step(reference.function, arguments, results, callee=reference.name))
    rate = named[1] or ("dq_d" if law == "feedforward_pd" else "rest_dq_d")  # θ̇_d of a rigid arm: q̇_d (0 at rest)
    steps.append(_pd_step(model, side, kp, kd, (named[0] or "q_d", rate, named[2])))
    return compose(f"controller_{law}", inputs, steps, [side.input_name], EQUATIONS[law],
                   _reference_guards(reference, arguments))
