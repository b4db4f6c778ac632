"""The gains of a motor-side PD law, per channel and joint: given in the model file, or derived here.

Each channel c (`motor_side.Channel`: θ, or k, p, s) is a second-order loop of its inertia I_c,

    I_c,i ẍ_i + K_D,i ẋ_i + K_P,i x_i = …,   I_c,i the diagonal of (∂ẍ_c/∂u_c)⁻¹

of the model's dynamics at rest at the design configuration (`design_configuration`: the experiment's initial q, else
q = 0; a stiffness at the centre of its range, the runtime parameters at their defaults): the reflected motor inertia B_i for θ
(rotors included), M_ii at the design configuration on a rigid arm, 1/γ_i for a stiffness servo k̈ = β + γ τ_k.

The first channel (θ; p; q) takes `kp`, `kd` as given. Where it acts through a spring K onto a link of
inertia m = M_ii (θ, p) the default is rule R1 (`_stiff_joint`): K_P = K, K_D = min(1.86 √(K max(m, I)),
I / (2T)). Otherwise (a rigid arm's q), or when `omega` or `zeta` is given: K_P = I ω², K_D = 2 ζ I ω
with ω, ζ given or the defaults ω = 2π f_rate / RATE_SAMPLES (ω T = 2π/RATE_SAMPLES rad per sample;
without a rate CONTINUOUS_FACTOR × the tracking poles' magnitude) and ζ = DEFAULT_ZETA.
A stiffness channel (k; s) takes `kp_k`, `kd_k` (`kp_s`, `kd_s`) as given, else places the declared
`control.stiffness_tracking` poles on its inertia: K_P = I P_0, K_D = I P_1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import UserError
from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..spec.laws import LawDeclaration
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .motor_side import MotorSide

RATE_SAMPLES = 20  # samples per period of the motor loop's natural frequency at the default ω
CONTINUOUS_FACTOR = 4.0  # the default ω of a law without a control rate: this times the fastest tracking pole
DEFAULT_ZETA = 1.0
INERTIA = {"theta": "B_i (the reflected motor inertia)", "q": "M_ii(q_0)", "p": "B_i (the motors' inertia)",
           "k": "1/gamma_i (the stiffness actuator k'' = beta + gamma u; 1 for the ideal one)", "s": "B_i (the motors' inertia)"}


def design_configuration(spec) -> np.ndarray:
    """Where the gains are designed: the model's experiment's initial q (where the firmware starts), else the
    home position q = 0; clipped into the q range."""
    low, high = np.array(spec.range("q")).T
    q = np.array(spec.experiment.q.initial) if spec.experiment is not None else np.zeros(spec.n)
    return np.clip(q, low, high)


def _rest_values(model: BuiltModel, side: MotorSide) -> dict[str, np.ndarray]:
    """The jets at rest at `design_configuration`, a stiffness at its range's centre."""
    spec = model.spec
    centre = Sampler(spec, 0, at="centre")
    sizes = side.sizes
    values = {name: np.zeros(sizes.get(name, spec.n)) for name in side.jets}
    for name in side.rest_jets:  # (Sampler.value: a mixed arm's k_d over its vsa joints)
        values[name] = design_configuration(spec) if name == "q_d" else centre.value(name, sizes[name])
    return values | {LOAD_INPUT: np.zeros(spec.n), PARAMS: np.array(model.parameter_defaults)}


def rest_point(model: BuiltModel, side: MotorSide) -> tuple[np.ndarray, np.ndarray, dict]:
    """(x0, u0, values): the model at rest at the design configuration (`_rest_values`: the reference's jets there, its outputs,
    p) with the static input u0 that holds it."""
    values = _rest_values(model, side)
    reference = side.reference.function
    out = reference.call([ca.DM(values[name]) for name in side.arguments])
    values |= {name: np.array(v).ravel() for name, v in zip(side.results, out)}
    dynamics = model.function("dynamics")
    x0, u0 = np.zeros(dynamics.size1_in(0)), np.zeros(dynamics.size1_in(1))
    n = model.spec.n
    x0[:n] = values["q_d"]
    for c in side.channels:
        x0[c.position:c.position + c.size] = values[c.reference]
        u0[c.output:c.output + c.size] = values[c.nominal]
    return x0, u0, values


