"""Modal analysis of the elastic joints, and the control rate it asks for.

About a static equilibrium (q̇ = θ̇ = 0, θ = q + K⁻¹ g(q)) the links and motors of the elastic and
vsa joints N (rigid joints locked by their own servo) move by

    [M_NN 0; 0 B] [δq̈; δθ̈] + [K + G_NN  −K; −K  K] [δq; δθ] = 0,     G = ∂g/∂q (gravity torque),

whose upper n_N eigenfrequencies ω = √λ(mass⁻¹ stiffness) are the elastic modes (the lower ones
are the links and motors moving together, held by gravity alone); with the motors locked
(δθ = 0, the high-gear limit) they are √λ(M_NN⁻¹ (K + G_NN)). A vsa joint counts with the top of
its k range (the stiffest, fastest case). These undamped frequencies are kept as the elastic modes;
`poles` adds every pole of the damped linearization of the whole arm, rigid joints free (`poles`:
the URDF's joint damping, spring and motor damping; a heavily damped light link gives a fast real
pole −D_ii/M_ii the undamped pencil misses), each with its damping ratio and dominant joint.

A zero-order hold at period T delays the feedback by about T/2: the loop keeps its phase margin
while ω_max T ≤ RATE_PHASE (0.3 rad, 17° at ω_max), ω_max the fastest of the modes, the damped
poles (|λ|, real ones included: the sampled law must cancel them within a period) and the
closed-loop poles; the recommended minimum control rate is ω_max / RATE_PHASE (about 21 samples
per period of the fastest mode). The configurations are the experiment's initial q (else the middle of the q
ranges) and CONFIGURATIONS − 1 seeded samples of the q ranges.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics.rigid_dynamics import rigid_dynamics
from ..spec.control import RATE_PHASE
from ..spec.expressions import value_at
from ..spec.sampling import Sampler
from ..spec.schema import ModelSpec
from .poles import arm_pencil, damped_poles, one_axis

CONFIGURATIONS = 4


def _stiffness(spec: ModelSpec, joints: tuple[int, ...]) -> np.ndarray:
    """K per elastic-or-vsa joint at the default runtime parameters (vsa: the top of the k range)."""
    defaults = {s: v for s, v in spec.runtime_parameters}
    elastic = dict(zip(spec.joints("elastic"), spec.transmission.stiffness)) if spec.transmission else {}
    k_top = [hi for _, hi in spec.range("k")] if spec.variable_stiffness else []  # per joint, as every range
    return np.array([value_at(elastic[j], defaults) if j in elastic else k_top[j] for j in joints])


def _per_joint(spec: ModelSpec, joints: tuple[int, ...], attribute: str) -> np.ndarray:
    """The elastic and vsa sections' `attribute` (motor_inertia, motor_damping, spring_damping; an empty
    tuple is zero) per joint of `joints`, at the default runtime parameters."""
    defaults = {s: v for s, v in spec.runtime_parameters}
    values = {}
    for section, kinds in ((spec.transmission, ("elastic",)), (spec.variable_stiffness, ("vsa",))):
        if section is not None:
            given = getattr(section, attribute) or (0.0,) * len(spec.joints(*kinds))
            values.update(zip(spec.joints(*kinds), (value_at(e, defaults) for e in given)))
    return np.array([values[j] for j in joints])


def modal_analysis(spec: ModelSpec) -> dict | None:
    """The manifest's `modes` (frequencies in Hz per configuration, with and without the motors; every
    pole of the damped linearization with its damping ratio and dominant joint; the fastest closed-loop
    pole; the recommended minimum rate and its rule), None without elastic joints."""
    joints = spec.joints("elastic", "vsa")
    if not joints or spec.drive.coupling == "complete" or spec.family == "antagonistic":
        return None
    rd = rigid_dynamics(spec)
    q, dq = ca.SX.sym("q", spec.n), ca.SX.sym("dq", spec.n)
    args = [q, dq] + ([rd.p] if rd.p.numel() else [])
    linear = ca.Function("linear", args, [rd.mass_matrix(q), ca.jacobian(rd.gravity(q), q),
                                          ca.jacobian(rd.bias(q, dq), dq)])
    p = [np.array([v for _, v in spec.runtime_parameters])] if spec.runtime_parameters else []
    sampler = Sampler(spec, 0)
    first = np.array(spec.experiment.q.initial) if spec.experiment else np.mean(np.array(spec.range("q")), axis=1)
    configurations = [first] + [sampler.range("q") for _ in range(CONFIGURATIONS - 1)]
    k_n, b_n, index = _stiffness(spec, joints), _per_joint(spec, joints, "motor_inertia"), list(joints)
    stiffness, inertia = np.diag(k_n), np.diag(b_n)
    d_s, d_m = _per_joint(spec, joints, "spring_damping"), _per_joint(spec, joints, "motor_damping")
    with_motors, locked, poles = [], [], []
    for q_value in configurations:
        mass, gravity, friction = (np.array(v) for v in linear(q_value, np.zeros(spec.n), *p))
        m, g = mass[np.ix_(index, index)], gravity[np.ix_(index, index)]
        pencil_mass = np.block([[m, np.zeros_like(m)], [np.zeros_like(m), inertia]])
        pencil_stiffness = np.block([[stiffness + g, -stiffness], [-stiffness, stiffness]])
        with_motors.append(_frequencies(pencil_mass, pencil_stiffness)[len(index):])  # the elastic half
        locked.append(_frequencies(m, stiffness + g))
        poles.append(damped_poles(*arm_pencil(mass, gravity, friction, index, k_n, b_n, d_s, d_m), spec.joint_names))
    pole = _fastest_pole(spec)
    omega = max(max(2 * np.pi * f for fs in with_motors + locked for f in fs),
                max((2 * np.pi * x["hz"] for ps in poles for x in ps), default=0.0), pole)
    out = {"configurations": [list(map(float, c)) for c in configurations],
           "frequencies_hz": with_motors, "locked_motor_hz": locked, "poles": poles, "fastest_pole_rad_s": pole,
           "recommended_rate_hz": float(np.ceil(omega / RATE_PHASE)),
           "rule": f"rate >= omega_max / {RATE_PHASE} (omega_max: the fastest elastic mode, pole of the damped "
                   "linearization or closed-loop pole, rad/s; a zero-order hold delays the loop by T/2)"}
    if spec.n == 1:
        mass = np.array(linear(first, np.zeros(1), *p)[0])
        out["one_axis"] = one_axis(float(mass[0, 0]), float(b_n[0]), float(k_n[0]), float(d_s[0]))
    return out


def _frequencies(mass: np.ndarray, stiffness: np.ndarray) -> list[float]:
    """√λ / 2π of the pencil (mass SPD), ascending; a negative λ (gravity beyond the springs) gives 0."""
    values = np.linalg.eigvals(np.linalg.solve(mass, stiffness)).real
    return [float(np.sqrt(max(v, 0.0)) / (2 * np.pi)) for v in np.sort(values)]


def _fastest_pole(spec: ModelSpec) -> float:
    """max |λ| over the tracking laws' characteristic polynomials s^r + Σ_j P_j s^j (per joint); a
    repeated pole comes back within about ε^(1/r) of itself (20.004 for (s + 20)⁴)."""
    fastest = 0.0
    for gains in (spec.gains, spec.stiffness_gains):
        if gains is None or not hasattr(gains, "coefficients"):
            continue
        coefficients = np.array(gains.coefficients)  # [order][joint]
        for joint in range(coefficients.shape[1]):
            roots = np.roots(np.concatenate([[1.0], coefficients[::-1, joint]]))
            fastest = max(fastest, float(np.max(np.abs(roots))))
    return fastest


def rate_warning(modes: dict | None, rate: float | None, what: str, sampled: bool = False) -> str | None:
    """One line when `rate` (Hz) is below the recommended minimum, else None; `sampled`: the
    sampled-data controller runs (it removes the hold's first-order error, not the rest)."""
    if modes is None or rate is None or rate >= modes["recommended_rate_hz"]:
        return None
    fastest = max((p for poles in modes["poles"] for p in poles), key=lambda p: p["hz"])
    return (f"warning: {what} {rate:g} Hz is below the recommended {modes['recommended_rate_hz']:g} Hz "
            f"(fastest elastic mode {max(max(f) for f in modes['frequencies_hz']):.1f} Hz, fastest pole of the damped "
            f"linearization {fastest['hz']:.1f} Hz at {fastest['joint']}, fastest closed-loop pole "
            f"{modes['fastest_pole_rad_s']:.1f} rad/s): " + (
                "the sampled-data controller compensates the hold to first order; its tracking is what simulate "
                "measures" if sampled else "expect the zero-order hold to cost tracking accuracy"))
