"""Time derivatives of inverse dynamics along a jet, by Taylor-mode Newton-Euler (on CasADi SX).

Given the jet of a joint trajectory, [q, q̇, q̈, …, q^(K+2)], `rnea_jet` returns the time
derivatives τ, τ̇, …, τ^(K) of τ(t) = RNEA(q, q̇, q̈) + D q̇ = M(q) q̈ + N(q, q̇). It propagates the
derivatives of every spatial quantity through the recursion itself (the Newton-Euler
formulation of the elastic-joint literature, e.g. De Luca & Ferrajoli 2009, "A modified
Newton-Euler method for dynamic computations in robot fault detection and control"), instead
of differentiating the expression graph of RNEA K times with nested first-order passes.

Body coordinates: body i has the motion transform X_i(q_i) from its parent and joint motion
subspace S_i (constant in body coordinates). For a one-degree-of-freedom joint
X_i(q_i) = X_J(q_i) X_origin with X_J = exp(−q_i S_i×), hence

    d/dt X_i = −(ω_i ×) X_i,          ω_i := S_i q̇_i,
    d/dt X_iᵀ = X_iᵀ (ω_i ×*),

so only X_i itself (never its derivatives) is applied to vectors. With y = X_i u:

    ẏ = X_i u̇ − ω_i × y,
    y^(k) = d^(k−1)/dt^(k−1) (X_i u̇) − Σ_{j<k} C(k−1, j) ω_i^(j) × y^(k−1−j),

a recursion over T[m][k] = d^k/dt^k (X_i u^(m)) (`_transform_jet`). For the force going back
to the parent, d^k/dt^k (X_iᵀ f) = X_iᵀ h_k with h_0 = f, h_k = ḣ_{k−1} + ω_i ×* h_{k−1}
(`_transform_back_jet`). The remaining RNEA terms are products, differentiated by Leibniz:

    v_i = X_i v_λ + S_i q̇_i,
    a_i = X_i a_λ + S_i q̈_i + v_i × ω_i,                 a_0 = −a_gravity,
    f_i = I_i a_i + v_i ×* (I_i v_i),
    f_λ += X_iᵀ f_i,       τ_i = S_iᵀ f_i.

In body coordinates the acceleration is the derivative of the velocity's coordinates plus the
carried gravity: d/dt v_i = −ω_i × (v_i − S_i q̇_i) + X_i a_λ + S_i q̈_i = a_i − X_i (a_λ − v̇_λ), so

    a_i = v̇_i + γ_i,       γ_i = X_i γ_λ,   γ_0 = −a_gravity   (a pure linear vector),
    f_i^(k) = Σ_j C(k, j) v_i^(j) ×* (I_i v_i^(k−j)) + I_i γ_i^(k) + I_i v_i^(k+1).

The velocity jet goes one order higher (to q^(K+2)), and no acceleration jet is propagated:
I_i v_i^(k) serves the product terms and the acceleration term alike, and γ's jet is a rotated
3-vector. The top term is added last, so that a pass with a zero top entry and a pass with a
set one share every other term (CasADi's cse merges equal sums, not reordered ones).

τ^(k) is affine in the top entry q^(k+2) with slope M(q): τ^(k) = M(q) q^(k+2) + τ^(k)|_{q^(k+2)=0}.
This is what the elastic family solves with one LDLᵀ factorization of M (see
`generator/families/elastic.py`). Constant zeros fold in SX, so a zero top entry costs nothing.
"""

from __future__ import annotations

from math import comb

import casadi as ca

from . import multibody as mb
from .spatial import RigidInertia, Transform, cross_force, cross_motion


def _scaled(c: int, v: ca.SX) -> ca.SX:
    return v if c == 1 else c * v


def _transform_jet(x: Transform, u_jet: list, omega_jet: list, order: int) -> list:
    """[d^k/dt^k (X u)]_{k ≤ order} from X, the jet of u and the jet of ω (d/dt X = −ω× X)."""
    table = {(m, 0): x.motion(u_jet[m]) for m in range(order + 1)}
    for k in range(1, order + 1):
        for m in range(order - k + 1):
            acc = table[(m + 1, k - 1)]
            for j in range(k):
                acc = acc - _scaled(comb(k - 1, j), cross_motion(omega_jet[j], table[(m, k - 1 - j)]))
            table[(m, k)] = acc
    return [table[(0, k)] for k in range(order + 1)]


