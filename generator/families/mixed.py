"""mixed family: rigid, elastic and variable-stiffness joints in one arm (DESIGN 8.7; De Luca,
"Decoupling and feedback linearization of robots with mixed rigid/elastic joints", 1998).

Per joint i the link torque S_i is τ_i (rigid), K_i (θ_i − q_i) (elastic) or k_i (θ_i − q_i)
(vsa, stiffness_model direct: k = τ_k):

    M(q) q̈ + N(q, q̇) = S,     B θ̈ + κ (θ − q) + D_m θ̇ = τ_m   (non-rigid joints, κ = K or k).

No static feedback linearizes it: the rigid torques reach every q̈ through M⁻¹ (inertial
coupling), so every q has relative degree 2 with a decoupling matrix [M⁻¹]_{:,R} of rank n_R < n
(the report shows it). The compensator delays the rigid torques by two integrators, as the vsa
direct model does its k: states τ_R, τ̇_R (and k, k̇), new inputs τ̈_R (and u_k = k̈). Then every q
has relative degree 4 and k degree 2, and along any trajectory S^(j) = M q^(j+2) + w_j (Taylor-mode
Newton-Euler, as in the elastic family), so with one LDLᵀ factor of M

    q̈ = M⁻¹ (S − N),  q^[3] = M⁻¹ (Ṡ − w_1),  q^[4] = α_q + Q_q u,  α_q = M⁻¹ (S̈|_{u=0} − w_2),
    Q = [[M⁻¹ [P_N diag(κ/B), P_R, P_V diag(θ − q)_V]], [0, 0, I]]     (u = [τ_m; τ̈_R; u_k]),

regular wherever κ > 0. w = Q⁻¹ (v − α) without inverting M: u_k = v_k, r = M (v_q − α_q) −
P_V ((θ − q)_V u_k), τ_m = B r_N / κ, τ̈_R = r_R. x_e = [q; q̇; θ; θ̇; k; k̇; τ_R; τ̇_R] and
z = Ψ(x_e) = [q; q̇; q̈; q^[3]; k; k̇] have 4n + 2 n_V entries each: full state linearization.
"""

from __future__ import annotations

import casadi as ca

from ..dynamics.rigid_dynamics import RigidDynamics, rigid_dynamics, sx_vector
from ..errors import UserError
from ..linearize.engine import ControlAffineSystem, OutputBlock, linearize, numeric_rank, relative_degrees
from ..spec.outputs import PARAMS, jet_names
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from . import compensator
from .common import cross_check, link_acceleration, link_jerk_and_snap, parameter_values, with_p
from .model import STIFFNESS_MIN, BuiltModel, make_function, stack
from .observer import link_force


def _selection(n: int, joints: tuple[int, ...]) -> ca.DM:
    """P (n × len(joints)): column c is the unit vector of joint joints[c]."""
    p = ca.DM.zeros(n, len(joints))
    for c, j in enumerate(joints):
        p[j, c] = 1
    return p


