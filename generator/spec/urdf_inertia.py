"""The mass matrix of an imported tree at one configuration, numerically (numpy, from the URDF's numbers).

With the bodies placed at q (world pose T_j of body j: its parent's pose, the joint origin, then the
joint's motion about or along its axis), the mass matrix is the sum over bodies of their kinetic
energy's metric, with J_j the Jacobian of body j's centre-of-mass velocity and angular velocity:

    M(q) = Σ_j m_j J_v,jᵀ J_v,j + J_ω,jᵀ R_j I_j R_jᵀ J_ω,j,
    column i of (J_v,j; J_ω,j) for i on j's path to the base: (a_i × (c_j − p_i); a_i) revolute, (a_i; 0) prismatic,

a_i the joint's axis and p_i its origin in the world, c_j body j's centre of mass, I_j its inertia
about it in its own frame, R_j its orientation; the diagonal M_ii is the inertia joint i carries (its
subtree about its axis, Featherstone's CRBA S_iᵀ I^c_i S_i). The spec stage reads the URDF's numbers,
it does not build the model's dynamics: this is a few lines of numpy, checked against Pinocchio's crba.
"""

from __future__ import annotations

import numpy as np

from .urdf import Body, pose


def _motion(axis: np.ndarray, value: float, revolute: bool) -> np.ndarray:
    """The joint's own transform: a rotation by `value` about the unit `axis` (Rodrigues) or a shift along it."""
    out = np.eye(4)
    if revolute:
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        out[:3, :3] = np.eye(3) + np.sin(value) * k + (1 - np.cos(value)) * k @ k
    else:
        out[:3, 3] = axis * value
    return out


def mass_matrix(bodies: tuple[Body, ...], q: list[float]) -> np.ndarray:
    """M(q) (kg m², kg m, kg), bodies in depth-first order (a parent before its children)."""
    poses, axes, origins = [], [], []
    for body, value in zip(bodies, q):
        parent = poses[body.parent] if body.parent >= 0 else np.eye(4)
        at_joint = parent @ pose(body.xyz, body.rpy)
        axis = np.asarray(body.joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        poses.append(at_joint @ _motion(axis, value, body.joint.type != "prismatic"))
        axes.append(at_joint[:3, :3] @ axis)
        origins.append(at_joint[:3, 3])
    n = len(bodies)
    mass = np.zeros((n, n))
    for j, body in enumerate(bodies):
        rotation, inertial = poses[j][:3, :3], body.inertial
        centre = rotation @ inertial.com + poses[j][:3, 3]
        linear, angular = np.zeros((3, n)), np.zeros((3, n))
        i = j
        while i >= 0:
            if bodies[i].joint.type == "prismatic":
                linear[:, i] = axes[i]
            else:
                linear[:, i], angular[:, i] = np.cross(axes[i], centre - origins[i]), axes[i]
            i = bodies[i].parent
        mass += inertial.mass * linear.T @ linear + angular.T @ rotation @ inertial.inertia @ rotation.T @ angular
    return (mass + mass.T) / 2
