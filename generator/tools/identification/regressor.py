"""The identification equations of a model, A(x, u, a) π = b(x, u, a): its link equation

    M(q; π) q̈ + N(q, q̇; π) − F(x, u; π) = 0,

F the family's torque on the links (`BuiltModel.link_force`: τ for a rigid joint, K(θ − q) for an
elastic one, …), π the runtime parameters. Where the left side is affine in π (the generated
`regressor`'s Y plus the transmission's share, e.g. a stiffness K declared as a runtime parameter),
A = ∂(M q̈ + N − F)/∂π and b = −(M q̈ + N − F)|_{π=0}; one row per joint and sample. Below them, where
the motors' accelerations depend on π, the motor equations A_m π = u_m − b_m (`motor`: B θ̈ + τ_s +
D_m θ̇ = τ for an elastic joint), one row per motor input; a = (q̈, the motor accelerations).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...dynamics.rigid_dynamics import rigid_dynamics
from ...errors import UserError
from ...families.model import BuiltModel
from ...families.regressors import affine_part
from ...spec.sampling import Sampler
from .base import BaseParameters, base_parameters
from .motor import motor_equations

STRUCTURAL_SAMPLES = 60  # random states stacked for the model's own base parameters
MOTOR_ACCELERATION = 10.0  # the motor accelerations' range there (any generic values do)


@dataclass(frozen=True)
class Equations:
    """A(x, u, a) π = b(x, u, a) at a sample: the link rows, then the motor rows (`motor`)."""
    function: ca.Function  # (x, u, acc) -> (A, b); acc the time derivatives of x's `rates` entries
    rates: tuple[int, ...]  # q̇'s entries, then the motor rates whose derivatives the motor rows need
    labels: tuple[str, ...]  # one per row: "joint 1", …, "input tau1", …
    entries: tuple[int, ...]  # the state entries the equations need (a log needs those columns only)
    inputs: tuple[int, ...]  # and the input entries (a rigid joint's τ, the motors' inputs)
    motor_note: str  # why there are no motor rows ("" where there are)

    @property
    def n_rows(self) -> int:
        return len(self.labels)


def _link_equation(model: BuiltModel) -> tuple[ca.SX, ca.SX, tuple[ca.SX, ca.SX, ca.SX, ca.SX]]:
    """(A_L, b_L) of the link equation and its symbols (x, u, q̈, π); UserError where it is not affine."""
    spec = model.spec
    rd, force = rigid_dynamics(spec), model.link_force
    x, u, ddq = ca.SX.sym("x", force.size1_in(0)), ca.SX.sym("u", force.size1_in(1)), ca.SX.sym("ddq", spec.n)
    residual = rd.inverse(x[:spec.n], x[spec.n:2 * spec.n], ddq) - force(x, u, rd.runtime)
    parts = affine_part(residual, rd.runtime, spec.runtime_names)
    if isinstance(parts, list):
        raise UserError(f"{spec.name}: the link equation is not linear in the runtime parameter(s) {', '.join(parts)}",
                        hint="Identification by least squares needs parameters that enter M, N and the "
                             "transmission torque linearly (masses, first moments, inertias, K, damping).")
    return parts[0], -parts[1], (x, u, ddq, rd.runtime)


def equation_regressor(model: BuiltModel) -> Equations:
    """The identification equations; UserError where the model has no runtime parameters, no link
    force, or a link equation not affine in them. Motor rows where `motor_equations` gives them."""
    spec = model.spec
    if not spec.runtime_parameters:
        raise UserError(f"{spec.name}: no runtime parameters to identify",
                        hint="Declare the uncertain masses, inertias or stiffnesses under 'runtime_parameters'.")
    if model.link_force is None or spec.drive.design_model == "complete":
        raise UserError(f"{spec.name}: identification needs the link equation M ddq + N = F(x, u), which the "
                        f"{'complete design model' if model.link_force is not None else 'model'} does not give")
    a_link, b_link, (x, u, ddq, _) = _link_equation(model)
    n = spec.n
    motor = motor_equations(model)
    rates, labels = tuple(range(n, 2 * n)), tuple(f"joint {j + 1}" for j in range(n))
    acc, a, b = ddq, a_link, b_link
    if not isinstance(motor, str):
        mx, ma = motor.symbols
        acc = ca.vertcat(ddq, ca.SX.sym("a", len(motor.rows)))
        a_motor, offset = ca.substitute([motor.slope, motor.offset], [mx, ma], [x, acc[n:]])
        a, b = ca.vertcat(a_link, a_motor), ca.vertcat(b_link, u[list(motor.inputs)] - offset)
        rates, labels = rates + motor.rows, labels + motor.labels
    function = ca.Function("identification", [x, u, acc], [a, b], ["x", "u", "acc"], ["A", "b"], {"cse": True})
    both = ca.vertcat(ca.vec(a), b)
    entries = tuple(i for i in range(x.numel()) if i < 2 * n or i in rates or ca.depends_on(both, x[i]))
    inputs = tuple(i for i in range(u.numel()) if ca.depends_on(both, u[i]))
    return Equations(function, rates, labels, entries, inputs,
                     motor if isinstance(motor, str) else "")


def structural_base(model: BuiltModel, samples: int = STRUCTURAL_SAMPLES, seed: int = 0,
                    motors: bool = True, equations: Equations | None = None) -> BaseParameters:
    """The base parameters of the model itself: A stacked at seeded states, inputs and accelerations
    in the declared ranges (what any data can identify at best); of the link rows alone without `motors`.
    `equations`: the model's `equation_regressor`, where the caller has it already."""
    equations = equations or equation_regressor(model)
    function = equations.function.map(samples)
    sampler, rng = Sampler(model.spec, seed, model.extra_state), np.random.default_rng(seed)
    n, motor = model.spec.n, len(equations.rates) - model.spec.n
    x = np.column_stack([sampler.value("x", 0) for _ in range(samples)])
    u = np.column_stack([sampler.value("u", 0) for _ in range(samples)])
    acc = np.vstack([np.column_stack([sampler.range("ddq") for _ in range(samples)]),
                     rng.uniform(-MOTOR_ACCELERATION, MOTOR_ACCELERATION, (motor, samples))])
    a = np.array(function(x, u, acc)[0])  # (rows, samples · n_π), the samples side by side
    n_pi, rows = len(model.spec.runtime_parameters), equations.n_rows if motors else n
    stacked = np.vstack([a[:rows, k * n_pi:(k + 1) * n_pi] for k in range(samples)])
    return base_parameters(stacked, model.spec.runtime_names)
