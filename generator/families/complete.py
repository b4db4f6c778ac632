"""elastic family, complete model: the rotors' kinetic coupling with the links (seed 000, seed 004).

    M(q) q̈ + S θ̈ + N(q, q̇) + K (q − θ) = 0,     Sᵀ q̈ + B θ̈ + K (θ − q) + D_m θ̇ = τ,

with a constant, strictly upper triangular S (the rotor of joint j rides on a link before
joint j; constant for parallel joint axes). Block elimination with the Schur complement
M_S = M − S B⁻¹ Sᵀ (positive definite when the coupled inertia is, checked at the sample points):

    q̈ = M_S⁻¹ (K (θ − q) − N − S B⁻¹ (τ − K (θ − q) − D_m θ̇)),   θ̈ = B⁻¹ (τ − K (θ − q) − D_m θ̇ − Sᵀ q̈),

so τ reaches q̈ through S: the decoupling matrix of y = q is singular at every order a static
feedback can reach, and the linearize stage's dynamic extension algorithm adds the compensator
(De Luca 1998: for the complete model full linearization needs dynamic feedback).

q is a flat output: along a q jet s_0, s_1, … the link equations give θ from the last joint back,
θ_i = q_i + ((M q̈ + N)_i + Σ_{j>i} S_ij θ̈_j) / k_i, and the motor equations τ; this is the
`flat` map from which `extended` builds Ψ⁻¹ and the feedforward.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics import multibody as mb
from ..dynamics.rigid_dynamics import rigid_dynamics, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock, evaluate
from ..linearize.extension import extend
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import extended
from .model import BuiltModel


def build(spec: ModelSpec) -> BuiltModel:
    rd = rigid_dynamics(spec)
    n, tr = spec.n, spec.transmission
    stiffness, inertia, damping = (sx_vector(v, rd) for v in (tr.stiffness, tr.motor_inertia, tr.motor_damping))
    coupling = ca.vertcat(*[sx_vector(row, rd).T for row in tr.coupling])
    q, dq, theta, dtheta, tau = (ca.SX.sym(name, n) for name in ("q", "dq", "theta", "dtheta", "tau"))
    x = ca.vertcat(q, dq, theta, dtheta)
    spring = stiffness * (theta - q)
    motor = tau - spring - damping * dtheta
    reduced = rd.mass_matrix(q) - coupling @ ca.diag(1 / inertia) @ coupling.T
    ddq = mb.ldl_factor(reduced).solve(spring - rd.bias(q, dq) - coupling @ (motor / inertia))
    rate = ca.vertcat(dq, ddq, dtheta, (motor - coupling.T @ ddq) / inertia)
    system = ControlAffineSystem(x, tau, rd.p, ca.substitute(rate, tau, ca.DM.zeros(n, 1)), ca.jacobian(rate, tau),
                                 (OutputBlock("q", q),), tuple(f"tau[{i}]" for i in range(n)), rate)
    if spec.outputs:
        raise UserError("declared outputs are not supported with the complete model's coupling yet",
                        hint="Remove 'outputs' (the output is q) or the coupling.")
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(("q", "dq", "theta", "dtheta")), sampler.parameters()) for _ in range(5)]
    for value in evaluate(reduced, system, points):
        if np.linalg.eigvalsh(0.5 * (value + value.T))[0] <= 0:
            raise UserError("the coupled inertia [[M, S], [S^T, B]] is not positive definite at a sample point: "
                            "the coupling S is too large for the motor inertias B")
    ext = extend(system, points)
    degree = ext.linearization.chains[0].relative_degree
    if len(spec.gains.coefficients) != degree:
        raise UserError(f"the complete model has relative degree {degree} after the dynamic extension: "
                        f"control.tracking needs {degree} poles (or gains) per joint, found "
                        f"{len(spec.gains.coefficients)}", hint="; ".join(ext.report[:len(ext.steps)]))
    if not ext.linearization.full_state:
        raise UserError(f"the complete model is not fully linearizable by the extension found: "
                        f"{'; '.join(ext.report)}")

    def flat(jet):
        """x and τ along the q jet: θ from the last joint back, then θ̇, θ̈ and the motor equations."""
        link = rd.inverse_jet(jet[:3])[0]  # M(q) q̈ + N(q, q̇)
        thetas: list = [None] * n
        for i in reversed(range(n)):
            pulled = sum((coupling[i, j] * extended.along(thetas[j], jet, 2) for j in range(i + 1, n)), ca.SX(0))
            thetas[i] = jet[0][i] + (link[i] + pulled) / stiffness[i]
        th = ca.vertcat(*thetas)
        dth, ddth = extended.along(th, jet, 1), extended.along(th, jet, 2)
        torque = coupling.T @ jet[2] + inertia * ddth + stiffness * (th - jet[0]) + damping * dth
        return ca.vertcat(jet[0], jet[1], th, dth), torque

    out = extended.functions(spec, rd, ext, flat, (("q", n), ("dq", n), ("theta", n), ("dtheta", n)), "tau")
    plant = ca.Function("plant", [x, tau] + ([rd.p] if rd.p.numel() else []), [rate])
    return BuiltModel(spec, out.layout, out.functions, linearization=ext.report,
                      chains=tuple((c.name, c.degrees) for c in ext.linearization.chains),
                      extension=tuple(s.manifest for s in ext.steps), plant=plant)