class _Joints:
    """The index sets and per-non-rigid-joint data of a mixed arm (non-rigid joints in joint order)."""

    def __init__(self, spec: ModelSpec, rd: RigidDynamics):
        n = spec.n
        self.rigid, self.motor, self.vsa = spec.joints("rigid"), spec.joints("elastic", "vsa"), spec.joints("vsa")
        self.p_r, self.p_n, self.p_v = (_selection(n, j) for j in (self.rigid, self.motor, self.vsa))
        elastic, vsa = spec.joints("elastic"), self.vsa
        values = {}
        for section, joints in ((spec.transmission, elastic), (spec.variable_stiffness, vsa)):
            if joints:
                for name in ("motor_inertia", "motor_damping"):
                    values.setdefault(name, {}).update(zip(joints, ca.vertsplit(sx_vector(getattr(section, name), rd))))
        self.inertia = ca.vertcat(*[values["motor_inertia"][j] for j in self.motor])
        self.damping = ca.vertcat(*[values["motor_damping"][j] for j in self.motor])
        self.constant = dict(zip(elastic, ca.vertsplit(sx_vector(spec.transmission.stiffness, rd)))) if elastic else {}
        self.v_of_n = ca.DM([[1.0 if j == v else 0.0 for j in self.motor] for v in self.vsa]).reshape((len(vsa),
                                                                                                       len(self.motor)))

    def stiffness(self, k, dk, ddk=None) -> tuple[ca.SX, ...]:
        """κ per non-rigid joint and its derivatives: K (constant) for elastic joints, k for vsa ones."""
        index = {j: i for i, j in enumerate(self.vsa)}
        zero = ca.SX(0)

        def pick(values, const):
            return ca.vertcat(*[values[index[j]] if j in index else (const(j)) for j in self.motor])
        out = [pick(k, lambda j: self.constant[j]), pick(dk, lambda j: zero)]
        return tuple(out + ([pick(ddk, lambda j: zero)] if ddk is not None else []))


