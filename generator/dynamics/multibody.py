"""multibody stage: rigid-body dynamics of a kinematic tree on CasADi SX (Featherstone).

Spatial vectors are ordered (angular; linear) and expressed in body coordinates. Body i has
pose (R_i, p_i) in its parent's frame, R_i = R_origin · R_joint(q_i), p_i = p_origin (+ axis q_i
for a prismatic joint), and the motion transform from parent to body coordinates is

    X_i = [[R_iᵀ, 0], [-R_iᵀ [p_i]×, R_iᵀ]],       forces go back up as f_λ += X_iᵀ f_i.

Motion subspace S_i = [axis; 0] (revolute) or [0; axis] (prismatic). Gravity enters as the
base acceleration a_0 = [0; -g]. Nothing here inverts M(q): forward dynamics is the
articulated-body algorithm (ABA), M(q) is the composite-rigid-body algorithm (CRBA).

X_i is never formed as a 6×6 product: `spatial.Transform` applies it from (R_i, p_i) as 3 + 3
vectors, composite inertias stay ten-number rigid-body inertias, articulated inertias are built
from their upper triangle. A joint about a coordinate axis and a URDF quarter-turn origin are
specialised by exact constant folding: S_i and the snapped entries of R_origin (`_snap`) are
constants, so S_iᵀ f is one entry of f and a zero of R_i is no instruction.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .spatial import RigidInertia, Transform, cross_force, cross_motion, skew, symmetric

SNAP = 1e-15


@dataclass(frozen=True)
class Body:
    parent: int
    kind: str  # "revolute" | "prismatic"
    axis: tuple[float, float, float]
    rotation: ca.SX  # R_origin, 3x3
    translation: ca.SX  # p_origin, 3x1
    inertia: ca.SX  # 6x6 spatial inertia about the body origin

    @property
    def subspace(self) -> ca.DM:
        axis = ca.DM(self.axis)
        zero = ca.DM.zeros(3, 1)
        return ca.vertcat(axis, zero) if self.kind == "revolute" else ca.vertcat(zero, axis)


@dataclass(frozen=True)
class TreeModel:
    bodies: tuple[Body, ...]
    gravity: tuple[float, float, float]

    @property
    def n(self) -> int:
        return len(self.bodies)


def _snap(value):
    """The exact-zero rule: a numeric rotation entry within SNAP = 1e-15 of 0, 1 or −1 is that number.

    cos(π/2) evaluates to 6.1e-17 and sin(π/2)·sin(π/2) to 1 − 1.1e-16: rounding noise of a URDF's
    quarter turns, which as exact zeros and ones fold out of every product in SX. No entry moves by
    more than 1e-15 (tests/test_spatial.py), far below what a rotation given to 16 digits carries.
    """
    if isinstance(value, (int, float)):
        for exact in (0.0, 1.0, -1.0):
            if abs(value - exact) <= SNAP:
                return exact
    return value


def snap_matrix(m: ca.SX) -> ca.SX:
    out = ca.SX(m)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            e = m[i, j]
            if e.is_constant():
                out[i, j] = _snap(float(e))
    return out


def rotation_axis(axis, angle) -> ca.SX:
    """Rodrigues: R = a aᵀ + cos θ (1 − a aᵀ) + sin θ [a]×, unit axis a.

    Written so that a coordinate axis gives the plain form (R_zz = 1, not 1 − cos θ + cos θ).
    """
    a = np.asarray(axis, dtype=float).reshape(3, 1)
    outer = a @ a.T
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.DM(outer) + c * ca.DM(np.eye(3) - outer) + s * skew(ca.DM(a))


def rotation_rpy(roll, pitch, yaw) -> ca.SX:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    rz = rotation_axis((0, 0, 1), yaw)
    ry = rotation_axis((0, 1, 0), pitch)
    rx = rotation_axis((1, 0, 0), roll)
    return snap_matrix(rz @ ry @ rx)


def spatial_inertia(mass, com, inertia_com) -> ca.SX:
    """I = [[I_c + m [c]×[c]×ᵀ, m [c]×], [m [c]×ᵀ, m 1]] about the body origin."""
    c = skew(com)
    return ca.blockcat([[inertia_com + mass * (c @ c.T), mass * c], [mass * c.T, mass * ca.SX.eye(3)]])


def joint_pose(body: Body, qi) -> tuple[ca.SX, ca.SX]:
    """The child frame in the parent frame: R = R_origin R_axis(q_i) (revolute) or R_origin, and
    p = p_origin (revolute) or p_origin + R_origin a q_i (prismatic)."""
    if body.kind == "revolute":
        return body.rotation @ rotation_axis(body.axis, qi), body.translation
    return body.rotation, body.translation + body.rotation @ (ca.DM(body.axis) * qi)


def joint_transforms(model: TreeModel, q) -> list[Transform]:
    """X_i(q_i) of every joint, kept as the body's pose in its parent (`spatial.Transform`)."""
    return [Transform(*joint_pose(body, q[i])) for i, body in enumerate(model.bodies)]


