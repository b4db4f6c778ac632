"""antagonistic family: two motors per joint in antagonism (Palli et al. 2007; seed 000).

Per joint, with φ = q − p and the link-side transmission torque T = F(s) g(φ) (+ D_v φ̇):

    M q̈ + N + T = 0,   2B p̈ + F(s) g(p − q) (+ D_v (ṗ − q̇)) = τ,   B s̈ + h(φ, s) = τ_k,

x = [q; q̇; p; ṗ; s; ṡ] (6n), u = [τ; τ_k], outputs q and the joint stiffness σ = f(s) g'(φ).
Motor coordinates: p = (θ_α − θ_β)/2, s = θ_α + θ_β, τ = τ_α − τ_β, τ_k = τ_α + τ_β, so
θ_α = s/2 + p, θ_β = s/2 − p, τ_α = (τ_k + τ)/2, τ_β = (τ_k − τ)/2.

Since q̈ = −M⁻¹(N + T), the inputs reach q^(r) only through T^(r−2): Q_q = −M⁻¹ C_T with
C_T = L_G L_f^{r−3} T, and C_T and Q_σ are diagonal per joint (T_i, σ_i depend on joint i
alone). Q u = w is then solved without inverting M: per joint the 2×2 system
[C_T; Q_σ]_i u_i = [−(M w_q)_i; w_σ,i] (Cramer's rule; its determinant is the regularity test).
"""

from __future__ import annotations

import casadi as ca

from ..dynamics.rigid_dynamics import RigidDynamics, rigid_dynamics, rotor_data, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock, lie, linearize
from ..spec.actuators import newton_tolerance
from ..spec.expressions import sympy_module, to_casadi
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import complete
from .common import cross_check, parameter_values, time_derivative, with_p
from .model import STIFFNESS_MIN, BuiltModel, make_function, stack
from .observer import link_force

DET_RELATIVE_MIN = 1e-12


class Transmission:
    """f(s), g(φ), g'(φ), h(φ, s) of every joint as CasADi expressions of SX vectors."""

    def __init__(self, spec: ModelSpec, rd: RigidDynamics):
        self.spec = spec.antagonistic
        self.rd = rd
        self.g_slope = tuple(sympy_module().diff(g, self.spec.phi) for g in self.spec.g)

    def _each(self, exprs, phi, s) -> ca.SX:
        return ca.vertcat(*[ca.SX(to_casadi(e, self.rd.substitution | {self.spec.phi: phi[i], self.spec.s: s[i]}))
                            for i, e in enumerate(exprs)])

    def scale(self) -> ca.SX | float:
        """κ per joint (`Antagonistic.stiffness_scale`), 1 when not declared."""
        scale = self.spec.stiffness_scale
        return ca.vertcat(*[ca.SX(to_casadi(e, self.rd.substitution)) for e in scale]) if scale else 1.0

    def f(self, s):
        """κ f(s): the scale rides on f (F g, f g') and on h."""
        f = self._each(self.spec.f, s, s)
        return f * self.scale() if self.spec.stiffness_scale else f

    def g(self, phi):
        return self._each(self.spec.g, phi, phi)

    def g_prime(self, phi):
        return self._each(self.g_slope, phi, phi)

    def h(self, phi, s):
        h = self._each(self.spec.h, phi, s)
        return h * self.scale() if self.spec.stiffness_scale else h


def _per_joint_solve(a, b, c, d, r1, r2):
    """[[a, b], [c, d]] [x; y] = [r1; r2] element-wise (Cramer): x = (d r1 − b r2)/Δ, y = (a r2 − c r1)/Δ."""
    det = a * d - b * c
    return (d * r1 - b * r2) / det, (a * r2 - c * r1) / det


def _diagonal_blocks(matrix: ca.SX, n: int):
    """The four diagonals of a 2n-column block row [diag; diag] pair, checked to be the only nonzeros."""
    sparse = ca.sparsify(matrix)
    for i in range(sparse.shape[0]):
        for j in range(sparse.shape[1]):
            if j % n != i % n and not sparse[i, j].is_zero():
                raise AssertionError("antagonistic decoupling blocks must be diagonal per joint")
    return [ca.vertcat(*[matrix[i, j * n + i] for i in range(n)]) for j in range(2)]


