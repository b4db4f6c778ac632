"""elastic family: Spong's flexible-joint model with constant stiffness.

    M(q) q̈ + N(q, q̇) + K (q − θ) = 0,     B θ̈ + K (θ − q) + D_m θ̇ = τ,

(K (θ − q) is the spring torque τ_s(θ − q) of a declared nonlinear spring, `families.spring`, with
K = τ_s'(φ) in Q and the jets below; a declared motor friction f(θ̇) joins D_m θ̇ in θ̈ and τ_d.)

x = [q; q̇; θ; θ̇] (4n), u = τ, y = q with relative degree 4 per joint (full state linearizable):
z = Ψ(x) = [q; q̇; q̈; q^[3]],  q^[4] = α(x) + Q(x) τ,  Q = M⁻¹ K B⁻¹.

Structure used for lean code (the generic `linearize` stage still derives the relative
degrees and the report). Along any trajectory the link torque τ_L(t) = M(q) q̈ + N(q, q̇)
equals the spring torque K(θ − q), so its time derivatives match:

    τ_L^(k) = K (θ^(k) − q^(k)),    τ_L^(k) = M(q) q^(k+2) + w_k(q, …, q^(k+1)),

where w_k = τ_L^(k) with the top jet entry q^(k+2) set to zero, from one Taylor-mode
Newton-Euler pass (`RigidDynamics.inverse_jet`, `generator/taylor.py`). With one LDLᵀ
factorization of M(q) (CRBA) every solve below costs O(n²):

    q̈      = M⁻¹ (K(θ − q) − N(q, q̇)),
    q^[3]  = M⁻¹ (K(θ̇ − q̇) − w_1(q, q̇, q̈)),
    q^[4]  = M⁻¹ (K(θ̈ − q̈) − w_2(q, q̇, q̈, q^[3])),   B θ̈ = τ − K(θ − q) − D_m θ̇,

hence α = M⁻¹ (K(θ̈_0 − q̈) − w_2) with θ̈_0 = −B⁻¹(K(θ − q) + D_m θ̇), and Q = M⁻¹ K B⁻¹.
ψ, α and Q share q̈, q^[3] and the factorization; `controller` is `linearizing_control` at
the tracking v. Nothing is differentiated through the articulated-body recursion or the
factorization, which is what nested first-order Lie derivatives of q̈(x) would do.
"""

from __future__ import annotations

import casadi as ca

from ..dynamics.rigid_dynamics import rigid_dynamics, sx_vector
from ..linearize.engine import ControlAffineSystem, OutputBlock
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import complete, declared, viscoelastic
from .common import (LinearizedApart, cross_check, link_acceleration, link_jerk_and_snap, parameter_values,
                     with_p)
from .declared import JointChain
from .fused import fused_definitions
from .model import BuiltModel, make_function, make_functions, stack
from .observer import link_force
from .spring import Spring, motor_friction


def build(spec: ModelSpec) -> BuiltModel:
    if spec.drive.design_model == "complete":
        return complete.build(spec)
    if spec.transmission.spring_damping:
        return viscoelastic.build(spec)
    rd = rigid_dynamics(spec, spec.compensate_load)
    n = spec.n
    springs = Spring(spec.transmission, rd)
    motor_inertia = sx_vector(spec.transmission.motor_inertia, rd)
    motor_damping = sx_vector(spec.transmission.motor_damping, rd)
    q, dq, theta, dtheta, tau = (ca.SX.sym(name, n) for name in ("q", "dq", "theta", "dtheta", "tau"))
    x = ca.vertcat(q, dq, theta, dtheta)
    stiffness = springs.slope(theta - q)  # K(φ): constant for the linear spring
    spring = springs.torque(theta - q)
    mass, factor, ddq = link_acceleration(rd, q, dq, spring)
    friction = motor_friction(spec.transmission, rd, dtheta)
    ddtheta0 = (-spring - motor_damping * dtheta - friction) / motor_inertia  # θ̈ at τ = 0
    f = ca.vertcat(dq, ddq, dtheta, ddtheta0)
    g = ca.vertcat(ca.SX.zeros(3 * n, n), ca.diag(1 / motor_inertia))
    outputs = tuple(OutputBlock(o.name, declared.output_map((o,), rd, q)) for o in spec.outputs) or (OutputBlock("q", q),)
    system = ControlAffineSystem(x, tau, rd.p, f, g, outputs, tuple(f"tau[{i}]" for i in range(n)))
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(("q", "dq", "theta", "dtheta")), parameter_values(rd, sampler)) for _ in range(5)]

    # Ψ⁻¹: θ = q + τ_s⁻¹(M q̈ + N),  θ̇ = q̇ + K(φ)⁻¹ d/dt (M q̈ + N)
    def state_of_jet(jet):
        link_torque, link_torque_rate = rd.inverse_jet(list(jet))
        phi = springs.inverse(link_torque)[0]
        return ca.vertcat(jet[0], jet[1], jet[0] + phi, jet[1] + link_torque_rate / springs.slope(phi))

    def state_guards(jet):
        phi, residual = springs.inverse(rd.inverse_jet(list(jet[:3]))[0])
        return springs.guards(phi, residual)

    # feedforward along the q_d jet: w = M q̈_d + N, φ_d = τ_s⁻¹(w), φ̇_d = ẇ/K, φ̈_d = (ẅ − τ_s'' φ̇_d²)/K,
    # θ_d = q_d + φ_d, τ_d = B θ̈_d + w + D_m θ̇_d + f(θ̇_d)
    def feedforward(jet):
        w0, w1, w2 = rd.inverse_jet(list(jet))
        phi, residual = springs.inverse(w0)
        slope = springs.slope(phi)
        dphi = w1 / slope
        ddphi = (w2 - springs.curvature(phi) * dphi ** 2) / slope
        theta_d, dtheta_d, ddtheta_d = jet[0] + phi, jet[1] + dphi, jet[2] + ddphi
        return [("theta_d", theta_d), ("dtheta_d", dtheta_d), ("ddtheta_d", ddtheta_d),
                ("tau_d", motor_inertia * ddtheta_d + w0 + motor_damping * dtheta_d
                  + motor_friction(spec.transmission, rd, dtheta_d))], springs.guards(phi, residual)

    # τ = Q⁻¹ (v − α) = B K⁻¹ M(q) (v − α): no inverse of M (M is at hand from the factorization)
    def linearizing(v):
        return motor_inertia * (mass @ (v - alpha)) / stiffness

    layout = (("x", stack(("q", n), ("dq", n), ("theta", n), ("dtheta", n))), ("u", stack(("tau", n))))
    with LinearizedApart(system, points) as generic:  # the linearize stage on the second core meanwhile
        dynamics = make_function("dynamics", with_p(rd, [("x", x), ("u", tau)]), [("dx", f + g @ tau)],
                                 "dx = f(x) + G(x) tau: M ddq + N - tau_s(theta - q) = 0, B ddtheta + tau_s(theta - q)"
                                 " + Dm dtheta + f(dtheta) = tau, tau_s(phi) = K phi or the declared spring, f the "
                                 "declared motor friction (or 0)")
        q3, alpha = link_jerk_and_snap(rd, factor, q, dq, ddq, stiffness * (dtheta - dq),
                                       stiffness * (ddtheta0 - ddq) + springs.curvature(theta - q) * (dtheta - dq) ** 2)
        decoupling = factor.inverse() @ ca.diag(stiffness / motor_inertia)
        chain = JointChain((q, dq, ddq, q3), alpha, decoupling, linearizing, state_of_jet, feedforward,
                           guards=(("x", tuple(springs.guards(theta - q))),), state_guards=state_guards)
        out = declared.functions(spec, rd, x, chain, "tau") if spec.outputs else _joint_functions(spec, rd, x, chain)
    lin = generic.verdict
    cross_check(rd, x, [(name, getattr(out, name), lin.values[name]) for name in ("psi", "alpha", "decoupling")],
                points)
    model = BuiltModel(spec, layout + out.layout, (dynamics,) + out.functions, linearization=lin.report,
                       chains=lin.chains, link_force=link_force(rd, x, tau, spring))
    return complete.with_plant(model, complete.elastic_plant(spec, rigid_dynamics(spec))) \
        if spec.drive.coupling == "complete" else model


