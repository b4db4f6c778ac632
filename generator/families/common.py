"""Pieces every family builder shares."""

from __future__ import annotations

import casadi as ca

from ..dynamics import multibody as mb
from ..dynamics.rigid_dynamics import RigidDynamics


def with_p(rd: RigidDynamics, inputs: list) -> list:
    """Runtime parameters, when declared, are the last input of every function."""
    return inputs + [("p", rd.p)] if rd.p.numel() else inputs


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
