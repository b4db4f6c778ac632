"""The complete model: the rotors' kinetic coupling with the links (seed 000, seed 004; DESIGN 8.3).

Generalized coordinates c = [q; m] with the motor coordinates m (elastic and vsa: θ; antagonistic:
p, s), and the rotor angles of the augmented tree of `dynamics.rotors` a constant linear map of
them, φ = T_m m (φ = n θ; θ_α = s/2 + p, θ_β = s/2 − p). With T = diag(1, T_m), the coupled
inertia [[M, S], [Sᵀ, B_m]] = Tᵀ M_aug(T c) T (CRBA) and the bias N = Tᵀ RNEA_aug(T c, T ċ, 0):

    M(q) q̈ + S(q) m̈ + N_q(q, q̇, ṁ) = Q_q,     S(q)ᵀ q̈ + B_m m̈ + N_m(q, q̇) = Q_m,

with the family's generalized forces Q(x, u) (springs, dampers, motor torques). S is strictly
upper triangular on a tree (the rotor of joint j rides on a link before j). Block elimination
with the Schur complement M_S = M − S B_m⁻¹ Sᵀ (B_m block diagonal per joint, LDLᵀ factors):

    q̈ = M_S⁻¹ (Q_q − N_q − S B_m⁻¹ (Q_m − N_m)),   m̈ = B_m⁻¹ (Q_m − N_m − Sᵀ q̈),

so τ reaches q̈ through S: the decoupling matrix of y = q is singular at every order a static
feedback can reach, and the linearize stage's dynamic extension algorithm adds the compensator
(De Luca 1998: for the complete model full linearization needs dynamic feedback).

q (with k or σ) is a flat output: along the output jets the link equation of joint i involves the
motor coordinates of joints j > i only, so they follow from the last joint back (`motor_jets`),
and the motor equations give u; this is the `flat` map from which `extended` builds Ψ⁻¹ and the
feedforward. How far the extension has to go is known before it runs: the motor coordinates of
joint i need the q derivatives up to o_i = max(2, o_j + 2 where m̈_j enters link row i, o_j + 1
where only ṁ_j does), and u_i up to o_i + 2 (`flat_orders`, read off the augmented RNEA at sample
points). The planar 2R arm needs q^(6); a Panda (consecutive axes orthogonal) q^(10) for joint 1,
≥ 21 compensator states, and Lie derivatives of that order along a 7-joint flow, which the
extension cannot form. Beyond MAX_FLAT_ORDER the builder says so and points at
`design_model: reduced`: the controller of the reduced (lumped) model, with the complete model
emitted as `plant_dynamics` and `energy` for simulation and the check.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics import multibody as mb
from ..dynamics import rotors
from ..dynamics.rigid_dynamics import RigidDynamics, link_tree, rigid_dynamics, rotor_data, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock
from ..linearize.extension import Extension, extend
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import extended
from .common import with_p
from .model import BuiltModel, GeneratedFunction, make_function

MAX_FLAT_ORDER = 6  # the largest derivative order of q the dynamic extension is run for


@dataclass(frozen=True)
class CompletePlant:
    """ẋ = f(x, u) of a complete model, its mechanical energy and the power of the generalized forces.

    E = ½ ċᵀ [[M, S], [Sᵀ, B_m]] ċ − Σ_b m_b gᵀ c_b over the links and rotors (c_b: centre of mass in
    the base frame), and dE/dt = Qᵀ ċ along f (springs, dampers and motor torques do the work).
    """

    rd: RigidDynamics
    tree: mb.TreeModel  # links, then the rotor bodies
    transform: ca.SX  # T: [q; φ] = T c
    x: ca.SX
    u: ca.SX
    rate: ca.SX
    energy: ca.SX
    power: ca.SX
    motor_joints: tuple[int, ...]  # the joint of each motor coordinate

    def rows(self, c, dc, ddc) -> ca.SX:
        """Tᵀ RNEA_aug(T c, T ċ, T c̈) = [M, S; Sᵀ, B_m] c̈ + N: the inertial and gravity side of every row."""
        t = self.transform
        return t.T @ mb.rnea(self.tree, t @ c, t @ dc, t @ ddc)


def coupled_plant(spec: ModelSpec, rd: RigidDynamics, coordinates: tuple[ca.SX, ca.SX], motor_map: ca.SX,
                  forces: ca.SX, sets: int = 1) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, mb.TreeModel]:
    """(q̈, m̈, E, T, tree) for c = coordinates[0], ċ = coordinates[1], φ = motor_map m, forces Q."""
    n = spec.n
    c, dc = coordinates
    mass_r, spin, transverse, _ = rotor_data(spec, rd.substitution)
    tree = rotors.augmented(link_tree(spec, rd), mass_r, spin, transverse, sets)
    transform = ca.diagcat(ca.SX.eye(n), motor_map)
    angles = transform @ c
    inertia = transform.T @ mb.crba(tree, angles) @ transform
    bias = transform.T @ mb.rnea(tree, angles, transform @ dc, ca.SX.zeros(tree.n, 1))
    mass, coupling, motor = inertia[:n, :n], inertia[:n, n:], mb.ldl_factor(inertia[n:, n:])
    rest_q, rest_m = forces[:n] - bias[:n], forces[n:] - bias[n:]
    schur = mass - coupling @ motor.solve(coupling.T)
    ddq = mb.ldl_factor(schur).solve(rest_q - coupling @ motor.solve(rest_m))
    ddm = motor.solve(rest_m - coupling.T @ ddq)
    energy = 0.5 * dc.T @ inertia @ dc + _gravity_potential(tree, angles)
    return ddq, ddm, energy, transform, tree


def _gravity_potential(tree: mb.TreeModel, angles) -> ca.SX:
    """−Σ_b m_b gᵀ (p_b + R_b c_b), with m_b and m_b c_b read off the spatial inertia
    [[·, m [c]×], [m [c]×ᵀ, m 1]] of body b."""
    total = ca.SX(0)
    for body, (rotation, position) in zip(tree.bodies, mb.link_poses(tree, angles)):
        mass, first = body.inertia[3, 3], body.inertia[:3, 3:]
        moment = ca.vertcat(first[2, 1], first[0, 2], first[1, 0])  # m c
        total -= ca.DM(tree.gravity).T @ (mass * position + rotation @ moment)
    return total


def elastic_plant(spec: ModelSpec, rd: RigidDynamics, stiffness_input: bool = False) -> CompletePlant:
    """Elastic joints (vsa direct with `stiffness_input`: K = τ_k an input), x = [q; q̇; θ; θ̇], u = τ (or [τ; τ_k]):
    Q_q = K (θ − q) − D q̇, Q_θ = τ − K (θ − q) − D_m θ̇, φ = n θ."""
    n = spec.n
    section = spec.variable_stiffness if stiffness_input else spec.transmission
    ratios = ca.vertcat(*rotor_data(spec, rd.substitution)[3])
    q, dq, theta, dtheta, tau, tau_k = (ca.SX.sym(name, n) for name in ("q", "dq", "theta", "dtheta", "tau", "tau_k"))
    stiffness = tau_k if stiffness_input else sx_vector(spec.transmission.stiffness, rd)
    damping = sx_vector(section.motor_damping, rd)
    spring = stiffness * (theta - q)
    forces = ca.vertcat(spring - rd.friction * dq, tau - spring - damping * dtheta)
    c, dc = ca.vertcat(q, theta), ca.vertcat(dq, dtheta)
    ddq, ddtheta, energy, transform, tree = coupled_plant(spec, rd, (c, dc), ca.diag(ratios), forces)
    u = ca.vertcat(tau, tau_k) if stiffness_input else tau
    return CompletePlant(rd, tree, transform, ca.vertcat(q, dq, theta, dtheta), u,
                         ca.vertcat(dq, ddq, dtheta, ddtheta), energy, forces.T @ dc, tuple(range(n)))


def plant_functions(plant: CompletePlant) -> tuple[GeneratedFunction, ...]:
    """The complete model as functions of the physical state: for a simulator, and for the check."""
    rd = plant.rd
    inputs = with_p(rd, [("x_plant", plant.x), ("u_plant", plant.u)])
    return (
        make_function("plant_dynamics", inputs, [("dx", plant.rate)],
                      "the complete model: [M, S; S^T, B] [ddq; ddm] + N = Q(x, u) over the links and rotors"),
        make_function("energy", inputs, [("E", plant.energy), ("power", plant.power)],
                      "E = kinetic (links and rotors) + gravity; power = Q(x, u)^T dc (springs, dampers, motor "
                      "torques) = dE/dt along plant_dynamics"),
    )


def with_plant(model: BuiltModel, plant: CompletePlant) -> BuiltModel:
    """`design_model: reduced` on a complete-coupling robot: the reduced model's controller, and the
    complete model as plant_dynamics and energy (the plant `vsagen simulate` integrates)."""
    note = ("controller designed on the reduced model (rotor mass and transverse inertia lumped into the links, "
            "no spin-link coupling); the plant is the complete model: plant_dynamics")
    return dataclasses.replace(model, functions=model.functions + plant_functions(plant), notes=model.notes + (note,),
                               plant=plant_function(plant))


def plant_function(plant: CompletePlant) -> ca.Function:
    return ca.Function("plant", [plant.x, plant.u] + ([plant.rd.p] if plant.rd.p.numel() else []), [plant.rate])


def flat_orders(plant: CompletePlant, points) -> tuple[int, ...]:
    """Per joint the q derivative order its motor coordinates need along a q jet (the module's
    docstring), from which link rows see m̈_j or ṁ_j of later joints: their Jacobians at seeded random
    coordinates, velocities and accelerations, with the runtime parameters p of each sample point."""
    n, joints = plant.rd.n, plant.motor_joints
    m = len(joints)
    c, dc, ddc = (ca.SX.sym(name, n + m) for name in ("c", "dc", "ddc"))
    rows = plant.rows(c, dc, ddc)[:n]
    sees = ca.Function("sees", [c, dc, ddc, plant.rd.p], [ca.fabs(ca.jacobian(rows, ddc[n:])),
                                                          ca.fabs(ca.jacobian(rows, dc[n:]))])
    rng = np.random.default_rng(0)
    accel, veloc = np.zeros((n, m)), np.zeros((n, m))
    for _, p in points:
        a, v = sees(*(rng.uniform(-1, 1, n + m) for _ in range(3)), p)
        accel, veloc = np.maximum(accel, np.array(a)), np.maximum(veloc, np.array(v))
    order = [2] * n
    for i in reversed(range(n)):
        for k, j in enumerate(joints):
            if j > i and accel[i, k] > 1e-12 * (1 + accel.max()):
                order[i] = max(order[i], order[j] + 2)
            elif j > i and veloc[i, k] > 1e-12 * (1 + veloc.max()):
                order[i] = max(order[i], order[j] + 1)
    return tuple(order)


def motor_jets(plant: CompletePlant, out: extended.OutputJets,
               solve_joint: Callable[[int, ca.SX], list[tuple[int, ca.SX]]]) -> tuple[list[ca.SX], ca.SX]:
    """The motor coordinates along the output jets and their first two derivatives, joint by joint
    from the last (row i of the link equations sees the motor coordinates of joints after i only):
    `solve_joint(i, row_i)` gives joint i's motor coordinates from its row Tᵀ RNEA_aug(…)_i. Also
    returns all rows at the solution."""
    n, m = plant.rd.n, len(plant.motor_joints)
    motors, q = [ca.SX.zeros(1, 1)] * m, out.jets["q"]

    def rows():
        jets = [extended.along(ca.vertcat(*motors), out.stacked, k) for k in range(3)]
        return plant.rows(*(ca.vertcat(q[k], jets[k]) for k in range(3))), jets
    for i in reversed(range(n)):
        for k, value in solve_joint(i, rows()[0][i]):
            motors[k] = value
    values, jets = rows()
    return jets, values


REDUCED_HINT = ("Set 'design_model: reduced' in the actuator section: the controller of the reduced model, "
                "with the complete model as plant_dynamics (see vsagen simulate).")


def check_budget(plant: CompletePlant, points) -> None:
    orders = tuple(o + 2 for o in flat_orders(plant, points))
    if max(orders) > MAX_FLAT_ORDER:
        raise UserError(
            f"the complete model of this robot needs the derivatives of q up to order {max(orders)} "
            f"(per joint: {', '.join(map(str, orders))}): a dynamic extension of at least "
            f"{sum(orders) - 4 * plant.rd.n} compensator states and Lie derivatives of that order, beyond what "
            f"vsagen derives (order {MAX_FLAT_ORDER} and below)",
            hint=REDUCED_HINT)


def extension(spec: ModelSpec, plant: CompletePlant, outputs: tuple[OutputBlock, ...], input_names: tuple[str, ...],
              state_blocks: tuple[str, ...]) -> Extension:
    """The dynamic extension of the complete plant, after the budget check; the gains must match the
    relative degrees it reaches (control.tracking for q, control.stiffness_tracking for k or σ)."""
    if spec.outputs:
        raise UserError("declared outputs are not supported with the complete model's coupling yet",
                        hint="Remove 'outputs' (the output is the family's own) or the coupling.")
    if plant.rd.tree is None or any(b.kind != "revolute" for b in plant.rd.tree.bodies):
        raise UserError("the complete model needs a kinematic tree of revolute joints (rotors ride on the links)")
    u = plant.u
    system = ControlAffineSystem(plant.x, u, plant.rd.p, ca.substitute(plant.rate, u, ca.DM.zeros(u.numel(), 1)),
                                 ca.jacobian(plant.rate, u), outputs, input_names, plant.rate)
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(state_blocks), sampler.parameters()) for _ in range(5)]
    check_budget(plant, points)
    ext = extend(system, points)
    for chain in ext.linearization.chains:
        if len(set(chain.degrees)) > 1:
            raise UserError(f"the complete model of this robot gives the components of {chain.name} relative degrees "
                            f"{', '.join(map(str, chain.degrees))} after the dynamic extension; one tracking law per "
                            f"output block needs one degree for all its components (not covered yet)",
                            hint=REDUCED_HINT + " Extension: " + "; ".join(ext.report[:len(ext.steps)]))
        gains = spec.gains if chain.name == "q" else spec.stiffness_gains
        section = "tracking" if chain.name == "q" else "stiffness_tracking"
        if len(gains.coefficients) != chain.relative_degree:
            raise UserError(f"the complete model gives {chain.name} relative degree {chain.relative_degree} after the "
                            f"dynamic extension: control.{section} needs {chain.relative_degree} poles (or gains) per "
                            f"joint, found {len(gains.coefficients)}", hint="; ".join(ext.report[:len(ext.steps)]))
    if not ext.linearization.full_state:
        raise UserError(f"the complete model is not fully linearizable by the extension found: "
                        f"{'; '.join(ext.report)}")
    return ext


def finish(spec: ModelSpec, plant: CompletePlant, ext: Extension, flat, x_blocks, input_name: str,
           positive: tuple[str, ...] = ()) -> BuiltModel:
    """The extended model's functions and the plant's, in a BuiltModel."""
    gains = {c.name: (spec.gains if c.name == "q" else spec.stiffness_gains).coefficients
             for c in ext.linearization.chains}
    try:
        out = extended.functions(spec, plant.rd, ext, flat, x_blocks, input_name, gains, positive)
    except extended.FlatMapBeyondDegree as exc:
        raise UserError(f"the complete model of this robot reaches relative degrees "
                        f"{', '.join(f'{c.name} {c.relative_degree}' for c in ext.linearization.chains)}, but its "
                        f"flat map (the state from the reference jets, used by psi_inv and the feedforward) does not "
                        f"cover that extension: {exc} (not covered yet for this tree)", hint=REDUCED_HINT) from None
    return BuiltModel(spec, out.layout, out.functions + plant_functions(plant), linearization=ext.report,
                      chains=tuple((c.name, c.degrees) for c in ext.linearization.chains),
                      extension=tuple(s.manifest for s in ext.steps), plant=plant_function(plant),
                      xi_inputs=tuple(j if kind == "input" and order == 0 else -1 for kind, j, order in ext.xi_meanings))


def build(spec: ModelSpec) -> BuiltModel:
    """The elastic family's complete model, y = q."""
    rd = rigid_dynamics(spec)
    n = spec.n
    plant = elastic_plant(spec, rd)
    q = plant.x[:n]
    ext = extension(spec, plant, (OutputBlock("q", q),), tuple(f"tau[{i}]" for i in range(n)),
                    ("q", "dq", "theta", "dtheta"))
    stiffness, damping = sx_vector(spec.transmission.stiffness, rd), sx_vector(spec.transmission.motor_damping, rd)

    def flat(out):
        """x and τ along the q jet: θ_i = q_i + (row_i + d_i q̇_i) / k_i from the last joint back, then
        τ = (motor rows) + K (θ − q) + D_m θ̇."""
        jet = out.jets["q"]
        (th, dth, _), rows = motor_jets(plant, out, lambda i, row: [(i, jet[0][i] + (row + rd.friction[i] * jet[1][i])
                                                                      / stiffness[i])])
        return ca.vertcat(jet[0], jet[1], th, dth), rows[n:] + stiffness * (th - jet[0]) + damping * dth

    return finish(spec, plant, ext, flat, (("q", n), ("dq", n), ("theta", n), ("dtheta", n)), "tau")


