"""The generalized-momentum observer of every family (seed 000; DESIGN 8.4), exact in discrete time
up to a corrected trapezoidal rule.

The links obey M(q) q̈ + N(q, q̇) = F(x, u) + τ_ext, with F the family's generalized force on the
links (rigid: τ; elastic: K(θ − q); vsa: k(θ − q); mixed: the rigid joints' τ_r and the springs;
antagonistic: −T). Their momentum p = M(q) q̇ then obeys

    ṗ = β(x, u) + τ_ext,   β = Ṁ q̇ − N + F,

and the residual e = p − p̂ of the observer p̂̇ = β + L e obeys ė = τ_ext − L e: the estimate
τ̂_ext = L e follows τ_ext through L/(s + L) (per joint). Discretized between the samples
x_k, x_{k+1} (period h, the input held at u_k):

    Δ_k = p_{k+1} − p_k − ∫β dt,
    ∫β dt ≈ (h/2)(β₀(x_k) + β₀(x_{k+1})) + (h²/12)(β̇(x_k, u_k) − β̇(x_{k+1}, u_k)) + h F_u u_k,
    e_{k+1} = e^{−L h} e_k + φ(L h) Δ_k,   φ(a) = (1 − e^{−a}) / a,   τ̂_ext,k+1 = L e_{k+1},

i.e. the filter integrated exactly for a load constant over the interval (Δ_k/h is its mean),
and the momentum balance by the trapezoidal rule with its end correction (Euler–Maclaurin, O(h⁵)
per interval) on the sampled states. β = β₀(x) + F_u u and its rate along the unloaded `dynamics`
β̇ = a(x) + B(x) u are affine in the held input: the rigid family's torque enters exactly,
and B(x_k) is kept where u reaches β̇ (the rigid family, a visco-elastic transmission), so both
ends of the correction use the held u_k. For a constant load from rest the estimate equals
τ_ext (1 − e^{−L t_k}) up to these rules: measured at 1 kHz 1e-6 to 3e-5 of the load on the
shipped models (1e-8 to 2e-7 at 10 kHz, tests/test_observer.py); forward Euler on p̂ misses by
O(β̇ h / L). The observer's state `p_hat` = (e_k, p_k, β₀(x_k), a(x_k)[, vec B(x_k)]):
`observer_init(x)` starts it at the first sample (e = 0), and `observer_step(x, [u,] p_hat, L, dt)`
takes the next sample x, dt after the previous one (u: the input held over that interval, where
the observer's model needs it).

β and β̇ come from Taylor-mode jets along the flow (`RigidDynamics.momentum_jet`, `inverse_jet`),
not from AD through M(q) q̇ and the flow: with p = M q̇ and τ = M q̈ + N along a trajectory,
ṗ = M q̈ + Ṁ q̇ and p̈ = M q^(3) + 2 Ṁ q̈ + M̈ q̇, τ̇ = M q^(3) + Ṁ q̈ + Ṅ, so for any q̈ and q^(3)

    β = ṗ − τ + F,     β̇ = p̈ − τ̇ + Ḟ = M̈ q̇ + Ṁ q̈ − Ṅ + Ḟ,

evaluated with the flow's q̈ and q^(3) = 0 (the momentum and the force jets share their velocity
jets); Ḟ = ∂F/∂x ẋ. B = ∂β̇/∂u takes q̈'s slope in u as M⁻¹ F_u, with ∂β/∂q̇ = Jᵀ − D + ∂F/∂q̇ for a
tree (J = ∂(M q̇)/∂q, `RigidDynamics.balance_slope`). observer_init of the Panda elastic: 5,032 ->
4,137 operations; of the rigid Panda, with B: 20,410 -> 11,945 -> 7,468.
"""

from __future__ import annotations

import casadi as ca

from ..dynamics.rigid_dynamics import RigidDynamics
from ..spec.outputs import PARAMS
from .common import with_p
from .model import Block, GeneratedFunction, Step, compose, make_functions, stack

SMALL_GAIN = 1e-6  # below this L h, φ(a) = 1 − a/2 + a²/6 (its series: no 0/0 at L = 0)


def _phi(a: ca.SX) -> ca.SX:
    """φ(a) = (1 − e^{−a}) / a, with φ(0) = 1."""
    return ca.if_else(a > SMALL_GAIN, -ca.expm1(-a) / ca.fmax(a, SMALL_GAIN), 1 - a / 2 + a * a / 6)


def link_force(rd: RigidDynamics, x: ca.SX, u: ca.SX, force: ca.SX) -> ca.Function:
    """F(x, u[, p]), the generalized force of the transmission (or the input) on the links."""
    return ca.Function("link_force", [x, u] + ([rd.p] if rd.p.numel() else []), [force],
                       ["x", "u"] + ([PARAMS] if rd.p.numel() else []), ["F"])