def _static_inverse(tr: Transmission, spec: ModelSpec, w, sigma):
    """(φ, s) with F(s) g(φ) = −w and f(s) g'(φ) = σ, the residual (zero for the closed forms) and
    the guards of the inversion (entries that must be positive for a real solution; σ must exceed
    STIFFNESS_MIN, since φ = −w/σ and its derivatives blow up as σ → 0⁺).

    exponential: tanh(cφ) = −c w/σ, e^{as} = σ √(1 − (c w/σ)²) / (κ b c);
    quadratic:   s = (σ/κ − a2)/a1, φ = −w/σ;
    cubic:       a1 s² + a2 s + a3 = σ/κ on the branch f'(s) > 0, φ = −w/σ
    (κ the stiffness scale, 1 when not declared: the closed forms of the scaled springs);
    custom:      fixed-iteration Newton on both equations from φ₀ = −w/σ, s₀ = mid-range.
    """
    at = spec.antagonistic
    params = {k: ca.DM(v) for k, v in at.preset_parameters}
    zero = ca.SX.zeros(spec.n, 1)
    kappa = tr.scale()
    if at.preset == "exponential":
        a, b, c = params["a"], params["b"] * kappa if at.stiffness_scale else params["b"], params["c"]
        ratio = -c * w / sigma
        return (ca.atanh(ratio) / c, ca.log(sigma * ca.sqrt(1 - ratio * ratio) / (b * c)) / a, zero,
                [("outside_domain", ca.vertcat(sigma - STIFFNESS_MIN, 1 - ratio * ratio))])  # |T| < σ/c
    if at.preset == "quadratic":
        unscaled = sigma / kappa if at.stiffness_scale else sigma
        return -w / sigma, (unscaled - params["a2"]) / params["a1"], zero, [("outside_domain", sigma - STIFFNESS_MIN)]
    if at.preset == "cubic":
        a1, a2, a3 = params["a1"], params["a2"], params["a3"]
        discriminant = a2 * a2 - 4 * a1 * (a3 - (sigma / kappa if at.stiffness_scale else sigma))
        s = (-a2 + ca.sqrt(discriminant)) / (2 * a1)
        return -w / sigma, s, zero, [("outside_domain", ca.vertcat(sigma - STIFFNESS_MIN, discriminant))]
    s_mid = ca.DM([0.5 * (lo + hi) for lo, hi in spec.range("s")])
    phi, s = -w / sigma, s_mid + 0 * w
    phi_sym, s_sym, w_sym, sigma_sym = (ca.SX.sym(name, spec.n) for name in ("phi", "s", "w", "sigma"))
    residual = ca.vertcat(tr.f(s_sym) * tr.g(phi_sym) + w_sym, tr.f(s_sym) * tr.g_prime(phi_sym) - sigma_sym)
    jac = [ca.jtimes(residual, var, ca.DM.ones(spec.n, 1)) for var in (phi_sym, s_sym)]  # diagonal Jacobian
    p = tr.rd.p  # a custom transmission may use runtime parameters
    step = ca.Function("newton_step", [phi_sym, s_sym, w_sym, sigma_sym, p],
                       list(_per_joint_solve(jac[0][:spec.n], jac[1][:spec.n], jac[0][spec.n:], jac[1][spec.n:],
                                             residual[:spec.n], residual[spec.n:])) + [residual])
    for _ in range(at.newton_iterations):
        d_phi, d_s, _ = step(phi, s, w, sigma, p)
        phi, s = phi - d_phi, s - d_s
    residual_end = step(phi, s, w, sigma, p)[2]
    scale = 1 + ca.vertcat(ca.fabs(w), ca.fabs(sigma))
    converged = {precision: newton_tolerance(at, precision) * scale - ca.fabs(residual_end)
                 for precision in ("double", "float")}
    return phi, s, residual_end, [("outside_domain", sigma - STIFFNESS_MIN), ("not_converged", converged)]