def build_vsa(spec: ModelSpec) -> BuiltModel:
    """The vsa family's complete model (stiffness_model direct, k = τ_k), y = [q; k]."""
    rd = rigid_dynamics(spec)
    n = spec.n
    plant = elastic_plant(spec, rd, stiffness_input=True)
    q, tau_k = plant.x[:n], plant.u[n:]
    names = tuple(f"tau[{i}]" for i in range(n)) + tuple(f"tau_k[{i}]" for i in range(n))
    ext = extension(spec, plant, (OutputBlock("q", q), OutputBlock("k", tau_k)), names, ("q", "dq", "theta", "dtheta"))
    damping = sx_vector(spec.variable_stiffness.motor_damping, rd)

    def flat(out):
        """x and u along the q and k jets: θ_i = q_i + (row_i + d_i q̇_i) / k_i from the last joint
        back, τ = (motor rows) + k (θ − q) + D_m θ̇, τ_k = k."""
        jet, k = out.jets["q"], out.jets["k"][0]
        (th, dth, _), rows = motor_jets(plant, out, lambda i, row: [(i, jet[0][i] + (row + rd.friction[i] * jet[1][i])
                                                                      / k[i])])
        return ca.vertcat(jet[0], jet[1], th, dth), ca.vertcat(rows[n:] + k * (th - jet[0]) + damping * dth, k)

    return finish(spec, plant, ext, flat, (("q", n), ("dq", n), ("theta", n), ("dtheta", n)), "u", ("k",))