def link_poses(model: TreeModel, q) -> list[tuple[ca.SX, ca.SX]]:
    """Every link frame in the base frame: R_i = R_λ(i) R_J,i, p_i = p_λ(i) + R_λ(i) p_J,i."""
    poses: list[tuple[ca.SX, ca.SX]] = []
    for i, body in enumerate(model.bodies):
        rotation, translation = joint_pose(body, q[i])
        if body.parent < 0:
            poses.append((rotation, translation))
        else:
            parent_rotation, parent_position = poses[body.parent]
            poses.append((parent_rotation @ rotation, parent_position + parent_rotation @ translation))
    return poses


def ancestors(model: TreeModel, link: int) -> list[int]:
    """The joints that move `link`: itself and its ancestors, base first."""
    chain = []
    while link >= 0:
        chain.append(link)
        link = model.bodies[link].parent
    return chain[::-1]


def frame_pose(link_pose: tuple[ca.SX, ca.SX], xyz, rpy) -> tuple[ca.SX, ca.SX]:
    """A frame fixed to a link at (xyz, rpy) in the link frame, in the base frame:
    R = R_link R(rpy), p = p_link + R_link xyz (the link's own pose when both are zero)."""
    rotation, position = link_pose
    if not any(xyz) and not any(rpy):
        return rotation, position
    return rotation @ rotation_rpy(*rpy), position + rotation @ ca.DM(xyz)


def frame_jacobian(model: TreeModel, q, link: int, poses: list[tuple[ca.SX, ca.SX]] | None = None,
                   position: ca.SX | None = None) -> ca.SX:
    """J (6 x n) with [v; ω] = J q̇ of a frame fixed to `link` with origin `position` in the base
    frame (default: the link frame's origin p), both in base axes at that origin (Pinocchio's
    LOCAL_WORLD_ALIGNED): column j of a joint on the path, with a_j = R_j a (the axis is
    invariant under its own rotation), is [a_j × (p − p_j); a_j] (revolute) or [a_j; 0]
    (prismatic); columns of the other joints are zero."""
    poses = poses or link_poses(model, q)
    position = poses[link][1] if position is None else position
    columns = [ca.SX.zeros(6, 1) for _ in model.bodies]
    for j in ancestors(model, link):
        axis = poses[j][0] @ ca.DM(model.bodies[j].axis)
        columns[j] = (ca.vertcat(ca.cross(axis, position - poses[j][1]), axis) if model.bodies[j].kind == "revolute"
                      else ca.vertcat(axis, ca.SX.zeros(3, 1)))
    return ca.horzcat(*columns)


def base_acceleration(model: TreeModel, with_gravity: bool) -> ca.SX:
    g = ca.DM(model.gravity) if with_gravity else ca.DM.zeros(3, 1)
    return ca.vertcat(ca.DM.zeros(3, 1), -g)