def _tracking(spec: ModelSpec, psi, r_q: int):
    """The reference jets (q_d to order r_q, σ_d to order 2) and the tracking law
    v = [q_d^(r); σ̈_d] + P (z_d − Ψ(x)). Returns (q jet, σ jet, named jet inputs, v)."""
    n = spec.n
    blocks = ca.vertsplit(psi, [k * n for k in range(r_q + 3)])
    jet_names = ("q_d", "dq_d", "ddq_d", "q3_d", "q4_d")[:r_q + 1]
    jet = [ca.SX.sym(name, n) for name in jet_names]
    sigma_names = ("sigma_d", "dsigma_d", "ddsigma_d")
    sigma_jet = [ca.SX.sym(name, n) for name in sigma_names]
    p_q, p_s = spec.gains.coefficients, spec.stiffness_gains.coefficients
    v_q = jet[r_q] + sum((ca.DM(p_q[j]) * (jet[j] - blocks[j]) for j in range(r_q)), ca.SX.zeros(n, 1))
    v_s = sigma_jet[2] + sum((ca.DM(p_s[j]) * (sigma_jet[j] - blocks[r_q + j]) for j in range(2)), ca.SX.zeros(n, 1))
    return jet, sigma_jet, list(zip(jet_names, jet)) + list(zip(sigma_names, sigma_jet)), ca.vertcat(v_q, v_s)


def build(spec: ModelSpec) -> BuiltModel:
    model = _reduced(spec)
    if spec.drive.coupling == "complete":
        rd = rigid_dynamics(spec)
        return complete.with_plant(model, _complete_plant(spec, rd, Transmission(spec, rd)))
    return model


def _complete_plant(spec: ModelSpec, rd: RigidDynamics, tr: Transmission) -> complete.CompletePlant:
    """The complete model (seed 000: M q̈ + H_α θ̈_α + H_β θ̈_β + … = 0, B θ̈_α + H_αᵀ q̈ + … = τ_α, …) in
    c = [q; p; s]: two rotors per joint, φ_α = n θ_α = n (p + s/2), φ_β = n (s/2 − p); generalized
    forces Q_q = −F(s) g(φ) − D q̇, Q_p = τ − F(s) g(−φ), Q_s = (τ_k − h(φ, s)) / 2 (the virtual work
    τ_α δθ_α + τ_β δθ_β = τ δp + τ_k/2 δs)."""
    n = spec.n
    q, dq, p, dp, s, ds = (ca.SX.sym(name, n) for name in ("q", "dq", "p", "dp", "s", "ds"))
    tau, tau_k = ca.SX.sym("tau", n), ca.SX.sym("tau_k", n)
    ratios = ca.diag(ca.vertcat(*rotor_data(spec, rd.substitution)[3]))
    phi = q - p
    forces = ca.vertcat(-tr.f(s) * tr.g(phi) - rd.friction * dq, tau - tr.f(s) * tr.g(-phi), (tau_k - tr.h(phi, s)) / 2)
    velocities = ca.vertcat(dq, dp, ds)
    ddq, ddm, energy, transform, tree = complete.coupled_plant(
        spec, rd, (ca.vertcat(q, p, s), velocities), ca.blockcat([[ratios, ratios / 2], [-ratios, ratios / 2]]),
        forces, sets=2)
    return complete.CompletePlant(rd, tree, transform, ca.vertcat(q, dq, p, dp, s, ds), ca.vertcat(tau, tau_k),
                                  ca.vertcat(dq, ddq, dp, ddm[:n], ds, ddm[n:]), energy, forces.T @ velocities,
                                  tuple(range(n)) * 2)


