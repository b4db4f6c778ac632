"""Declared outputs y = h(q) (joint subsets, task-space points) on a family's structured q chain.

A family whose links follow q^(r) = α_q(x) + Q_q(x) u, with z_q = [q; q̇; …; q^(r−1)] given as
functions of x (`JointChain`), gets the same relative degree r for any y = h(q) with a regular
H = ∂h/∂q. Along any trajectory, by the chain rule on the q jet s_j = q^(j),

    y^(j) = Y_j(s_0, …, s_j),  Y_{j+1} = Σ_i ∂Y_j/∂s_i s_{i+1},   Y_r = T_r(s_0, …, s_{r−1}) + H(s_0) s_r,

so (one forward-mode sweep per order, no Lie derivative through the dynamics)

    Ψ_y = [Y_0; …; Y_{r−1}](z_q(x)),  α_y = T_r + H α_q,  Q_y = H Q_q,
    u = Q_y⁻¹ (v − α_y) = (the family's q-linearizing control)(H⁻¹ (v − T_r)).

Inverse maps go through the q jet: q from h(q) = y_0 by Newton's method from a guess q_guess
(NEWTON_STEPS unrolled steps, status NOT_CONVERGED when the residual stays above its tolerance),
then s_j = H⁻¹ (Y_j − T_j) order by order. H⁻¹ b = Hᵀ (H Hᵀ)⁻¹ b with one unpivoted LDLᵀ of the
positive definite H Hᵀ; its pivots d_i / (H Hᵀ)_ii are the squared sines of the angles between
each row of H and the rows before it, and the decoupling is SINGULAR_DECOUPLING when the least
of them is below SINE2_MIN (the task Jacobian loses rank: a kinematic singularity).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..dynamics import multibody as mb
from ..dynamics.rigid_dynamics import RigidDynamics, sx_vector
from ..spec.outputs import FrameOutput, JointOutput, Output, jet_names
from ..spec.schema import ModelSpec
from .common import time_derivative, with_p
from .fused import fused_definitions
from .model import Block, make_functions, stack

NEWTON_STEPS = 12
NEWTON_TOLERANCE = {"double": 1e-9, "float": 1e-4}  # |h(q) − y_0| relative to 1 + |y_0|
SINE2_MIN = {"double": 1e-10, "float": 1e-6}


@dataclass(frozen=True)
class OtherChain:
    """A family output kept beside the declared ones (the vsa stiffness k, relative degree 2): its
    rows of Ψ, α and Q, the symbols of its part of Ψ⁻¹'s input z and of its reference jet."""

    name: str
    psi: ca.SX  # its orders stacked, e.g. [k; k̇]
    alpha: ca.SX
    decoupling: ca.SX
    z: ca.SX
    jet: tuple[ca.SX, ...]  # k_d, dk_d, ddk_d
    gains: tuple[tuple[float, ...], ...]

    @property
    def degree(self) -> int:
        return len(self.jet) - 1


@dataclass(frozen=True)
class JointChain:
    """A family's q chain: z_q(x) = [q, q̇, …, q^(r−1)], q^(r) = α_q + Q_q u, and the maps back.

    `control(v)`: the u with q^(r) = v_q (and the other chain's top derivative = v_other, v stacked);
    `state(jet)`: x from [q, …, q^(r−1)] (and the other chain's z symbols);
    `feedforward(jet)`: the family's named feedforward outputs from [q_d, …, q_d^(r)] (and the other
    chain's reference jet) and their domain conditions. `guards`: the family's domain conditions of
    the other functions, by the arguments they use: "x" (functions of the state), "z" (Ψ⁻¹)."""

    jet: tuple[ca.SX, ...]
    alpha: ca.SX
    decoupling: ca.SX
    control: Callable[[ca.SX], ca.SX]
    state: Callable[[list[ca.SX]], ca.SX]
    feedforward: Callable[[list[ca.SX]], tuple[list[tuple[str, ca.SX]], list]]
    other: OtherChain | None = None
    guards: tuple[tuple[str, tuple], ...] = ()
    state_guards: Callable[[list[ca.SX]], list] | None = None  # `state`'s own domain conditions, on its jet

    def guard(self, kind: str) -> list:
        return list(dict(self.guards).get(kind, ()))

    @property
    def degree(self) -> int:
        return len(self.jet)


def output_map(outputs: tuple[Output, ...], rd: RigidDynamics, q: ca.SX) -> ca.SX:
    """h(q): the declared blocks stacked in order."""
    parts = []
    poses = mb.link_poses(rd.tree, q) if any(isinstance(o, FrameOutput) for o in outputs) else None
    for o in outputs:
        if isinstance(o, JointOutput):
            parts.append(ca.vertcat(*[q[j] for j in o.joints]))
        else:
            rotation, position = poses[o.link]
            point = position + rotation @ sx_vector(o.point, rd)
            parts.append(ca.vertcat(*[point[a] for a in o.axes]))
    return ca.vertcat(*parts)