def _transform_back_jet(x: Transform, f_jet: list, omega_jet: list, order: int) -> list:
    """[d^k/dt^k (Xᵀ f)]_{k ≤ order}: Xᵀ h_k with h_0 = f, h_k = ḣ_{k−1} + ω ×* h_{k−1}."""
    h = list(f_jet)  # h_k^(m) for the current k, m = 0 .. order − k
    out = [x.force_back(h[0])]
    for k in range(1, order + 1):
        h = [h[m + 1] + sum((_scaled(comb(m, j), cross_force(omega_jet[j], h[m - j])) for j in range(m + 1)),
                            ca.SX.zeros(6, 1))
             for m in range(order - k + 1)]
        out.append(x.force_back(h[0]))
    return out


def _omegas(body: mb.Body, jet: list, i: int, count: int) -> list:
    """ω_i^(k) = S_i q_i^(k+1), k < count."""
    return [body.subspace * jet[k + 1][i] for k in range(count)]


def _forward(model: mb.TreeModel, jet: list, top: int) -> tuple[list, list, list]:
    """The joint transforms, and per body v^(k) for k ≤ top and γ^(k) for k < top, from
    jet = [q, q̇, …, q^(top+1)] (v_i = X_i v_λ + S_i q̇_i, γ_i = X_i γ_λ, γ_0 = −a_gravity)."""
    xs = mb.joint_transforms(model, jet[0])
    zero6 = ca.SX.zeros(6, 1)
    base = [mb.base_acceleration(model, True)] + [zero6] * (top - 1)
    vel, gravity = [], []
    for i, body in enumerate(model.bodies):
        omega = _omegas(body, jet, i, top)
        if body.parent >= 0:
            xv, gp = _transform_jet(xs[i], vel[body.parent], omega, top), gravity[body.parent]
        else:
            xv, gp = [zero6] * (top + 1), base
        gravity.append(_transform_jet(xs[i], gp, omega, top - 1))
        vel.append([xv[k] + body.subspace * jet[k + 1][i] for k in range(top + 1)])
    return xs, vel, gravity


def _backward(model: mb.TreeModel, xs: list, jet: list, body_jets: list) -> list:
    """[S_iᵀ F_i^(k)]_i for k ≤ K: F_i = body_jets[i] + Σ_children X_cᵀ F_c, its jet by `_transform_back_jet`."""
    order = len(body_jets[0]) - 1
    accumulated = [list(f) for f in body_jets]
    out = [[None] * model.n for _ in range(order + 1)]
    for i in reversed(range(model.n)):
        body = model.bodies[i]
        for k in range(order + 1):
            out[k][i] = ca.dot(body.subspace, accumulated[i][k])
        if body.parent >= 0:
            back = _transform_back_jet(xs[i], accumulated[i], _omegas(body, jet, i, order), order)
            accumulated[body.parent] = [accumulated[body.parent][k] + back[k] for k in range(order + 1)]
    return [ca.vertcat(*out[k]) for k in range(order + 1)]


def rnea_jet(model: mb.TreeModel, jet: list, friction: ca.SX | None = None) -> list:
    """τ^(k), k = 0 .. K, of τ = RNEA(q, q̇, q̈) (+ D q̇) along jet = [q, q̇, …, q^(K+2)]."""
    order = len(jet) - 3
    if order < 0:
        raise ValueError("a jet needs at least q, dq, ddq")
    xs, vel, gravity = _forward(model, jet, order + 1)
    forces = []
    for body, v, g in zip(model.bodies, vel, gravity):
        inertia = RigidInertia.of(body.inertia)
        iv = [inertia.times(vk) for vk in v]
        forces.append([sum((_scaled(comb(k, j), cross_force(v[j], iv[k - j])) for j in range(k + 1)),
                           inertia.times(g[k])) + iv[k + 1] for k in range(order + 1)])
    out = _backward(model, xs, jet, forces)
    if friction is not None:
        out = [out[k] + friction * jet[k + 1] for k in range(order + 1)]
    return out


def momentum_jet(model: mb.TreeModel, jet: list) -> list:
    """p^(k), k = 0 .. K, of the generalized momentum p = M(q) q̇ along jet = [q, q̇, …, q^(K+1)].

    p_i = S_iᵀ H_i with H_i = I_i v_i + Σ_children X_cᵀ H_c, the composite momentum in body
    coordinates; the body momentum's jet is I_i v_i^(k) (I_i is constant there), carried up like
    the forces. The velocity jets are `rnea_jet`'s own, so a Function with both computes them once.
    """
    order = len(jet) - 2
    if order < 0:
        raise ValueError("a jet needs at least q, dq")
    xs, vel, _ = _forward(model, jet, order)
    momenta = [[RigidInertia.of(body.inertia).times(vk) for vk in v] for body, v in zip(model.bodies, vel)]
    return _backward(model, xs, jet, momenta)
