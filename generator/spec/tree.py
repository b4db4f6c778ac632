"""Reading a model's kinematic tree (`links`, `gravity`, `frames`) into a `robot.Tree`.

Each link: a joint (revolute, prismatic or fixed; child frame = origin(xyz, rpy) · motion), a
mass, a centre of mass and an inertia about it. The inertia may be omitted (a point mass, the
zero tensor); given, it must be positive semidefinite and satisfy the triangle inequality.
Links declare their parent above them. Fixed joints are merged away by `fixed_links.merge`;
whether M(q) stays positive definite with point masses is checked on the built dynamics
(`families.samples.check_mass_matrix`).
"""

from __future__ import annotations

import numpy as np

from . import fixed_links
from .robot import Joint, Link, Tree
from .scope import MAX_JOINTS, Scope, check_identifier, vector
from .yamlnode import Node

MAX_LINKS = 4 * MAX_JOINTS  # moving and fixed links of a tree
MAX_GRAVITY = 1e3  # m/s^2
JOINT_TYPES = ("revolute", "prismatic", "fixed")
INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def inertia_checks(node: Node, mass: float, tensor: np.ndarray, fixed: bool) -> None:
    """m > 0 (m ≥ 0 on a fixed joint), I = Iᵀ positive semidefinite (zero: a point mass), and the
    principal moments a ≤ b ≤ c satisfy a + b ≥ c."""
    if mass < 0 or (mass == 0 and not fixed):
        raise node.error(f"mass must be {'non-negative' if fixed else 'positive'}, found {mass:g}")
    if not np.allclose(tensor, tensor.T):
        raise node.error("inertia tensor is not symmetric")
    principal = np.linalg.eigvalsh(tensor)
    a, b, c = principal
    tol = 1e-12 * max(abs(c), abs(a))
    if a < -tol:
        raise node.error(f"inertia tensor is not positive semidefinite: negative principal moment {a:g} (principal "
                         f"moments {np.round(principal, 12).tolist()})",
                         "A point mass has a zero tensor (or none); no body has a negative moment.")
    if a + b < c - tol:
        raise node.error(f"inertia tensor violates the triangle inequality: principal moments {a:g} + {b:g} < {c:g}",
                         "No physical body has such moments; check the units and the axes.")


def _joint(scope: Scope, node: Node, numeric_origin: bool) -> Joint:
    """A joint; its origin in numbers when it takes part in a merge (`numeric_origin`, or fixed)."""
    fields = node.mapping(("name", "type", "axis", "origin", "damping"), ("name", "type"))
    name = check_identifier(fields["name"], "joint name")
    kind = fields["type"].string()
    if kind not in JOINT_TYPES:
        raise fields["type"].error(f"joint type '{kind}' is not supported; use one of {', '.join(JOINT_TYPES)}")
    for key in ("axis", "damping"):
        if kind == "fixed" and key in fields:
            raise fields[key].error(f"a fixed joint has no {key}", "Remove it, or make the joint revolute or prismatic.")
    axis = np.array([item.number() for item in fields["axis"].sequence(3)]) if "axis" in fields else np.array([0.0, 0, 1])
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        raise fields["axis"].error("joint axis must not be zero")
    xyz = rpy = (0.0,) * 3
    if "origin" in fields:
        origin = fields["origin"].mapping(("xyz", "rpy"))
        if kind == "fixed" or numeric_origin:
            what = "the origin of a fixed joint" if kind == "fixed" else "the origin of a joint below a fixed joint"
            xyz = fixed_links.numbers(scope, origin["xyz"], f"{what} (xyz)") if "xyz" in origin else xyz
            rpy = fixed_links.numbers(scope, origin["rpy"], f"{what} (rpy)") if "rpy" in origin else rpy
        else:
            xyz = vector(scope, origin["xyz"], 3) if "xyz" in origin else xyz
            rpy = vector(scope, origin["rpy"], 3) if "rpy" in origin else rpy
    damping = scope.expr(fields["damping"]) if "damping" in fields else 0.0
    if "damping" in fields and scope.at_defaults(damping) < 0:
        raise fields["damping"].error("joint damping must not be negative")
    if "damping" in fields:
        scope.hold_over_range(fields["damping"], (damping,), lambda row: row[0] >= 0, "joint damping must not be negative")
    return Joint(name, kind, tuple(float(a) for a in axis / norm), xyz, rpy, damping)