def build(spec: ModelSpec) -> BuiltModel:
    rd = rigid_dynamics(spec, spec.compensate_load)
    n, js = spec.n, _Joints(spec, rd)
    n_r, n_m, n_v = len(js.rigid), len(js.motor), len(js.vsa)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    theta, dtheta, tau_m = (ca.SX.sym(name, n_m) for name in ("theta", "dtheta", "tau"))
    k, dk, u_k = (ca.SX.sym(name, n_v) for name in ("k", "dk", "u_k"))
    tau_r, dtau_r, ddtau_r = (ca.SX.sym(name, n_r) for name in ("tau_r", "dtau_r", "ddtau_r"))
    x, u = ca.vertcat(q, dq, theta, dtheta, k, dk, tau_r, dtau_r), ca.vertcat(tau_m, ddtau_r, u_k)
    kappa, dkappa = js.stiffness(k, dk)
    deflection, deflection_rate = theta - js.p_n.T @ q, dtheta - js.p_n.T @ dq
    spring = kappa * deflection
    mass, factor, ddq = link_acceleration(rd, q, dq, js.p_r @ tau_r + js.p_n @ spring)
    ddtheta0 = (-spring - js.damping * dtheta) / js.inertia
    f = ca.vertcat(dq, ddq, dtheta, ddtheta0, dk, ca.SX.zeros(n_v, 1), dtau_r, ca.SX.zeros(n_r, 1))
    g = ca.jacobian(ca.vertcat(ca.SX.zeros(2 * n + n_m, 1), tau_m / js.inertia, ca.SX.zeros(n_v, 1), u_k,
                               ca.SX.zeros(n_r, 1), ddtau_r), u)
    rate = js.p_r @ dtau_r + js.p_n @ (dkappa * deflection + kappa * deflection_rate)
    acceleration0 = js.p_n @ (2 * dkappa * deflection_rate + kappa * (ddtheta0 - js.p_n.T @ ddq))
    q3, alpha_q = link_jerk_and_snap(rd, factor, q, dq, ddq, rate, acceleration0)
    deflection_v = js.v_of_n @ deflection
    columns = ca.horzcat(js.p_n @ ca.diag(kappa / js.inertia), js.p_r, js.p_v @ ca.diag(deflection_v))
    alpha = ca.vertcat(alpha_q, ca.SX.zeros(n_v, 1))
    decoupling = ca.vertcat(factor.inverse() @ columns, ca.horzcat(ca.SX.zeros(n_v, n_m + n_r), ca.SX.eye(n_v)))

    def linearizing(v):
        """u = Q⁻¹ (v − α): u_k = v_k, r = M (v_q − α_q) − P_V ((θ − q)_V u_k), τ_m = B r_N / κ, τ̈_R = r_R."""
        w_k = v[n:]
        r = mass @ (v[:n] - alpha_q) - js.p_v @ (deflection_v * w_k)
        return ca.vertcat(js.inertia * (js.p_n.T @ r) / kappa, js.p_r.T @ r, w_k)

    outputs = (OutputBlock("q", q),) + ((OutputBlock("k", k),) if n_v else ())
    names = tuple(f"tau[{j}]" for j in js.motor) + tuple(f"ddtau[{j}]" for j in js.rigid) + tuple(
        f"u_k[{j}]" for j in js.vsa)
    system = ControlAffineSystem(x, u, rd.p, f, g, outputs, names)
    sampler = Sampler(spec, 0, (("tau_r", n_r), ("dtau_r", n_r)))
    points = [(sampler.state(), parameter_values(rd, sampler)) for _ in range(5)]
    lin = linearize(system, points)
    if lin.defect or not lin.full_state:
        raise UserError(lin.defect or f"the mixed arm is not fully linearized: {'; '.join(lin.report)}")
    psi = ca.vertcat(q, dq, ddq, q3, k, dk)
    cross_check(rd, x, [("psi", psi, lin.psi), ("alpha", alpha, lin.alpha), ("decoupling", decoupling,
                                                                             lin.decoupling)], points)
    plant = _plant(spec, rd, js)
    static = _static_report(spec, rd, js, plant, points)
    guards = [("nonpositive_stiffness", k - STIFFNESS_MIN)] if n_v else []
    functions = _functions(spec, rd, js, x, u, f + g @ u, psi, alpha, decoupling, linearizing, guards)
    plant_input = ca.vertcat(js.p_r @ tau_r + js.p_n @ tau_m, k)
    functions += tuple(compensator.functions([("x", x)], x[:2 * n + 2 * n_m], ca.vertcat(k, dk, tau_r, dtau_r), u,
                                             plant_input, ca.vertcat(dk, u_k, dtau_r, ddtau_r), "u",
                                             [(PARAMS, rd.p)] if rd.p.numel() else []))
    compensator_blocks = (("k", n_v), ("dk", n_v), ("tau_r", n_r), ("dtau_r", n_r))
    layout = (("x", stack(("q", n), ("dq", n), ("theta", n_m), ("dtheta", n_m), *compensator_blocks)),
              ("u", stack(("tau", n_m), ("ddtau_r", n_r), ("u_k", n_v))),
              ("y", stack(("q", n), ("k", n_v))),
              ("z", stack(("q", n), ("dq", n), ("ddq", n), ("q3", n), ("k", n_v), ("dk", n_v))),
              ("xi", stack(*compensator_blocks)), ("w", stack(("tau", n_m), ("ddtau_r", n_r), ("u_k", n_v))))
    delayed = [f"tau_k[{j}]" for j in js.vsa] + [f"tau[{j}]" for j in js.rigid]
    return BuiltModel(spec, tuple((key, tuple(b for b in blocks if b.size)) for key, blocks in layout),
                      functions, linearization=static + lin.report,
                      chains=tuple((c.name, c.degrees) for c in lin.chains),
                      extension=({"delayed": delayed, "integrators": 2, "rank_after": n + n_v},),
                      plant=plant, link_force=link_force(rd, x, u, js.p_r @ tau_r + js.p_n @ spring))


def _static_report(spec: ModelSpec, rd: RigidDynamics, js: _Joints, plant: ca.Function, points) -> tuple[str, ...]:
    """The plant before the compensator, u = [τ (every joint); τ_k]: its relative degrees and the rank of
    its decoupling matrix, which is why the rigid torques (and k) are delayed."""
    x0, u0 = ca.SX.sym("x", plant.size1_in(0)), ca.SX.sym("u", plant.size1_in(1))
    rate = plant(x0, u0, *([rd.p] if rd.p.numel() else []))
    n = spec.n
    system = ControlAffineSystem(x0, u0, rd.p, ca.substitute(rate, u0, ca.DM.zeros(u0.numel(), 1)),
                                 ca.jacobian(rate, u0), (OutputBlock("q", x0[:n]),) + (
                                     (OutputBlock("k", u0[n:]),) if js.vsa else ()),
                                 tuple(f"u[{i}]" for i in range(u0.numel())), rate)
    report: list[str] = []
    at = [(x_value[:x0.numel()], p) for x_value, p in points]
    chains, _, matrix = relative_degrees(system, at, report)
    degrees = ", ".join(str(d) for c in chains for d in c.degrees)
    rank = numeric_rank(matrix, system, at)
    return (f"static feedback: relative degrees ({degrees}), decoupling matrix of rank {rank} of {u0.numel()} "
            f"(the rigid torques reach every q'' through M^-1); compensator: the rigid torques"
            + (" and the stiffness inputs" if js.vsa else "") + " delayed by two integrators",)