def _joint_functions(spec: ModelSpec, rd, x: ca.SX, chain: JointChain) -> declared.Declared:
    """The family's own output y = q: z = [q; q̇; q̈; q^[3]]."""
    n = spec.n
    q, dq, ddq, q3 = chain.jet
    psi = ca.vertcat(*chain.jet)
    z = ca.SX.sym("z", 4 * n)
    jet_names = ("q_d", "dq_d", "ddq_d", "q3_d", "q4_d")
    jet = [ca.SX.sym(name, n) for name in jet_names]
    v = ca.SX.sym("v", n)
    gains = spec.gains.coefficients
    v_track = jet[4] + sum((ca.DM(gains[j]) * (jet[j] - chain.jet[j]) for j in range(4)), ca.SX.zeros(n, 1))
    jet_inputs = list(zip(jet_names, jet))
    z_jet = ca.vertsplit(z, [0, n, 2 * n, 3 * n, 4 * n])
    ff_outputs, ff_guards = chain.feedforward(jet)
    # the spring's inverse: K^-1 w for a constant stiffness, Newton on tau_s(phi) = w for a declared spring
    spring = "K^-1" if not spec.transmission.spring else "tau_s^-1"
    alpha = ("alpha", with_p(rd, [("x", x)]), [("alpha", chain.alpha)], "q4 = alpha(x) + Q(x) tau")
    decoupling = ("decoupling", with_p(rd, [("x", x)]), [("Q", chain.decoupling)],
                  "Q(x) = M(q)^-1 K(phi) B^-1, K(phi) the spring's slope (LDL^T of M, no inverse)")
    functions = make_functions([
        ("psi", with_p(rd, [("x", x)]), [("z", psi)], "z = Psi(x) = [q; dq; ddq; q3]"),
        ("psi_inv", with_p(rd, [("z", z)]), [("x", chain.state(z_jet))],
         f"x = Psi^-1(z): theta = q + {spring}(M ddq + N), dtheta = dq + K(phi)^-1 d/dt (M ddq + N)",
         chain.state_guards(z_jet) if chain.state_guards else []),
        alpha, decoupling, *fused_definitions(alpha, decoupling),
        ("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [("tau", chain.control(v))],
         "tau = Q^-1 (v - alpha) = B K(phi)^-1 M(q) (v - alpha): then q4 = v", chain.guard("x")),
        ("feedforward", with_p(rd, jet_inputs), ff_outputs,
         f"theta_d = q_d + {spring}(w), w = M(q_d) ddq_d + N(q_d, dq_d); tau_d = B ddtheta_d + w + Dm "
         "dtheta_d + f(dtheta_d)", ff_guards),
        ("controller", with_p(rd, [("x", x)] + jet_inputs), [("tau", chain.control(v_track))],
         "tau = Q^-1 (v - alpha), v = q4_d + sum_j P_j (q_d^[j] - z_j)", chain.guard("x")),
    ])
    layout = (("y", stack(("q", n))), ("z", stack(("q", n), ("dq", n), ("ddq", n), ("q3", n))))
    return declared.Declared(functions, layout, (), psi, chain.alpha, chain.decoupling)
