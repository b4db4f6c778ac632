"""rigid family: M(q) q̈ + N(q, q̇) = τ, x = [q; q̇], u = τ.

With declared outputs y = h(q) (a point of a link, joint subsets) the family also gets the
operational-space linearization of `declared`: ÿ = α(x) + Q(x) τ with Q = H M⁻¹.
"""

from __future__ import annotations

import casadi as ca

from ..dynamics import multibody as mb
from ..dynamics.rigid_dynamics import RigidDynamics, rigid_dynamics
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock, linearize
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import declared
from .common import cross_check, parameter_values, with_p
from .declared import JointChain
from .model import BuiltModel, make_function, stack
from .observer import link_force


def build(spec: ModelSpec) -> BuiltModel:
    rd = rigid_dynamics(spec, spec.compensate_load)
    n = spec.n
    q, dq, ddq, tau = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq", "tau"))
    x = ca.vertcat(q, dq)
    q_d, dq_d, ddq_d = (ca.SX.sym(name, n) for name in ("q_d", "dq_d", "ddq_d"))
    kp, kv = ca.DM(spec.gains.kp), ca.DM(spec.gains.kv)
    tau_id = rd.inverse(q, dq, ddq)
    reference_acc = ddq_d + kv * (dq_d - dq) + kp * (q_d - q)
    functions = [
        make_function("dynamics", with_p(rd, [("x", x), ("u", tau)]),
                      [("dx", ca.vertcat(dq, rd.forward(q, dq, tau)))],
                      "dx = [dq; M(q)^-1 (tau - N(q, dq))], x = [q; dq], u = tau"),
        make_function("mass_matrix", with_p(rd, [("q", q)]), [("M", rd.mass_matrix(q))],
                      "M(q), joint-space inertia (CRBA), symmetric positive definite"),
        make_function("bias", with_p(rd, [("q", q), ("dq", dq)]), [("N", rd.bias(q, dq))],
                      "N(q, dq) = C(q, dq) dq + D dq + g(q)"),
        make_function("gravity", with_p(rd, [("q", q)]), [("g", rd.gravity(q))], "g(q) = N(q, 0)"),
        make_function("coriolis", with_p(rd, [("q", q), ("dq", dq)]), [("C", rd.coriolis(q, dq))],
                      "C(q, dq) = (dM/dt + J - J^T) / 2, J = d(M dq)/dq (Christoffel); dM/dt - 2C is skew"),
        make_function("inverse_dynamics", with_p(rd, [("q", q), ("dq", dq), ("ddq", ddq)]), [("tau", tau_id)],
                      "tau = M(q) ddq + N(q, dq) (recursive Newton-Euler)"),
        make_function("forward_dynamics", with_p(rd, [("q", q), ("dq", dq), ("tau", tau)]),
                      [("ddq", rd.forward(q, dq, tau))],
                      "ddq = M(q)^-1 (tau - N(q, dq)) (articulated-body algorithm / LDL^T, no inverse)"),
        make_function("computed_torque",
                      with_p(rd, [("q", q), ("dq", dq), ("q_d", q_d), ("dq_d", dq_d), ("ddq_d", ddq_d)]),
                      [("tau", rd.inverse(q, dq, reference_acc))],
                      "tau = M(q) (ddq_d + Kv (dq_d - dq) + Kp (q_d - q)) + N(q, dq)"),
    ]
    layout = (("x", stack(("q", n), ("dq", n))), ("u", stack(("tau", n))))
    if spec.outputs:
        out, report = _declared(spec, rd, q, dq, tau)
        return BuiltModel(spec, layout + out.layout, tuple(functions) + out.functions, (),
                          linearization=report, chains=out.chains, link_force=link_force(rd, x, tau, tau))
    # computed torque linearizes y = q with relative degree 2: z = x = [q; dq], q̈ = M⁻¹(τ − N)
    return BuiltModel(spec, layout + (("y", stack(("q", n))),), tuple(functions), (),
                      chains=(("q", (2,) * n),), link_force=link_force(rd, x, tau, tau))


def _declared(spec: ModelSpec, rd: RigidDynamics, q, dq, tau):
    """Declared outputs y = h(q) (operational space): the q chain has relative degree 2 with
    q̈ = α_q + Q_q τ, α_q = −M⁻¹ N, Q_q = M⁻¹, and τ = M v_q + N gives q̈ = v_q (inverse dynamics);
    `declared` adds Ψ, α, Q and the maps back; the linearize stage's Lie derivatives cross-check them."""
    x = ca.vertcat(q, dq)
    alpha_q = rd.forward(q, dq, ca.SX.zeros(spec.n, 1))
    inverse_mass = mb.ldl_factor(rd.mass_matrix(q)).inverse()
    chain = JointChain((q, dq), alpha_q, inverse_mass, lambda v: rd.inverse(q, dq, v),
                       lambda jet: ca.vertcat(jet[0], jet[1]),
                       lambda jet: ([("tau_d", rd.inverse(jet[0], jet[1], jet[2]))], []))
    out = declared.functions(spec, rd, x, chain, "tau")
    outputs = tuple(OutputBlock(o.name, declared.output_map((o,), rd, q)) for o in spec.outputs)
    system = ControlAffineSystem(x, tau, rd.p, ca.vertcat(dq, alpha_q), ca.vertcat(ca.SX.zeros(spec.n, spec.n),
                                                                                   inverse_mass),
                                 outputs, tuple(f"tau[{i}]" for i in range(spec.n)))
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(), parameter_values(rd, sampler)) for _ in range(5)]
    lin = linearize(system, points)
    if lin.defect:
        raise UserError(lin.defect)
    cross_check(rd, x, [("psi", out.psi, lin.psi), ("alpha", out.alpha, lin.alpha),
                        ("decoupling", out.decoupling, lin.decoupling)], points)
    return out, lin.report