def _plant(spec: ModelSpec, rd: RigidDynamics, js: _Joints) -> ca.Function:
    """dx = f(x, u[, p]) of the arm itself: x = [q; q̇; θ; θ̇], u = [τ (every joint: on the link for a
    rigid joint, on the motor otherwise); τ_k (the vsa joints)]."""
    n, n_m, n_v = spec.n, len(js.motor), len(js.vsa)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    theta, dtheta = ca.SX.sym("theta", n_m), ca.SX.sym("dtheta", n_m)
    tau, tau_k = ca.SX.sym("tau", n), ca.SX.sym("tau_k", n_v)
    kappa = js.stiffness(tau_k, ca.SX.zeros(n_v, 1))[0]
    spring = kappa * (theta - js.p_n.T @ q)
    ddq = link_acceleration(rd, q, dq, js.p_r @ (js.p_r.T @ tau) + js.p_n @ spring)[2]
    rate = ca.vertcat(dq, ddq, dtheta, (js.p_n.T @ tau - spring - js.damping * dtheta) / js.inertia)
    p = [rd.p] if rd.p.numel() else []
    return ca.Function("plant", [ca.vertcat(q, dq, theta, dtheta), ca.vertcat(tau, tau_k)] + p, [rate],
                       ["x", "u"] + [PARAMS] * len(p), ["dx"])