def observer_functions(rd: RigidDynamics, x: ca.SX, u: ca.SX, force: ca.SX,
                       dynamics: ca.Function) -> tuple[list[GeneratedFunction], tuple[Block, ...]]:
    """observer_init, observer_step, dynamics_load and the layout of the observer's state;
    `force` is F(x[, u]) with M q̈ + N = F + τ_ext."""
    n, m = rd.n, u.numel()
    q, dq = x[:n], x[n:2 * n]
    p = [rd.p] if rd.p.numel() else []
    f_u = ca.jacobian(force, u)
    assert not ca.depends_on(f_u, x), "F must be affine in u with a constant F_u (the rigid family: I)"
    no_input = ca.DM.zeros(m, 1)
    force0, flow = ca.substitute(force, u, no_input), dynamics(x, u, *p)
    # the jets of p = M q̇ and τ = M q̈ + N with q̈ a symbol, q^(3) = 0 (module docstring); then the flow's q̈
    ddq, flow_ddq = ca.SX.sym("ddq", n), flow[n:2 * n]
    jet = [q, dq, ddq, ca.SX.zeros(n, 1)]
    momentum, p_rate, p_acceleration = rd.momentum_jet(jet)
    tau, tau_rate = rd.inverse_jet(jet)
    beta0 = ca.substitute(p_rate - tau, ddq, ca.substitute(flow_ddq, u, no_input)) + force0  # β at u = 0
    # β̇ = a(x) + B(x) u along the unloaded flow (affine: F_u is constant, the flow affine in u)
    free = p_acceleration - tau_rate + ca.jtimes(force0, x, ca.vertcat(flow[:n], ddq, flow[2 * n:]))
    rate = ca.substitute(free, ddq, flow_ddq)
    rate_a = ca.substitute(rate, u, no_input)
    in_force, in_rate = ca.depends_on(force, u), ca.depends_on(rate, u)
    # B = ∂β̇/∂u: q̈ enters β̇ = ∂β/∂x ẋ through ∂β/∂q̇, and ∂q̈/∂u = M⁻¹ F_u (M q̈ + N = F + τ_ext), so
    # nothing is differentiated through the flow's q̈; ∂(Ṁ q̇ − N)/∂q̇ = Jᵀ − D for a tree (`balance_slope`)
    rate_b = ca.substitute((rd.balance_slope(q, dq) + ca.jacobian(force0, dq)) @ rd.inverse_mass_times(q, f_u)
                           + ca.jacobian(free, u), ddq, flow_ddq) if in_rate else None
    blocks = [("e", n), ("p", n), ("beta", n), ("dbeta", n)] + ([("dbeta_u", n * m)] if in_rate else [])
    layout = stack(*blocks)
    size = layout[-1].offset + layout[-1].size
    p_hat, started = ca.SX.sym("p_hat", size), ca.SX.sym("started", size)  # started = observer_init(x)
    gain, dt, tau_ext = ca.SX.sym("L", n), ca.SX.sym("dt"), ca.SX.sym("tau_ext", n)
    e, p_last, beta_last, a_last = (p_hat[b.offset:b.offset + b.size] for b in layout[:4])
    b_last = ca.reshape(p_hat[layout[4].offset:], n, m) if in_rate else ca.SX.zeros(n, m)
    p_now, beta_now, a_now = (started[b.offset:b.offset + b.size] for b in layout[1:4])
    b_now = ca.reshape(started[layout[4].offset:], n, m) if in_rate else ca.SX.zeros(n, m)
    uses_u = in_force or in_rate
    held = u if uses_u else ca.DM.zeros(m, 1)
    integral = (dt / 2 * (beta_last + beta_now) + dt * (f_u @ held)
                + dt ** 2 / 12 * (a_last + b_last @ held - a_now - b_now @ held))
    e_next = ca.exp(-gain * dt) * e + _phi(gain * dt) * (p_now - p_last - integral)
    memory = ca.vertcat(momentum, beta0, rate_a, *([ca.vec(rate_b)] if in_rate else []))
    loaded = dynamics(x, u, *p) + ca.vertcat(ca.SX.zeros(n, 1), rd.inverse_mass_times(q, tau_ext),
                                            ca.SX.zeros(x.numel() - 2 * n, 1))
    step_inputs = [("x", x)] + ([("u", u)] if uses_u else []) + [("p_hat", p_hat), ("L", gain), ("dt", dt)]
    init, with_load = make_functions([  # one cse: both evaluate the dynamics and factor M(q)
        ("observer_init", with_p(rd, [("x", x)]), [("p_hat", ca.vertcat(ca.SX.zeros(n, 1), memory))],
         "p_hat = [e; p; beta; dbeta" + ("; dbeta_u" if in_rate else "") + "] at the first sample: "
         "e = 0, p = M(q) dq, beta = d/dt(M) dq - N + F at u = 0, dbeta = its rate a(x)"
         + (", dbeta_u = d(rate)/du" if in_rate else "")),
        ("dynamics_load", with_p(rd, [("x", x), ("u", u), ("tau_ext", tau_ext)]), [("dx", loaded)],
         "dynamics with an external joint torque tau_ext on the links: M ddq + N = F + tau_ext")])
    update = ca.Function("update", [started] + ([u] if uses_u else []) + [p_hat, gain, dt] + p,
                         [ca.vertcat(e_next, started[n:]), gain * e_next], {"cse": True})
    parameters = (PARAMS,) if p else ()
    steps = [Step(init.function, ("x",) + parameters, ("~started",), "observer_init"),
             Step(update, ("~started",) + (("u",) if uses_u else ()) + ("p_hat", "L", "dt") + parameters,
                  ("p_hat_next", "tau_ext_hat"))]
    return [
        init,
        compose("observer_step", with_p(rd, step_inputs), steps, ["p_hat_next", "tau_ext_hat"],
                "momentum observer, x the next sample dt later" + (", u held since the last" if uses_u else "")
                + ": e+ = exp(-L dt) e + (1 - exp(-L dt))/(L dt) (M dq - p - int beta), int beta = dt/2 (beta "
                "+ beta(x)) + dt^2/12 (dbeta - dbeta(x))" + (" + dt F_u u" if in_force else "")
                + "; tau_ext_hat = L e+ -> tau_ext as L/(s + L)"),
        with_load,
    ], layout
