"""Visco-elastic joints (`spring_damping`, elastic and vsa families): a damper D_s in parallel with
each spring,

    M(q) q̈ + N(q, q̇) = S,   S = τ_s + D_s φ̇,   φ = θ − q,   B θ̈ + S + D_m θ̇ + f(θ̇) = τ,

τ_s = τ_s(φ) (elastic: K φ or the declared spring) or k φ (vsa, with k = τ_k for the direct model
and k̈ = β + γ τ_k for the second-order one). x = [q; q̇; θ; θ̇] (vsa: and k, k̇), y = q (vsa: and k).
The damper carries θ̇ into q̈, so τ reaches the jerk:

    q^[3] = M⁻¹ (Ṡ − w_1(q, q̇, q̈)),   Ṡ = τ̇_s + D_s (θ̈ − q̈),   B θ̈ = τ − S − D_m θ̇ − f(θ̇),

with τ̇_s = K(φ) φ̇ (elastic) or k̇ φ + k φ̇ (vsa): relative degree 3 per joint, q^[3] = α_q + [Q_q, 0] u
with Q_q = M⁻¹ D_s B⁻¹ (regular for D_s > 0), and for vsa k̈ = β + γ u_k, so Q is block diagonal and
u = Q⁻¹ (v − α) is τ = B D_s⁻¹ M (v_q − α_q), u_k = (v_k − β)/γ. The direct vsa model keeps the
undamped model's extension (k, k̇ integrators on τ_k, u_k = k̈, the same compensator and layout;
one integrator would already give a regular Q, with k of relative degree 1). z = Ψ(x) = [q; q̇; q̈]
(vsa: and k, k̇): input-output linearization, zero dynamics of dimension n. Holding the outputs,
θ̇ = q̇ + D_s⁻¹ (M q̈ + N − τ_s(θ − q)); at rest its linearization has the eigenvalues −τ_s'(φ)/D_s
(−k/D_s), stable for any increasing spring (`linearize.zero_dynamics` computes them from Ψ, α, Q
without this structure: `vsagen info`).

Feedforward along the q_d jet (vsa: and k_d): the link equation is an ODE for the deflection, the
zero dynamics driven by the reference,

    D_s φ̇_d = w − τ_s(φ_d),   w = M(q_d) q̈_d + N(q_d, q̇_d),

stable with the time constants D_s/τ_s'. `feedforward` takes its state φ_d and returns φ̇_d for the
caller to integrate (from the quasi-static φ_static = τ_s⁻¹(w), also returned, at a reference at
rest), with φ̈_d = (ẇ − τ̇_s(φ_d, φ̇_d))/D_s, θ_d = q_d + φ_d, τ_d = B θ̈_d + w + D_m θ̇_d + f(θ̇_d)
(vsa: u_k_d = k̈_d, or τ_k_d = (k̈_d − β)/γ). Any φ_d gives a state and input that reproduce the jets
exactly; the integrated one is the bounded solution the plant's own φ converges to. Ψ is no
diffeomorphism, so there is no psi_inv.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.rigid_dynamics import RigidDynamics, rigid_dynamics, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock, linearize
from ..linearize.zero_dynamics import describe, zero_dynamics
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import compensator
from .common import cross_check, link_acceleration, parameter_values, with_p
from .model import BuiltModel, make_function, stack
from .observer import link_force
from .spring import SLOPE_MIN, Spring, motor_friction
from .vsa import K_JET, _beta_gamma, _regular

JET = ("q_d", "dq_d", "ddq_d", "q3_d")


@dataclass(frozen=True)
class Parallel:
    """The static torque τ_s in parallel with the damper: elastic springs, or vsa's k φ with `stiffness`
    the (k, k̇, …) symbols of the state or of the reference jet."""

    springs: Spring | None  # None: the vsa spring k φ

    def torque(self, phi, stiffness):
        return stiffness[0] * phi if self.springs is None else self.springs.torque(phi)

    def rate(self, phi, dphi, stiffness):
        """d/dt τ_s: k̇ φ + k φ̇, or K(φ) φ̇."""
        return stiffness[1] * phi + stiffness[0] * dphi if self.springs is None else self.springs.slope(phi) * dphi

    def inverse(self, w, stiffness):
        """φ with τ_s(φ) = w, and the relative residual of a Newton inverse (None where exact)."""
        return (w / stiffness[0], None) if self.springs is None else self.springs.inverse(w)

    def guards(self, phi, residual) -> list:
        """A declared spring's domain (`Spring.guards`); vsa's k φ: none beyond k > 0 (`vsa._regular`)."""
        return [] if self.springs is None else self.springs.guards(phi, residual)


def build(spec: ModelSpec) -> BuiltModel:
    rd = rigid_dynamics(spec, spec.compensate_load)
    n, vsa = spec.n, spec.family == "vsa"
    section = spec.variable_stiffness if vsa else spec.transmission
    direct = vsa and section.stiffness_model == "direct"
    parallel = Parallel(None if vsa else Spring(section, rd))
    inertia, motor_damping, damper = (sx_vector(e, rd) for e in (section.motor_inertia, section.motor_damping,
                                                                   section.spring_damping))
    q, dq, theta, dtheta, tau = (ca.SX.sym(name, n) for name in ("q", "dq", "theta", "dtheta", "tau"))
    stiffness_input = "u_k" if direct else "tau_k"
    k, dk, u_k = (ca.SX.sym(name, n) for name in ("k", "dk", stiffness_input))
    stiffness = (k, dk) if vsa else None
    x, u = ca.vertcat(q, dq, theta, dtheta, *((k, dk) if vsa else ())), ca.vertcat(tau, *((u_k,) if vsa else ()))
    phi, dphi = theta - q, dtheta - dq
    transmitted = parallel.torque(phi, stiffness) + damper * dphi
    mass, factor, ddq = link_acceleration(rd, q, dq, transmitted)
    ddtheta0 = (-transmitted - motor_damping * dtheta - motor_friction(section, rd, dtheta)) / inertia  # θ̈ at u = 0
    beta, gamma = _beta_gamma(spec, rd, q, theta, k, dk) if vsa else (ca.SX(0, 1), ca.SX(0, 1))
    f = ca.vertcat(dq, ddq, dtheta, ddtheta0, *((dk, beta) if vsa else ()))
    g = ca.diagcat(ca.vertcat(ca.SX.zeros(3 * n, n), ca.diag(1 / inertia)),
                   *((ca.vertcat(ca.SX.zeros(n, n), ca.diag(gamma)),) if vsa else ()))
    outputs = (OutputBlock("q", q),) + ((OutputBlock("k", k),) if vsa else ())
    names = tuple(f"tau[{i}]" for i in range(n)) + (tuple(f"{stiffness_input}[{i}]" for i in range(n)) if vsa else ())
    system = ControlAffineSystem(x, u, rd.p, f, g, outputs, names)
    sampler = Sampler(spec, seed=0)
    points = [(sampler.state(), parameter_values(rd, sampler)) for _ in range(5)]
    lin = linearize(system, points)
    if lin.defect:
        raise UserError(lin.defect)
    rate = parallel.rate(phi, dphi, stiffness) + damper * (ddtheta0 - ddq)  # Ṡ at u = 0
    alpha = ca.vertcat(factor.solve(rate - rd.inverse_jet([q, dq, ddq, ca.SX.zeros(n, 1)])[1]), beta)
    decoupling = ca.diagcat(factor.inverse() @ ca.diag(damper / inertia), *((ca.diag(gamma),) if vsa else ()))
    psi = ca.vertcat(q, dq, ddq, *((k, dk) if vsa else ()))
    cross_check(rd, x, [("psi", psi, lin.psi), ("alpha", alpha, lin.alpha), ("decoupling", decoupling, lin.decoupling)],
                points)
    zd = zero_dynamics(system, lin, _equilibria(rd, parallel, points, vsa))
    # a damping that is a runtime parameter may be set to zero: Q is singular there
    damper_guard = [("singular_decoupling", ca.mmin(damper) - SLOPE_MIN)] if ca.depends_on(damper, rd.p) else []
    guards = damper_guard + (_regular(k, gamma, direct) if vsa else [])

    def control(v):  # u = Q⁻¹ (v − α): τ = B D_s⁻¹ M(q) (v_q − α_q), u_k = (v_k − β)/γ
        w = v - alpha
        return ca.vertcat(inertia * (mass @ w[:n]) / damper, *((w[n:] / gamma,) if vsa else ()))

    dynamics = make_function("dynamics", with_p(rd, [("x", x), ("u", u)]), [("dx", f + g @ u)],
                             "dx = f(x) + G(x) u: M ddq + N = S, B ddtheta + S + Dm dtheta + f(dtheta) = tau, "
                             "S = tau_s(theta - q) + Ds (dtheta - dq), tau_s = " + ("k (theta - q), " + (
                                 "k'' = u_k (extension)" if direct else "k'' = beta + gamma tau_k") if vsa else
                                 "K (theta - q) or the declared spring") + ", f the declared motor friction (or 0)")
    feedforward = _feedforward(spec, rd, parallel, (inertia, motor_damping, damper), damper_guard, direct)
    functions = (dynamics,) + _laws(spec, rd, x, (psi, alpha, decoupling), control, guards) + (feedforward,)
    if direct:  # the compensator of the extension: τ_k = k, (k, k̇) integrate u_k twice
        functions += tuple(compensator.functions([("x", x)], x[:4 * n], ca.vertcat(k, dk), u, ca.vertcat(tau, k),
                                                 ca.vertcat(dk, u_k), "u", [(PARAMS, rd.p)] if rd.p.numel() else []))
    notes = (f"visco-elastic joints (spring_damping): input-output linearization, q of relative degree 3, zero "
             f"dynamics of dimension {lin.zero_dynamics_dimension}; no psi_inv (Psi is not a diffeomorphism); the "
             "feedforward integrates the deflection phi_d along the reference",)
    if zd.unstable:
        notes += (f"warning: the zero dynamics are unstable at {len(zd.unstable)} of {len(zd.states)} sample "
                  "equilibria (see vsagen info): tracking q leaves the motors diverging",)
    return BuiltModel(spec, _layout(n, vsa, direct, stiffness_input), functions, notes, lin.report + describe(zd, n),
                      tuple((c.name, c.degrees) for c in lin.chains), link_force=link_force(rd, x, u, transmitted),
                      zero_dynamics=zd, plant=_plant(rd, x[:4 * n], transmitted, ddtheta0, inertia, k) if direct
                      else None, extension=_extension_steps(n) if direct else ())


def _layout(n: int, vsa: bool, direct: bool, stiffness_input: str) -> tuple:
    blocks = [("q", n), ("dq", n), ("theta", n), ("dtheta", n)] + ([("k", n), ("dk", n)] if vsa else [])
    layout = (("x", stack(*blocks)), ("u", stack(("tau", n), *(((stiffness_input, n),) if vsa else ()))),
              ("y", stack(("q", n), *((("k", n),) if vsa else ()))),
              ("z", stack(("q", n), ("dq", n), ("ddq", n), *((("k", n), ("dk", n)) if vsa else ()))))
    if direct:  # the compensator states (k, k̇) are kept inside x (DESIGN 8.2); w is u
        layout += (("xi", stack(("k", n), ("dk", n))), ("w", stack(("tau", n), ("u_k", n))))
    return layout


def _plant(rd: RigidDynamics, x_plant, transmitted, ddtheta0, inertia, k) -> ca.Function:
    """The direct vsa model's physical plant dx = f(x, [τ; τ_k]) before the extension (k = τ_k)."""
    n = rd.n
    q, dq, theta, dtheta = ca.vertsplit(x_plant, n)
    tau, tau_k = ca.SX.sym("tau", n), ca.SX.sym("tau_k", n)
    rate = ca.substitute(ca.vertcat(dq, link_acceleration(rd, q, dq, transmitted)[2], dtheta, ddtheta0 + tau / inertia),
                         k, tau_k)
    p = [rd.p] if rd.p.numel() else []
    return ca.Function("plant", [x_plant, ca.vertcat(tau, tau_k)] + p, [rate], ["x", "u"] + [PARAMS] * len(p), ["dx"])


