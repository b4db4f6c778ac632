"""Motor rotors on the kinematic tree (DESIGN 8.3): the reduced model's lumped inertias and the
complete model's augmented tree.

The rotor of joint i rides on joint i's parent link, centred at joint i's origin O_i, and spins
about joint i's axis a_i at φ_i = n_i θ_i relative to the parent. With its transverse inertia I_t
and spin inertia I_s its inertia about O_i is I_r = I_t (1 − a aᵀ) + I_s a aᵀ, and its kinetic
energy ½ m |v_O|² + ½ ωᵀ I_r ω with ω = ω_parent + φ̇_i a_i.

- reduced (Spong): the rotor's mass and I_t (1 − a aᵀ) are part of the parent link (X_Oᵀ I X_O
  added to its spatial inertia); its spin enters only as B = n² I_s;
- complete: the rotor is a body of its own, a revolute joint φ_i about a_i at O_i, child of the
  parent link: the augmented tree of 2n bodies (3n with two motors per joint), whose CRBA and
  RNEA on [q; φ] give the complete model's M, S and Coriolis terms (with φ = T_m m for the motor
  coordinates m, e.g. φ = n θ: T = diag(1, T_m) on both sides).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import multibody as mb
from .spatial import RigidInertia, Transform


def rotor_inertia(mass, spin, transverse, axis, with_spin: bool) -> ca.SX:
    """Spatial inertia of a rotor about its centre O: I_t (1 − a aᵀ) (+ I_s a aᵀ), mass at O."""
    a = np.asarray(axis, dtype=float).reshape(3, 1)
    outer = ca.DM(a @ a.T)
    inertia = transverse * (ca.DM.eye(3) - outer) + (spin * outer if with_spin else 0)
    return mb.spatial_inertia(mass, ca.DM.zeros(3, 1), inertia)


def lumped(tree: mb.TreeModel, mass, spin, transverse) -> mb.TreeModel:
    """The reduced model's tree: each rotor's mass and transverse inertia added to its parent link."""
    bodies = list(tree.bodies)
    for i, body in enumerate(tree.bodies):
        if body.parent < 0:
            continue  # a rotor on the fixed base adds no link inertia
        x = Transform(body.rotation, body.translation)  # parent coordinates -> O_i coordinates
        rotor = RigidInertia.of(rotor_inertia(mass[i], spin[i], transverse[i], body.axis, with_spin=False))
        parent = bodies[body.parent]
        bodies[body.parent] = mb.Body(parent.parent, parent.kind, parent.axis, parent.rotation, parent.translation,
                                      parent.inertia + x.rigid_back(rotor).matrix())
    return mb.TreeModel(tuple(bodies), tree.gravity)


def augmented(tree: mb.TreeModel, mass, spin, transverse, sets: int = 1) -> mb.TreeModel:
    """The complete model's tree: the n links, then `sets` revolute bodies per joint (one per motor
    of the joint; joint variable φ about a_i at O_i, child of joint i's parent link), set after set."""
    rotors = tuple(mb.Body(body.parent, "revolute", body.axis, body.rotation, body.translation,
                           rotor_inertia(mass[i], spin[i], transverse[i], body.axis, with_spin=True))
                   for _ in range(sets) for i, body in enumerate(tree.bodies))
    return mb.TreeModel(tree.bodies + rotors, tree.gravity)
