"""The identification equations of a model: its link equation as A(x, u, q̈) π = b(x, u, q̈).

    M(q; π) q̈ + N(q, q̇; π) − F(x, u; π) = 0,

F the family's torque on the links (`BuiltModel.link_force`: τ for a rigid joint, K(θ − q) for an
elastic one, …), π the runtime parameters. Where the left side is affine in π (the generated
`regressor`'s Y plus the transmission's share, e.g. a stiffness K declared as a runtime parameter),
A = ∂(M q̈ + N − F)/∂π and b = −(M q̈ + N − F)|_{π=0}; one row per joint and sample.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...dynamics.rigid_dynamics import rigid_dynamics
from ...errors import UserError
from ...families.model import BuiltModel
from ...families.regressors import affine_part
from ...spec.sampling import Sampler
from .base import BaseParameters, base_parameters

STRUCTURAL_SAMPLES = 60  # random states stacked for the model's own base parameters


def equation_regressor(model: BuiltModel) -> ca.Function:
    """(x, u, ddq) -> (A, b) with A π = b the link equation at that point; UserError where the model
    has no runtime parameters, no link force, or the equation is not affine in them."""
    spec = model.spec
    if not spec.runtime_parameters:
        raise UserError(f"{spec.name}: no runtime parameters to identify",
                        hint="Declare the uncertain masses, inertias or stiffnesses under 'runtime_parameters'.")
    if model.link_force is None or spec.drive.design_model == "complete":
        raise UserError(f"{spec.name}: identification needs the link equation M ddq + N = F(x, u), which the "
                        f"{'complete design model' if model.link_force is not None else 'model'} does not give")
    rd, force = rigid_dynamics(spec), model.link_force
    n = spec.n
    x, u, ddq = ca.SX.sym("x", force.size1_in(0)), ca.SX.sym("u", force.size1_in(1)), ca.SX.sym("ddq", n)
    residual = rd.inverse(x[:n], x[n:2 * n], ddq) - force(x, u, rd.runtime)
    parts = affine_part(residual, rd.runtime, model.spec.runtime_names)
    if isinstance(parts, list):
        raise UserError(f"{spec.name}: the link equation is not linear in the runtime parameter(s) {', '.join(parts)}",
                        hint="Identification by least squares needs parameters that enter M, N and the "
                             "transmission torque linearly (masses, first moments, inertias, K, damping).")
    a, b0 = parts
    return ca.Function("identification", [x, u, ddq], [a, -b0], ["x", "u", "ddq"], ["A", "b"], {"cse": True})


def used_entries(function: ca.Function, n: int) -> tuple[tuple[int, ...], bool]:
    """The state entries the link equation needs — q and q̇ always (q̈ is q̇'s derivative), and those
    the link force depends on (θ; k, p, s; not a compensator's k̇) — and whether it needs u (a rigid
    joint's τ). A log needs those columns only. `function`: `equation_regressor`'s, n the joints."""
    x, u = ca.SX.sym("x", function.size1_in(0)), ca.SX.sym("u", function.size1_in(1))
    a, b = function.call([x, u, ca.SX.sym("ddq", n)])
    both = ca.vertcat(ca.vec(a), b)
    entries = tuple(i for i in range(x.numel()) if i < 2 * n or ca.depends_on(both, x[i]))
    return entries, bool(ca.depends_on(both, u))


def structural_base(model: BuiltModel, samples: int = STRUCTURAL_SAMPLES, seed: int = 0) -> BaseParameters:
    """The base parameters of the model itself: A stacked at seeded states, inputs and accelerations
    in the declared ranges (what any data can identify at best)."""
    function = equation_regressor(model).map(samples)
    sampler = Sampler(model.spec, seed, model.extra_state)
    x = np.column_stack([sampler.value("x", 0) for _ in range(samples)])
    u = np.column_stack([sampler.value("u", 0) for _ in range(samples)])
    ddq = np.column_stack([sampler.range("ddq") for _ in range(samples)])
    a = np.array(function(x, u, ddq)[0])  # (n, samples · n_π), the samples side by side
    n_pi = len(model.spec.runtime_parameters)
    stacked = np.vstack([a[:, k * n_pi:(k + 1) * n_pi] for k in range(samples)])
    return base_parameters(stacked, model.spec.runtime_names)
