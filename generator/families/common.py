"""Pieces every family builder shares."""

from __future__ import annotations

import casadi as ca

from ..rigid_dynamics import RigidDynamics


def with_p(rd: RigidDynamics, inputs: list) -> list:
    """Runtime parameters, when declared, are the last input of every function."""
    return inputs + [("p", rd.p)] if rd.p.numel() else inputs


def time_derivative(expr: ca.SX, jet: list[ca.SX]) -> ca.SX:
    """d/dt expr(j_0, …, j_k) along a jet, where d/dt j_i = j_{i+1}: uses j_0..j_{k+1}."""
    return ca.jtimes(expr, ca.vertcat(*jet[:-1]), ca.vertcat(*jet[1:]))
