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

How far the extension has to go is known before it runs: along the jet, θ_i needs the q
derivatives up to o_i = max(2, o_j + 2 where θ̈_j enters link row i, o_j + 1 where only θ̇_j
does), and τ_i up to o_i + 2 (`flat_orders`, read off the augmented RNEA at sample points). The
planar 2R arm needs q^(6); a Panda (consecutive axes orthogonal) q^(10) for joint 1, ≥ 21
compensator states, and Lie derivatives of that order along a 7-joint flow, which the
extension cannot form. Beyond MAX_FLAT_ORDER the builder says so and points at
`design_model: reduced`: the controller of the reduced (lumped) model, with the complete model
emitted as `plant_dynamics` and `energy` for simulation and the check.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics import multibody as mb
from ..dynamics import rotors
from ..dynamics.rigid_dynamics import RigidDynamics, link_tree, rigid_dynamics, rotor_data, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock
from ..linearize.extension import extend
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import extended
from .common import with_p
from .model import BuiltModel, GeneratedFunction, make_function

MAX_FLAT_ORDER = 6  # the largest derivative order of q the dynamic extension is run for


@dataclass(frozen=True)
class CompletePlant:
    """ẋ = f(x, τ) of the complete model on x = [q; q̇; θ; θ̇], its energy and the power that enters.

    E = ½ [q̇; θ̇]ᵀ [[M, S], [Sᵀ, B]] [q̇; θ̇] − Σ_b m_b gᵀ c_b + ½ Σ K_i (θ_i − q_i)² over the links and
    rotors (c_b: centre of mass in the base frame), and dE/dt = τᵀθ̇ − q̇ᵀ D q̇ − θ̇ᵀ D_m θ̇ along f.
    """

    rd: RigidDynamics
    tree: mb.TreeModel  # links, then one rotor body per joint (φ = n θ)
    ratios: ca.SX
    scale: ca.SX  # diag of T = diag(1, n): [q; φ] = T [q; θ]
    stiffness: ca.SX
    damping: ca.SX
    x: ca.SX
    tau: ca.SX
    rate: ca.SX
    energy: ca.SX
    power: ca.SX

    def rnea(self, q, theta, dq, dtheta, ddq, ddtheta) -> ca.SX:
        """T RNEA_aug([q; nθ], [q̇; nθ̇], [q̈; nθ̈]): the link and motor rows of the coupled inertia and bias."""
        r = self.ratios
        return self.scale * mb.rnea(self.tree, ca.vertcat(q, r * theta), ca.vertcat(dq, r * dtheta),
                                    ca.vertcat(ddq, r * ddtheta))


def complete_plant(spec: ModelSpec, rd: RigidDynamics) -> CompletePlant:
    n, tr = spec.n, spec.transmission
    mass_r, spin, transverse, ratio = rotor_data(spec, rd.substitution)
    tree = rotors.augmented(link_tree(spec, rd), mass_r, spin, transverse)
    ratios = ca.vertcat(*ratio)
    scale = ca.vertcat(ca.DM.ones(n, 1), ratios)
    stiffness, damping = sx_vector(tr.stiffness, rd), sx_vector(tr.motor_damping, rd)
    q, dq, theta, dtheta, tau = (ca.SX.sym(name, n) for name in ("q", "dq", "theta", "dtheta", "tau"))
    angles = ca.vertcat(q, ratios * theta)
    coupled = ca.diag(scale) @ mb.crba(tree, angles) @ ca.diag(scale)
    mass, coupling, inertia = coupled[:n, :n], coupled[:n, n:], ca.diag(coupled[n:, n:])
    bias = scale * mb.rnea(tree, angles, ca.vertcat(dq, ratios * dtheta), ca.SX.zeros(2 * n, 1))
    spring = stiffness * (theta - q)
    motor = tau - spring - damping * dtheta - bias[n:]
    reduced = mass - coupling @ ca.diag(1 / inertia) @ coupling.T
    ddq = mb.ldl_factor(reduced).solve(spring - bias[:n] - rd.friction * dq - coupling @ (motor / inertia))
    rate = ca.vertcat(dq, ddq, dtheta, (motor - coupling.T @ ddq) / inertia)
    velocity = ca.vertcat(dq, dtheta)
    energy = 0.5 * velocity.T @ coupled @ velocity + _gravity_potential(tree, angles) + 0.5 * ca.sumsqr(
        ca.sqrt(stiffness) * (theta - q))
    power = tau.T @ dtheta - dq.T @ (rd.friction * dq) - dtheta.T @ (damping * dtheta)
    return CompletePlant(rd, tree, ratios, scale, stiffness, damping, ca.vertcat(q, dq, theta, dtheta), tau, rate,
                         energy, power)


def _gravity_potential(tree: mb.TreeModel, angles) -> ca.SX:
    """−Σ_b m_b gᵀ (p_b + R_b c_b), with m_b and m_b c_b read off the spatial inertia
    [[·, m [c]×], [m [c]×ᵀ, m 1]] of body b."""
    total = ca.SX(0)
    for body, (rotation, position) in zip(tree.bodies, mb.link_poses(tree, angles)):
        mass, first = body.inertia[3, 3], body.inertia[:3, 3:]
        moment = ca.vertcat(first[2, 1], first[0, 2], first[1, 0])  # m c
        total -= ca.DM(tree.gravity).T @ (mass * position + rotation @ moment)
    return total