def _reduced(spec: ModelSpec) -> BuiltModel:
    rd = rigid_dynamics(spec, spec.compensate_load)
    n = spec.n
    at = spec.antagonistic
    tr = Transmission(spec, rd)
    inertia = sx_vector(at.motor_inertia, rd)
    viscous = sx_vector(at.viscous_damping, rd)
    q, dq, p, dp, s, ds = (ca.SX.sym(name, n) for name in ("q", "dq", "p", "dp", "s", "ds"))
    tau, tau_k = ca.SX.sym("tau", n), ca.SX.sym("tau_k", n)
    x, u = ca.vertcat(q, dq, p, dp, s, ds), ca.vertcat(tau, tau_k)
    phi = q - p
    link_torque = tr.f(s) * tr.g(phi) + viscous * (dq - dp)  # T
    motor_torque = tr.f(s) * tr.g(-phi) + viscous * (dp - dq)
    sigma = tr.f(s) * tr.g_prime(phi)
    f = ca.vertcat(dq, rd.forward(q, dq, -link_torque), dp, -motor_torque / (2 * inertia), ds, -tr.h(phi, s) / inertia)
    g = ca.vertcat(ca.SX.zeros(3 * n, 2 * n), ca.horzcat(ca.diag(1 / (2 * inertia)), ca.SX.zeros(n, n)),
                   ca.SX.zeros(n, 2 * n), ca.horzcat(ca.SX.zeros(n, n), ca.diag(1 / inertia)))
    names = tuple(f"tau[{i}]" for i in range(n)) + tuple(f"tau_k[{i}]" for i in range(n))
    system = ControlAffineSystem(x, u, rd.p, f, g, (OutputBlock("q", q), OutputBlock("sigma", sigma)), names)
    sampler = Sampler(spec, seed=0)
    lin = linearize(system, points := [(sampler.state(), parameter_values(rd, sampler)) for _ in range(5)])
    if lin.defect:
        raise UserError(lin.defect)
    r_q = lin.chains[0].relative_degree
    torque_rate = link_torque
    for _ in range(r_q - 3):
        torque_rate = lie(torque_rate, x, f)
    c_t = lie(torque_rate, x, g)  # q^(r) = α_q − M⁻¹ C_T u
    q_sigma = lin.decoupling[n:, :]
    ct_a, ct_b = _diagonal_blocks(c_t, n)
    qs_c, qs_d = _diagonal_blocks(q_sigma, n)

    def linearizing(v):
        w = v - lin.alpha
        return ca.vertcat(*_per_joint_solve(ct_a, ct_b, qs_c, qs_d, -rd.mass_times(q, w[:n]), w[n:]))

    # the per-joint 2×2 systems must be regular: |Δ_i| above 1e-12 of the size of its terms
    regular = [("singular_decoupling", ca.fabs(ct_a * qs_d - ct_b * qs_c)
                - DET_RELATIVE_MIN * (ca.fabs(ct_a * qs_d) + ca.fabs(ct_b * qs_c)))]

    v = ca.SX.sym("v", 2 * n)
    jet, sigma_jet, jet_inputs, v_tracking = _tracking(spec, lin.psi, r_q)
    decoupling = ca.vertcat(rd.inverse_mass_times(q, -c_t), q_sigma)  # Ψ and α are the engine's own
    cross_check(rd, x, [("decoupling", decoupling, lin.decoupling)], points)
    functions = [
        make_function("dynamics", with_p(rd, [("x", x), ("u", u)]), [("dx", f + g @ u)],
                      "dx = f(x) + G(x) u: M ddq + N + F(s) g(q - p) = 0, 2B ddp + F(s) g(p - q) = tau, "
                      "B dds + h(q - p, s) = tau_k; motor coordinates: p = (theta_a - theta_b)/2, "
                      "s = theta_a + theta_b, tau = tau_a - tau_b, tau_k = tau_a + tau_b, so theta_a = s/2 + p, "
                      "theta_b = s/2 - p, tau_a = (tau_k + tau)/2, tau_b = (tau_k - tau)/2"),
        make_function("stiffness", with_p(rd, [("x", x)]), [("sigma", sigma)], "sigma = f(s) g'(q - p) per joint"),
        make_function("psi", with_p(rd, [("x", x)]), [("z", lin.psi)],
                      "z = Psi(x) = [q; dq; ddq" + ("; q3" if r_q == 4 else "") + "; sigma; dsigma]"),
        make_function("alpha", with_p(rd, [("x", x)]), [("alpha", lin.alpha)],
                      f"[q^({r_q}); sigma''] = alpha(x) + Q(x) u"),
        make_function("decoupling", with_p(rd, [("x", x)]),
                      [("Q", decoupling)],
                      "Q(x) = [-M^-1 C_T; Q_sigma], C_T = dT^(r-2)/du, diagonal per joint"),
        make_function("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [("u", linearizing(v))],
                      "u = Q^-1 (v - alpha): per joint [C_T; Q_sigma]_i u_i = [-(M w_q)_i; w_sigma_i]", regular),
        make_function("controller", with_p(rd, [("x", x)] + jet_inputs), [("u", linearizing(v_tracking))],
                      "u = Q^-1 (v - alpha), v = [q_d^(r); ddsigma_d] + P (z_d - Psi(x))", regular),
    ]
    notes = []
    if lin.full_state:
        functions += _inverse_maps(spec, rd, tr, inertia, jet, sigma_jet, jet_inputs)
    else:
        notes.append("visco-elastic transmission: input-output linearization only (zero dynamics of dimension "
                     f"{lin.zero_dynamics_dimension}); psi_inv and feedforward are not generated (Psi is not a "
                     "diffeomorphism and the feedforward needs the zero dynamics integrated)")
    z_blocks = [("q", n), ("dq", n), ("ddq", n)] + ([("q3", n)] if r_q == 4 else []) + [("sigma", n), ("dsigma", n)]
    layout = (("x", stack(("q", n), ("dq", n), ("p", n), ("dp", n), ("s", n), ("ds", n))),
              ("u", stack(("tau", n), ("tau_k", n))), ("y", stack(("q", n), ("sigma", n))), ("z", stack(*z_blocks)))
    return BuiltModel(spec, layout, tuple(functions), tuple(notes), lin.report,
                      tuple((c.name, c.degrees) for c in lin.chains), link_force=link_force(rd, x, u, -link_torque))


