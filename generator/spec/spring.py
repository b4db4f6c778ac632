"""An elastic joint's declared spring τ_s(φ) of the deflection φ = θ − q (`elastic.spring`) and its
motor friction f(θ̇) (`elastic.motor_friction`), per joint."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .expressions import ExpressionError, sympy_module, to_casadi
from .scope import Expr, Scope, Symbol, per_joint_exprs
from .yamlnode import Node

VALIDATION_POINTS = 201
UNSUPPORTED = (("spring", "a nonlinear spring", "Give a constant stiffness."),
               ("motor_friction", "motor friction", "Use motor_damping."),
               ("spring_damping", "spring damping", "Remove spring_damping (an ideal spring)."))


LOSS_KEYS = ("motor_friction", "spring_damping")


def parse_losses(scope: Scope, fields: dict[str, Node], n: int, velocity: tuple, mixed: bool, drive) -> dict:
    """{motor_friction: f(θ̇), dtheta: its symbol θ̇, spring_damping: D_s > 0} of an elastic or vsa
    section (the fields of `Transmission` and `VariableStiffness`), each empty when not declared. These, and a nonlinear spring, are not built on mixed arms or for the
    complete model yet: refused with the field's location."""
    reduced = drive.coupling == drive.design_model == "reduced"
    for key, what, hint in UNSUPPORTED:
        if key in fields and (mixed or not reduced):
            raise fields[key].error(f"{what} is not supported {'on mixed arms' if mixed else 'with the complete model'} "
                                    "yet", hint)
    friction, dtheta = parse_friction(scope, fields, n, velocity) if "motor_friction" in fields else ((), None)
    damping = per_joint_exprs(scope, fields, "spring_damping", n, True) if "spring_damping" in fields else ()
    return {"motor_friction": friction, "dtheta": dtheta, "spring_damping": damping}


def parse_spring(scope: Scope, fields: dict[str, Node], n: int, deflection: tuple
                 ) -> tuple[tuple[Expr, ...], tuple[Expr, ...], Symbol]:
    """(stiffness τ_s'(0), spring τ_s, φ) of `fields["spring"]`, validated over the deflection range."""
    sympy = sympy_module()
    phi = sympy.Symbol("phi", real=True)
    spring = per_joint_exprs(scope, fields, "spring", n, False, {"phi": phi})
    try:
        _validate(spring, phi, fields["spring"], deflection, {k: float(v) for k, v in scope.runtime})
    except ExpressionError as exc:
        raise fields["spring"].error(f"spring: {exc}") from None
    return tuple(sympy.diff(e, phi).subs(phi, 0) for e in spring), spring, phi


def _validate(spring: tuple[Expr, ...], phi: Symbol, node: Node, deflection: tuple, runtime: dict) -> None:
    """Per joint over the declared deflection range: τ_s(0) = 0 and τ_s strictly increasing (τ_s' > 0),
    evaluated at VALIDATION_POINTS points, runtime parameters at their nominal values."""
    for i, expr in enumerate(spring):
        at_zero = float(_probe(expr, phi, runtime, np.zeros(1))[0])
        if not abs(at_zero) <= 1e-12:
            raise node.error(f"joint {i + 1}: the spring torque at zero deflection is {at_zero:.6g}, must be 0")
        phis = np.linspace(*deflection[i], VALIDATION_POINTS)
        slopes = _probe(sympy_module().diff(expr, phi), phi, runtime, phis)
        if np.any(~np.isfinite(slopes)) or np.any(slopes <= 0):
            k = int(np.argmin(np.where(np.isfinite(slopes), slopes, -np.inf)))
            raise node.error(f"joint {i + 1}: the spring torque is not strictly increasing over the deflection range "
                             f"[{deflection[i][0]:g}, {deflection[i][1]:g}]: its slope at phi = {phis[k]:.4g} is "
                             f"{slopes[k]:.4g}", "The spring torque must grow with the deflection theta - q.")


def parse_friction(scope: Scope, fields: dict[str, Node], n: int, velocity: tuple
                   ) -> tuple[tuple[Expr, ...], Symbol]:
    """(f, θ̇) of `fields["motor_friction"]`: per joint a smooth torque of the motor velocity `dtheta`
    (e.g. Coulomb fc*tanh(dtheta/eps), Stribeck terms), f(0) = 0 and dissipative, f(v) v >= 0, at
    VALIDATION_POINTS points of the velocity range."""
    sympy = sympy_module()
    dtheta = sympy.Symbol("dtheta", real=True)
    friction = per_joint_exprs(scope, fields, "motor_friction", n, False, {"dtheta": dtheta})
    runtime = {k: float(v) for k, v in scope.runtime}
    node = fields["motor_friction"]
    try:
        for i, expr in enumerate(friction):
            velocities = np.linspace(*velocity[i], VALIDATION_POINTS)
            torque = _probe(expr, dtheta, runtime, velocities)
            at_rest = float(_probe(expr, dtheta, runtime, np.zeros(1))[0])
            if not abs(at_rest) <= 1e-12:
                raise node.error(f"joint {i + 1}: the motor friction at rest is {at_rest:.6g}, must be 0")
            if np.any(~np.isfinite(torque)) or np.any(torque * velocities < 0):
                k = int(np.argmin(np.where(np.isfinite(torque), torque * velocities, -np.inf)))
                raise node.error(f"joint {i + 1}: the motor friction is not dissipative over the velocity range: "
                                 f"f({velocities[k]:.4g}) = {torque[k]:.4g}", "Friction must oppose the motion.")
    except ExpressionError as exc:
        raise node.error(f"motor_friction: {exc}") from None
    return friction, dtheta


def _probe(expr: Expr, symbol: Symbol, runtime: dict, points: np.ndarray) -> np.ndarray:
    """expr(symbol) at the points (runtime parameters at their nominal values)."""
    probe = ca.SX.sym("v")
    f = ca.Function("probe", [probe], [ca.SX(to_casadi(expr, {**runtime, symbol: probe}))])
    return np.array(f.map(len(points))(points)).ravel()