def _extension_steps(n: int) -> tuple[dict, ...]:
    """The manifest's extension entry: τ_k delayed by two integrators (k, k̇), u_k = τ̈_k."""
    return ({"delayed": [f"tau_k[{i}]" for i in range(n)], "integrators": 2, "rank_after": 2 * n},)


def _equilibria(rd: RigidDynamics, parallel: Parallel, points: list, vsa: bool) -> list:
    """(x_e, p) at the q (vsa: and k) of each sample point (x, p): at rest, τ_s(θ − q) = N(q, 0) (gravity),
    with a loaded model's load τ̂ set to zero (the emitted dynamics has none)."""
    n = rd.n
    q, k, zero = ca.SX.sym("q", n), ca.SX.sym("k", n), ca.SX.zeros(n, 1)
    phi = parallel.inverse(rd.inverse(q, zero, zero), (k, zero))[0]
    rest = ca.Function("rest", [q, k, rd.p], [ca.vertcat(q, zero, q + phi, zero, *((k, zero) if vsa else ()))])
    out = []
    for x, p in points:
        p = np.array(p, dtype=float).ravel()
        if rd.loaded:
            p[len(p) - n:] = 0.0
        out.append((np.array(rest(x[:n], x[4 * n:5 * n] if vsa else np.ones(n), p), dtype=float).ravel(), p))
    return out


