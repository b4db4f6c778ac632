"""An elastic joint's declared spring: τ_s(φ) per joint of the deflection φ = θ − q (`elastic.spring`)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import sympy

from .expressions import ExpressionError, to_casadi
from .scope import Expr, Scope, per_joint_exprs
from .yamlnode import Node

VALIDATION_POINTS = 201


def parse_spring(scope: Scope, fields: dict[str, Node], n: int, deflection: tuple
                 ) -> tuple[tuple[Expr, ...], tuple[Expr, ...], sympy.Symbol]:
    """(stiffness τ_s'(0), spring τ_s, φ) of `fields["spring"]`, validated over the deflection range."""
    phi = sympy.Symbol("phi", real=True)
    spring = per_joint_exprs(scope, fields, "spring", n, False, {"phi": phi})
    try:
        _validate(spring, phi, fields["spring"], deflection, {k: sympy.Float(v) for k, v in scope.runtime})
    except ExpressionError as exc:
        raise fields["spring"].error(f"spring: {exc}") from None
    return tuple(sympy.diff(e, phi).subs(phi, 0) for e in spring), spring, phi


def _validate(spring: tuple[Expr, ...], phi: sympy.Symbol, node: Node, deflection: tuple, runtime: dict) -> None:
    """Per joint over the declared deflection range: τ_s(0) = 0 and τ_s strictly increasing (τ_s' > 0),
    evaluated at VALIDATION_POINTS points, runtime parameters at their nominal values."""
    probe = ca.SX.sym("phi")

    def values(expr: Expr, points: np.ndarray) -> np.ndarray:
        f = ca.Function("probe", [probe], [ca.SX(to_casadi(expr.xreplace(runtime), {phi: probe}))])
        return np.array(f.map(len(points))(points)).ravel()
    for i, expr in enumerate(spring):
        at_zero = float(values(expr, np.zeros(1))[0])
        if not abs(at_zero) <= 1e-12:
            raise node.error(f"joint {i + 1}: the spring torque at zero deflection is {at_zero:.6g}, must be 0")
        phis = np.linspace(*deflection[i], VALIDATION_POINTS)
        slopes = values(sympy.diff(expr, phi), phis)
        if np.any(~np.isfinite(slopes)) or np.any(slopes <= 0):
            k = int(np.argmin(np.where(np.isfinite(slopes), slopes, -np.inf)))
            raise node.error(f"joint {i + 1}: the spring torque is not strictly increasing over the deflection range "
                             f"[{deflection[i][0]:g}, {deflection[i][1]:g}]: its slope at phi = {phis[k]:.4g} is "
                             f"{slopes[k]:.4g}", "The spring torque must grow with the deflection theta - q.")
