"""Every pole of the linearized arm, damping included: what the sampled law must cancel within a period.

About a static equilibrium the whole arm (rigid joints free, their torque held: the feedback
linearization cancels their dynamics too) with the motors θ of the elastic and vsa joints N moves by

    𝓜 ẍ + 𝓓 ẋ + 𝓚 x = 0,   x = [δq; δθ],   𝓜 = [M 0; 0 B],
    𝓚 = [G + E K Eᵀ  −E K; −K Eᵀ  K],   𝓓 = [D + E D_s Eᵀ  −E D_s; −D_s Eᵀ  D_s + D_m],

E the n × n_N selector of the joints N, G = ∂g/∂q, D = ∂N/∂q̇ at q̇ = 0 (the URDF's joint damping),
D_s the spring damping, D_m the motor damping. The poles are the eigenvalues λ of the first-order
form [0 1; −𝓜⁻¹𝓚 −𝓜⁻¹𝓓]: a damped mode ω_n = |λ|, ζ = −Re λ / |λ|, or a real pole — the fast
ones −D_ii / M_ii of heavy damping on a light link, which the undamped pencil does not have. A
pole's dominant joint is the one holding most of its kinetic energy, Σ over the joint's link and
motor coordinates c of 𝓜_cc |v_c|² (v the eigenvector's position part).

A one-axis model (one elastic joint) also gets seed 004's pole and zero pairs of the flexible joint,
J_a = M_11(q), J_m = B, k = K, d = D_s:

    ω_p = √(k (J_a + J_m) / (J_a J_m)),  ζ_p = (d / 2) √((J_a + J_m) / (k J_a J_m)),
    ω_z = √(k / J_a),                    ζ_z = (d / 2) √(1 / (k J_a)).
"""

from __future__ import annotations

import numpy as np

ZERO = 1e-9  # rad/s: a pole this slow is a free rigid joint without gravity (λ = 0)


def damped_poles(mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray, owner: list[int],
                 names: tuple[str, ...]) -> list[dict]:
    """The poles of 𝓜 ẍ + 𝓓 ẋ + 𝓚 x = 0 (one of each complex pair), ascending in |λ|: Hz, ζ, joint;
    `owner[c]` the joint of coordinate c."""
    size = len(mass)
    first_order = np.block([[np.zeros((size, size)), np.eye(size)],
                            [-np.linalg.solve(mass, stiffness), -np.linalg.solve(mass, damping)]])
    values, vectors = np.linalg.eig(first_order)
    poles = []
    for value, vector in zip(values, vectors.T):
        magnitude = abs(value)
        if magnitude < ZERO or value.imag < 0:
            continue
        energy = np.diag(mass) * np.abs(vector[:size]) ** 2
        per_joint = np.zeros(len(names))
        np.add.at(per_joint, owner, energy)
        poles.append({"hz": float(magnitude / (2 * np.pi)), "zeta": float(-value.real / magnitude),
                      "joint": names[int(np.argmax(per_joint))]})
    return sorted(poles, key=lambda p: p["hz"])


def arm_pencil(m: np.ndarray, g: np.ndarray, d: np.ndarray, joints: list[int], k: np.ndarray, b: np.ndarray,
               d_s: np.ndarray, d_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """(𝓜, 𝓓, 𝓚, owner) of the module docstring: m, g, d the whole arm's (n × n), the others per joint of N."""
    n = len(m)
    e = np.zeros((n, len(joints)))
    e[joints, range(len(joints))] = 1.0
    k, d_s = np.diag(k), np.diag(d_s)
    mass = np.block([[m, np.zeros((n, len(joints)))], [np.zeros((len(joints), n)), np.diag(b)]])
    stiffness = np.block([[g + e @ k @ e.T, -e @ k], [-k @ e.T, k]])
    damping = np.block([[d + e @ d_s @ e.T, -e @ d_s], [-d_s @ e.T, d_s + np.diag(d_m)]])
    return mass, damping, stiffness, list(range(n)) + list(joints)


def one_axis(j_a: float, j_m: float, k: float, d: float) -> dict:
    """Seed 004's ω_p, ζ_p, ω_z, ζ_z (rad/s) of the flexible joint (module docstring)."""
    return {"omega_p": float(np.sqrt(k * (j_a + j_m) / (j_a * j_m))),
            "zeta_p": float(d / 2 * np.sqrt((j_a + j_m) / (k * j_a * j_m))),
            "omega_z": float(np.sqrt(k / j_a)), "zeta_z": float(d / 2 * np.sqrt(1 / (k * j_a)))}
