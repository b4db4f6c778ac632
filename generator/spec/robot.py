"""The robot of a model: a kinematic tree (`links`, as a URDF would give it) or explicit formulas.

A tree link has a joint (child frame = origin(xyz, rpy) · motion about/along the axis), a mass,
a centre of mass and an inertia about it (positive definite, triangle inequality); links are
ordered so every parent precedes its children. Explicit models give M(q) (symmetric, checked
numerically) and N(q, q̇) as expressions.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .expressions import sympy_module, to_casadi, value_at
from .scope import Expr, Scope, Symbol, check_identifier, vector
from .yamlnode import Node

MAX_JOINTS = 32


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


@dataclass(frozen=True)
class Tree:
    """A kinematic tree; links are ordered so that every parent precedes its children."""

    links: tuple[Link, ...]
    gravity: tuple[float, float, float]


@dataclass(frozen=True)
class Explicit:
    """Closed-form M(q) and N(q, q̇) = C(q, q̇)q̇ + D q̇ + g(q) (any joint friction is part of N)."""

    mass_matrix: tuple[tuple[Expr, ...], ...]
    bias: tuple[Expr, ...]
    q: tuple[Symbol, ...]
    dq: tuple[Symbol, ...]


def _inertia_checks(node: Node, mass: float, tensor: np.ndarray) -> None:
    if mass <= 0:
        raise node.error(f"mass must be positive, found {mass:g}")
    if not np.allclose(tensor, tensor.T):
        raise node.error("inertia tensor is not symmetric")
    principal = np.linalg.eigvalsh(tensor)
    if principal[0] <= 0:
        raise node.error(f"inertia tensor is not positive definite (principal moments {np.round(principal, 12).tolist()})",
                         "Use small positive moments for point-like bodies.")
    a, b, c = principal
    tol = 1e-12 * max(principal)
    if a + b < c - tol:
        raise node.error(f"inertia tensor violates the triangle inequality: principal moments {a:g} + {b:g} < {c:g}",
                         "No physical body has such moments; check the units and the axes.")


def _joint(scope: Scope, node: Node) -> Joint:
    fields = node.mapping(("name", "type", "axis", "origin", "damping"), ("name", "type"))
    name = check_identifier(fields["name"], "joint name")
    kind = fields["type"].string()
    if kind not in ("revolute", "prismatic"):
        raise fields["type"].error(f"joint type '{kind}' is not supported; use 'revolute' or 'prismatic'")
    axis = np.array([item.number() for item in fields["axis"].sequence(3)]) if "axis" in fields else np.array([0.0, 0, 1])
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        raise fields["axis"].error("joint axis must not be zero")
    xyz = rpy = (0.0,) * 3
    if "origin" in fields:
        origin = fields["origin"].mapping(("xyz", "rpy"))
        xyz = vector(scope, origin["xyz"], 3) if "xyz" in origin else xyz
        rpy = vector(scope, origin["rpy"], 3) if "rpy" in origin else rpy
    damping = scope.expr(fields["damping"]) if "damping" in fields else 0.0
    if "damping" in fields and scope.at_defaults(damping) < 0:
        raise fields["damping"].error("joint damping must not be negative")
    return Joint(name, kind, tuple(float(a) for a in axis / norm), xyz, rpy, damping)


def tree(scope: Scope, links_node: Node, gravity_node: Node | None) -> Tree:
    links: list[Link] = []
    index: dict[str, int] = {}
    joint_names: set[str] = set()
    items = links_node.sequence()
    if not items:
        raise links_node.error("a kinematic tree needs at least one link")
    if len(items) > MAX_JOINTS:
        raise links_node.error(f"{len(items)} links, the limit is {MAX_JOINTS}")
    for item in items:
        fields = item.mapping(("name", "parent", "joint", "mass", "com", "inertia"), ("name", "joint", "mass", "inertia"))
        name = check_identifier(fields["name"], "link name")
        if name in index or name == "base":
            raise fields["name"].error(f"link name '{name}' is used twice (or is the reserved 'base')")
        parent_name = fields["parent"].string() if "parent" in fields else "base"
        if parent_name != "base" and parent_name not in index:
            raise fields["parent"].error(f"parent '{parent_name}' is not a link declared above",
                                         "Declare links parent first; 'base' is the fixed base.")
        joint = _joint(scope, fields["joint"])
        if joint.name in joint_names:
            raise fields["joint"].error(f"joint name '{joint.name}' is used twice")
        joint_names.add(joint.name)
        mass = scope.expr(fields["mass"])
        com = vector(scope, fields["com"], 3) if "com" in fields else (0.0,) * 3
        inertia_fields = fields["inertia"].mapping(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), ("ixx", "iyy", "izz"))
        inertia = tuple(scope.expr(inertia_fields[k]) if k in inertia_fields else 0.0
                        for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
        ixx, iyy, izz, ixy, ixz, iyz = (scope.at_defaults(e) for e in inertia)
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        _inertia_checks(fields["mass"] if scope.at_defaults(mass) <= 0 else fields["inertia"],
                        scope.at_defaults(mass), tensor)
        index[name] = len(links)
        links.append(Link(name, index.get(parent_name, -1), joint, mass, com, inertia))
    gravity = tuple(item.number() for item in gravity_node.sequence(3)) if gravity_node else (0.0, 0.0, -9.81)
    return Tree(tuple(links), gravity)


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