def _laws(spec: ModelSpec, rd, x, maps, control, guards) -> tuple:
    """psi, alpha, decoupling, linearizing_control and controller, v = [q3_d; ddk_d] + P (z_d − z)."""
    n = spec.n
    psi, alpha, decoupling = maps
    vsa = psi.numel() > 3 * n
    jet, k_jet = [ca.SX.sym(name, n) for name in JET], [ca.SX.sym(name, n) for name in K_JET]
    v = ca.SX.sym("v", alpha.numel())
    z = ca.vertsplit(psi, n)
    v_track = jet[3] + sum((ca.DM(spec.gains.coefficients[j]) * (jet[j] - z[j]) for j in range(3)), ca.SX.zeros(n, 1))
    if vsa:
        gains = spec.stiffness_gains.coefficients
        v_track = ca.vertcat(v_track, k_jet[2] + sum((ca.DM(gains[j]) * (k_jet[j] - z[3 + j]) for j in range(2)),
                                                     ca.SX.zeros(n, 1)))
    reference = list(zip(JET, jet)) + (list(zip(K_JET, k_jet)) if vsa else [])
    top = "[q3; k'']" if vsa else "q3"
    return (
        make_function("psi", with_p(rd, [("x", x)]), [("z", psi)],
                      f"z = Psi(x) = [q; dq; ddq{'; k; dk' if vsa else ''}] (zero dynamics: n)"),
        make_function("alpha", with_p(rd, [("x", x)]), [("alpha", alpha)], f"{top} = alpha(x) + Q(x) u"),
        make_function("decoupling", with_p(rd, [("x", x)]), [("Q", decoupling)],
                      "Q(x) = " + ("diag(M(q)^-1 Ds B^-1, Gamma)" if vsa else "M(q)^-1 Ds B^-1")
                      + ", Ds the spring damping (LDL^T of M, no inverse)"),
        make_function("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [("u", control(v))],
                      f"u = Q^-1 (v - alpha): tau = B Ds^-1 M(q) (v_q - alpha_q){', u_k = (v_k - beta) / gamma' if vsa else ''}"
                      f": then {top} = v", guards),
        make_function("controller", with_p(rd, [("x", x)] + reference), [("u", control(v_track))],
                      f"u = Q^-1 (v - alpha), v = [q3_d{'; ddk_d' if vsa else ''}] + sum_j P_j (z_d^[j] - z_j)", guards),
    )


