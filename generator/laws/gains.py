"""The gains of a motor-side PD law, per joint: given in the model file, or derived here.

A given `kp`, `kd` is used as it is; a given `omega`, `zeta` (or the derived defaults of both) set the
motor loop of each joint as the second-order loop of its motor inertia B_i,

    B_i θ̈_i + K_D,i θ̇_i + K_P,i θ_i = …   with  K_P,i = B_i ω², K_D,i = 2 ζ B_i ω,

B_i the diagonal of (∂θ̈/∂u)⁻¹ of the model's dynamics at rest at the home position (the reflected
motor inertia, rotors included; on a rigid arm the link inertia M_ii(q_home)). The default ω is
the fastest loop the control rate samples well, ω = 2π f_rate / RATE_SAMPLES (ω T = 2π/RATE_SAMPLES
rad per sample), and for a continuous law CONTINUOUS_FACTOR × the fastest declared tracking pole;
the default ζ is DEFAULT_ZETA (critical damping).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..families.model import BuiltModel
from ..spec.laws import LawDeclaration
from ..spec.sampling import Sampler
from .motor_side import MotorSide

RATE_SAMPLES = 20  # samples per period of the motor loop's natural frequency at the default ω
CONTINUOUS_FACTOR = 4.0  # the default ω of a law without a control rate: this times the fastest tracking pole
DEFAULT_ZETA = 1.0


def motor_inertias(model: BuiltModel, side: MotorSide) -> np.ndarray:
    """B_i = diag((∂θ̈/∂u)⁻¹) of `dynamics` at rest at the home position q = 0 (clipped into the ranges), the
    runtime parameters at their defaults, u the static input there."""
    spec, n = model.spec, model.spec.n
    home = Sampler(spec, 0, at="zero")
    q0, p = home.range("q"), np.array(model.parameter_defaults)
    reference = side.reference.function
    values = {"q_d": q0, "dq_d": np.zeros(n), "ddq_d": np.zeros(n), "q3_d": np.zeros(n), "q4_d": np.zeros(n),
              "tau_ext_hat": np.zeros(n), "params": p}
    out = dict(zip((reference.name_out(k) for k in range(reference.n_out())),
                   reference.call([ca.DM(values[name]) for name in side.arguments])))
    theta0 = np.array(out[side.outputs[0]]).ravel() if side.outputs[0] else q0
    x0 = np.concatenate([q0, np.zeros(n)] + ([theta0, np.zeros(n)] if side.motor else []))
    dynamics = model.function("dynamics")
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    pp = [ca.DM(p)] if dynamics.n_in() == 3 else []
    gain = ca.Function("dtheta_du", [x, u], [ca.jacobian(dynamics(x, u, *pp)[side.rate:side.rate + n], u)])
    return np.diag(np.linalg.inv(np.array(gain(x0, np.array(out[side.outputs[2]]).ravel()))))


def default_omega(model: BuiltModel) -> tuple[float, str]:
    """The motor loop's default natural frequency ω (rad/s) and the rule that gave it."""
    rate = model.spec.control_rate
    if rate is not None:
        return 2 * math.pi * rate / RATE_SAMPLES, f"omega = 2 pi f_rate / {RATE_SAMPLES} at {rate:g} Hz"
    fastest = max(abs(c) for c in model.spec.gains.coefficients[0]) ** (1 / len(model.spec.gains.coefficients))
    return CONTINUOUS_FACTOR * fastest, f"omega = {CONTINUOUS_FACTOR:g} x the tracking poles' magnitude"


def pd_gains(model: BuiltModel, side: MotorSide, declared: LawDeclaration | None
             ) -> tuple[tuple[tuple[str, tuple[float, ...]], ...], tuple[tuple[str, str], ...]]:
    """(("kp", K_P), ("kd", K_D)) per joint and the rule of each: given, or from ω and ζ (given or default)."""
    given = dict(declared.gains) if declared is not None else {}
    if "kp" in given and "kd" in given:
        return (("kp", given["kp"]), ("kd", given["kd"])), (("kp", "given"), ("kd", "given"))
    b = motor_inertias(model, side)
    if "omega" in given:
        omega, omega_rule = np.array(given["omega"]), "omega given"
    else:
        default, omega_rule = default_omega(model)
        omega = np.full(model.spec.n, default)
    zeta = np.array(given["zeta"]) if "zeta" in given else np.full(model.spec.n, DEFAULT_ZETA)
    zeta_rule = "zeta given" if "zeta" in given else f"zeta = {DEFAULT_ZETA:g}"
    inertia = "B_i (the reflected motor inertia)" if side.motor else "M_ii(q_home)"
    kp = given.get("kp") or tuple(float(v) for v in b * omega ** 2)
    kd = given.get("kd") or tuple(float(v) for v in 2 * zeta * b * omega)
    rules = (("kp", "given" if "kp" in given else f"K_P = {inertia} omega^2, {omega_rule}"),
             ("kd", "given" if "kd" in given else f"K_D = 2 zeta {inertia} omega, {zeta_rule}, {omega_rule}"))
    return (("kp", kp), ("kd", kd)), rules