def linearization(model: BuiltModel, side: MotorSide) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (∂f/∂x, ∂f/∂u) of `dynamics` at `rest_point`."""
    x0, u0, values = rest_point(model, side)
    dynamics = model.function("dynamics")
    x, u = ca.SX.sym("x", x0.size), ca.SX.sym("u", u0.size)
    dx = dynamics(x, u, *([ca.DM(values[PARAMS])] if dynamics.n_in() == 3 else []))
    jacobians = ca.Function("jacobians", [x, u], [ca.jacobian(dx, x), ca.jacobian(dx, u)])
    return tuple(np.array(j) for j in jacobians(x0, u0))


@dataclass(frozen=True)
class TwoMass:
    """Per joint the two-mass model of a channel at `rest_point`: its inertia I (the reflected motor inertia
    B; M_ii on a rigid arm's q), the spring K it acts through (−I ∂ẍ_c/∂x_c; 0 on a rigid arm and for a
    stiffness channel) and the link inertia m = M_ii (diag of K (∂q̈/∂x_c)⁻¹; I where K is 0)."""

    inertia: np.ndarray
    spring: np.ndarray
    link: np.ndarray


def two_mass(model: BuiltModel, side: MotorSide) -> list[TwoMass]:
    a, b = linearization(model, side)
    n, out = model.spec.n, []
    for k, c in enumerate(side.channels):
        rows, columns = slice(c.rate, c.rate + c.size), slice(c.position, c.position + c.size)
        inertia = np.diag(np.linalg.inv(b[rows, c.output:c.output + c.size]))
        coupling = a[[n + j for j in c.joints], columns]  # ∂q̈/∂x_c over the channel's joints
        if c.link_pd:  # a mixed arm's τ_r: ∂q̈/∂τ_r = M⁻¹ there, M_ii ≈ 1 / (M⁻¹)_ii
            out.append(TwoMass(inertia, np.zeros(c.size), 1 / np.diag(coupling)))
        elif c.name == "q" or k:  # a rigid arm's q, a stiffness's channel: no spring between it and the link
            out.append(TwoMass(inertia, np.zeros(c.size), inertia))
        else:  # ∂q̈/∂θ = M⁻¹ K
            spring = -inertia * np.diag(a[rows, columns])
            out.append(TwoMass(inertia, spring, np.diag(np.linalg.inv(coupling)) * spring))
    return out


def tracking_magnitude(model: BuiltModel) -> float:
    """The tracking poles' magnitude of the fastest joint, max_i P_0,i^(1/r) (rad/s)."""
    coefficients = model.spec.gains.coefficients
    return max(abs(c) for c in coefficients[0]) ** (1 / len(coefficients))


def default_omega(model: BuiltModel) -> tuple[float, str]:
    """The first channel's default natural frequency ω (rad/s) and the rule that gave it."""
    rate = model.spec.control_rate
    if rate is not None:
        return 2 * math.pi * rate / RATE_SAMPLES, f"omega = 2 pi f_rate / {RATE_SAMPLES} at {rate:g} Hz"
    return CONTINUOUS_FACTOR * tracking_magnitude(model), f"omega = {CONTINUOUS_FACTOR:g} x the tracking poles' magnitude"


def _stiff_joint(model: BuiltModel, name: str, joint: TwoMass, given: dict) -> tuple[list, list]:
    """Rule R1 of a channel acting through a spring K onto a link m (measured on the Panda, the UR5 and the
    planar arm under ±20 % mass, ±10 % stiffness and motor inertia): K_P = K (the link's static compliance
    2/K: the error from a gravity mismatch Δg is 2 Δg / K), K_D = min(1.86 √(K max(m, B)), B / (2T)),
    close to the damping that makes the slowest pole of the two-mass loop decay fastest at K_P = K, and
    within what the zero-order hold carries. Tomei's condition at K_P = K: min K > 2.618 max ‖∂g/∂q‖."""
    damping = 1.86 * np.sqrt(joint.spring * np.maximum(joint.link, joint.inertia))
    rate = model.spec.control_rate
    cap = f", at most B/(2T) = {0.5 * rate:g} B" if rate is not None else ""
    if rate is not None:
        damping = np.minimum(damping, 0.5 * joint.inertia * rate)
    return ([("kp", given.get("kp") or tuple(float(v) for v in joint.spring)),
             ("kd", given.get("kd") or tuple(float(v) for v in damping))],
            [("kp", "given" if "kp" in given else "K_P = K (the spring the motor acts through)"),
             ("kd", "given" if "kd" in given else f"K_D = 1.86 sqrt(K max(M_ii, B)){cap} ({INERTIA[name]})")])


