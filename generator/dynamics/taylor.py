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

a recursion over T[m][k] = d^k/dt^k (X_i u^(m)) (`_transform_jet`). For a force going back
to the parent, d^k/dt^k (X_iᵀ f) = X_iᵀ h_k with h_0 = f, h_k = ḣ_{k−1} + ω_i ×* h_{k−1}
(`_transform_back_jet`); a point's coordinates alike with the rotation R_i of X_i.

No body force is formed. Each joint torque is the projection of Euler's equation for the
subtree the joint carries, in body i's moving coordinates (the derivative of a vector's
coordinates plus the frame's motion):

    τ_i = S_iᵀ (Ḣ_i + v_i ×* H_i + W_i),
    v_i = X_i v_λ + S_i q̇_i,                      H_i = I_i v_i + Σ_children X_cᵀ H_c,
    W_i = [c_i × γ_i; m_i γ_i],                   c_i = h_i + Σ_children (R_c c_c + m_c r_c),

H_i the subtree's momentum, W_i the wrench that holds its weight (γ_i = X_i γ_λ, γ_0 = −a_gravity, a
pure linear vector), c_i its first moment of mass (h_i = m c̄ of body i itself), m_i its mass, and
(R_c, r_c) the pose of child c (d/dt (R_c y) = R_c (ẏ + ω_c × y), d/dt r_c = R_c times the linear
part of ω_c). Differentiated by Leibniz:

    τ_i^(k) = S_iᵀ (H_i^(k+1) + Σ_m C(k, m) (v_i^(m) ×* H_i^(k−m) + [c_i^(m) × γ_i^(k−m); 0]) + [0; m_i γ_i^(k)]).

Only S_iᵀ of each cross term is formed: one component for a joint about a coordinate axis, 4
products where the body forces of Newton-Euler, f_i^(k) = Σ_j C(k, j) v_i^(j) ×* (I_i v_i^(k−j))
+ I_i γ_i^(k) + I_i v_i^(k+1) carried back as F_i (τ_i^(k) = S_iᵀ F_i^(k)), need 18. Both forms are
kept (`FORMS`, the same values up to rounding): a planar arm's body forces are sparse themselves,
and `RigidDynamics.inverse_jet` inlines whichever has fewer operations for the tree (the Panda's
jets of orders 0 to 2: 3,482 operations in the momentum form, 3,969 in the body forces; a planar
two-link arm: 298 and 285). The velocity jet goes one order higher (to q^(K+2)) and the
momentum's with it; the top term (S_iᵀ H_i^(k+1), I_i v_i^(k+1)) is added last, so that a pass
with a zero top entry and a pass with a set one share every other term (CasADi's cse merges equal
sums, not reordered ones).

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


def _back_jet(apply, cross, f_jet: list, omega_jet: list, order: int) -> list:
    """[d^k/dt^k (A f)]_{k ≤ order} for an A with d/dt A = A (ω ⋆): A h_k with h_0 = f, h_k = ḣ_{k−1} + ω ⋆ h_{k−1}
    (A = X_iᵀ on forces with ⋆ = ×*, or the rotation R_i on 3-vectors with ⋆ = ω's angular part ×)."""
    h = list(f_jet)  # h_k^(m) for the current k, m = 0 .. order − k
    out = [apply(h[0])]
    for k in range(1, order + 1):
        h = [h[m + 1] + sum((_scaled(comb(m, j), cross(omega_jet[j], h[m - j])) for j in range(m + 1)),
                            ca.SX.zeros(h[0].shape))
             for m in range(order - k + 1)]
        out.append(apply(h[0]))
    return out


def _transform_back_jet(x: Transform, f_jet: list, omega_jet: list, order: int) -> list:
    """[d^k/dt^k (Xᵀ f)]_{k ≤ order}: Xᵀ h_k with h_0 = f, h_k = ḣ_{k−1} + ω ×* h_{k−1}."""
    return _back_jet(x.force_back, cross_force, f_jet, omega_jet, order)


def _rotation_back_jet(x: Transform, y_jet: list, omega_jet: list, order: int) -> list:
    """[d^k/dt^k (R y)]_{k ≤ order} of 3-vectors, R the child-to-parent rotation of X (d/dt R = R (ω_ang ×))."""
    return _back_jet(lambda y: x.rotation @ y, lambda w, y: ca.cross(w[:3], y), y_jet, omega_jet, order)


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


def _composite(model: mb.TreeModel, xs: list, jet: list, body_jets: list) -> list:
    """Per body the jet of its subtree's sum A_i = body_jets[i] + Σ_children X_cᵀ A_c (forces, momenta) in its
    own coordinates, the children's terms by `_transform_back_jet`."""
    order = len(body_jets[0]) - 1
    accumulated = [list(f) for f in body_jets]
    for i in reversed(range(model.n)):
        body = model.bodies[i]
        if body.parent >= 0:
            back = _transform_back_jet(xs[i], accumulated[i], _omegas(body, jet, i, order), order)
            accumulated[body.parent] = [accumulated[body.parent][k] + back[k] for k in range(order + 1)]
    return accumulated


def _body_momenta(model: mb.TreeModel, vel: list) -> list:
    """Per body the jet of its own momentum, I_i v_i^(k) (I_i is constant in body coordinates)."""
    return [[RigidInertia.of(body.inertia).times(vk) for vk in v] for body, v in zip(model.bodies, vel)]


