"""The robot of a model: a kinematic tree (`links`, as a URDF would give it) or explicit formulas.

A tree link has a joint (child frame = origin(xyz, rpy) · motion about/along the axis), a mass,
a centre of mass and an inertia about it (positive semidefinite, triangle inequality: a zero
tensor, or an omitted one, is a point mass); links are ordered so every parent precedes its
children. A `fixed` joint's link is merged into the moving body it hangs from
(`fixed_links`), its frame kept as a named frame; `frames` says which frames get
forward_kinematics and jacobian. `tree` reads them. Explicit models give M(q) (symmetric,
checked numerically) and N(q, q̇) as expressions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import Location
from .expressions import sympy_module, to_casadi, value_at
from .scope import MAX_JOINTS, Expr, Scope, Symbol
from .yamlnode import Node


@dataclass(frozen=True)
class Joint:
    """Joint of a tree link: child frame = origin(xyz, rpy) · motion about/along `axis` (URDF)."""

    name: str
    type: str
    axis: tuple[float, float, float]
    xyz: tuple[Expr, Expr, Expr]
    rpy: tuple[Expr, Expr, Expr]
    damping: Expr


@dataclass(frozen=True)
class Link:
    """A rigid body: mass, centre of mass and inertia about the centre of mass, in the link frame."""

    name: str
    parent: int  # index into Tree.links, -1 for the fixed base
    joint: Joint
    mass: Expr
    com: tuple[Expr, Expr, Expr]
    inertia: tuple[Expr, Expr, Expr, Expr, Expr, Expr]  # ixx, iyy, izz, ixy, ixz, iyz
    where: Location | None = field(default=None, compare=False)  # its inertia (or mass) in the model file


@dataclass(frozen=True)
class Frame:
    """A frame fixed to a moving link: its pose in the link frame T = [[R, xyz], [0, 1]],
    R = Rz(yaw) Ry(pitch) Rx(roll) of `rpy` (URDF)."""

    name: str
    link: int  # index into Tree.links
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def at_origin(self) -> bool:
        return not any(self.xyz) and not any(self.rpy)


@dataclass(frozen=True)
class Tree:
    """A kinematic tree of moving links (parents before children), the named frames of the links its
    fixed joints merged away, and the frames forward_kinematics and jacobian give (default: the leaves)."""

    links: tuple[Link, ...]
    gravity: tuple[float, float, float]
    named: tuple[Frame, ...] = ()
    frames: tuple[Frame, ...] = ()

    def frame(self, name: str) -> Frame | None:
        """A link's own frame, a named frame or a declared frame, by name (None if there is none)."""
        for frame in self.frames + self.named:
            if frame.name == name:
                return frame
        return next((Frame(link.name, i) for i, link in enumerate(self.links) if link.name == name), None)


@dataclass(frozen=True)
class Explicit:
    """Closed-form M(q) and N(q, q̇) = C(q, q̇)q̇ + D q̇ + g(q) (any joint friction is part of N)."""

    mass_matrix: tuple[tuple[Expr, ...], ...]
    bias: tuple[Expr, ...]
    q: tuple[Symbol, ...]
    dq: tuple[Symbol, ...]


def _symmetry_points(scope: Scope, q: tuple) -> list[dict]:
    """Seeded configurations (runtime parameters at their nominal values) to compare M_ij with M_ji."""
    rng = np.random.default_rng(0)
    sympy = sympy_module()
    runtime = {s: sympy.Float(v) for s, v in scope.runtime}
    return [runtime | {s: sympy.Float(v) for s, v in zip(q, rng.uniform(-np.pi, np.pi, len(q)))}
            for _ in range(3)]


def _numerically_equal(a: Expr, b: Expr, points: list[dict]) -> bool:
    """a = b at every point to 1e-12 relative (no `simplify`, which can take unbounded time)."""
    if a == b:
        return True
    for point in points:
        va, vb = (value_at(e, point) for e in (a, b))
        if not abs(va - vb) <= 1e-12 * max(1.0, abs(va), abs(vb)):
            return False
    return True


def explicit(scope: Scope, node: Node) -> Explicit:
    fields = node.mapping(("mass_matrix", "bias"), ("mass_matrix", "bias"))
    rows = fields["mass_matrix"].sequence()
    n = len(rows)
    if not 1 <= n <= MAX_JOINTS:
        raise fields["mass_matrix"].error(f"mass_matrix must have between 1 and {MAX_JOINTS} rows")
    sympy = sympy_module()
    q = tuple(sympy.Symbol(f"q{i + 1}", real=True) for i in range(n))
    dq = tuple(sympy.Symbol(f"dq{i + 1}", real=True) for i in range(n))
    only_q = {s.name: s for s in q}
    mass_matrix = tuple(tuple(scope.expr(entry, only_q) for entry in row.sequence(n)) for row in rows)
    points = _symmetry_points(scope, q)
    for i in range(n):
        for j in range(i):
            if not _numerically_equal(mass_matrix[i][j], mass_matrix[j][i], points):
                raise rows[i].sequence(n)[j].error(f"mass_matrix is not symmetric: entry ({i + 1},{j + 1}) differs "
                                                   f"from ({j + 1},{i + 1})")
    bias = tuple(scope.expr(entry, dict(only_q, **{s.name: s for s in dq})) for entry in fields["bias"].sequence(n))
    return Explicit(mass_matrix, bias, q, dq)


def check_mass_matrix(robot: Explicit, scope: Scope, node: Node, q_range, dq_range, points: int = 8) -> None:
    """An explicit M(q) must be symmetric positive definite and M, N finite inside the declared
    ranges (runtime parameters at their nominal values): a Cholesky factorization at seeded points,
    and the first point where it fails is named."""
    q, dq = ca.SX.sym("q", len(robot.q)), ca.SX.sym("dq", len(robot.q))
    values = {s: v for s, v in scope.runtime} | dict(zip(robot.q, ca.vertsplit(q))) | dict(zip(robot.dq,
                                                                                            ca.vertsplit(dq)))
    mass = ca.Function("M", [q], [ca.vertcat(*[ca.horzcat(*[ca.SX(to_casadi(e, values)) for e in row])
                                                for row in robot.mass_matrix])])
    bias = ca.Function("N", [q, dq], [ca.vertcat(*[ca.SX(to_casadi(e, values)) for e in robot.bias])])
    fields = node.mapping(("mass_matrix", "bias"))
    rng = np.random.default_rng(0)
    lo_q, hi_q = np.array(q_range).T
    lo_dq, hi_dq = np.array(dq_range).T
    for _ in range(points):
        qs, dqs = rng.uniform(lo_q, hi_q), rng.uniform(lo_dq, hi_dq)
        where = f"q = {np.round(qs, 4).tolist()}"
        m = np.array(mass(qs))
        if not np.all(np.isfinite(m)):
            raise fields["mass_matrix"].error(f"mass_matrix is not finite at {where}")
        n_value = np.array(bias(qs, dqs)).ravel()
        if not np.all(np.isfinite(n_value)):
            raise fields["bias"].error(f"bias is not finite at {where}, dq = {np.round(dqs, 4).tolist()}")
        try:
            np.linalg.cholesky(0.5 * (m + m.T))
        except np.linalg.LinAlgError:
            eigenvalues = np.linalg.eigvalsh(0.5 * (m + m.T))
            raise fields["mass_matrix"].error(f"mass_matrix is not positive definite at {where} (smallest eigenvalue "
                             f"{eigenvalues[0]:.4g}): no physical inertia matrix is", "Check the signs.") from None