def _inverse_maps(spec, rd, tr, inertia, jet, sigma_jet, jet_inputs):
    """Ψ⁻¹ and the feedforward, both from the static inversion (w, σ) → (φ, s) and its time derivatives."""
    n = spec.n
    z = ca.SX.sym("z", 6 * n)
    zq, zdq, zddq, zq3, zs, zds = ca.vertsplit(z, [k * n for k in range(7)])
    w = rd.inverse(zq, zdq, zddq)
    phi, s, _, psi_inv_guards = _static_inverse(tr, spec, w, zs)
    path = [ca.vertcat(zq, zdq, zddq, zs), ca.vertcat(zdq, zddq, zq3, zds)]
    psi_inv = ca.vertcat(zq, zdq, zq - phi, zdq - time_derivative(phi, path), s, time_derivative(s, path))

    w_d = rd.inverse(jet[0], jet[1], jet[2])
    phi_d, s_d, residual, feedforward_guards = _static_inverse(tr, spec, w_d, sigma_jet[0])
    first = [ca.vertcat(*jet[:3], sigma_jet[0]), ca.vertcat(*jet[1:4], sigma_jet[1])]
    second = [ca.vertcat(*jet[:4], sigma_jet[0], sigma_jet[1]), ca.vertcat(*jet[1:5], sigma_jet[1], sigma_jet[2])]
    dphi_d, ds_d = time_derivative(phi_d, first), time_derivative(s_d, first)
    ddphi_d, dds_d = time_derivative(dphi_d, second), time_derivative(ds_d, second)
    p_d, dp_d, ddp_d = jet[0] - phi_d, jet[1] - dphi_d, jet[2] - ddphi_d
    tau_d = 2 * inertia * ddp_d + tr.f(s_d) * tr.g(-phi_d)
    tau_k_d = inertia * dds_d + tr.h(phi_d, s_d)
    outputs = [("p_d", p_d), ("dp_d", dp_d), ("s_d", s_d), ("ds_d", ds_d), ("tau_d", tau_d), ("tau_k_d", tau_k_d)]
    if spec.antagonistic.preset == "custom":
        outputs.append(("residual", residual))
    return [
        make_function("psi_inv", with_p(rd, [("z", z)]), [("x", psi_inv)],
                      "x = Psi^-1(z): (q - p, s) from F(s) g(q - p) = -(M ddq + N), f(s) g'(q - p) = sigma",
                      psi_inv_guards),
        make_function("feedforward", with_p(rd, jet_inputs), outputs,
                      "(p_d, s_d) from F(s) g(q_d - p_d) = -(M ddq_d + N), f(s_d) g'(q_d - p_d) = sigma_d; "
                      "tau_d = 2B ddp_d + F g(p_d - q_d), tau_k_d = B dds_d + h"
                      + ("; residual of the Newton solve" if spec.antagonistic.preset == "custom" else ""),
                      feedforward_guards),
    ]
