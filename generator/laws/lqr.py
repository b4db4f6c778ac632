"""The LQ state feedback of seed 004 ("LQ Control / State Feedback") around the feedforward:

    u = sat(u_d + K (x_d − x)),   K = dlqr(A_d, B_d, Q, R)

x_d, u_d the feedforward's state and input for the reference jets (`motor_side`: q_d, q̇_d and each
channel's reference), (A_d, B_d) the zero-order-hold discretization at the control period T of the
linearization ẋ = A δx + B δu of `dynamics` at rest at the design configuration (`gains.rest_point`: the
experiment's initial q, else q = 0), and
Bryson's weights Q = diag(1/x̄²), R = diag(1/ū²) from the scales: link positions q̄ (rad), speeds, the
channels' positions and speeds, and the input ū. K is a constant of the C, computed at build time for
that point: the law tracks through its feedforward, and its feedback is exact for the linearization
there (a regulation target), as seed 004 designs it. Without a control rate T = 1 / (20 × the fastest
tracking pole's magnitude / 2π) stands for the period.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import UserError
from ..families.model import BuiltModel, GeneratedFunction, Step, compose
from ..spec.laws import LawDeclaration
from .gains import linearization, tracking_magnitude
from .law import channel_bound, saturated
from .motor_side import MotorSide
from .pd import reference_guards
from .riccati import dlqr, zoh

# Bryson's scales x̄, ū of the default weights: the errors the law trades against one newton metre
SCALES = {"q_scale": 1e-3, "dq_scale": 1e-2, "motor_scale": 1e-2, "dmotor_scale": 1.0, "u_scale": 1.0}
EQUATION = ("u = sat(u_d + K (x_d - x)), x_d, u_d = feedforward(jets), K = dlqr of the ZOH linearization at rest at "
            "the design configuration, Q = diag(1/x_scale^2), R = diag(1/u_scale^2)")


def _period(model: BuiltModel) -> float:
    rate = model.spec.control_rate
    if rate is not None:
        return 1.0 / rate
    return 2 * math.pi / (20 * tracking_magnitude(model))


def lqr_gain(model: BuiltModel, side: MotorSide, declared: LawDeclaration) -> tuple[np.ndarray, dict]:
    """K (nu × nx) and the scales used (given or SCALES), per joint."""
    n = model.spec.n
    scales = {key: np.array(declared.gain(key) or (value,) * n) for key, value in SCALES.items()}
    a, b = linearization(model, side)
    x_scale = np.zeros(a.shape[0])
    x_scale[:n], x_scale[n:2 * n] = scales["q_scale"], scales["dq_scale"]
    u_scale = np.zeros(b.shape[1])
    for c in side.channels:
        if c.name != "q":  # a rigid arm's channel is q itself
            x_scale[c.position:c.position + c.size] = scales["motor_scale"][list(c.joints)]
            x_scale[c.rate:c.rate + c.size] = scales["dmotor_scale"][list(c.joints)]
        u_scale[c.output:c.output + c.size] = scales["u_scale"][list(c.joints)]
    a_d, b_d = zoh(a, b, _period(model))
    try:
        k = dlqr(a_d, b_d, np.diag(1 / x_scale ** 2), np.diag(1 / u_scale ** 2))
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise UserError(f"the law lqr: no LQ gain for {model.spec.name} at rest at the design configuration ({exc})", declared.location,
                        "Check the model's linearization there, or give other scales.") from None
    return k, scales


def lqr_law(model: BuiltModel, side: MotorSide, k: np.ndarray) -> GeneratedFunction:
    """`controller_lqr`: x, the jets, the load estimate where the model compensates one, params."""
    n = model.spec.n
    inputs = side.law_inputs(ca.SX.sym("x", k.shape[1]), side.jets)
    term_x, q_d, dq_d = ca.SX.sym("x", k.shape[1]), ca.SX.sym("q_d", n), ca.SX.sym("dq_d", n)
    x_d, u_d, term_inputs = ca.SX.zeros(k.shape[1]), ca.SX.zeros(side.nu), [term_x, q_d, dq_d]
    x_d[:n], x_d[n:2 * n] = q_d, dq_d
    for c in side.channels:
        ref, ref_rate, nominal = (ca.SX.sym(f"{name}_{c.name}", c.size) for name in ("x_d", "dx_d", "u_d"))
        term_inputs += [ref, ref_rate, nominal]
        x_d[c.position:c.position + c.size], x_d[c.rate:c.rate + c.size] = ref, ref_rate
        u_d[c.output:c.output + c.size] = nominal
    u = u_d + ca.DM(k) @ (x_d - term_x)
    for c in side.channels:
        u[c.output:c.output + c.size] = saturated(u[c.output:c.output + c.size], channel_bound(model.spec, c))
    term = ca.Function("lqr_term", term_inputs, [u], {"cse": True})
    values = ("x", "q_d", "dq_d") + tuple(name for c in side.channels
                                         for name in (c.reference, c.reference_rate, c.nominal))
    steps = [Step(side.reference.function, side.arguments, side.results, callee=side.reference.name),
             Step(term, values, (side.input_name,))]
    return compose("controller_lqr", inputs, steps, [side.input_name], EQUATION,
                   reference_guards(side.reference, side.arguments))
