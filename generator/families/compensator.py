"""The dynamic compensator of an extended model: u(x, ξ, w), ξ̇(x, ξ, w) and its exact sampled step.

The extension algorithm (`linearize.extension`) returns the plant input u and the compensator
rate ξ̇ as functions of the extended state and the new inputs w. When ξ̇ = F ξ + E w with
constant F, E and F nilpotent (integrator chains, the case of pure delays), the zero-order-hold
step over dt is exact and finite:

    ξ(t + dt) = Σ_{k<m} F^k dt^k / k! ξ(t) + Σ_{k<m} F^k dt^{k+1} / (k+1)! E w,   m = dim ξ,

and the plant input held over the interval is u(x, ξ(t + dt/2), w): the midpoint value of u along
the compensator's exact path with x frozen, an O(dt²) approximation of its mean over the
interval (for planar2_elastic_complete at 10 kHz it cuts the tracking error 12-fold against u at
the start of the interval). Other compensators (ξ̇ depending on x) have no such step; they get
`compensator` only.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .model import GeneratedFunction, make_function


def integrator_chains(xi_rate: ca.SX, x: ca.SX, xi: ca.SX, w: ca.SX) -> tuple[np.ndarray, np.ndarray] | None:
    """(F, E) when ξ̇ = F ξ + E w with constant F, E and F nilpotent; else None."""
    if ca.depends_on(xi_rate, x):
        return None
    f_sx, e_sx = ca.jacobian(xi_rate, xi), ca.jacobian(xi_rate, w)
    if not (f_sx.is_constant() and e_sx.is_constant()):
        return None
    f, e = np.array(ca.DM(f_sx)), np.array(ca.DM(e_sx))
    if np.any(np.linalg.matrix_power(f, max(1, len(f))) != 0):
        return None
    return f, e


def zoh_step(f: np.ndarray, e: np.ndarray, xi: ca.SX, w: ca.SX, dt: ca.SX) -> ca.SX:
    """The exact ZOH step of ξ̇ = F ξ + E w for nilpotent F (finite exponential series)."""
    m = len(f)
    power = np.eye(m)
    out = ca.SX.zeros(m, 1)
    for k in range(m):
        out += ca.DM(power) @ xi * dt ** k / math.factorial(k) + ca.DM(power @ e) @ w * dt ** (k + 1) / math.factorial(k + 1)
        power = power @ f
    return out


def functions(inputs: list[tuple[str, ca.SX]], x: ca.SX, xi: ca.SX, w: ca.SX, plant_input: ca.SX, xi_rate: ca.SX,
              input_name: str, p: list) -> list[GeneratedFunction]:
    """`compensator(inputs…, w) -> (u, dxi)` and, for integrator chains, `compensator_step(inputs…, w, dt)
    -> (u, xi_next)`; `inputs` name the state arguments (x, or x and xi), `p` the runtime parameters."""
    made = [make_function("compensator", inputs + [("w", w)] + p, [(input_name, plant_input), ("dxi", xi_rate)],
                          "the dynamic compensator of the extension: plant input u(x, xi, w), dxi/dt = rate(x, xi, w)")]
    chains = integrator_chains(xi_rate, x, xi, w)
    if chains is not None:
        dt = ca.SX.sym("dt")
        held = ca.substitute([plant_input], [xi], [zoh_step(*chains, xi, w, dt / 2)])[0]
        made.append(make_function(
            "compensator_step", inputs + [("w", w), ("dt", dt)] + p,
            [(input_name, held), ("xi_next", zoh_step(*chains, xi, w, dt))],
            "exact zero-order-hold step of the compensator's integrator chains over dt (w held); the u to "
            "hold is its value at the middle of the interval"))
    return made
