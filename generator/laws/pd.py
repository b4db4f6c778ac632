"""The motor-side PD laws of seeds 004 and 002, on the channels of `motor_side` (θ; k or s beside it):

    feedforward_pd (tracking):   u_c = sat(u_c,d + K_P,c (x_c,d − x_c) + K_D,c (ẋ_c,d − ẋ_c))
    motor_pd (regulation):       u_c = sat(ū_c,d + K_P,c (x̄_c,d − x_c) − K_D,c ẋ_c)

x_c,d, ẋ_c,d, u_c,d the reference and nominal input of channel c from the reference jets (q_d, …, and
k_d, … or σ_d, …: the feedforward), x̄_c,d and ū_c,d their static solution at the set point (every
derivative zero: θ̄_d = q_d + K⁻¹ g(q_d), τ̄_d = g(q_d) on an elastic arm — Tomei's PD with constant
gravity compensation, whose equilibrium q = q_d, θ = θ̄_d is asymptotically stable for K_P > 0,
K_D > 0 when K and K_P dominate the gravity gradient). K_P, K_D diagonal (`gains`); sat clips each
entry to the actuator's limit (`law.saturated`). Each law is a composition (`families.model.compose`):
its C calls the generated feedforward (inverse_dynamics on a rigid arm) and adds the PD terms, so the
feedforward's code is printed once.
"""

from __future__ import annotations

import casadi as ca

from ..families.model import BuiltModel, GeneratedFunction, Step, compose
from .law import channel_bound, saturated
from .motor_side import MotorSide

EQUATIONS = {"feedforward_pd": "u = sat(u_d + K_P (x_d - x) + K_D (dx_d - dx)) per motor channel (theta; k, s), "
                               "x_d, dx_d, u_d = feedforward(jets)",
             "motor_pd": "u = sat(u_bar + K_P (x_bar - x) - K_D dx) per motor channel, x_bar, u_bar the feedforward "
                         "at rest at the set point (theta_bar = q_d + K^-1 g(q_d), tau_bar = g(q_d))"}


def _pd_step(model: BuiltModel, side: MotorSide, gains: dict, values: tuple[str, ...], rate: str) -> Step:
    """u = sat(u_d + K_P (x_d − x) + K_D (ẋ_d − ẋ)) of x, q_d, q̇_d and, per channel, the named (x_d, ẋ_d, u_d)
    `values` (a mixed arm's τ_r channel: x_d + K_P,q (q_d − q) + K_D,q (q̇_d − q̇) over its joints; q̇_d the value
    named `rate`)."""
    n = model.spec.n
    x, q_d, dq_d = ca.SX.sym("x", model.function("dynamics").size1_in(0)), ca.SX.sym("q_d", n), ca.SX.sym("dq_d", n)
    inputs, u = [x, q_d, dq_d], ca.SX.zeros(side.nu)
    for k, c in enumerate(side.channels):
        suffix = f"_{c.name}" if k else ""
        ref, ref_rate, nominal = (ca.SX.sym(f"{name}{suffix}", c.size) for name in ("x_d", "dx_d", "u_d"))
        inputs += [ref, ref_rate, nominal]
        if c.link_pd:
            joints = list(c.joints)
            ref = ref + ca.DM(gains["kp_q"]) * (q_d[joints] - x[joints]) + ca.DM(gains["kd_q"]) * (
                dq_d[joints] - x[[n + j for j in joints]])
        feedback = (ca.DM(gains[f"kp{suffix}"]) * (ref - x[c.position:c.position + c.size])
                    + ca.DM(gains[f"kd{suffix}"]) * (ref_rate - x[c.rate:c.rate + c.size]))
        u[c.output:c.output + c.size] = saturated(nominal + feedback, channel_bound(model.spec, c))
    return Step(ca.Function("motor_pd_term", inputs, [u], {"cse": True}), ("x", "q_d", rate) + values,
                (side.input_name,))


def reference_guards(reference: GeneratedFunction, arguments: tuple[str, ...]):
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


def _at_rest(reference: ca.Function, arguments: tuple[str, ...], zero: set[str]) -> ca.Function:
    """`reference` with the inputs named in `zero` set to 0 and folded away (CasADi's SX call simplifies)."""
    symbols = [ca.SX.sym(name, reference.size1_in(k)) for k, name in enumerate(arguments)]
    values = [ca.SX.zeros(s.size1()) if name in zero else s for name, s in zip(arguments, symbols)]
    kept = [s for name, s in zip(arguments, symbols) if name not in zero]
    return ca.Function(f"{reference.name()}_at_rest", kept, reference.call(values), {"cse": True})


def pd_law(model: BuiltModel, side: MotorSide, law: str, gains: dict) -> GeneratedFunction:
    """`controller_<law>` for feedforward_pd or motor_pd: its inputs are x, the jets (motor_pd: the set
    point's order-0 jets only), the load estimate where the model compensates one, and params."""
    reference = side.reference
    sizes = side.sizes
    jets = side.jets if law == "feedforward_pd" else side.rest_jets
    inputs = side.law_inputs(ca.SX.sym("x", model.function("dynamics").size1_in(0)), jets)
    steps, rest = [], {}
    if law == "motor_pd":  # the feedforward at rest at the set point: every higher jet zero
        higher = tuple(name for name in side.jets if name not in side.rest_jets)
        rest = {name: f"rest_{name}" for name in higher}
        anchor = jets[0]
        steps.append(Step(ca.Function("rest_jets", [ca.SX.sym(anchor, sizes[anchor])],
                                      [ca.SX.zeros(sizes[name]) for name in higher]), (anchor,), tuple(rest.values())))
    arguments = tuple(rest.get(name, name) for name in side.arguments)
    if rest:  # printed with its zero jets folded (the Panda's gravity terms: 200 operations, not 3,600)
        steps.append(Step(_at_rest(reference.function, side.arguments, set(rest)),
                          tuple(name for name in side.arguments if name not in rest), side.results))
    else:  # the tracking law calls the feedforward's body
        steps.append(Step(reference.function, arguments, side.results, callee=reference.name))
    values = tuple(rest.get(name, name) for c in side.channels for name in (c.reference, c.reference_rate, c.nominal))
    steps.append(_pd_step(model, side, gains, values, rest.get("dq_d", "dq_d")))
    return compose(f"controller_{law}", inputs, steps, [side.input_name], EQUATIONS[law],
                   reference_guards(reference, arguments))
