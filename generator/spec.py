"""spec stage: read a model YAML, validate every field, return a frozen `ModelSpec`.

Numeric parameters may be numbers or formulas of earlier parameters; they are folded to
floats here. Runtime parameters stay symbols (they become the input ``p`` of every generated
function) and carry a default value used by the checks. Link inertial data and explicit
M(q), N(q, q̇) entries are sympy expressions over the runtime parameters (and, for explicit
models, the joint symbols ``q1..qn``, ``dq1..dqn``).
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy

from . import actuators, experiment as experiments
from .actuators import Antagonistic, Transmission, VariableStiffness
from .freetext import check_description
from .scope import Expr, Scope, check_identifier, is_identifier_name, vector
from .yamlnode import Node, load_file

FAMILIES = ("rigid", "elastic", "vsa", "antagonistic")
# time derivatives of each output the tracking law feeds back (its relative degree)
TRACKING_ORDER = {"elastic": 4, "vsa": 4, "antagonistic": 4}  # antagonistic visco-elastic: 3
PRECISIONS = ("double", "float")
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
    q: tuple[sympy.Symbol, ...]
    dq: tuple[sympy.Symbol, ...]


@dataclass(frozen=True)
class Gains:
    """Computed-torque gains: ë + K_v ė + K_p e = 0, K_p = ω_n², K_v = 2 ζ ω_n when given so."""

    kp: tuple[float, ...]
    kv: tuple[float, ...]


@dataclass(frozen=True)
class TrackingGains:
    """Tracking law v = y_d^(r) + Σ_j P_j (y_d^(j) − y^(j)); coefficients[j] is diag(P_j) per joint.

    With error e = y_d − y the closed loop is e^(r) + P_{r-1} e^(r-1) + … + P_0 e = 0; given poles
    λ_1..λ_r its characteristic polynomial is Π (s − λ_i) = s^r + Σ_j P_j s^j.
    """

    coefficients: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class ModelSpec:
    name: str
    family: str
    source: str  # the model file's name, as generated files quote it (no directories)
    source_sha256: str
    description: str
    precision: str
    parameters: tuple[tuple[str, float], ...]
    runtime_parameters: tuple[tuple[sympy.Symbol, float], ...]
    robot: Tree | Explicit
    joint_names: tuple[str, ...]
    ranges: tuple[tuple[str, tuple[tuple[float, float], ...]], ...]
    gains: Gains | TrackingGains
    transmission: Transmission | None = None
    variable_stiffness: VariableStiffness | None = None
    path: str = ""  # the model file as the user named it, for messages
    antagonistic: Antagonistic | None = None
    stiffness_gains: TrackingGains | None = None  # vsa: the k chain, order 2
    experiment: experiments.Experiment | None = None  # what `vsagen simulate` runs (generator/experiment.py)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def range(self, name: str) -> tuple[tuple[float, float], ...]:
        return dict(self.ranges)[name]


TOP_KEYS = ("name", "family", "description", "precision", "parameters", "runtime_parameters",
            "gravity", "links", "explicit", "elastic", "vsa", "antagonistic", "ranges", "control",
            "experiment", "imported")
IMPORTED_KEYS = ("from", "sha256", "vsagen", "robot", "merged_fixed_joints", "locked_joints", "renamed",
                 "range_sources")
# q3, q4: jerk and snap of reference jets; deflection: θ − q of elastic joints
# k, dk, ddk: variable joint stiffness and its rates (vsa)
RANGE_DEFAULTS = {"q": (-math.pi, math.pi), "dq": (-2.0, 2.0), "ddq": (-5.0, 5.0), "q3": (-20.0, 20.0),
                  "q4": (-100.0, 100.0), "tau": (-10.0, 10.0), "deflection": (-0.05, 0.05),
                  "k": (50.0, 500.0), "dk": (-50.0, 50.0), "ddk": (-200.0, 200.0),
                  "s": (0.0, 1.0), "ds": (-1.0, 1.0), "tau_k": (-10.0, 10.0),
                  "sigma": (5.0, 50.0), "dsigma": (-10.0, 10.0), "ddsigma": (-100.0, 100.0)}


def _per_joint(node: Node, n: int, what: str, positive: bool = False) -> tuple[float, ...]:
    """A scalar broadcast to all joints, or a list of n numbers."""
    values = [item.number() for item in node.sequence(n)] if node.is_sequence() else [node.number()] * n
    if positive and any(v <= 0 for v in values):
        raise node.error(f"{what} must be positive, found {values}")
    return tuple(values)


def _parameters(scope: Scope, node: Node | None, runtime: bool) -> tuple[tuple[str, float], ...]:
    if node is None:
        return ()
    out = []
    for name, value_node in node.entries():
        if name in ("q", "dq") or re.fullmatch(r"d?q\d+", name):
            raise value_node.error(f"parameter name '{name}' is reserved for joint variables")
        if not is_identifier_name(name):
            raise value_node.error(f"parameter name '{name}' is not a valid identifier")
        value = scope.number(value_node) if not runtime else value_node.number()
        scope.define(value_node, name, value, runtime)
        out.append((name, value))
    return tuple(out)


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
    xyz = rpy = (sympy.Float(0),) * 3
    if "origin" in fields:
        origin = fields["origin"].mapping(("xyz", "rpy"))
        xyz = vector(scope, origin["xyz"], 3) if "xyz" in origin else xyz
        rpy = vector(scope, origin["rpy"], 3) if "rpy" in origin else rpy
    damping = scope.expr(fields["damping"]) if "damping" in fields else sympy.Float(0)
    if "damping" in fields and scope.at_defaults(damping) < 0:
        raise fields["damping"].error("joint damping must not be negative")
    return Joint(name, kind, tuple(float(a) for a in axis / norm), xyz, rpy, damping)


def _tree(scope: Scope, links_node: Node, gravity_node: Node | None) -> Tree:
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
        com = vector(scope, fields["com"], 3) if "com" in fields else (sympy.Float(0),) * 3
        inertia_fields = fields["inertia"].mapping(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), ("ixx", "iyy", "izz"))
        inertia = tuple(scope.expr(inertia_fields[k]) if k in inertia_fields else sympy.Float(0)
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
    runtime = {s: sympy.Float(v) for s, v in scope.runtime}
    return [runtime | {s: sympy.Float(v) for s, v in zip(q, rng.uniform(-np.pi, np.pi, len(q)))}
            for _ in range(3)]


def _numerically_equal(a: Expr, b: Expr, points: list[dict]) -> bool:
    """a = b at every point to 1e-12 relative (no `simplify`, which can take unbounded time)."""
    if a == b:
        return True
    for point in points:
        va, vb = complex(a.xreplace(point).evalf()), complex(b.xreplace(point).evalf())
        if not abs(va - vb) <= 1e-12 * max(1.0, abs(va), abs(vb)):
            return False
    return True


def _explicit(scope: Scope, node: Node) -> Explicit:
    fields = node.mapping(("mass_matrix", "bias"), ("mass_matrix", "bias"))
    rows = fields["mass_matrix"].sequence()
    n = len(rows)
    if not 1 <= n <= MAX_JOINTS:
        raise fields["mass_matrix"].error(f"mass_matrix must have between 1 and {MAX_JOINTS} rows")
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


RANGE_KEYS = {"rigid": ("q", "dq", "ddq", "tau"), "elastic": ("q", "dq", "ddq", "q3", "q4", "tau", "deflection")}
RANGE_KEYS["vsa"] = RANGE_KEYS["elastic"] + ("k", "dk", "ddk")
RANGE_KEYS["antagonistic"] = RANGE_KEYS["elastic"] + ("s", "ds", "tau_k", "sigma", "dsigma", "ddsigma")


def _ranges(node: Node | None, family: str, n: int) -> tuple[tuple[str, tuple[tuple[float, float], ...]], ...]:
    """Per-joint [lo, hi] of each quantity the checks sample (the family's keys only)."""
    keys = RANGE_KEYS[family]
    fields = node.mapping(keys) if node is not None else {}
    out = []
    for name, default in ((k, RANGE_DEFAULTS[k]) for k in keys):
        if name not in fields:
            out.append((name, (default,) * n))
            continue
        items = fields[name].sequence()
        if items and items[0].is_sequence():
            pairs = [tuple(p.number() for p in item.sequence(2)) for item in fields[name].sequence(n)]
        else:
            pairs = [tuple(p.number() for p in fields[name].sequence(2))] * n
        for lo, hi in pairs:
            if not lo < hi:
                raise fields[name].error(f"range [{lo:g}, {hi:g}] is empty: the lower bound must be below the upper")
        out.append((name, tuple(pairs)))
    return tuple(out)


def _computed_torque(law: Node, n: int) -> Gains:
    gains = law.mapping(("kp", "kv", "omega_n", "zeta"))
    if set(gains) == {"kp", "kv"}:
        return Gains(_per_joint(gains["kp"], n, "kp", True), _per_joint(gains["kv"], n, "kv", True))
    if set(gains) == {"omega_n", "zeta"}:
        omega = _per_joint(gains["omega_n"], n, "omega_n", True)
        zeta = _per_joint(gains["zeta"], n, "zeta", True)
        return Gains(tuple(w * w for w in omega), tuple(2 * z * w for z, w in zip(zeta, omega)))
    raise law.error("give either 'kp' and 'kv', or 'omega_n' and 'zeta'")


def _poles(node: Node, order: int) -> np.ndarray:
    """Poles of one joint: numbers (real poles) or [re, im] pairs (the pair re ± i im)."""
    roots: list[complex] = []
    for item in node.sequence():
        if item.is_sequence():
            re, im = (v.number() for v in item.sequence(2))
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(item.number()))
    if len(roots) != order:
        raise node.error(f"expected {order} poles (a [re, im] pair counts as two), found {len(roots)}")
    if any(r.real >= 0 for r in roots):
        raise node.error(f"poles must have negative real parts for a stable tracking error, found {roots}")
    return np.real(np.poly(roots))[::-1][:order]  # P_0 .. P_{r-1}


