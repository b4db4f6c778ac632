"""Spatial algebra that keeps the structure of its operands (3 + 3 vectors, symmetric inertias).

Spatial vectors are ordered (angular; linear) and expressed in body coordinates. A joint's
transform from parent to body coordinates is stored as the body's pose (R, r) in the parent
(body axes R, origin r), not as the 6×6 Plücker matrix X = [[Rᵀ, 0], [−Rᵀ [r]×, Rᵀ]]:

    X v       = [Rᵀ ω; Rᵀ (v_lin − r × ω)],                         motion vectors down,
    Xᵀ f      = [R n + r × (R f_lin); R f_lin],                       force vectors up,
    Xᵀ I X    = Tᵀ diag(R, R) I diag(Rᵀ, Rᵀ) T,   T = [[1, 0], [−[r]×, 1]],  inertias up.

Applied to a vector that is 27 multiplications instead of the 6×6 product's 45, and the 3×3
blocks of R are sparse for a URDF joint about a coordinate axis, which SX folds exactly.
A rigid-body inertia is ten numbers, I = [[Ī, [h]×], [[h]×ᵀ, m 1]] with h = m c and Ī the
rotational inertia about the origin; moved to the parent it stays one (Featherstone, RBDA
Table 2.5, with a = R h):

    m' = m,   h' = a + m r,   Ī' = R Ī Rᵀ − (a rᵀ + r aᵀ + m r rᵀ) + (2 a·r + m r·r) 1.

An articulated-body inertia is a general symmetric 6×6 [[A, B], [Bᵀ, C]]; with A', B', C' its
rotated blocks, Xᵀ I X = [[A' + D + Dᵀ − [r]× C' [r]×, B' + [r]× C'], [·, C']], D = [r]× B'ᵀ.
Symmetric results are formed from their upper triangle, so no entry is computed twice.

Each operation on spatial quantities is built once as a Function of symbols (`_compiled`) and
evaluated at its arguments: CasADi inlines an SX Function called on SX, the same operations with
zero and constant arguments folded alike, at ~30 µs a call, where building it again through the
Python API costs ~20 µs per SX call in it (cross_motion: 170 µs; the Panda's order-2 jet 65 -> 35 ms,
CRBA 27 -> 13 ms). Evaluated on nodes, an operation whose operands are one node folds too (x − x = 0,
which a direct build could not see before cse): the Panda's M(q) 621 -> 616 operations, ABA
1,886 -> 1,876, α 5,922 -> 5,917.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca


def _compiled(*shapes: tuple[int, int]):
    """Decorator: the operation as a Function of symbols of `shapes`, built on its first call and
    evaluated at the arguments of every call (one result, or a tuple for several); the decorated
    operation keeps its direct form as `__wrapped__` and its Function as `function()`."""
    def wrap(operation):
        @functools.cache
        def function() -> ca.Function:
            symbols = [ca.SX.sym(f"a{k}", *shape) for k, shape in enumerate(shapes)]
            out = operation(*symbols)
            return ca.Function(operation.__name__.strip("_"), symbols, list(out) if isinstance(out, tuple) else [out])

        @functools.wraps(operation)
        def call(*arguments):
            out = function().call(list(arguments))
            return tuple(out) if len(out) > 1 else out[0]
        call.function = function
        return call
    return wrap


def skew(v) -> ca.SX:
    """[v]× with [v]× w = v × w."""
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def symmetric(size: int, entry) -> ca.SX:
    """The symmetric size × size matrix with entries entry(i, j) computed for i ≤ j only."""
    upper = {(i, j): entry(i, j) for i in range(size) for j in range(i, size)}
    return ca.vertcat(*[ca.horzcat(*[upper[min(i, j), max(i, j)] for j in range(size)]) for i in range(size)])


def congruence(r: ca.SX, a: ca.SX) -> ca.SX:
    """R A Rᵀ for a symmetric A (upper triangle of the product only)."""
    ra = r @ a
    return symmetric(3, lambda i, j: ca.dot(ra[i, :].T, r[j, :].T))


@_compiled((6, 1), (6, 1))
def cross_motion(v: ca.SX, u: ca.SX) -> ca.SX:
    """v × u for motion vectors (angular; linear): [ω × u_ω; ω × u_v + v_v × u_ω]."""
    w, lin = v[:3], v[3:]
    return ca.vertcat(ca.cross(w, u[:3]), ca.cross(w, u[3:]) + ca.cross(lin, u[:3]))


@_compiled((6, 1), (6, 1))
def cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """v ×* f for a motion v and a force f: [ω × f_n + v_v × f_f; ω × f_f]."""
    w, lin = v[:3], v[3:]
    return ca.vertcat(ca.cross(w, f[:3]) + ca.cross(lin, f[3:]), ca.cross(w, f[3:]))


@dataclass(frozen=True)
class Transform:
    """Parent-to-body coordinates of a spatial quantity, from the body's pose (R, r) in the parent."""

    rotation: ca.SX  # R: body axes in parent coordinates
    translation: ca.SX  # r: body origin in parent coordinates

    def motion(self, v: ca.SX) -> ca.SX:
        """X v = [Rᵀ ω; Rᵀ (v_lin − r × ω)]."""
        return _motion(self.rotation, self.translation, v)

    def force_back(self, f: ca.SX) -> ca.SX:
        """Xᵀ f = [R n + r × (R f_lin); R f_lin]: a body force in parent coordinates."""
        return _force_back(self.rotation, self.translation, f)

    def rigid_back(self, inertia: "RigidInertia") -> "RigidInertia":
        """Xᵀ I X of a rigid-body inertia, as ten numbers (module docstring)."""
        return RigidInertia(*_rigid_back(self.rotation, self.translation, inertia.mass, inertia.first,
                                         inertia.rotational))

    def articulated_back(self, inertia: ca.SX) -> ca.SX:
        """Xᵀ I X of a symmetric 6×6 inertia [[A, B], [Bᵀ, C]] (module docstring)."""
        return _articulated_back(self.rotation, self.translation, inertia)


