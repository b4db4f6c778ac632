"""Spong's singular-perturbation composite control of an elastic arm (seed 004, "Suggested Control Methods"):
the rigid model's computed torque for the slow subsystem plus a fast damping of the elastic torque,

    u = sat(u_s + u_f),
    u_s = (M(q) + B) a + N(q, q̇) + D_m q̇ + f(q̇),   a = q̈_d + K_D,s (q̇_d − q̇) + K_P,s (q_d − q),
    u_f = K_v ((θ̇_d − q̇_d) − (θ̇ − q̇)).

With ε² = 1/K the spring torque z = K(θ − q) is the fast variable; on the slow manifold (ε → 0, θ = q) the
arm is the rigid one of inertia M + B, whose computed torque u_s gives ë + K_D,s ė + K_P,s e = 0. The
fast subsystem, in the deflection, is a spring between B and M: u_f damps it about the deflection rate
the reference needs (θ̇_d − q̇_d = K⁻¹ d/dt (M q̈_d + N) of the feedforward: Spong's ż_s, so u_f vanishes
on the reference). u_s reads q, q̇ only (the link side); θ enters through u_f.

Gains per joint (given, or derived at rest at the design configuration, `gains.two_mass`: motor B, spring
K, link m = M_ii): the elastic frequency ω_e = √(K (1/m + 1/B)); the slow loop at
ω_s = min(the tracking poles' magnitude, min_i ω_e,i / SPLIT) (a time-scale separation of SPLIT),
K_P,s = ω_s², K_D,s = 2 ω_s; the fast damping K_v = 2 ζ_f B ω_e with ζ_f = ZETA_FAST, at most B / (2T)
(what a zero-order hold at the rate carries, as rule R1).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics.rigid_dynamics import rigid_dynamics, sx_vector
from ..families.model import BuiltModel, GeneratedFunction, Step, compose
from ..families.spring import motor_friction
from ..spec.laws import LawDeclaration
from ..spec.outputs import PARAMS
from ..families.load import LOAD_INPUT
from .gains import tracking_magnitude, two_mass
from .law import channel_bound, saturated
from .motor_side import MotorSide
from .pd import reference_guards

SPLIT, ZETA_FAST = 4.0, 0.7
GAINS = ("kp", "kd", "kv")
EQUATION = ("u = sat((M(q) + B) a + N(q, dq) + Dm dq + f(dq) + K_v ((dtheta_d - dq_d) - (dtheta - dq))), "
            "a = ddq_d + K_D (dq_d - dq) + K_P (q_d - q)")


def applies(model: BuiltModel, side: MotorSide) -> str | None:
    """Why the law does not apply (None: it does): an elastic arm (one motor channel θ of constant-type spring)."""
    if model.spec.family != "elastic":
        return (f"the {model.spec.family} family: the rigid reduced model needs a spring of its own stiffness between "
                "every motor and link (the stiffness of a vsa or antagonistic joint is a state, a rigid joint has "
                "no fast subsystem, a mixed arm both)")
    return None


def composite_gains(model: BuiltModel, side: MotorSide, declared: LawDeclaration) -> tuple[tuple, tuple]:
    """K_P,s, K_D,s, K_v per joint (given, or the module's rule) and the rule of each."""
    joint = two_mass(model, side)[0]
    elastic = np.sqrt(joint.spring * (1 / joint.link + 1 / joint.inertia))
    slow = min(tracking_magnitude(model), float(elastic.min()) / SPLIT)
    damping = 2 * ZETA_FAST * joint.inertia * elastic
    rate = model.spec.control_rate
    if rate is not None:
        damping = np.minimum(damping, 0.5 * joint.inertia * rate)
    derived = {"kp": np.full(model.spec.n, slow ** 2), "kd": np.full(model.spec.n, 2 * slow), "kv": damping}
    cap = f", at most B/(2T) = {0.5 * rate:g} B" if rate is not None else ""
    rules = {"kp": f"K_P = w_s^2, w_s = min(tracking poles' magnitude, min w_e / {SPLIT:g}) = {slow:.4g} rad/s, "
                   "w_e = sqrt(K (1/M_ii + 1/B))",
             "kd": f"K_D = 2 w_s = {2 * slow:.4g} 1/s",
             "kv": f"K_v = 2 {ZETA_FAST:g} B w_e{cap}"}
    gains = tuple((key, declared.gain(key) or tuple(float(v) for v in derived[key])) for key in GAINS)
    return gains, tuple((key, "given" if declared.gain(key) else rules[key]) for key in GAINS)


def _slow_fast_step(model: BuiltModel, side: MotorSide, gains: dict) -> Step:
    """The composite term of x, q_d, q̇_d, q̈_d, θ̇_d (the feedforward's), the load estimate, params."""
    spec, n = model.spec, model.spec.n
    rd = rigid_dynamics(spec, side.load)
    x, q_d, dq_d, ddq_d, dtheta_d = (ca.SX.sym(name, 4 * n if name == "x" else n)
                                     for name in ("x", "q_d", "dq_d", "ddq_d", "dtheta_d"))
    q, dq, dtheta = x[:n], x[n:2 * n], x[3 * n:]
    a = ddq_d + ca.DM(gains["kd"]) * (dq_d - dq) + ca.DM(gains["kp"]) * (q_d - q)
    motor = sx_vector(spec.transmission.motor_inertia, rd) * a + sx_vector(spec.transmission.motor_damping, rd) * dq
    slow = rd.inverse(q, dq, a) + motor + motor_friction(spec.transmission, rd, dq)
    fast = ca.DM(gains["kv"]) * ((dtheta_d - dq_d) - (dtheta - dq))
    u = saturated(slow + fast, channel_bound(spec, side.channels[0]))
    runtime, load = rd.runtime.numel(), n if side.load else 0
    loads, params = ([ca.SX.sym(LOAD_INPUT, load)] if load else []), ([ca.SX.sym(PARAMS, runtime)] if runtime else [])
    packed = ca.vertcat(*params, *loads)  # rd.p: the runtime parameters, then the load
    body = ca.Function("composite_term", [x, q_d, dq_d, ddq_d, dtheta_d] + loads + params,
                       [ca.substitute(u, rd.p, packed) if rd.p.numel() else u], {"cse": True})
    names = ("x", "q_d", "dq_d", "ddq_d", side.channels[0].reference_rate)
    return Step(body, names + ((LOAD_INPUT,) if load else ()) + ((PARAMS,) if runtime else ()), (side.input_name,))


def composite_law(model: BuiltModel, side: MotorSide, gains: dict) -> GeneratedFunction:
    """`controller_composite`: x, the jets, the load estimate where the model compensates one, params."""
    inputs = side.law_inputs(ca.SX.sym("x", 4 * model.spec.n), side.jets)
    steps = [Step(side.reference.function, side.arguments, side.results, callee=side.reference.name),
             _slow_fast_step(model, side, gains)]
    return compose("controller_composite", inputs, steps, [side.input_name], EQUATION,
                   reference_guards(side.reference, side.arguments))