def _feedforward(spec: ModelSpec, rd, parallel: Parallel, drive, damper_guard: list, direct: bool):
    """The feedforward with its deflection state φ_d (module docstring)."""
    n, vsa = spec.n, spec.family == "vsa"
    inertia, motor_damping, damper = drive
    jet, k_jet = [ca.SX.sym(name, n) for name in JET], [ca.SX.sym(name, n) for name in K_JET]
    phi_d = ca.SX.sym("phi_d", n)
    stiffness = k_jet if vsa else None
    w0, w1 = rd.inverse_jet(list(jet))
    phi_static, residual = parallel.inverse(w0, stiffness)
    dphi = (w0 - parallel.torque(phi_d, stiffness)) / damper
    ddphi = (w1 - parallel.rate(phi_d, dphi, stiffness)) / damper
    theta_d, dtheta_d, ddtheta_d = jet[0] + phi_d, jet[1] + dphi, jet[2] + ddphi
    section = spec.variable_stiffness if vsa else spec.transmission
    tau_d = inertia * ddtheta_d + w0 + motor_damping * dtheta_d + motor_friction(section, rd, dtheta_d)
    outputs = [("theta_d", theta_d), ("dtheta_d", dtheta_d), ("ddtheta_d", ddtheta_d), ("tau_d", tau_d)]
    domain = damper_guard + parallel.guards(phi_static, residual)
    if vsa:
        beta_d, gamma_d = _beta_gamma(spec, rd, jet[0], theta_d, k_jet[0], k_jet[1])
        outputs.append(("u_k_d", k_jet[2]) if direct else ("tau_k_d", (k_jet[2] - beta_d) / gamma_d))
        domain += _regular(k_jet[0], gamma_d, direct)
    outputs += [("dphi_d", dphi), ("phi_static", phi_static)]
    reference = list(zip(JET, jet)) + (list(zip(K_JET, k_jet)) if vsa else [])
    return make_function("feedforward", with_p(rd, reference + [("phi_d", phi_d)]), outputs,
                         "Ds dphi_d = w - tau_s(phi_d), w = M(q_d) ddq_d + N(q_d, dq_d) (integrate phi_d from "
                         "phi_static = tau_s^-1(w)); theta_d = q_d + phi_d, tau_d = B ddtheta_d + w + Dm dtheta_d "
                         "+ f(dtheta_d)" + ((", u_k_d = ddk_d" if direct else ", tau_k_d = (ddk_d - beta) / gamma")
                                            if vsa else ""), domain)
