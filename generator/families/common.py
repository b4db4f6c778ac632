"""Pieces every family builder shares."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..background import Background
from ..dynamics import multibody as mb
from ..dynamics.rigid_dynamics import RigidDynamics
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, Verdict, verdict
from ..spec.outputs import PARAMS
from ..spec.schema import ModelSpec
from .model import GeneratedFunction, make_function


def with_p(rd: RigidDynamics, inputs: list) -> list:
    """Runtime parameters, when declared, are the last input of every function."""
    return inputs + [(PARAMS, rd.p)] if rd.p.numel() else inputs


def parameter_values(rd: RigidDynamics, sampler) -> np.ndarray:
    """Values of rd.p at a sample point of the build's checks: the runtime parameters, then for a
    loaded rd (`control.compensate_load`) a load τ̂_ext from the torque range, so the engine and the
    cross-checks see the load terms too."""
    runtime = sampler.parameters()
    return np.concatenate([runtime, sampler.value("tau_ext_hat", rd.n)]) if rd.loaded else runtime


def time_derivative(expr: ca.SX, jet: list[ca.SX]) -> ca.SX:
    """d/dt expr(j_0, …, j_k) along a jet, where d/dt j_i = j_{i+1}: uses j_0..j_{k+1}."""
    return ca.jtimes(expr, ca.vertcat(*jet[:-1]), ca.vertcat(*jet[1:]))


def link_acceleration(rd: RigidDynamics, q, dq, spring) -> tuple[ca.SX, mb.LDLFactor, ca.SX]:
    """M(q), its LDLᵀ factor and q̈ = M⁻¹ (S − N(q, q̇)) for the transmission torque S on the links."""
    mass = rd.mass_matrix(q)
    factor = mb.ldl_factor(mass)
    return mass, factor, factor.solve(spring - rd.bias(q, dq))


def link_jerk_and_snap(rd: RigidDynamics, factor: mb.LDLFactor, q, dq, ddq, spring_rate,
                       spring_acceleration) -> tuple[ca.SX, ca.SX]:
    """q^[3] and the input-free part of q^[4] from the link-torque jet (Taylor-mode Newton-Euler).

    Along any trajectory M q^(j+2) + w_j = S^(j), w_j the j-th derivative of M q̈ + N with its top
    entry q^(j+2) set to zero (`RigidDynamics.inverse_jet`), so with the same factor of M:
    q^[3] = M⁻¹ (Ṡ − w_1(q, q̇, q̈)),  α = M⁻¹ (S̈|_{u=0} − w_2(q, q̇, q̈, q^[3])).
    `spring_rate` is Ṡ, `spring_acceleration` is S̈ with the inputs set to zero.
    """
    zero = ca.SX.zeros(rd.n, 1)
    q3 = factor.solve(spring_rate - rd.inverse_jet([q, dq, ddq, zero])[1])
    alpha = factor.solve(spring_acceleration - rd.inverse_jet([q, dq, ddq, q3, zero])[2])
    return q3, alpha


CROSS_CHECK_TOLERANCE = 1e-9


def cross_check(rd: RigidDynamics, x: ca.SX, pairs: list[tuple[str, ca.SX, ca.SX | list]], points: list) -> None:
    """The family's structured (fast) forms of Ψ, α, Q against the linearize engine's generic
    Lie-derivative forms of the same system (SX, or their values at the points: `Verdict.values`), at
    the engine's sample points (x, p): relative disagreement max|a − b| / max(1, max|b|) above
    CROSS_CHECK_TOLERANCE is a build error."""
    for name, fast, generic in pairs:
        symbolic = isinstance(generic, ca.SX)
        both = ca.Function(f"{name}_cross_check", [x, rd.p],
                           [ca.densify(fast)] + ([ca.densify(generic)] if symbolic else []))
        for k, (x_value, p_value) in enumerate(points):
            values = both.call([ca.DM(x_value), ca.DM(p_value)])
            a, b = np.array(values[0], dtype=float), np.array(values[1] if symbolic else generic[k], dtype=float)
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
                continue  # a model that overflows here is refused by `samples.check_finite`, with its message
            if a.shape != b.shape:  # the engine's numeric rank decisions found other relative degrees
                raise UserError(f"the linearize stage finds another structure of this model than its family's "
                                f"({name}: {b.size} entries against {a.size}): a coupling is negligible at the "
                                "engine's rank tolerance", hint="Check the magnitudes: e.g. a spring stiffness of "
                                "1e-15 N m/rad decouples motor and link numerically.")
            error = float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(b)))) if b.size else 0.0
            if not error <= CROSS_CHECK_TOLERANCE:
                raise UserError(f"the structured {name} disagrees with the Lie-derivative form of the linearize "
                                f"stage by {error:.3g} (relative) at x = {np.round(x_value, 6).tolist()}",
                                hint="This is a vsagen bug, not a problem of the model: please report it.")


class LinearizedApart:
    """`engine.verdict(system, points)` in a forked child (`background`) while the with-block derives
    the family's own Ψ, α, Q: `verdict` after the block. The errors come in the order of one process:
    the stage's own (its UserError, then a singular Q's defect) before any of the block's, which may be
    a crash of the structured derivation on a model the stage refuses (a constant output)."""

    def __init__(self, system: ControlAffineSystem, points: list):
        self._child = Background(lambda: verdict(system, points))
        self.verdict: Verdict | None = None

    def __enter__(self) -> "LinearizedApart":
        return self

    def __exit__(self, kind, error, trace) -> bool:
        if error is not None and not isinstance(error, Exception):  # an interrupt: stop the child
            self._child.cancel()
            return False
        self.verdict = self._child.result()
        if self.verdict.defect:
            raise UserError(self.verdict.defect) from None
        return False


def kinematics(spec: ModelSpec, rd: RigidDynamics) -> list[GeneratedFunction]:
    """forward_kinematics and jacobian of the tree's frames (`frames`, default the leaf links), in the base frame."""
    q = ca.SX.sym("q", spec.n)
    frames = spec.robot.frames
    poses = mb.link_poses(rd.tree, q)
    placed = [mb.frame_pose(poses[f.link], f.xyz, f.rpy) for f in frames]
    names = ", ".join(f.name for f in frames)
    return [
        make_function("forward_kinematics", with_p(rd, [("q", q)]),
                      [("position", ca.horzcat(*[p for _, p in placed])),
                       ("rotation", ca.horzcat(*[r for r, _ in placed]))],
                      f"pose of the frames of {names} in the base frame: position (3 x frames), rotation "
                      "(3 x 3 per frame); R_i = R_parent R_joint, p_i = p_parent + R_parent p_joint"),
        make_function("jacobian", with_p(rd, [("q", q)]),
                      [("J", ca.vertcat(*[mb.frame_jacobian(rd.tree, q, f.link, poses, p)
                                          for f, (_, p) in zip(frames, placed)]))],
                      f"[v; omega] = J(q) dq of the frames of {names} (6 rows per frame), base axes at the "
                      "frame origin"),
    ]