def _tracking(law: Node, n: int, order: int) -> TrackingGains:
    """`poles` / `gains` apply to every joint; `*_per_joint` give one list per joint."""
    keys = ("poles", "gains", "poles_per_joint", "gains_per_joint")
    fields = law.mapping(keys)
    if len(fields) != 1:
        raise law.error(f"give exactly one of {', '.join(keys)}")
    key, node = next(iter(fields.items()))
    items = node.sequence(n) if key.endswith("_per_joint") else [node] * n
    if key.startswith("poles"):
        rows = [_poles(item, order) for item in items]
    else:
        rows = [np.array([v.number() for v in item.sequence(order)]) for item in items]
        if any(np.any(r <= 0) for r in rows):
            raise node.error("tracking gains must be positive (necessary for a stable error dynamics)")
    return TrackingGains(tuple(tuple(float(rows[i][j]) for i in range(n)) for j in range(order)))


def _gains(node: Node | None, root: Node, family: str, n: int,
           order: int) -> tuple[Gains | TrackingGains, TrackingGains | None]:
    """The control section: computed-torque gains (rigid) or tracking gains of order `order`, plus the
    stiffness chain's (order 2) for vsa and antagonistic."""
    laws = {"rigid": ("computed_torque",), "elastic": ("tracking",), "vsa": ("tracking", "stiffness_tracking"),
            "antagonistic": ("tracking", "stiffness_tracking")}[family]
    if node is None:
        raise root.error(f"missing required field 'control' ({', '.join('control.' + law for law in laws)})")
    fields = node.mapping(laws, laws)
    if family == "rigid":
        return _computed_torque(fields["computed_torque"], n), None
    stiffness = _tracking(fields["stiffness_tracking"], n, 2) if "stiffness_tracking" in fields else None
    return _tracking(fields["tracking"], n, order), stiffness