def rnea(model: TreeModel, q, dq, ddq, with_gravity: bool = True) -> ca.SX:
    """Recursive Newton-Euler: τ = M(q) q̈ + C(q, q̇) q̇ + g(q) (no joint friction)."""
    xs = joint_transforms(model, q)
    v, a, f = [], [], []
    for i, body in enumerate(model.bodies):
        s = body.subspace
        if body.parent >= 0:
            vi = xs[i].motion(v[body.parent]) + s * dq[i]
            ai = xs[i].motion(a[body.parent]) + s * ddq[i] + cross_motion(vi, s * dq[i])
        else:
            vi = s * dq[i]
            ai = xs[i].motion(base_acceleration(model, with_gravity)) + s * ddq[i]
        v.append(vi)
        a.append(ai)
        inertia = RigidInertia.of(body.inertia)
        f.append(inertia.times(ai) + cross_force(vi, inertia.times(vi)))
    tau = [None] * model.n
    for i in reversed(range(model.n)):
        body = model.bodies[i]
        tau[i] = ca.dot(body.subspace, f[i])
        if body.parent >= 0:
            f[body.parent] = f[body.parent] + xs[i].force_back(f[i])
    return ca.vertcat(*tau)


def crba(model: TreeModel, q) -> ca.SX:
    """Composite-rigid-body algorithm: the joint-space inertia matrix M(q), symmetric.

    The composite inertias I^c_λ += X_iᵀ I^c_i X_i stay rigid-body inertias (ten numbers each);
    column i is the force F = I^c_i S_i carried up the path, M_ji = S_jᵀ X…ᵀ F.
    """
    xs = joint_transforms(model, q)
    composite = [RigidInertia.of(body.inertia) for body in model.bodies]
    for i in reversed(range(model.n)):
        parent = model.bodies[i].parent
        if parent >= 0:
            composite[parent] = composite[parent] + xs[i].rigid_back(composite[i])
    m = ca.SX.zeros(model.n, model.n)
    for i, body in enumerate(model.bodies):
        force = composite[i].times(body.subspace)
        m[i, i] = ca.dot(body.subspace, force)
        j = i
        while model.bodies[j].parent >= 0:
            force = xs[j].force_back(force)
            j = model.bodies[j].parent
            m[i, j] = m[j, i] = ca.dot(model.bodies[j].subspace, force)
    return m


def aba(model: TreeModel, q, dq, tau) -> ca.SX:
    """Articulated-body algorithm: q̈ with M(q) q̈ + C q̇ + g = τ, in O(n), no inverse of M.

    The articulated inertias I^A_i − U_i D_i⁻¹ U_iᵀ are symmetric: formed from their upper
    triangle and moved to the parent by `Transform.articulated_back`.
    """
    xs = joint_transforms(model, q)
    n = model.n
    v, c, inertia, bias = [], [], [], []
    for i, body in enumerate(model.bodies):
        s = body.subspace
        vi = xs[i].motion(v[body.parent]) + s * dq[i] if body.parent >= 0 else s * dq[i]
        v.append(vi)
        c.append(cross_motion(vi, s * dq[i]) if body.parent >= 0 else ca.SX.zeros(6, 1))
        rigid = RigidInertia.of(body.inertia)
        inertia.append(rigid.matrix())
        bias.append(cross_force(vi, rigid.times(vi)))
    # the divisions by D_i written out (CasADi rewrites a product with 1/D as one anyway): the Panda's
    # forward dynamics 31 operations fewer than with D⁻¹ formed first
    u_vec, pivot, u_scalar = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        body = model.bodies[i]
        s = body.subspace
        u_vec[i] = inertia[i] @ s
        pivot[i] = ca.dot(s, u_vec[i])
        u_scalar[i] = tau[i] - ca.dot(s, bias[i])
        if body.parent >= 0:
            scaled = u_vec[i] / pivot[i]
            ia = symmetric(6, lambda r, k: inertia[i][r, k] - scaled[r] * u_vec[i][k])
            pa = bias[i] + ia @ c[i] + scaled * u_scalar[i]
            inertia[body.parent] = inertia[body.parent] + xs[i].articulated_back(ia)
            bias[body.parent] = bias[body.parent] + xs[i].force_back(pa)
    a, ddq = [None] * n, [None] * n
    for i, body in enumerate(model.bodies):
        ap = a[body.parent] if body.parent >= 0 else base_acceleration(model, True)
        ai = xs[i].motion(ap) + c[i]
        ddq[i] = (u_scalar[i] - ca.dot(u_vec[i], ai)) / pivot[i]
        a[i] = ai + body.subspace * ddq[i]
    return ca.vertcat(*ddq)


