"""vsa family: variable joint stiffness (Palli, Melchiorri, De Luca; seed 000).

    M(q) q̈ + N(q, q̇) + Φ k = 0,   Φ = diag(q − θ),   B θ̈ + K (θ − q) + D_m θ̇ = τ,   K = diag(k),

outputs y = [q; k]. Stiffness models:
- direct, k = τ_k: the decoupling matrix [[0, −M⁻¹Φ], [0, 1]] is structurally singular; the
  dynamic extension τ̈_k = u_k adds the integrator states (k, k̇), x_e = [q; q̇; θ; θ̇; k; k̇],
  u = [τ; u_k];
- second_order, k̈ = β(q, θ) + γ(q, θ) τ_k: x_e as above, u = [τ; τ_k].

Then [q^[4]; k̈] = [α; β] + Q u with Q = [[M⁻¹ K B⁻¹, −M⁻¹ Φ Γ], [0, Γ]], Γ = 1 or diag(γ),
z = Ψ(x_e) = [q; q̇; q̈; q^[3]; k; k̇] (6n), regular iff k_i > 0 and γ_i ≠ 0.
Q⁻¹ is applied without inverting M: with w = v − [α; β],
u_k = Γ⁻¹ w_k,  τ = B K⁻¹ (M(q) w_q + Φ w_k).

As in the elastic family, q̈, q^[3] and α come from one LDLᵀ factorization of M and the
Taylor-mode Newton-Euler jet of the link torque (M q^(j+2) + w_j = S^(j), S = k (θ − q)); the
generic `linearize` stage derives the relative degrees, the report and the singular matrix
before the extension.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..dynamics.rigid_dynamics import RigidDynamics, rigid_dynamics, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock, linearize
from ..linearize.extension import Extension, extend, rename
from ..spec.expressions import to_casadi
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import compensator, complete, declared
from .common import cross_check, link_acceleration, link_jerk_and_snap, parameter_values, with_p
from .fused import fused_definitions
from .model import STIFFNESS_MIN, BuiltModel, make_function, make_functions, stack
from .observer import link_force
from .spring import motor_friction

Q_JET = ("q_d", "dq_d", "ddq_d", "q3_d", "q4_d")  # the reference jets the feedforward takes
K_JET = ("k_d", "dk_d", "ddk_d")
GAMMA_MIN = 1e-9  # |γ_i| at or below this is a singular decoupling matrix (second-order stiffness model)


def _beta_gamma(spec: ModelSpec, rd: RigidDynamics, q, theta, k, dk) -> tuple[ca.SX, ca.SX]:
    """k̈ = β + γ τ_k; the direct model after extension is β = 0, γ = 1 (k̈ = u_k)."""
    vs = spec.variable_stiffness
    if vs.stiffness_model == "direct":
        return ca.SX.zeros(spec.n, 1), ca.SX.ones(spec.n, 1)
    subs = rd.substitution | dict(zip(vs.symbols, ca.vertsplit(ca.vertcat(q, theta, k, dk))))
    beta = ca.vertcat(*[ca.SX(to_casadi(e, subs)) for e in vs.beta])
    gamma = ca.vertcat(*[ca.SX(to_casadi(e, subs)) for e in vs.gamma])
    return beta, gamma


def _extension(rd: RigidDynamics, n: int, x: ca.SX, u: ca.SX, motor_inertia, motor_loss, points,
               q_outputs: tuple[OutputBlock, ...]) -> tuple[Extension, ca.Function]:
    """The direct model before its extension, k = τ_k an input and y = [q (or `q_outputs`); τ_k] an
    output with feedthrough, run through the dynamic extension algorithm; its states and inputs renamed to
    x_e = [q; q̇; θ; θ̇; k; k̇] and [τ; u_k]. The algorithm delays τ_k twice (its rows have relative
    degree 0, then 1, with Q_R = [0, I]), so k = τ_k and k̇ = τ̇_k, and u_k = τ̈_k. Also returns the
    physical plant (x, [τ; τ_k]) before the extension."""
    q, dq, theta, dtheta = ca.vertsplit(x[:4 * n], [0, n, 2 * n, 3 * n, 4 * n])
    tau, tau_k = ca.SX.sym("tau", n), ca.SX.sym("tau_k", n)
    x0, u0 = x[:4 * n], ca.vertcat(tau, tau_k)
    spring = tau_k * (theta - q)
    ddq = link_acceleration(rd, q, dq, spring)[2]
    rate = ca.vertcat(dq, ddq, dtheta, (tau - spring - motor_loss(dtheta)) / motor_inertia)
    system = ControlAffineSystem(x0, u0, rd.p, ca.substitute(rate, u0, ca.DM.zeros(2 * n, 1)), ca.jacobian(rate, u0),
                                 q_outputs + (OutputBlock("k", tau_k),),
                                 tuple(f"tau[{i}]" for i in range(n)) + tuple(f"tau_k[{i}]" for i in range(n)), rate)
    ext = extend(system, [(point[:4 * n], p) for point, p in points])
    if ext.xi.numel() != 2 * n or [len(s.delayed) for s in ext.steps] != [n, n]:
        raise AssertionError(f"the direct VSA model must extend by two integrators on tau_k: {ext.report}")
    p = [rd.p] if rd.p.numel() else []
    return rename(ext, ca.vertcat(x0, x[4 * n:]), u), ca.Function("plant", [x0, u0] + p, [rate],
                                                                  ["x", "u"] + [PARAMS] * len(p), ["dx"])


def _linearization(spec: ModelSpec, rd: RigidDynamics, system: ControlAffineSystem, motor_inertia, motor_loss,
                   direct: bool):
    """The engine's result (the direct model: the extension algorithm's), the report and the
    sample points (x, p) it used, and the extension (None for the second-order model)."""
    n = spec.n
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(), parameter_values(rd, sampler)) for _ in range(5)]
    ext, plant = _extension(rd, n, system.x, system.u, motor_inertia, motor_loss, points,
                            system.outputs[:-1]) if direct else (None, None)
    lin = ext.linearization if direct else linearize(system, points)
    if lin.defect:
        raise UserError(lin.defect)
    report = list(ext.report if direct else lin.report)
    degrees = ", ".join(map(str, lin.degrees))
    report.append(f"relative degrees ({degrees}); full state linearization, 6n = {6 * n} = dim x_e"
                  if lin.full_state else f"relative degrees ({degrees})")
    return lin, report, points, ext, plant


def _state_of_jet(rd: RigidDynamics, jet: list, zk, zdk) -> ca.SX:
    """Ψ⁻¹: θ = q + d with d = w / k, w = M q̈ + N; θ̇ = q̇ + ḋ, ḋ = (ẇ − k̇ d) / k, from the q jet and (k, k̇)."""
    link_torque, link_torque_rate = rd.inverse_jet(list(jet))
    deflection = link_torque / zk
    return ca.vertcat(jet[0], jet[1], jet[0] + deflection, jet[1] + (link_torque_rate - zdk * deflection) / zk, zk, zdk)


def _inverse_map(rd: RigidDynamics, n: int):
    """Ψ⁻¹ of z = [q; q̇; q̈; q^[3]; k; k̇]. Returns (z, k of z, x)."""
    z = ca.SX.sym("z", 6 * n)
    zq0, zq1, zq2, zq3, zk, zdk = ca.vertsplit(z, [0, n, 2 * n, 3 * n, 4 * n, 5 * n, 6 * n])
    return z, zk, _state_of_jet(rd, [zq0, zq1, zq2, zq3], zk, zdk)


def _feedforward(spec: ModelSpec, rd: RigidDynamics, motor_inertia, motor_loss, direct: bool, jet=None,
                 k_jet=None):
    """Along the q_d jet (C⁴) and the k_d jet (C²): w_j = d^j/dt^j (k_d d), so d = w₀/k,
    ḋ = (w₁ − k̇ d)/k, d̈ = (w₂ − k̈ d − 2 k̇ ḋ)/k; θ_d = q_d + d, τ_d = B θ̈_d + w₀ + D_m θ̇_d + f(θ̇_d).
    Returns (q jet, k jet, named outputs, γ at the reference); the jets are new symbols unless given."""
    n = spec.n
    jet = jet or [ca.SX.sym(s, n) for s in Q_JET]
    k_jet = k_jet or [ca.SX.sym(s, n) for s in K_JET]
    w0, w1_d, w2_d = rd.inverse_jet(jet)
    d0 = w0 / k_jet[0]
    d1 = (w1_d - k_jet[1] * d0) / k_jet[0]
    d2 = (w2_d - k_jet[2] * d0 - 2 * k_jet[1] * d1) / k_jet[0]
    theta_d, dtheta_d, ddtheta_d = jet[0] + d0, jet[1] + d1, jet[2] + d2
    tau_d = motor_inertia * ddtheta_d + w0 + motor_loss(dtheta_d)
    beta_d, gamma_d = _beta_gamma(spec, rd, jet[0], theta_d, k_jet[0], k_jet[1])
    stiffness_input_d = k_jet[2] if direct else (k_jet[2] - beta_d) / gamma_d
    outputs = [("theta_d", theta_d), ("dtheta_d", dtheta_d), ("tau_d", tau_d),
               ("u_k_d" if direct else "tau_k_d", stiffness_input_d)]
    return jet, k_jet, outputs, gamma_d


def _regular(k_values, gamma_values, direct: bool):
    """Q is regular iff k_i > 0 and γ_i ≠ 0 (numerically: k_i > STIFFNESS_MIN, |γ_i| > GAMMA_MIN):
    guard values that must be positive."""
    guards = [("nonpositive_stiffness", k_values - STIFFNESS_MIN)]
    if not direct:
        guards.append(("singular_decoupling", ca.fabs(gamma_values) - GAMMA_MIN))
    return guards


def _layout(n: int, stiffness_input: str, direct: bool) -> tuple:
    layout = (("x", stack(("q", n), ("dq", n), ("theta", n), ("dtheta", n), ("k", n), ("dk", n))),
              ("u", stack(("tau", n), (stiffness_input, n))),
              ("y", stack(("q", n), ("k", n))),
              ("z", stack(("q", n), ("dq", n), ("ddq", n), ("q3", n), ("k", n), ("dk", n))))
    if direct:  # the compensator states (k, k̇) are kept inside x (DESIGN 8.2); w is u
        layout += (("xi", stack(("k", n), ("dk", n))), ("w", stack(("tau", n), ("u_k", n))))
    return layout


@dataclass(frozen=True)
class _Model:
    """The structured pieces of the vsa model: x, u, the q chain and the k chain (β, γ)."""

    x: ca.SX
    u: ca.SX
    q_jet: tuple  # q, q̇, q̈, q^[3] as functions of x
    alpha: ca.SX  # [α_q; β]
    decoupling: ca.SX
    linearizing: object  # v = [v_q; v_k] -> u
    gamma: ca.SX
    inertia: tuple  # (B, the motor's loss torque D_m θ̇ + f(θ̇) as a function of θ̇)


def _structured(spec: ModelSpec, rd: RigidDynamics, x: ca.SX, u: ca.SX, f_parts) -> _Model:
    """q^[3], α and Q from the link-torque jet (Taylor-mode Newton-Euler, see the elastic family):
    M q^(j+2) + w_j = S^(j), S = k (θ − q), S' = k'(θ − q) + k (θ' − q'),
    S'' = k''(θ − q) + 2 k'(θ' − q') + k (θ'' − q''), with k'' = β + γ u_k and B θ'' = τ − S − D_m θ';
    u = Q⁻¹ (v − [α; β]): u_k = Γ⁻¹ w_k, τ = B K⁻¹ (M w_q + Φ w_k)."""
    n = spec.n
    q, dq, theta, dtheta, k, dk = ca.vertsplit(x, n)
    mass, factor, ddq, ddtheta0, beta, gamma, motor_inertia, motor_loss = f_parts
    q3, alpha_q = link_jerk_and_snap(rd, factor, q, dq, ddq, dk * (theta - q) + k * (dtheta - dq),
                                     beta * (theta - q) + 2 * dk * (dtheta - dq) + k * (ddtheta0 - ddq))
    alpha = ca.vertcat(alpha_q, beta)
    decoupling = ca.vertcat(
        factor.inverse() @ ca.horzcat(ca.diag(k / motor_inertia), -ca.diag((q - theta) * gamma)),
        ca.horzcat(ca.SX.zeros(n, n), ca.diag(gamma)))

    def linearizing(v):
        w = v - alpha
        w_q, w_k = w[:n], w[n:]
        return ca.vertcat(motor_inertia * (mass @ w_q + (q - theta) * w_k) / k, w_k / gamma)
    return _Model(x, u, (q, dq, ddq, q3), alpha, decoupling, linearizing, gamma, (motor_inertia, motor_loss))


def build(spec: ModelSpec) -> BuiltModel:
    if spec.drive.design_model == "complete":
        return complete.build_vsa(spec)
    model = _reduced(spec)
    if spec.drive.coupling == "complete":
        return complete.with_plant(model, complete.elastic_plant(spec, rigid_dynamics(spec), stiffness_input=True))
    return model


def _reduced(spec: ModelSpec) -> BuiltModel:
    rd = rigid_dynamics(spec, spec.compensate_load)
    n = spec.n
    vs = spec.variable_stiffness
    direct = vs.stiffness_model == "direct"
    motor_inertia = sx_vector(vs.motor_inertia, rd)
    motor_damping = sx_vector(vs.motor_damping, rd)

    def motor_loss(dtheta):  # D_m θ̇ + f(θ̇), f the declared motor friction (or 0)
        return motor_damping * dtheta + motor_friction(vs, rd, dtheta)
    q, dq, theta, dtheta, k, dk = (ca.SX.sym(s, n) for s in ("q", "dq", "theta", "dtheta", "k", "dk"))
    tau, u_k = ca.SX.sym("tau", n), ca.SX.sym("u_k", n)
    x = ca.vertcat(q, dq, theta, dtheta, k, dk)
    spring = k * (theta - q)  # S = −Φ k, the link torque: M q̈ + N = S
    beta, gamma = _beta_gamma(spec, rd, q, theta, k, dk)
    mass, factor, ddq = link_acceleration(rd, q, dq, spring)
    ddtheta0 = (-spring - motor_loss(dtheta)) / motor_inertia  # θ̈ at τ = 0
    f = ca.vertcat(dq, ddq, dtheta, ddtheta0, dk, beta)
    g = ca.vertcat(ca.SX.zeros(3 * n, 2 * n), ca.horzcat(ca.diag(1 / motor_inertia), ca.SX.zeros(n, n)),
                   ca.SX.zeros(n, 2 * n), ca.horzcat(ca.SX.zeros(n, n), ca.diag(gamma)))
    u = ca.vertcat(tau, u_k)
    stiffness_input = "u_k" if direct else "tau_k"
    u_names = tuple(f"tau[{i}]" for i in range(n)) + tuple(f"{stiffness_input}[{i}]" for i in range(n))
    q_outputs = tuple(OutputBlock(o.name, declared.output_map((o,), rd, q)) for o in spec.outputs) or \
        (OutputBlock("q", q),)
    system = ControlAffineSystem(x, u, rd.p, f, g, q_outputs + (OutputBlock("k", k),), u_names)
    lin, report, points, ext, plant = _linearization(spec, rd, system, motor_inertia, motor_loss, direct)
    model = _structured(spec, rd, x, u, (mass, factor, ddq, ddtheta0, beta, gamma, motor_inertia, motor_loss))
    # the direct model: the engine's extended dynamics replaces the structured one (cross-checked below)
    dynamics = make_function("dynamics", with_p(rd, [("x", x), ("u", u)]),
                             [("dx", ext.system.dynamics if direct else f + g @ u)],
                             "dx = f(x) + G(x) u: M ddq + N + Phi k = 0, B ddtheta + K (theta - q) + Dm dtheta + "
                             "f(dtheta) = tau (f the declared motor friction, or 0), "
                             + ("k'' = u_k (extension)" if direct else "k'' = beta + gamma tau_k"))
    out = _declared(spec, rd, model, direct) if spec.outputs else _joint_functions(spec, rd, model, direct)
    cross_check(rd, x, [("psi", out.psi, lin.psi), ("alpha", out.alpha, lin.alpha),
                        ("decoupling", out.decoupling, lin.decoupling)]
                + ([("drift", f, ext.system.f), ("input_matrix", g, ext.system.g)] if direct else []), points)
    compensators = compensator.functions([("x", x)], x[:4 * n], ca.vertcat(k, dk), u, ext.plant_input, ext.xi_rate,
                                         "u", [(PARAMS, rd.p)] if rd.p.numel() else []) if direct else []
    layout = tuple((key, dict(out.layout).get(key, blocks)) for key, blocks in _layout(n, stiffness_input, direct))
    return BuiltModel(spec, layout, (dynamics,) + out.functions + tuple(compensators),
                      linearization=tuple(report), chains=tuple((c.name, c.degrees) for c in lin.chains),
                      extension=tuple(s.manifest for s in ext.steps) if direct else (), plant=plant,
                      link_force=link_force(rd, x, u, spring))


def _joint_functions(spec: ModelSpec, rd: RigidDynamics, model: _Model, direct: bool) -> declared.Declared:
    """The family's own outputs y = [q; k]: z = [q; q̇; q̈; q^[3]; k; k̇]."""
    n = spec.n
    q, dq, ddq, q3 = model.q_jet
    k, dk = model.x[4 * n:5 * n], model.x[5 * n:]
    motor_inertia, motor_loss = model.inertia
    psi = ca.vertcat(q, dq, ddq, q3, k, dk)
    z, zk, psi_inv = _inverse_map(rd, n)
    jet, k_jet, ff_outputs, gamma_d = _feedforward(spec, rd, motor_inertia, motor_loss, direct)
    v = ca.SX.sym("v", 2 * n)
    psi_blocks = [q, dq, ddq, q3, k, dk]
    p_q, p_k = spec.gains.coefficients, spec.stiffness_gains.coefficients
    v_q = jet[4] + sum((ca.DM(p_q[j]) * (jet[j] - psi_blocks[j]) for j in range(4)), ca.SX.zeros(n, 1))
    v_k = k_jet[2] + sum((ca.DM(p_k[j]) * (k_jet[j] - psi_blocks[4 + j]) for j in range(2)), ca.SX.zeros(n, 1))
    jet_inputs = list(zip(Q_JET, jet)) + list(zip(K_JET, k_jet))
    x, gamma = model.x, model.gamma
    alpha = ("alpha", with_p(rd, [("x", x)]), [("alpha", model.alpha)], "[q4; k''] = [alpha(x); beta(x)] + Q(x) u")
    decoupling = ("decoupling", with_p(rd, [("x", x)]), [("Q", model.decoupling)],
                  "Q(x) = [[M^-1 K B^-1, -M^-1 Phi Gamma], [0, Gamma]], Gamma = diag(gamma) (LDL^T of M)")
    functions = make_functions([
        ("psi", with_p(rd, [("x", x)]), [("z", psi)], "z = Psi(x) = [q; dq; ddq; q3; k; dk]"),
        ("psi_inv", with_p(rd, [("z", z)]), [("x", psi_inv)],
         "x = Psi^-1(z): theta = q + (M ddq + N) / k, dtheta = dq + d/dt ((M ddq + N) / k)",
         [("nonpositive_stiffness", zk - STIFFNESS_MIN)]),
        alpha, decoupling, *fused_definitions(alpha, decoupling),
        ("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [("u", model.linearizing(v))],
         "u = Q^-1 (v - [alpha; beta]): u_k = (v_k - beta) / gamma, tau = B K^-1 (M w_q + Phi w_k)",
         _regular(k, gamma, direct)),
        ("feedforward", with_p(rd, jet_inputs), ff_outputs,
         "theta_d = q_d + w / k_d, w = M(q_d) ddq_d + N; tau_d = B ddtheta_d + w + Dm dtheta_d + "
         "f(dtheta_d); "
         + ("u_k_d = ddk_d" if direct else "tau_k_d = (ddk_d - beta) / gamma"),
         _regular(k_jet[0], gamma_d, direct)),
        ("controller", with_p(rd, [("x", x)] + jet_inputs),
         [("u", model.linearizing(ca.vertcat(v_q, v_k)))],
         "u = Q^-1 (v - [alpha; beta]), v = [q4_d; ddk_d] + P (z_d - Psi(x))", _regular(k, gamma, direct)),
    ])
    layout = (("y", stack(("q", n), ("k", n))), ("z", stack(("q", n), ("dq", n), ("ddq", n), ("q3", n), ("k", n),
                                                           ("dk", n))))
    return declared.Declared(functions, layout, (), psi, model.alpha, model.decoupling)


