"""The functions of a model linearized by dynamic feedback (DESIGN 8.2), from its extension.

The extended state x_e = [x; ξ] (the compensator states ξ are the last blocks of x, as in the
vsa direct model) follows ẋ_e = f_e + G_e w, and y^(r) = α(x_e) + Q(x_e) w with Q regular; y stacks the output
blocks (q, and k or σ), each of one relative degree r_b. Ψ, α and Q are the linearize stage's Lie derivatives; w = Q⁻¹ (v − α) uses the Gram
solver of `declared` (Q⁻¹ b = Qᵀ (Q Qᵀ)⁻¹ b, SINGULAR_DECOUPLING by its least relative pivot).

Ψ⁻¹ and the feedforward use flatness: the family gives its state and input along the output
jets, x(s_0, …) and u(s_0, …) (`flat`, one jet per block), and the extension says what each compensator state
and each new input stands for (`Extension.xi_meanings`, `input_meanings`): a derivative
d^m/dt^m u_j of a plant input, taken along the jet (d/dt Σ_i ∂·/∂s_i s_{i+1}), or an output
derivative y_i^(r) = s_r[i]. Full state linearization makes x_e a function of s_0 … s_{r_b−1}
of each block alone, which is checked here; the feedforward also gives w_d from s_{r_b}.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.rigid_dynamics import RigidDynamics
from ..errors import UserError
from ..linearize.extension import Extension
from ..spec.outputs import PARAMS, jet_names
from . import compensator
from .common import time_derivative, with_p
from .declared import Declared, gram_solver, guards
from .model import STIFFNESS_MIN, make_function, stack


def along(expr: ca.SX, jet: list[ca.SX], times: int) -> ca.SX:
    """d^times/dt^times expr(s_0, …) along the jet, d/dt s_i = s_{i+1}."""
    for _ in range(times):
        if ca.depends_on(expr, jet[-1]):
            raise AssertionError("the jet is too short for this derivative (a vsagen bug)")
        expr = time_derivative(expr, jet)
    return expr


def _meaning(meaning: tuple[str, int, int], u: ca.SX, jet: list[ca.SX]) -> ca.SX:
    kind, index, order = meaning
    return along(u[index], jet, order) if kind == "input" else jet[order][index]


@dataclass(frozen=True)
class OutputJets:
    """Symbols of the output jets along which `flat` is taken: per output block (name, size, relative
    degree r) s_0 … s_{L−1} (L = max r + 3), and the stacked jet over all blocks, order by order."""

    blocks: tuple[tuple[str, int, int], ...]
    jets: dict[str, list[ca.SX]]

    @staticmethod
    def of(chains) -> OutputJets:
        blocks = tuple((c.name, c.size, c.relative_degree) for c in chains)
        length = max(r for _, _, r in blocks) + 3
        return OutputJets(blocks, {name: [ca.SX.sym(f"{name}_s{j}", size) for j in range(length)]
                                   for name, size, _ in blocks})

    @property
    def stacked(self) -> list[ca.SX]:
        length = len(next(iter(self.jets.values())))
        return [ca.vertcat(*[self.jets[name][j] for name, _, _ in self.blocks]) for j in range(length)]

    def known(self) -> list[ca.SX]:
        """The entries a full-state linearization may use: s_0 … s_{r−1} of every block."""
        return [self.jets[name][j] for name, _, r in self.blocks for j in range(r)]

    def top(self) -> list[ca.SX]:
        return [self.jets[name][j] for name, _, r in self.blocks for j in range(r, len(self.jets[name]))]


class FlatMapBeyondDegree(ValueError):
    """The family's x(s_0, …) reads a jet of order r_b or more: its Ψ⁻¹ and feedforward formulas do not
    cover the extension found (the caller says what to do instead)."""


def functions(spec, rd: RigidDynamics, ext: Extension, flat: Callable[[OutputJets], tuple[ca.SX, ca.SX]],
              x_blocks: tuple[tuple[str, int], ...], input_name: str, gains: dict[str, tuple],
              positive: tuple[str, ...] = ()) -> Declared:
    """dynamics, psi, psi_inv, alpha, decoupling, linearizing_control, feedforward, controller,
    compensator (and compensator_step) of an extended model; output blocks (q, and k or sigma) of
    relative degrees r_b, tracked with v_b = y_b,d^(r_b) + Σ_j P_b,j (y_b,d^(j) − y_b^(j)), P = gains[b].
    The outputs named in `positive` (a stiffness the flat map divides by) must exceed STIFFNESS_MIN
    in Ψ⁻¹ and the feedforward (status nonpositive_stiffness)."""
    lin, system = ext.linearization, ext.system
    x, w = system.x, system.u
    solve, least = gram_solver(lin.decoupling)
    out = OutputJets.of(lin.chains)
    stacked = out.stacked
    x_of_jet, u_of_jet = flat(out)
    xi_of_jet = ca.vertcat(*[_meaning(m, u_of_jet, stacked) for m in ext.xi_meanings])
    state = ca.vertcat(x_of_jet, xi_of_jet)
    if ca.depends_on(state, ca.vertcat(*out.top())):
        raise FlatMapBeyondDegree("the family's flat map gives the extended state from output derivatives of order "
                                  "r or more, not from s_0 ... s_(r-1) alone")
    w_of_jet = ca.vertcat(*[_meaning(m, u_of_jet, stacked) for m in ext.input_meanings])

    known = out.known()
    z = ca.SX.sym("z", sum(e.numel() for e in known))
    z_parts = ca.vertsplit(z, list(np.cumsum([0] + [e.numel() for e in known])))
    psi_inv = ca.substitute([state], known, z_parts)[0]
    stiff = [("nonpositive_stiffness", ca.substitute([out.jets[name][0]], known, z_parts)[0] - STIFFNESS_MIN)
             for name in positive]
    reference, jet_inputs, v_track, z_blocks = {}, [], [], []
    orders = ca.vertsplit(lin.psi, list(np.cumsum([0] + [e.numel() for e in known])))
    offset = 0
    for name, size, r in out.blocks:
        names = jet_names(name, r)
        reference[name] = [ca.SX.sym(jet, size) for jet in names]
        jet_inputs += list(zip(names, reference[name]))
        mine, offset = orders[offset:offset + r], offset + r
        v_track.append(reference[name][r] + sum((ca.DM(gains[name][j]) * (reference[name][j] - mine[j])
                                                 for j in range(r)), ca.SX.zeros(size, 1)))
        z_blocks += [(jet[:-2], size) for jet in names[:r]]
    v_track = ca.vertcat(*v_track)
    v = ca.SX.sym("v", w.numel())

    def at_reference(expr):
        return ca.substitute([expr], [out.jets[name][j] for name, _, r in out.blocks for j in range(r + 1)],
                             [reference[name][j] for name, _, r in out.blocks for j in range(r + 1)])[0]
    outputs = ", ".join(f"{name}^({r})" for name, _, r in out.blocks)
    named = [(f"{b.name}_d", at_reference(x_of_jet[b.offset:b.offset + b.size])) for b in stack(*x_blocks)[2:]]
    made = [
        make_function("dynamics", with_p(rd, [("x", x), ("w", w)]), [("dx", system.dynamics)],
                      "dx_e = f_e(x_e) + G_e(x_e) w: the plant with u from the compensator, and the compensator"),
        make_function("psi", with_p(rd, [("x", x)]), [("z", lin.psi)],
                      "z = Psi(x_e): each output and its derivatives below its relative degree"),
        make_function("psi_inv", with_p(rd, [("z", z)]), [("x", psi_inv)],
                      "x_e = Psi^-1(z): the plant state and the compensator states along the output jets (flatness)",
                      stiff),
        make_function("alpha", with_p(rd, [("x", x)]), [("alpha", lin.alpha)], f"[{outputs}] = alpha(x_e) + Q(x_e) w"),
        make_function("decoupling", with_p(rd, [("x", x)]), [("Q", lin.decoupling)],
                      "Q(x_e): Lie derivatives along the extended flow"),
        make_function("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [("w", solve(v - lin.alpha))],
                      f"w = Q^-1 (v - alpha): then [{outputs}] = v", guards(least)),
        make_function("feedforward", with_p(rd, jet_inputs),
                      named + [("xi_d", at_reference(xi_of_jet)), ("w_d", at_reference(w_of_jet)),
                               (f"{input_name}_d", at_reference(u_of_jet))],
                      "the plant state, compensator states and inputs along the reference jets (flatness)",
                      [("nonpositive_stiffness", reference[name][0] - STIFFNESS_MIN) for name in positive]),
        make_function("controller", with_p(rd, [("x", x)] + jet_inputs), [("w", solve(v_track - lin.alpha))],
                      "w = Q^-1 (v - alpha), v = y_d^(r) + sum_j P_j (y_d^(j) - y^(j)) per output", guards(least)),
    ] + compensator.functions([("x", x)], ext.original.x, ext.xi, w, ext.plant_input, ext.xi_rate, input_name,
                              [(PARAMS, rd.p)] if rd.p.numel() else [])
    layout = (("x", stack(*x_blocks, ("xi", ext.xi.numel()))), ("u", stack(("w", w.numel()))),
              ("y", stack(*[(name, size) for name, size, _ in out.blocks])), ("z", stack(*z_blocks)),
              ("xi", stack(("xi", ext.xi.numel()))), ("w", stack(("w", w.numel()))))
    _round_trip(made[1].function, made[2].function, ext.points)
    return Declared(tuple(made), layout, (), lin.psi, lin.alpha, lin.decoupling)


ROUND_TRIP_TOLERANCE = 1e-9


def _round_trip(psi: ca.Function, psi_inv: ca.Function, points) -> None:
    """The flatness map inverts the engine's Ψ at its sample points, Ψ⁻¹(Ψ(x_e)) = x_e (relative to
    max(1, |x_e|)); anything else is a vsagen bug, refused at build time."""
    for x, p in points:
        args = [p] if len(p) else []
        back = np.array(psi_inv(np.array(psi(x, *args)).ravel(), *args)).ravel()
        error = float(np.max(np.abs(back - x))) / max(1.0, float(np.max(np.abs(x))))
        if not error <= ROUND_TRIP_TOLERANCE:
            raise UserError(f"Psi^-1 from flatness does not invert the Lie-derivative Psi ({error:.3g} relative at "
                            f"x = {np.round(x, 6).tolist()})", hint="This is a vsagen bug: please report it.")