def _first(model: BuiltModel, name: str, joint: TwoMass, given: dict) -> tuple[list, list]:
    """The first channel: R1 through a spring (`_stiff_joint`) unless ω or ζ are given; else ω, ζ."""
    if name != "q" and "omega" not in given and "zeta" not in given and np.all(joint.spring > 0):
        return _stiff_joint(model, name, joint, given)
    inertia = joint.inertia
    if "omega" in given:
        omega, omega_rule = np.array(given["omega"]), "omega given"
    else:
        default, omega_rule = default_omega(model)
        omega = np.full(inertia.size, default)
    zeta = np.array(given["zeta"]) if "zeta" in given else np.full(inertia.size, DEFAULT_ZETA)
    zeta_rule = "zeta given" if "zeta" in given else f"zeta = {DEFAULT_ZETA:g}"
    what = INERTIA[name]
    return ([("kp", given.get("kp") or tuple(float(v) for v in inertia * omega ** 2)),
             ("kd", given.get("kd") or tuple(float(v) for v in 2 * zeta * inertia * omega))],
            [("kp", "given" if "kp" in given else f"K_P = {what} omega^2, {omega_rule}"),
             ("kd", "given" if "kd" in given else f"K_D = 2 zeta {what} omega, {zeta_rule}, {omega_rule}")])


def _stiffness(model: BuiltModel, name: str, inertia: np.ndarray, given: dict) -> tuple[list, list]:
    keys = (f"kp_{name}", f"kd_{name}")
    coefficients = model.spec.stiffness_gains.coefficients
    derived = [tuple(float(v) for v in inertia * np.array(coefficients[j])) for j in (0, 1)]
    rules = [f"K_P,{name} = {INERTIA[name]} P_0 of control.stiffness_tracking",
             f"K_D,{name} = {INERTIA[name]} P_1 of control.stiffness_tracking"]
    return ([(key, given.get(key) or derived[j]) for j, key in enumerate(keys)],
            [(key, "given" if key in given else rules[j]) for j, key in enumerate(keys)])


SERVO_SPLIT = 4.0  # a mixed arm's rigid joints: the link PD this many times slower than the τ_r servo


def _torque_servo(model: BuiltModel, joint: TwoMass, given: dict) -> tuple[list, list]:
    """A mixed arm's rigid joints: the τ_r servo (a double integrator of the compensator, inertia 1) at the
    default ω, K_P,τ = ω², K_D,τ = 2ω, and the link PD in its reference at ω_q = ω / SERVO_SPLIT,
    K_P,q = M_ii ω_q², K_D,q = 2 M_ii ω_q."""
    omega, rule = default_omega(model)
    slow = omega / SERVO_SPLIT
    derived = {"kp_tau_r": (omega ** 2 * joint.inertia, f"K_P = omega^2, {rule}"),
               "kd_tau_r": (2 * omega * joint.inertia, f"K_D = 2 omega, {rule}"),
               "kp_q": (joint.link * slow ** 2, f"K_P,q = M_ii (omega / {SERVO_SPLIT:g})^2"),
               "kd_q": (2 * joint.link * slow, f"K_D,q = 2 M_ii omega / {SERVO_SPLIT:g}")}
    return ([(key, given.get(key) or tuple(float(v) for v in value)) for key, (value, _) in derived.items()],
            [(key, "given" if key in given else why) for key, (_, why) in derived.items()])


def pd_gains(model: BuiltModel, side: MotorSide, declared: LawDeclaration
             ) -> tuple[tuple[tuple[str, tuple[float, ...]], ...], tuple[tuple[str, str], ...]]:
    """Per channel its (K_P, K_D) per joint, keyed kp, kd (first channel), kp_<c>, kd_<c>, and the rule of each."""
    given = dict(declared.gains)
    names = [c.name for c in side.channels]
    suffixes = names[1:] + (["q"] if "tau_r" in names else [])  # (kp_q, kd_q: the link PD of the τ_r channel)
    for key in given:
        channel = key.partition("_")[2]
        if channel and channel not in suffixes:
            raise UserError(f"{declared.name}'s gain {key}: {model.spec.name} has no stiffness channel '{channel}' "
                            f"(its channels: {', '.join(names)})", declared.location)
    gains, rules = [], []
    for k, (channel, joint) in enumerate(zip(side.channels, two_mass(model, side))):
        mine = {key: tuple(values[j] for j in channel.joints) for key, values in given.items()}  # its joints'
        # (a stiffness's channel: its family requires control.stiffness_tracking)
        part = (_first(model, channel.name, joint, mine) if k == 0 else _torque_servo(model, joint, mine)
                if channel.link_pd else _stiffness(model, channel.name, joint.inertia, mine))
        gains += part[0]
        rules += part[1]
    return tuple(gains), tuple(rules)