@_compiled((3, 3), (3, 1), (6, 1))
def _motion(rotation: ca.SX, r: ca.SX, v: ca.SX) -> ca.SX:
    rt = rotation.T
    return ca.vertcat(rt @ v[:3], rt @ (v[3:] - ca.cross(r, v[:3])))


@_compiled((3, 3), (3, 1), (6, 1))
def _force_back(rotation: ca.SX, r: ca.SX, f: ca.SX) -> ca.SX:
    linear = rotation @ f[3:]
    return ca.vertcat(rotation @ f[:3] + ca.cross(r, linear), linear)


@_compiled((3, 3), (3, 1), (1, 1), (3, 1), (3, 3))
def _rigid_back(rotation: ca.SX, r: ca.SX, m: ca.SX, first: ca.SX, inertia: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    a = rotation @ first
    ar, rr = ca.dot(a, r), ca.dot(r, r)
    rotated = congruence(rotation, inertia)
    rotational = symmetric(3, lambda i, j: rotated[i, j] - (a[i] * r[j] + r[i] * a[j] + m * r[i] * r[j])
                           + ((2 * ar + m * rr) if i == j else 0))
    return m, a + m * r, rotational


@_compiled((3, 3), (3, 1), (6, 6))
def _articulated_back(rot: ca.SX, r: ca.SX, inertia: ca.SX) -> ca.SX:
    rx = skew(r)
    a, c = congruence(rot, inertia[:3, :3]), congruence(rot, inertia[3:, 3:])
    b = rot @ inertia[:3, 3:] @ rot.T
    d = rx @ b.T
    rc = rx @ c
    crc = rc @ rx
    top = symmetric(3, lambda i, j: a[i, j] + d[i, j] + d[j, i] - crc[i, j])
    return ca.blockcat([[top, b + rc], [(b + rc).T, c]])


@dataclass(frozen=True)
class RigidInertia:
    """I = [[Ī, [h]×], [[h]×ᵀ, m 1]] as (m, h = m c, Ī about the body origin)."""

    mass: ca.SX
    first: ca.SX  # h = m c, 3x1
    rotational: ca.SX  # Ī, symmetric 3x3

    @staticmethod
    def of(matrix: ca.SX) -> "RigidInertia":
        """Read the ten numbers off a 6×6 rigid-body inertia."""
        b = matrix[:3, 3:]
        return RigidInertia(matrix[3, 3], ca.vertcat(b[2, 1], b[0, 2], b[1, 0]), matrix[:3, :3])

    def matrix(self) -> ca.SX:
        h = skew(self.first)
        return ca.blockcat([[self.rotational, h], [h.T, self.mass * ca.SX.eye(3)]])

    def times(self, v: ca.SX) -> ca.SX:
        """I v = [Ī ω + h × v_lin; m v_lin − h × ω]."""
        return _inertia_times(self.mass, self.first, self.rotational, v)

    def __add__(self, other: "RigidInertia") -> "RigidInertia":
        return RigidInertia(self.mass + other.mass, self.first + other.first, self.rotational + other.rotational)


@_compiled((1, 1), (3, 1), (3, 3), (6, 1))
def _inertia_times(m: ca.SX, h: ca.SX, rotational: ca.SX, v: ca.SX) -> ca.SX:
    return ca.vertcat(rotational @ v[:3] + ca.cross(h, v[3:]), m * v[3:] - ca.cross(h, v[:3]))
