"""elastic family, complete model: the rotors' kinetic coupling with the links (seed 000, seed 004).

    M(q) q̈ + S(q) θ̈ + N_q(q, q̇, θ̇) + K (q − θ) = 0,     S(q)ᵀ q̈ + B θ̈ + N_θ(q, q̇) + K (θ − q) + D_m θ̇ = τ,

from the augmented tree of `dynamics.rotors` (links and one rotor body per joint, φ = n θ):
with T = diag(1, n), [[M, S], [Sᵀ, B]] = T M_aug(q) T (CRBA) and [N_q; N_θ] = T N_aug (RNEA at
zero acceleration), plus the link friction D q̇. S is strictly upper triangular on a tree (the
rotor of joint j moves with the links before j). Block elimination with the Schur complement
M_S = M − S B⁻¹ Sᵀ (B diagonal, M_S positive definite when the coupled inertia is):

    q̈ = M_S⁻¹ (−N_q − K (q − θ) − S B⁻¹ (τ − K (θ − q) − D_m θ̇ − N_θ)),   θ̈ = B⁻¹ (τ − … − Sᵀ q̈),

so τ reaches q̈ through S: the decoupling matrix of y = q is singular at every order a static
feedback can reach, and the linearize stage's dynamic extension algorithm adds the compensator
(De Luca 1998: for the complete model full linearization needs dynamic feedback).

q is a flat output: along a q jet s_0, s_1, … the link equation of joint i involves θ_j only for
j > i (rotor j rides on a link before j), so θ follows from the last joint back,
θ_i = q_i + (T RNEA_aug(…)_i + d_i q̇_i) / k_i with θ_j (j > i) and their derivatives along the jet,
and the motor equations give τ; this is the `flat` map from which `extended` builds Ψ⁻¹ and the
feedforward.
"""

from __future__ import annotations

import casadi as ca

from ..dynamics import multibody as mb
from ..dynamics import rotors
from ..dynamics.rigid_dynamics import rigid_dynamics, rotor_data, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock
from ..linearize.extension import extend
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import extended
from .model import BuiltModel


def build(spec: ModelSpec) -> BuiltModel:
    if spec.outputs:
        raise UserError("declared outputs are not supported with the complete model's coupling yet",
                        hint="Remove 'outputs' (the output is q) or the coupling.")
    rd = rigid_dynamics(spec)
    n, tr = spec.n, spec.transmission
    if rd.tree is None or any(b.kind != "revolute" for b in rd.tree.bodies):
        raise UserError("the complete model needs a kinematic tree of revolute joints (rotors ride on the links)")
    mass_r, spin, transverse, ratio = rotor_data(spec, rd.substitution)
    tree = rotors.augmented(rd.tree, mass_r, spin, transverse)
    ratios = ca.vertcat(*ratio)
    scale = ca.vertcat(ca.DM.ones(n, 1), ratios)  # T = diag(1, n): [q; φ] = T [q; θ]
    stiffness, damping = sx_vector(tr.stiffness, rd), sx_vector(tr.motor_damping, rd)
    q, dq, theta, dtheta, tau = (ca.SX.sym(name, n) for name in ("q", "dq", "theta", "dtheta", "tau"))
    x = ca.vertcat(q, dq, theta, dtheta)
    coupled = ca.diag(scale) @ mb.crba(tree, ca.vertcat(q, ratios * theta)) @ ca.diag(scale)
    mass, coupling, inertia = coupled[:n, :n], coupled[:n, n:], ca.diag(coupled[n:, n:])
    bias = scale * mb.rnea(tree, ca.vertcat(q, ratios * theta), ca.vertcat(dq, ratios * dtheta), ca.SX.zeros(2 * n, 1))
    spring = stiffness * (theta - q)
    motor = tau - spring - damping * dtheta - bias[n:]
    reduced = mass - coupling @ ca.diag(1 / inertia) @ coupling.T
    ddq = mb.ldl_factor(reduced).solve(spring - bias[:n] - rd.friction * dq - coupling @ (motor / inertia))
    rate = ca.vertcat(dq, ddq, dtheta, (motor - coupling.T @ ddq) / inertia)
    system = ControlAffineSystem(x, tau, rd.p, ca.substitute(rate, tau, ca.DM.zeros(n, 1)), ca.jacobian(rate, tau),
                                 (OutputBlock("q", q),), tuple(f"tau[{i}]" for i in range(n)), rate)
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(("q", "dq", "theta", "dtheta")), sampler.parameters()) for _ in range(5)]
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
        """x and τ along the q jet: θ from the last joint back (row i of the link equations sees θ_j,
        j > i, only), then the motor equations."""
        thetas = [ca.SX.zeros(1, 1)] * n

        def rows():
            th = ca.vertcat(*thetas)
            jets = [extended.along(th, jet, m) for m in range(3)]
            return scale * mb.rnea(tree, ca.vertcat(jet[0], ratios * jets[0]), ca.vertcat(jet[1], ratios * jets[1]),
                                   ca.vertcat(jet[2], ratios * jets[2])), jets
        for i in reversed(range(n)):
            link = rows()[0][i] + rd.friction[i] * jet[1][i]
            thetas[i] = jet[0][i] + link / stiffness[i]
        torques, (th, dth, _) = rows()
        torque = torques[n:] + stiffness * (th - jet[0]) + damping * dth
        return ca.vertcat(jet[0], jet[1], th, dth), torque

    out = extended.functions(spec, rd, ext, flat, (("q", n), ("dq", n), ("theta", n), ("dtheta", n)), "tau")
    plant = ca.Function("plant", [x, tau] + ([rd.p] if rd.p.numel() else []), [rate])
    return BuiltModel(spec, out.layout, out.functions, linearization=ext.report,
                      chains=tuple((c.name, c.degrees) for c in ext.linearization.chains),
                      extension=tuple(s.manifest for s in ext.steps), plant=plant)