def _link(scope: Scope, fields: dict[str, Node], name: str, parent: int, joint: Joint) -> Link:
    """Mass (optional on a fixed joint: 0), centre of mass, inertia (optional: a point mass), checked."""
    fixed = joint.type == "fixed"
    mass = scope.expr(fields["mass"]) if "mass" in fields else 0.0
    com = vector(scope, fields["com"], 3) if "com" in fields else (0.0,) * 3
    inertia_fields = fields["inertia"].mapping(INERTIA_KEYS, ("ixx", "iyy", "izz")) if "inertia" in fields else {}
    inertia = tuple(scope.expr(inertia_fields[k]) if k in inertia_fields else 0.0 for k in INERTIA_KEYS)
    ixx, iyy, izz, ixy, ixz, iyz = (scope.at_defaults(e) for e in inertia)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    value = scope.at_defaults(mass)
    where = fields.get("inertia") or fields.get("mass") or fields["joint"]
    inertia_checks(fields["mass"] if value < 0 or (value == 0 and not fixed) else where, value, tensor, fixed)
    if "mass" in fields:
        scope.hold_over_range(fields["mass"], (mass,), lambda row: row[0] > 0 or (fixed and row[0] == 0),
                              f"mass must be {'non-negative' if fixed else 'positive'}")
    scope.hold_over_range(where, (mass,) + inertia, lambda row: _physical(row, fixed),
                          "the inertia tensor must stay positive semidefinite with a + b >= c over the runtime "
                          "parameters' range: m, ixx, iyy, izz, ixy, ixz, iyz")
    return Link(name, parent, joint, mass, com, inertia, where.location)


def _physical(row: np.ndarray, fixed: bool) -> bool:
    """`inertia_checks`' rule at one point: (m, ixx, iyy, izz, ixy, ixz, iyz)."""
    m, ixx, iyy, izz, ixy, ixz, iyz = row
    if m < 0 or (m == 0 and not fixed):
        return False
    a, b, c = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    tol = 1e-12 * max(abs(c), abs(a))
    return a >= -tol and a + b >= c - tol


def tree(scope: Scope, links_node: Node, gravity_node: Node | None, frames_node: Node | None = None) -> Tree:
    raw: list[Link] = []
    index: dict[str, int] = {}
    joint_names: set[str] = set()
    items = links_node.sequence()
    if not items:
        raise links_node.error("a kinematic tree needs at least one link")
    if len(items) > MAX_LINKS:
        raise links_node.error(f"{len(items)} links, the limit is {MAX_LINKS}")
    keys = ("name", "parent", "joint", "mass", "com", "inertia")
    for item in items:
        fields = item.mapping(keys, ("name", "joint"))
        name = check_identifier(fields["name"], "link name")
        if name in index or name == "base":
            raise fields["name"].error(f"link name '{name}' is used twice (or is the reserved 'base')")
        parent_name = fields["parent"].string() if "parent" in fields else "base"
        if parent_name != "base" and parent_name not in index:
            raise fields["parent"].error(f"parent '{parent_name}' is not a link declared above",
                                         "Declare links parent first; 'base' is the fixed base.")
        parent = index.get(parent_name, -1)
        joint = _joint(scope, fields["joint"], parent >= 0 and raw[parent].joint.type == "fixed")
        if joint.type != "fixed":
            item.mapping(keys, ("mass",))  # a moving link needs a mass
        if joint.name in joint_names:
            raise fields["joint"].error(f"joint name '{joint.name}' is used twice")
        joint_names.add(joint.name)
        index[name] = len(raw)
        raw.append(_link(scope, fields, name, parent, joint))
    merged = fixed_links.merge(raw)
    links = merged.links
    if not links:
        raise links_node.error("a kinematic tree needs at least one moving joint (revolute or prismatic)")
    if len(links) > MAX_JOINTS:
        raise links_node.error(f"{len(links)} moving joints, the limit is {MAX_JOINTS}")
    gravity = tuple(item.number() for item in gravity_node.sequence(3)) if gravity_node else (0.0, 0.0, -9.81)
    if gravity_node is not None and float(np.linalg.norm(gravity)) > MAX_GRAVITY:
        raise gravity_node.error(f"gravity of {np.linalg.norm(gravity):g} m/s^2 is beyond {MAX_GRAVITY:g} (100 g): the "
                                 "checks' tolerances assume torques of the magnitudes the ranges give", "Check the units.")
    return Tree(links, gravity, merged.named, fixed_links.declared(scope, frames_node, merged))