def _imported(node: Node | None) -> None:
    """`imported`: where import-urdf took the model from. Data for people (URDF names as they were);
    validated for shape, never emitted."""
    if node is None:
        return
    fields = node.mapping(IMPORTED_KEYS)
    for key in ("from", "sha256", "vsagen", "robot"):
        if key in fields:
            fields[key].string()
    for key in ("merged_fixed_joints", "locked_joints"):
        for item in fields[key].sequence() if key in fields else []:
            item.string()
    for item in fields["renamed"].sequence() if "renamed" in fields else []:
        for value in item.mapping(("urdf", "name"), ("urdf", "name")).values():
            value.string()
    for _, sources in fields["range_sources"].entries() if "range_sources" in fields else []:
        for item in sources.sequence():
            item.string()


def load_spec(path: Path) -> ModelSpec:
    """Read and validate the model file at `path`."""
    root = load_file(path)
    fields = root.mapping(TOP_KEYS, ("name", "family"))
    name = check_identifier(fields["name"], "model name")
    _imported(fields.get("imported"))
    family = fields["family"].string()
    if family not in FAMILIES:
        raise fields["family"].error(f"unknown family '{family}'; supported: {', '.join(FAMILIES)}")
    precision = fields["precision"].string() if "precision" in fields else "double"
    if precision not in PRECISIONS:
        raise fields["precision"].error(f"precision must be one of {', '.join(PRECISIONS)}")
    scope = Scope()
    parameters = _parameters(scope, fields.get("parameters"), runtime=False)
    _parameters(scope, fields.get("runtime_parameters"), runtime=True)
    if ("links" in fields) == ("explicit" in fields):
        raise root.error("declare the robot either as a kinematic tree ('links') or by formulas ('explicit'), "
                         "exactly one of them")
    if "links" in fields:
        robot: Tree | Explicit = _tree(scope, fields["links"], fields.get("gravity"))
        joint_names = tuple(link.joint.name for link in robot.links)
    else:
        if "gravity" in fields:
            raise fields["gravity"].error("'gravity' belongs to a kinematic tree; explicit models put g(q) in 'bias'")
        robot = _explicit(scope, fields["explicit"])
        joint_names = tuple(s.name for s in robot.q)
    n = len(joint_names)
    ranges = _ranges(fields.get("ranges"), family, n)
    antagonistic = actuators.antagonistic(scope, fields.get("antagonistic"), root, family, n)
    if antagonistic is not None:
        actuators.validate_antagonistic(antagonistic, fields["antagonistic"], dict(ranges)["deflection"],
                                        dict(ranges)["s"], dict(scope.runtime))
    order = 3 if antagonistic is not None and antagonistic.viscous else TRACKING_ORDER.get(family, 0)
    gains, stiffness_gains = _gains(fields.get("control"), root, family, n, order)
    return ModelSpec(
        name=name, family=family, source=path.name, path=str(path),
        source_sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
        description=check_description(fields["description"]) if "description" in fields else "",
        precision=precision, parameters=parameters, runtime_parameters=tuple(scope.runtime),
        robot=robot, joint_names=joint_names, ranges=ranges,
        gains=gains, stiffness_gains=stiffness_gains,
        transmission=actuators.transmission(scope, fields.get("elastic"), root, family, n),
        variable_stiffness=actuators.variable_stiffness(scope, fields.get("vsa"), root, family, n),
        antagonistic=antagonistic,
        experiment=experiments.parse(fields.get("experiment"), family, n,
                                     tuple(s.name for s, _ in scope.runtime), dict(ranges)),
    )