def _functions(spec: ModelSpec, rd: RigidDynamics, js: _Joints, x, u, dynamics, psi, alpha, decoupling,
               linearizing, guards) -> tuple:
    n, n_v = spec.n, len(js.vsa)
    q_names, k_names = jet_names("q", 4), jet_names("k", 2) if n_v else ()
    q_jet = [ca.SX.sym(name, n) for name in q_names]
    k_jet = [ca.SX.sym(name, n_v) for name in k_names] or [ca.SX.zeros(n_v, 1)] * 3
    jet_inputs = list(zip(q_names, q_jet)) + list(zip(k_names, k_jet))
    blocks = ca.vertsplit(psi, [0, n, 2 * n, 3 * n, 4 * n, 4 * n + n_v, 4 * n + 2 * n_v])
    gains = spec.gains.coefficients
    v_q = q_jet[4] + sum((ca.DM(gains[j]) * (q_jet[j] - blocks[j]) for j in range(4)), ca.SX.zeros(n, 1))
    v_k = k_jet[2] + (sum((ca.DM(spec.stiffness_gains.coefficients[j]) * (k_jet[j] - blocks[4 + j]) for j in range(2)),
                          ca.SX.zeros(n_v, 1)) if n_v else ca.SX.zeros(0, 1))
    v = ca.SX.sym("v", n + n_v)
    z = ca.SX.sym("z", 4 * n + 2 * n_v)
    zq = ca.vertsplit(z[:4 * n], [0, n, 2 * n, 3 * n, 4 * n])
    zk, zdk = z[4 * n:4 * n + n_v], z[4 * n + n_v:]
    w0, w1 = rd.inverse_jet(zq)
    kappa, dkappa = js.stiffness(zk, zdk)
    deflection = js.p_n.T @ w0 / kappa
    psi_inv = ca.vertcat(zq[0], zq[1], js.p_n.T @ zq[0] + deflection,
                         js.p_n.T @ zq[1] + (js.p_n.T @ w1 - dkappa * deflection) / kappa, zk, zdk,
                         js.p_r.T @ w0, js.p_r.T @ w1)
    feedforward = _feedforward(rd, js, q_jet, k_jet)
    stiff_z = [("nonpositive_stiffness", zk - STIFFNESS_MIN)] if n_v else []
    stiff_d = [("nonpositive_stiffness", k_jet[0] - STIFFNESS_MIN)] if n_v else []
    return (
        make_function("dynamics", with_p(rd, [("x", x), ("u", u)]), [("dx", dynamics)],
                      "dx = f(x) + G(x) u: M ddq + N = S (S_i = tau_r,i rigid, kappa_i (theta_i - q_i) otherwise), "
                      "B ddtheta + kappa (theta - q) + Dm dtheta = tau; compensator tau_r'' = ddtau_r, k'' = u_k"),
        make_function("psi", with_p(rd, [("x", x)]), [("z", psi)], "z = Psi(x) = [q; dq; ddq; q3; k; dk]"),
        make_function("psi_inv", with_p(rd, [("z", z)]), [("x", psi_inv)],
                      "x = Psi^-1(z): S = M ddq + N (rigid: tau_r, its rate), theta = q + S / kappa", stiff_z),
        make_function("alpha", with_p(rd, [("x", x)]), [("alpha", alpha)], "[q4; ddk] = alpha(x) + Q(x) u"),
        make_function("decoupling", with_p(rd, [("x", x)]), [("Q", decoupling)],
                      "Q = [M^-1 [P_N kappa/B, P_R, P_V (theta - q)_V]; 0 0 I] (LDL^T of M, no inverse)"),
        make_function("linearizing_control", with_p(rd, [("x", x), ("v", v)]), [("u", linearizing(v))],
                      "u = Q^-1 (v - alpha): then [q4; ddk] = v", guards),
        make_function("feedforward", with_p(rd, jet_inputs), feedforward,
                      "S = M ddq_d + N and its rates; rigid joints: tau_r_d = S; others: theta_d = q_d + S / kappa_d, "
                      "tau_d = B ddtheta_d + S + Dm dtheta_d", stiff_d),
        make_function("controller", with_p(rd, [("x", x)] + jet_inputs), [("u", linearizing(ca.vertcat(v_q, v_k)))],
                      "u = Q^-1 (v - alpha), v = [q4_d; ddk_d] + sum_j P_j (y_d^[j] - z_j)", guards),
    )


def _feedforward(rd: RigidDynamics, js: _Joints, q_jet, k_jet) -> list:
    """Along the q_d jet (to q4_d) and the k_d jet: S, Ṡ, S̈ by Taylor-mode Newton-Euler; the deflection
    d = S/κ and its rates by the quotient rule (κ̇ = k̇ for vsa joints, 0 for elastic ones)."""
    s0, s1, s2 = (js.p_n.T @ w for w in rd.inverse_jet(q_jet))
    kappa, dkappa, ddkappa = js.stiffness(k_jet[0], k_jet[1], k_jet[2])
    d0 = s0 / kappa
    d1 = (s1 - dkappa * d0) / kappa
    d2 = (s2 - ddkappa * d0 - 2 * dkappa * d1) / kappa
    theta, dtheta, ddtheta = (js.p_n.T @ q_jet[j] + d for j, d in enumerate((d0, d1, d2)))
    rigid = [js.p_r.T @ w for w in rd.inverse_jet(q_jet)]
    outputs = [("theta_d", theta), ("dtheta_d", dtheta), ("tau_d", js.inertia * ddtheta + s0 + js.damping * dtheta),
               ("tau_r_d", rigid[0]), ("dtau_r_d", rigid[1]), ("ddtau_r_d", rigid[2]), ("u_k_d", k_jet[2])]
    return [(name, value) for name, value in outputs if value.numel()]  # C has no zero-size arrays