@dataclass(frozen=True)
class OutputJets:
    """Y_j(s_0..s_j) for j < r and T_r, as functions of the q-jet symbols s; H = ∂h/∂q."""

    s: tuple[ca.SX, ...]
    orders: tuple[ca.SX, ...]  # Y_0 … Y_r
    rests: tuple[ca.SX, ...]  # T_j = Y_j at s_j = 0, j = 1 … r
    h_jacobian: ca.SX

    @classmethod
    def of(cls, h: Callable[[ca.SX], ca.SX], n: int, degree: int) -> OutputJets:
        s = tuple(ca.SX.sym(f"s{j}", n) for j in range(degree + 1))
        orders = [h(s[0])]
        for j in range(degree):
            orders.append(time_derivative(orders[-1], list(s[:j + 2])))
        zero = ca.DM.zeros(n, 1)
        rests = tuple(ca.substitute(orders[j], s[j], zero) for j in range(1, degree + 1))
        return cls(s, tuple(orders), rests, ca.jacobian(orders[0], s[0]))

    def at(self, expr: ca.SX, jet: list[ca.SX]) -> ca.SX:
        """expr with s_j = jet[j] (the jet may be shorter than s when expr does not use the rest)."""
        return ca.substitute([expr], list(self.s[:len(jet)]), list(jet))[0]


def gram_solver(h_jacobian: ca.SX):
    """b -> H⁻¹ b = Hᵀ (H Hᵀ)⁻¹ b, and the least relative pivot of H Hᵀ = L D Lᵀ."""
    gram = h_jacobian @ h_jacobian.T
    factor = mb.ldl_factor(gram)
    least = ca.mmin(ca.vertcat(*[factor.diag[i] / gram[i, i] for i in range(gram.shape[0])]))
    return (lambda b: h_jacobian.T @ factor.solve(b)), least


def inverse_jet(jets: OutputJets, y: list[ca.SX], q_guess: ca.SX, orders: int) -> tuple[list[ca.SX], ca.SX, ca.SX]:
    """[s_0, …, s_{orders−1}] from [y_0, …]: Newton for h(s_0) = y_0 from q_guess, then
    s_j = H⁻¹ (y_j − T_j). Returns the jet, the residual |h(s_0) − y_0|∞ / (1 + |y_0|∞) and the least pivot."""
    q = q_guess
    for _ in range(NEWTON_STEPS):
        solve, _ = gram_solver(jets.at(jets.h_jacobian, [q]))
        q = q + solve(y[0] - jets.at(jets.orders[0], [q]))
    solve, least = gram_solver(jets.at(jets.h_jacobian, [q]))
    residual = ca.mmax(ca.fabs(jets.at(jets.orders[0], [q]) - y[0])) / (1 + ca.mmax(ca.fabs(y[0])))
    jet = [q]
    for j in range(1, orders):
        jet.append(solve(y[j] - jets.at(jets.rests[j - 1], jet)))
    return jet, residual, least


def z_layout(outputs: tuple[Output, ...], degree: int,
             other: OtherChain | None = None) -> tuple[tuple[str, tuple[Block, ...]], ...]:
    """The y and z layouts: z stacks, block by block, each block's orders 0 … r − 1 (the family's
    other chain last)."""
    size = other.jet[0].numel() if other else 0
    extra = [(other.name, size)] if other else []
    y = stack(*[(o.name, o.size) for o in outputs], *extra)
    z = stack(*[(name[:-2], o.size) for o in outputs for name in jet_names(o.name, degree)[:degree]],
              *([(name[:-2], size) for name in jet_names(other.name, other.degree)[:other.degree]] if other else []))
    return (("y", y), ("z", z))


def per_block(outputs: tuple[Output, ...], orders: list[ca.SX]) -> ca.SX:
    """Ψ's order: block after block, each block's rows of Y_0, then of Y_1, …"""
    parts, offset = [], 0
    for o in outputs:
        parts += [order[offset:offset + o.size] for order in orders]
        offset += o.size
    return ca.vertcat(*parts)


def from_blocks(outputs: tuple[Output, ...], z: ca.SX, degree: int) -> list[ca.SX]:
    """The inverse of `per_block`: [y_0, …, y_{r−1}] (each the full y) from z."""
    orders, offset = [[] for _ in range(degree)], 0
    for o in outputs:
        for j in range(degree):
            orders[j].append(z[offset:offset + o.size])
            offset += o.size
    return [ca.vertcat(*parts) for parts in orders]


def guards(least: ca.SX, residual: ca.SX | None = None) -> list:
    guards = [("singular_decoupling", {p: least - SINE2_MIN[p] for p in SINE2_MIN})]
    if residual is not None:
        guards.insert(0, ("not_converged", {p: NEWTON_TOLERANCE[p] - residual for p in NEWTON_TOLERANCE}))
    return guards


@dataclass(frozen=True)
class Declared:
    """The functions of a declared-output model and what names its data."""

    functions: tuple
    layout: tuple
    chains: tuple
    psi: ca.SX
    alpha: ca.SX
    decoupling: ca.SX


