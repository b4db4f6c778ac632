"""Torque feedback with motor-side PD (Albu-Schäffer, Ott, Hirzinger; seed 004's "Passivity Based Robust
Control"), around the feedforward of an elastic arm:

    u = sat(τ_d + K_P (θ_d − θ) + K_D (θ̇_d − θ̇) + K_T (τ_J,d − τ_J) + K_S (τ̇_J,d − τ̇_J))

τ_J = F(x) the joint torque the links feel (M q̈ + N = F: K(θ − q) or the declared spring τ_s(θ − q), the
model's `link_force`), τ̇_J its rate along (q̇, θ̇), and τ_J,d, τ̇_J,d both at the feedforward's state
x_d = (q_d, q̇_d, θ_d, θ̇_d). K_T scales the motor inertia the loop sees to B_θ = B / (1 + K_T) (Ott's
form), K_S damps the joint torque. Per joint the four gains place the two-mass loop (link m = M_ii,
motor B, spring K, motor damping D, at rest at the design configuration) on

    (s² + 2ζ₁ω₁ s + ω₁²)(s² + 2ζ₂ω₂ s + ω₂²) = s⁴ + a₃ s³ + a₂ s² + a₁ s + a₀:
    K_P = a₀ B m / K,  K_D = a₁ B m / K − D,  K_S = (a₃ B − D − K_D) / K,  K_T = ((a₂ − K/m) B − K_P) / K − 1

with the elastic mode damped, not moved (ω₂ = √(K (1/m + 1/B)), ζ₂ = 0.7) and the slow pair at twice the
tracking poles' magnitude (ω₁ = 2 P₀^(1/r), ζ₁ = 1), lowered per joint until 1 + K_T ≥ 1/2 (B_θ ≤ 2B:
a negative B_θ would cancel the spring, the fragility of feedback linearization). The placement is per
joint; the arm couples them. So the gains are then held to the coupled loop: the model's linearization at
rest at the design configuration (under the zero-order hold at the rate, when one is known) closed by the
law's linear part δu = −K_P δθ − K_D δθ̇ − K_T K (δθ − δq) − K_S K (δθ̇ − δq̇) must have every mode decay
with a time constant under DECAY s; ω₁ is halved (at most HALVINGS times) until it does, else the law is
refused. An imported UR10 (wrist links of 5e-4 kg m² against motors of 0.18) needs one halving: its
placed K_T of 393 made the coupled loop unstable (a pole at +15 1/s, 1.3 rad of error on the nominal
plant). Measured on the Panda, the UR5 and the planar arm under ±20 % mass, ±10 % stiffness and motor
inertia (their placed gains pass the coupled test unchanged).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import UserError
from ..families.model import BuiltModel, GeneratedFunction, Step, compose
from ..spec.laws import LawDeclaration
from ..spec.outputs import PARAMS
from .gains import linearization, two_mass
from .riccati import zoh
from .law import channel_bound, saturated
from .motor_side import MotorSide
from .pd import reference_guards

ZETA_ELASTIC, ZETA_SLOW, SLOW_FACTOR, MIN_INERTIA_SCALE = 0.7, 1.0, 2.0, 0.5
DECAY, HALVINGS = 1.0, 8
GAINS = ("kp", "kd", "kt", "ks")
EQUATION = ("u = sat(tau_d + K_P (theta_d - theta) + K_D (dtheta_d - dtheta) + K_T (tau_J_d - tau_J) + K_S (dtau_J_d - "
            "dtau_J)), tau_J = link_force(x)")


def applies(model: BuiltModel, side: MotorSide) -> str | None:
    """Why the law does not apply (None: it does): an elastic arm whose joint torque is a function of q, θ."""
    names = [c.name for c in side.channels]
    if names != ["theta"] or model.link_force is None:
        return (f"the {model.spec.family} family's channels ({', '.join(names)}): the joint torque of a vsa or "
                "antagonistic joint depends on the stiffness state, a rigid joint has none (built for elastic arms)")
    force = model.link_force
    x, u = ca.SX.sym("x", force.size1_in(0)), ca.SX.sym("u", force.size1_in(1))
    p = [ca.SX.sym("p", force.size1_in(2))] if force.n_in() == 3 else []
    n, out = model.spec.n, force(x, u, *p)
    rates = ca.vertcat(x[n:2 * n], x[3 * n:4 * n], u)
    if ca.jacobian(out, rates).nnz():
        return "a joint torque that depends on the speeds or the input (a damper in parallel with the spring)"
    return None


def _placed(joint, damping: np.ndarray, slow: np.ndarray) -> dict[str, np.ndarray]:
    """K_P, K_D, K_T, K_S per joint for the poles of the module, ω₁ lowered until 1 + K_T ≥ MIN_INERTIA_SCALE."""
    b, k, m = joint.inertia, joint.spring, joint.link
    w2 = np.sqrt(k * (1 / m + 1 / b))
    w1 = slow.copy()
    for _ in range(200):
        a3 = 2 * ZETA_SLOW * w1 + 2 * ZETA_ELASTIC * w2
        a2 = w1 ** 2 + w2 ** 2 + 4 * ZETA_SLOW * ZETA_ELASTIC * w1 * w2
        a1 = 2 * ZETA_SLOW * w1 * w2 ** 2 + 2 * ZETA_ELASTIC * w2 * w1 ** 2
        a0 = (w1 * w2) ** 2
        kp = a0 * b * m / k
        kd = a1 * b * m / k - damping
        ks = (a3 * b - damping - kd) / k
        kt = ((a2 - k / m) * b - kp) / k - 1
        low = 1 + kt < MIN_INERTIA_SCALE
        if not low.any():
            return {"kp": kp, "kd": kd, "kt": kt, "ks": ks}
        w1 = np.where(low, 0.98 * w1, w1)
    raise ValueError("no slow pair keeps the motor inertia the loop sees positive")


def coupled_decay(a: np.ndarray, b: np.ndarray, rate: float | None, gains: dict, spring: np.ndarray) -> float:
    """The slowest decay rate (1/s) of the coupled linearized loop closed by the law's linear part (the module's
    δu; sampled by the zero-order hold at `rate` when given): min over modes of −Re λ (continuous) or
    −ln|λ| / T (sampled); negative when a mode grows."""
    feedback = np.hstack([np.diag(-gains["kt"] * spring), np.diag(-gains["ks"] * spring),
                          np.diag(gains["kp"] + gains["kt"] * spring), np.diag(gains["kd"] + gains["ks"] * spring)])
    if rate is None:
        return float(-np.max(np.linalg.eigvals(a - b @ feedback).real))
    ad, bd = zoh(a, b, 1.0 / rate)
    radius = float(np.max(np.abs(np.linalg.eigvals(ad - bd @ feedback))))
    return -np.log(radius) * rate if radius > 0 else float("inf")


def _held_to_the_arm(model: BuiltModel, a, b, joint, damping, slow, declared) -> tuple[dict, int]:
    """The placed gains and the halvings of ω₁ after which the coupled loop (A, B) decays faster than 1/DECAY."""
    given = {key: np.array(declared.gain(key)) for key in GAINS if declared.gain(key)}
    for halvings in range(HALVINGS + 1):
        try:
            placed = _placed(joint, damping, slow / 2 ** halvings)
        except ValueError as exc:
            raise UserError(f"the law passivity on {model.spec.name}: {exc}", declared.location) from None
        if coupled_decay(a, b, model.spec.control_rate, placed | given, joint.spring) >= 1 / DECAY:
            return placed, halvings
    raise UserError(f"the law passivity on {model.spec.name}: no slow pair (w1 down to 1/{2 ** HALVINGS} of the rule's) "
                    f"makes the coupled loop at the design configuration decay within {DECAY:g} s", declared.location,
                    "Give control.gains.passivity (kp, kd, kt, ks), or leave passivity out of control.laws.")


def passivity_gains(model: BuiltModel, side: MotorSide, declared: LawDeclaration) -> tuple[tuple, tuple]:
    """The four gains per joint (given, or placed and held to the coupled loop) and their rules."""
    joint = two_mass(model, side)[0]
    a, b = linearization(model, side)
    c = side.channels[0]
    damping = -joint.inertia * np.diag(a[c.rate:c.rate + c.size, c.rate:c.rate + c.size])
    coefficients = model.spec.gains.coefficients
    slow = SLOW_FACTOR * np.array(coefficients[0]) ** (1 / len(coefficients))
    if all(declared.gain(key) for key in GAINS):
        placed = {key: np.array(declared.gain(key)) for key in GAINS}
        halvings = 0
    else:
        placed, halvings = _held_to_the_arm(model, a, b, joint, damping, slow, declared)
    halved = f", halved {halvings}x for the coupled loop to decay within {DECAY:g} s" if halvings else ""
    rule = ("placed: (s^2 + 2 s w1 + w1^2)(s^2 + 1.4 w2 s + w2^2), w2 = sqrt(K (1/M_ii + 1/B)), w1 = 2 x the "
            f"tracking poles' magnitude (lowered until 1 + K_T >= 0.5{halved})")
    gains = tuple((key, declared.gain(key) or tuple(float(v) for v in placed[key])) for key in GAINS)
    return gains, tuple((key, "given" if declared.gain(key) else rule) for key in GAINS)


def _torques(model: BuiltModel, x: ca.SX, p: list) -> tuple[ca.SX, ca.SX]:
    """τ_J = F(x) and τ̇_J = ∂F/∂x (q̇, 0, θ̇, 0) (F of q and θ only: `applies`)."""
    n, force = model.spec.n, model.link_force
    if force.n_in() == 3:  # (a loaded model's parameters end with the load estimate, which F does not read)
        p = [ca.vertcat(*p, ca.SX.zeros(force.size1_in(2) - sum(v.numel() for v in p)))]
    tau = force(x, ca.SX.zeros(force.size1_in(1)), *p)
    direction = ca.vertcat(x[n:2 * n], ca.SX.zeros(n), x[3 * n:4 * n], ca.SX.zeros(n))
    return tau, ca.jtimes(tau, x, direction)


def passivity_law(model: BuiltModel, side: MotorSide, gains: dict) -> GeneratedFunction:
    """`controller_passivity`: x, the jets, the load estimate where the model compensates one, params."""
    n = model.spec.n
    sizes = side.sizes
    inputs = side.law_inputs(ca.SX.sym("x", 4 * n), side.jets)
    c = side.channels[0]
    term_x, q_d, dq_d, theta_d, dtheta_d, tau_d = (ca.SX.sym(name, 4 * n if name == "x" else n)
                                                  for name in ("x", "q_d", "dq_d", "theta_d", "dtheta_d", "tau_d"))
    p = [ca.SX.sym(PARAMS, sizes[PARAMS])] if PARAMS in sizes else []
    tau_j, dtau_j = _torques(model, term_x, p)
    tau_jd, dtau_jd = _torques(model, ca.vertcat(q_d, dq_d, theta_d, dtheta_d), p)
    theta, dtheta = term_x[c.position:c.position + n], term_x[c.rate:c.rate + n]
    g = {key: ca.DM(gains[key]) for key in GAINS}
    u = saturated(tau_d + g["kp"] * (theta_d - theta) + g["kd"] * (dtheta_d - dtheta) + g["kt"] * (tau_jd - tau_j)
                  + g["ks"] * (dtau_jd - dtau_j), channel_bound(model.spec, c))
    term = ca.Function("passivity_term", [term_x, q_d, dq_d, theta_d, dtheta_d, tau_d] + p, [u], {"cse": True})
    steps = [Step(side.reference.function, side.arguments, side.results, callee=side.reference.name),
             Step(term, ("x", "q_d", "dq_d", c.reference, c.reference_rate, c.nominal) + ((PARAMS,) if p else ()),
                  (side.input_name,))]
    return compose("controller_passivity", inputs, steps, [side.input_name], EQUATION,
                   reference_guards(side.reference, side.arguments))
