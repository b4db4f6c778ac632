"""The motor equations of a model as identification equations A_m(x, a) π = u_m.

The motor coordinates are the physical position blocks other than q (θ of the elastic and vsa joints,
k of a vsa stiffness, p and s of the antagonistic pairs). The rows of ẋ = f(x; π) + G(x; π) u that are
their accelerations, a = f_m + G_m u, are kept where they depend on the runtime parameters π; with the
inputs that reach them (G_m's nonzero columns, one per motor in every family: B⁻¹ per motor) the
motor inverse dynamics is

    u_m = G_m⁻¹ (a − f_m),   e.g. an elastic joint's  u_m = B θ̈ + τ_s(θ − q) + D_m θ̇,

linear in B, D_m and a linear spring's K even though f_m and G_m are not (CasADi does not cancel
B · B⁻¹, so linearity is decided numerically: u_m(π) at seeded points and parameter vectors must equal
A_m π + b_m to AFFINE_TOLERANCE, A_m = ∂u_m/∂π at the model's values). The identification equation is
A_m π = u_m − b_m: a logged input is an equation per motor and sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...families.model import BuiltModel
from ...spec.sampling import Sampler
from .columns import column_names

MOTOR_BLOCKS = ("theta", "k", "p", "s")
AFFINE_TOLERANCE = 1e-9  # relative to the largest |u_m| at a test point
AFFINE_TRIALS = 5


@dataclass(frozen=True)
class MotorEquations:
    rows: tuple[int, ...]  # the entries of ẋ that are these motors' accelerations
    inputs: tuple[int, ...]  # the entries of u that drive them: one equation u_i = (A_m π + b_m)_i each
    labels: tuple[str, ...]  # the input each equation gives, e.g. "input tau1"
    slope: ca.SX  # A_m(x, a), at the symbols of `symbols`
    offset: ca.SX  # b_m(x, a)
    symbols: tuple[ca.SX, ca.SX]  # (x, a)


def motor_rows(model: BuiltModel) -> list[int]:
    """The rows of ẋ that are motor accelerations: the rate block d<b> of each motor block b."""
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    return [blocks["d" + name].offset + j for name in MOTOR_BLOCKS
            if name in blocks and "d" + name in blocks for j in range(blocks["d" + name].size)]


def _inverse(model: BuiltModel) -> tuple[ca.Function, tuple[int, ...], tuple[int, ...], tuple[str, ...]] | str:
    """(x, a, params) -> u_m with its rows, inputs and labels, or why the model has no motor equations."""
    dynamics = model.function("dynamics")
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    p = ca.SX.sym("params", len(model.spec.runtime_parameters))
    rate = dynamics(x, u, p)
    if not motor_rows(model):
        return "the model has no motors"
    rows = [r for r in motor_rows(model) if ca.depends_on(rate[r], p)]
    if not rows:
        return "no motor acceleration depends on the runtime parameters"
    motor = ca.vertcat(*[rate[r] for r in rows])
    columns = [c for c in range(u.numel()) if ca.depends_on(motor, u[c])]
    if len(columns) != len(rows):
        return f"{len(columns)} inputs drive the {len(rows)} motors whose accelerations depend on the parameters"
    gain = ca.jacobian(motor, u[columns])
    a = ca.SX.sym("a", len(rows))
    drift = ca.substitute(motor, u, ca.DM.zeros(u.shape))
    solved = ca.solve(gain, a - drift)
    inverse = ca.Function("motor_inverse", [x, a, p], [solved], ["x", "a", "params"], ["u_m"], {"cse": True})
    names = column_names(model, "u")
    return inverse, tuple(rows), tuple(columns), tuple(f"input {names[c]}" for c in columns)


def _nonlinear(model: BuiltModel, inverse: ca.Function, slope: ca.Function, rng: np.random.Generator) -> list[str]:
    """The parameters in which u_m is not affine: A_m π + b_m misses u_m(π) at seeded points when π_i
    alone moves off the model's value."""
    sampler, nominal = Sampler(model.spec, 0, model.extra_state), np.array(model.parameter_defaults, dtype=float)
    names, suspects = model.spec.runtime_names, set()
    for _ in range(AFFINE_TRIALS):
        x, a = sampler.value("x", 0), rng.uniform(-10, 10, inverse.size1_in(1))
        exact0 = np.array(inverse(x, a, nominal)).ravel()
        gradient = np.array(slope(x, a))
        for i in range(len(nominal)):
            trial = nominal.copy()
            trial[i] = nominal[i] * rng.uniform(0.5, 1.5) if nominal[i] else rng.uniform(-1, 1)
            exact = np.array(inverse(x, a, trial)).ravel()
            predicted = exact0 + gradient @ (trial - nominal)
            if np.max(np.abs(predicted - exact)) > AFFINE_TOLERANCE * max(1.0, float(np.max(np.abs(exact)))):
                suspects.add(names[i])
    return [name for name in names if name in suspects]


def motor_equations(model: BuiltModel, seed: int = 0) -> MotorEquations | str:
    """A_m, b_m with u_m = A_m π + b_m, or why the model's motors give no identification equations."""
    if model.link_force is None or not model.spec.runtime_parameters:
        return "the model has no motor equations"
    found = _inverse(model)
    if isinstance(found, str):
        return found
    inverse, rows, inputs, labels = found
    x, a = ca.SX.sym("x", inverse.size1_in(0)), ca.SX.sym("a", inverse.size1_in(1))
    p = ca.SX.sym("params", inverse.size1_in(2))
    nominal = ca.DM(model.parameter_defaults)
    u_m = inverse(x, a, p)
    slope = ca.substitute(ca.jacobian(u_m, p), p, nominal)
    offset = ca.substitute(u_m, p, nominal) - slope @ nominal
    nonlinear = _nonlinear(model, inverse, ca.Function("slope", [x, a], [slope]), np.random.default_rng(seed))
    if nonlinear:
        return f"the motor equations are not linear in the runtime parameter(s) {', '.join(nonlinear)}"
    return MotorEquations(rows, inputs, labels, slope, offset, (x, a))
