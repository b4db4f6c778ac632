"""The elastic joints' spring: τ_s(φ) per joint of the deflection φ = θ − q, linear or declared.

    τ_s(φ) = K φ (linear), or the model's expression (`elastic.spring`), with slope K(φ) = τ_s'(φ)
    and curvature τ_s''(φ), elementwise. Along a trajectory the spring's torque derivatives are
    Ṡ = K(φ) φ̇ and S̈ = K(φ) φ̈ + τ_s''(φ) φ̇², and its inverse φ = τ_s⁻¹(w) is w/K for the linear
    spring and NEWTON_STEPS fixed Newton steps φ ← φ − (τ_s(φ) − w)/K(φ) from φ₀ = w/K(0) otherwise.
    τ_s is strictly increasing over the deflection range (validated at parse), so the steps are
    monotone for a spring that is convex or concave on each side of zero (hardening or softening);
    the relative residual |τ_s(φ) − w| / (1 + |w|) is returned for the `not_converged` guard.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..dynamics.rigid_dynamics import RigidDynamics, sx_vector
from ..spec.actuators import Transmission
from ..spec.expressions import sympy_module, to_casadi
from ..spec.scope import Symbol

NEWTON_STEPS = 12
NEWTON_TOLERANCE = {"double": 1e-10, "float": 1e-4}  # relative residual of the spring inverse
SLOPE_MIN = 1e-9  # N m/rad: a spring slope at or below this makes Q singular


@dataclass(frozen=True)
class Spring:
    transmission: Transmission
    rd: RigidDynamics

    @property
    def linear(self) -> bool:
        return not self.transmission.spring

    def _elementwise(self, exprs, phi: ca.SX) -> ca.SX:
        return _per_joint(exprs, self.transmission.phi, phi, self.rd)

    def _derivative(self, order: int) -> tuple:
        return tuple(sympy_module().diff(e, self.transmission.phi, order) for e in self.transmission.spring)

    def torque(self, phi: ca.SX) -> ca.SX:
        """τ_s(φ)."""
        if self.linear:
            return sx_vector(self.transmission.stiffness, self.rd) * phi
        return self._elementwise(self.transmission.spring, phi)

    def slope(self, phi: ca.SX) -> ca.SX:
        """K(φ) = τ_s'(φ)."""
        if self.linear:
            return sx_vector(self.transmission.stiffness, self.rd)
        return self._elementwise(self._derivative(1), phi)

    def curvature(self, phi: ca.SX) -> ca.SX:
        """τ_s''(φ) (zero for the linear spring)."""
        if self.linear:
            return ca.SX.zeros(phi.shape)
        return self._elementwise(self._derivative(2), phi)

    def inverse(self, w: ca.SX) -> tuple[ca.SX, ca.SX | None]:
        """φ with τ_s(φ) = w, and the relative residual (None where the inverse is exact)."""
        stiffness = sx_vector(self.transmission.stiffness, self.rd)
        phi = w / stiffness
        if self.linear:
            return phi, None
        for _ in range(NEWTON_STEPS):
            phi = phi - (self.torque(phi) - w) / self.slope(phi)
        return phi, ca.mmax(ca.fabs(self.torque(phi) - w) / (1 + ca.fabs(w)))

    def guards(self, phi: ca.SX, residual: ca.SX | None = None) -> list:
        """The domain of a nonlinear spring's laws: slope K(φ) > 0 (Q regular), the inverse converged."""
        if self.linear:
            return []
        out = [("singular_decoupling", ca.mmin(self.slope(phi)) - SLOPE_MIN)]
        if residual is not None:
            out.insert(0, ("not_converged", {p: NEWTON_TOLERANCE[p] - residual for p in NEWTON_TOLERANCE}))
        return out


def motor_friction(transmission: Transmission, rd: RigidDynamics, dtheta: ca.SX) -> ca.SX:
    """f(θ̇) per joint, the declared motor friction (zero without one): B θ̈ + τ_s + D_m θ̇ + f(θ̇) = τ."""
    if not transmission.motor_friction:
        return ca.SX.zeros(dtheta.shape)
    return _per_joint(transmission.motor_friction, transmission.dtheta, dtheta, rd)


def _per_joint(exprs, symbol: Symbol, values: ca.SX, rd: RigidDynamics) -> ca.SX:
    """expr_i(symbol = values[i]) per joint, the runtime parameters as rd's p."""
    return ca.vertcat(*[to_casadi(e, rd.substitution | {symbol: values[i]}) for i, e in enumerate(exprs)])