def _first_moments(model: mb.TreeModel, xs: list, jet: list, order: int) -> tuple[list, list]:
    """Per body the jet (k ≤ order) of its subtree's first moment of mass c_i = Σ m_b p_b (p_b the centre of mass of
    body b in body i's coordinates), and the subtree's mass: c_λ = h_λ + Σ_children (R_c c_c + m_c r_c), where
    d/dt (R_c y) = R_c (ẏ + ω_c × y) and d/dt r_c = R_c v_c (ω_c, v_c: the angular and linear parts of S_c q̇_c)."""
    inertias = [RigidInertia.of(body.inertia) for body in model.bodies]
    masses = [inertia.mass for inertia in inertias]
    zero3 = ca.SX.zeros(3, 1)
    moments = [[inertia.first] + [zero3] * order for inertia in inertias]
    for i in reversed(range(model.n)):
        body, x = model.bodies[i], xs[i]
        if body.parent < 0:
            continue
        omega = _omegas(body, jet, i, order)
        back = _rotation_back_jet(x, moments[i], omega, order)
        parent = body.parent
        moments[parent] = [moments[parent][0] + back[0] + masses[i] * x.translation] + [
            moments[parent][k] + back[k] + masses[i] * (x.rotation @ omega[k - 1][3:]) for k in range(1, order + 1)]
        masses[parent] = masses[parent] + masses[i]
    return moments, masses


def _backward(model: mb.TreeModel, xs: list, jet: list, body_jets: list) -> list:
    """[S_iᵀ A_i^(k)]_i for k ≤ K of the subtree sums A_i of `_composite`."""
    accumulated = _composite(model, xs, jet, body_jets)
    return [ca.vertcat(*[ca.dot(body.subspace, accumulated[i][k]) for i, body in enumerate(model.bodies)])
            for k in range(len(body_jets[0]))]


def _torques_by_forces(model: mb.TreeModel, xs: list, jet: list, vel: list, gravity: list, order: int) -> list:
    """τ^(k) = S_iᵀ F_i^(k), F_i the subtree sum of the body forces
    f_i^(k) = Σ_j C(k, j) v_i^(j) ×* (I_i v_i^(k−j)) + I_i γ_i^(k) + I_i v_i^(k+1)."""
    forces = []
    for body, v, g in zip(model.bodies, vel, gravity):
        inertia = RigidInertia.of(body.inertia)
        iv = [inertia.times(vk) for vk in v]
        forces.append([sum((_scaled(comb(k, j), cross_force(v[j], iv[k - j])) for j in range(k + 1)),
                           inertia.times(g[k])) + iv[k + 1] for k in range(order + 1)])
    return _backward(model, xs, jet, forces)


def _torques_by_momentum(model: mb.TreeModel, xs: list, jet: list, vel: list, gravity: list, order: int) -> list:
    """τ_i^(k) = S_iᵀ (H_i^(k+1) + Σ_m C(k, m) (v_i^(m) ×* H_i^(k−m) + [c_i^(m) × γ_i^(k−m); 0]) + [0; m_i γ_i^(k)])."""
    momenta = _composite(model, xs, jet, _body_momenta(model, vel))
    moments, masses = _first_moments(model, xs, jet, order)
    out = []
    for k in range(order + 1):
        torques = []
        for i, body in enumerate(model.bodies):
            s, v, h, c, g = body.subspace, vel[i], momenta[i], moments[i], gravity[i]
            terms = sum((_scaled(comb(k, m), ca.dot(s, cross_force(v[m], h[k - m]))
                                 + ca.dot(s[:3], ca.cross(c[m], g[k - m][3:]))) for m in range(k + 1)), ca.SX(0))
            torques.append(terms + ca.dot(s[3:], masses[i] * g[k][3:]) + ca.dot(s, h[k + 1]))
        out.append(ca.vertcat(*torques))
    return out


# The two exact forms of the torque jets (the module's docstring); `RigidDynamics` keeps the cheaper per tree.
FORMS = {"momentum": _torques_by_momentum, "forces": _torques_by_forces}


def rnea_jets(model: mb.TreeModel, jet: list, friction: ca.SX | None = None, forms=tuple(FORMS)) -> tuple:
    """τ^(k), k = 0 .. K, of τ = RNEA(q, q̇, q̈) (+ D q̇) along jet = [q, q̇, …, q^(K+2)], once in each of
    `forms` (of `FORMS`: the same values up to rounding), from one forward pass."""
    order = len(jet) - 3
    if order < 0:
        raise ValueError("a jet needs at least q, dq, ddq")
    xs, vel, gravity = _forward(model, jet, order + 1)
    out = tuple(FORMS[form](model, xs, jet, vel, gravity, order) for form in forms)
    return out if friction is None else tuple([o[k] + friction * jet[k + 1] for k in range(order + 1)] for o in out)


def rnea_jet(model: mb.TreeModel, jet: list, friction: ca.SX | None = None, form: str = "momentum") -> list:
    """τ^(k), k = 0 .. K, in one of the `FORMS` (`rnea_jets`)."""
    return rnea_jets(model, jet, friction, (form,))[0]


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
    return _backward(model, xs, jet, _body_momenta(model, vel))