def _declared(spec: ModelSpec, rd: RigidDynamics, model: _Model, direct: bool) -> declared.Declared:
    """Declared outputs y = h(q) beside the stiffness k (the family's second output, kept as it is)."""
    n = spec.n
    k, dk = model.x[4 * n:5 * n], model.x[5 * n:]
    zk, zdk = ca.SX.sym("z_k", n), ca.SX.sym("z_dk", n)
    k_jet = [ca.SX.sym(s, n) for s in K_JET]
    motor_inertia, motor_loss = model.inertia

    def feedforward(jet):
        _, _, outputs, gamma_d = _feedforward(spec, rd, motor_inertia, motor_loss, direct, list(jet), k_jet)
        return outputs, _regular(k_jet[0], gamma_d, direct)
    other = declared.OtherChain("k", ca.vertcat(k, dk), model.alpha[n:], model.decoupling[n:, :],
                                ca.vertcat(zk, zdk), tuple(k_jet), spec.stiffness_gains.coefficients)
    chain = declared.JointChain(model.q_jet, model.alpha[:n], model.decoupling[:n, :], model.linearizing,
                                lambda jet: _state_of_jet(rd, jet, zk, zdk), feedforward, other,
                                (("x", tuple(_regular(k, model.gamma, direct))),
                                 ("z", (("nonpositive_stiffness", zk - STIFFNESS_MIN),))))
    return declared.functions(spec, rd, model.x, chain, "u")