def plant_functions(plant: CompletePlant) -> tuple[GeneratedFunction, ...]:
    """The complete model as functions of the physical state: for a simulator, and for the check."""
    rd, x, tau = plant.rd, plant.x, plant.tau
    return (
        make_function("plant_dynamics", with_p(rd, [("x_plant", x), ("u", tau)]), [("dx", plant.rate)],
                      "the complete model: M ddq + S ddtheta + N_q + K (q - theta) + D dq = 0, "
                      "S^T ddq + B ddtheta + N_theta + K (theta - q) + Dm dtheta = tau (links and rotors)"),
        make_function("energy", with_p(rd, [("x_plant", x), ("u", tau)]), [("E", plant.energy), ("power", plant.power)],
                      "E = kinetic (links and rotors) + gravity + spring; power = tau^T dtheta - dq^T D dq - "
                      "dtheta^T Dm dtheta = dE/dt along plant_dynamics"),
    )


def flat_orders(plant: CompletePlant, points) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(o, t): the q derivative orders θ_i and τ_i need along a q jet (the module's docstring), from
    which link rows see θ̈_j or θ̇_j (j > i) at the sample points."""
    n = plant.stiffness.numel()
    q, dq, ddq, theta, dtheta, ddtheta = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq", "th", "dth", "ddth"))
    rows = plant.rnea(q, theta, dq, dtheta, ddq, ddtheta)
    args = [q, dq, ddq, theta, dtheta, ddtheta, plant.rd.p]
    sees = ca.Function("sees", args, [ca.fabs(ca.jacobian(rows, ddtheta)), ca.fabs(ca.jacobian(rows, dtheta))])
    rng = np.random.default_rng(0)
    accel, veloc = np.zeros((2 * n, n)), np.zeros((2 * n, n))
    for x, p in points:
        a, v = sees(*np.split(np.asarray(x), 4)[:2], rng.uniform(-1, 1, n), *np.split(np.asarray(x), 4)[2:],
                    rng.uniform(-1, 1, n), p)
        accel, veloc = np.maximum(accel, np.array(a)), np.maximum(veloc, np.array(v))
    order = [2] * n
    for i in reversed(range(n)):
        for j in range(i + 1, n):
            if accel[i, j] > 1e-12 * (1 + accel.max()):
                order[i] = max(order[i], order[j] + 2)
            elif veloc[i, j] > 1e-12 * (1 + veloc.max()):
                order[i] = max(order[i], order[j] + 1)
    return tuple(order), tuple(o + 2 for o in order)


def build(spec: ModelSpec) -> BuiltModel:
    if spec.outputs:
        raise UserError("declared outputs are not supported with the complete model's coupling yet",
                        hint="Remove 'outputs' (the output is q) or the coupling.")
    rd = rigid_dynamics(spec)
    n = spec.n
    if rd.tree is None or any(b.kind != "revolute" for b in rd.tree.bodies):
        raise UserError("the complete model needs a kinematic tree of revolute joints (rotors ride on the links)")
    plant = complete_plant(spec, rd)
    x, tau, rate = plant.x, plant.tau, plant.rate
    system = ControlAffineSystem(x, tau, rd.p, ca.substitute(rate, tau, ca.DM.zeros(n, 1)), ca.jacobian(rate, tau),
                                 (OutputBlock("q", x[:n]),), tuple(f"tau[{i}]" for i in range(n)), rate)
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(("q", "dq", "theta", "dtheta")), sampler.parameters()) for _ in range(5)]
    _, torque_orders = flat_orders(plant, points)
    if max(torque_orders) > MAX_FLAT_ORDER:
        raise UserError(
            f"the complete model of this robot needs the derivatives of q up to order {max(torque_orders)} "
            f"(per joint: {', '.join(map(str, torque_orders))}): a dynamic extension of at least "
            f"{sum(torque_orders) - 4 * n} compensator states and Lie derivatives of that order, beyond what "
            f"vsagen derives (order {MAX_FLAT_ORDER} and below)",
            hint="Set 'design_model: reduced' in the elastic section: the controller of the reduced model, "
                 "with the complete model as plant_dynamics (see vsagen simulate).")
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
            return plant.rnea(jet[0], jets[0], jet[1], jets[1], jet[2], jets[2]), jets
        for i in reversed(range(n)):
            link = rows()[0][i] + rd.friction[i] * jet[1][i]
            thetas[i] = jet[0][i] + link / plant.stiffness[i]
        torques, (th, dth, _) = rows()
        torque = torques[n:] + plant.stiffness * (th - jet[0]) + plant.damping * dth
        return ca.vertcat(jet[0], jet[1], th, dth), torque

    out = extended.functions(spec, rd, ext, flat, (("q", n), ("dq", n), ("theta", n), ("dtheta", n)), "tau")
    return BuiltModel(spec, out.layout, out.functions + plant_functions(plant), linearization=ext.report,
                      chains=tuple((c.name, c.degrees) for c in ext.linearization.chains),
                      extension=tuple(s.manifest for s in ext.steps), plant=plant_function(plant))


def plant_function(plant: CompletePlant) -> ca.Function:
    return ca.Function("plant", [plant.x, plant.tau] + ([plant.rd.p] if plant.rd.p.numel() else []), [plant.rate])