def functions(spec: ModelSpec, rd: RigidDynamics, x: ca.SX, chain: JointChain, input_name: str) -> Declared:
    """psi, psi_inv, alpha, decoupling, linearizing_control, feedforward and controller for y = h(q)
    (and the family's other output chain, kept as it is)."""
    n, r, outputs, other = spec.n, chain.degree, spec.outputs, chain.other
    jets = OutputJets.of(lambda q: output_map(outputs, rd, q), n, r)
    on_x = list(chain.jet)
    h_jacobian = jets.at(jets.h_jacobian, on_x[:1])
    solve, least = gram_solver(h_jacobian)
    orders = [jets.at(jets.orders[j], on_x[:j + 1]) for j in range(r)]
    rest = jets.at(jets.rests[r - 1], on_x)
    empty = ca.SX(0, 1)
    psi = ca.vertcat(per_block(outputs, orders), other.psi if other else empty)
    alpha = ca.vertcat(rest + h_jacobian @ chain.alpha, other.alpha if other else empty)
    decoupling = h_jacobian @ chain.decoupling
    if other:
        decoupling = ca.vertcat(decoupling, other.decoupling)

    def linearizing(v):
        return chain.control(ca.vertcat(solve(v[:n] - rest), v[n:]))

    z_y, q_guess = ca.SX.sym("z", n * r), ca.SX.sym("q_guess", n)
    z = ca.vertcat(z_y, other.z) if other else z_y
    jet_z, residual_z, least_z = inverse_jet(jets, from_blocks(outputs, z_y, r), q_guess, r)
    names = [name for o in outputs for name in jet_names(o.name, r)]
    reference = {name: ca.SX.sym(name, o.size) for o in outputs for name in jet_names(o.name, r)}
    y_d = [ca.vertcat(*[reference[jet_names(o.name, r)[j]] for o in outputs]) for j in range(r + 1)]
    jet_d, residual_d, least_d = inverse_jet(jets, y_d, q_guess, r + 1)
    coefficients = spec.gains.coefficients
    v = ca.SX.sym("v", n + (other.jet[0].numel() if other else 0))
    v_track = y_d[r] + sum((ca.DM(coefficients[j]) * (y_d[j] - orders[j]) for j in range(r)), ca.SX.zeros(n, 1))
    jet_inputs = [(name, reference[name]) for name in names]
    if other:
        others = ca.vertsplit(other.psi, other.psi.numel() // other.degree)
        v_track = ca.vertcat(v_track, other.jet[-1] + sum((ca.DM(other.gains[j]) * (other.jet[j] - others[j])
                                                            for j in range(other.degree)), ca.SX.zeros(others[0].shape)))
        jet_inputs += [(name, symbol) for name, symbol in zip(jet_names(other.name, other.degree), other.jet)]
    ff_outputs, ff_guards = chain.feedforward(jet_d)
    labels = ", ".join(f"{o.name} ({o.size})" for o in outputs) + (f"; {other.name} as the family's" if other else "")
    alpha_definition = ("alpha", with_p(rd, [("x", x)]), [("alpha", alpha)],
                        f"y^({r}) = alpha(x) + Q(x) {input_name}: alpha = T_{r} + H alpha_q")
    decoupling_definition = ("decoupling", with_p(rd, [("x", x)]), [("Q", decoupling)], "Q(x) = H(q) Q_q(x), H = dh/dq")
    made = make_functions([
        ("psi", with_p(rd, [("x", x)]), [("z", psi)],
         f"z = Psi(x) = [y; dy; ...; y^({r - 1})] per output block, y = h(q) = [{labels}]"),
        ("psi_inv", with_p(rd, [("z", z), ("q_guess", q_guess)]), [("x", chain.state(jet_z))],
         f"x = Psi^-1(z): q from h(q) = y by {NEWTON_STEPS} Newton steps from q_guess, "
         "q^(j) = H^-1 (y^(j) - T_j), then the family's state of the q jet",
         guards(least_z, residual_z) + chain.guard("z")
         + (chain.state_guards(jet_z) if chain.state_guards else [])),
        alpha_definition, decoupling_definition, *fused_definitions(alpha_definition, decoupling_definition),
        ("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [(input_name, linearizing(v))],
         f"{input_name} = Q^-1 (v - alpha) = (q-linearizing control)(H^-1 (v - T_{r}))",
         guards(least) + chain.guard("x")),
        ("feedforward", with_p(rd, jet_inputs + [("q_guess", q_guess)]),
         [("q_d", jet_d[0]), ("dq_d", jet_d[1])] + ff_outputs,
         "the q_d jet from the y_d jet (Newton from q_guess, then q_d^(j) = H^-1 (y_d^(j) - T_j)), "
         "then the family's feedforward", guards(least_d, residual_d) + ff_guards),
        ("controller", with_p(rd, [("x", x)] + jet_inputs), [(input_name, linearizing(v_track))],
         f"{input_name} = Q^-1 (v - alpha), v = y_d^({r}) + sum_j P_j (y_d^(j) - y^(j))",
         guards(least) + chain.guard("x")),
    ])
    chains = tuple((o.name, (r,) * o.size) for o in outputs)
    return Declared(tuple(made), z_layout(outputs, r, other), chains, psi, alpha, decoupling)