@dataclass(frozen=True)
class LDLFactor:
    """M = L D Lᵀ, unit lower triangular L (rows of SX entries, None above the diagonal), D diagonal
    (kept with D⁻¹: the solves multiply, one division per pivot in all)."""

    lower: tuple
    diag: tuple
    inverse_diag: tuple

    def solve(self, b) -> ca.SX:
        """X = M⁻¹ B: forward substitution L Y = B, scaling by D⁻¹, back substitution Lᵀ X = D⁻¹ Y."""
        n = len(self.diag)
        b = ca.SX(b)
        y = []
        for i in range(n):
            y.append(b[i, :] - sum((self.lower[i][k] * y[k] for k in range(i)), ca.SX.zeros(1, b.shape[1])))
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = y[i] * self.inverse_diag[i] - sum((self.lower[k][i] * x[k] for k in range(i + 1, n)),
                                                     ca.SX.zeros(1, b.shape[1]))
        return ca.vertcat(*x)

    def inverse(self) -> ca.SX:
        """M⁻¹ from its upper triangle, rows bottom up: Lᵀ X = D⁻¹ L⁻¹ is lower triangular with
        diagonal D⁻¹, so X_ij = −Σ_(k>i) L_ki X_kj (j > i) and X_ii = d_i⁻¹ − Σ_(k>i) L_ki X_ki, with
        X_kj = X_jk mirrored (about n³/6 multiplications; `solve` of the identity needs n³/2).
        For M⁻¹ B with B diagonal or a column selection (the decoupling matrices)."""
        n = len(self.diag)
        x = {}
        for i in reversed(range(n)):
            for j in range(n - 1, i, -1):
                x[i, j] = -sum((self.lower[k][i] * x[min(k, j), max(k, j)] for k in range(i + 1, n)), ca.SX(0))
            x[i, i] = self.inverse_diag[i] - sum((self.lower[k][i] * x[i, k] for k in range(i + 1, n)), ca.SX(0))
        return ca.vertcat(*[ca.horzcat(*[x[min(i, j), max(i, j)] for j in range(n)]) for i in range(n)])


def ldl_factor(m) -> LDLFactor:
    """Unpivoted LDLᵀ of a symmetric positive definite M (n³/6 multiplications, once per M):
    d_j = M_jj − Σ_k L_jk² d_k, L_ij = (M_ij − Σ_k L_ik L_jk d_k) d_j⁻¹. (Forming E_jk = L_jk d_k
    once saves n³/6 multiplications but doubled the float rounding of a mixed arm's wrist rows.)"""
    n = m.shape[0]
    lower = [[None] * n for _ in range(n)]
    diag, inverse = [None] * n, [None] * n
    for j in range(n):
        diag[j] = m[j, j] - sum((lower[j][k] ** 2 * diag[k] for k in range(j)), ca.SX(0))
        inverse[j] = 1 / diag[j]
        for i in range(j + 1, n):
            lower[i][j] = (m[i, j] - sum((lower[i][k] * lower[j][k] * diag[k] for k in range(j)), ca.SX(0))) \
                * inverse[j]
    return LDLFactor(tuple(tuple(row) for row in lower), tuple(diag), tuple(inverse))


def ldl_solve(m, b) -> ca.SX:
    """Solve M X = B (B may have several columns) for symmetric positive definite M, by LDLᵀ."""
    return ldl_factor(m).solve(b)


def coriolis_matrix(m, q, dq) -> ca.SX:
    """Christoffel-symbol Coriolis matrix C = ½(Ṁ + J − Jᵀ), J = ∂(M q̇)/∂q; Ṁ − 2C = Jᵀ − J is skew."""
    m_dot = ca.jtimes(m, q, dq)
    jac = ca.jacobian(m @ dq, q)
    return 0.5 * (m_dot + jac - jac.T)
