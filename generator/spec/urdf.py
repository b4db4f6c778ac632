"""Reading a URDF: its kinematic tree as moving bodies, fixed and locked joints merged away.

Every moving joint (revolute, continuous as revolute, prismatic) becomes one link of the
model. Fixed joints, and joints named in ``lock`` (fixed at q = 0), are merged away: with
T_bc the pose of merged link c in the frame of the moving body b it is fixed to,

    T_bc = T_ba · T_origin(xyz, rpy),    T = [[R, p], [0, 1]],  R = Rz(yaw) Ry(pitch) Rx(roll),

its inertial data go into b (parallel-axis theorem, about the combined centre of mass)

    m = Σ m_k,   c = Σ m_k c_k / m,   I = Σ R_k I_k R_kᵀ + m_k (|d_k|² 1 − d_k d_kᵀ),  d_k = c_k − c,

where c_k = p + R c_k' and R_k = R R_inertial for link k's own <inertial><origin>; and the
moving joints below c are re-parented to b with origin T_bc · T_origin. Links fixed to the
root belong to the fixed base and drop out. URDF ``<dynamics damping>`` becomes joint damping;
``<limit>`` gives the q, dq and tau ranges.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

import numpy as np

from ..errors import Location, UserError
from .scope import MAX_JOINTS
from .files import read_input
from .yamlnode import MAX_MAGNITUDE

MAX_URDF_BYTES = 16 << 20
MAX_URDF_ELEMENTS = 1_000_000  # a 16 MB URDF holds about 300,000 at most; this bounds the tree built
MOVING = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
UNSUPPORTED = ("floating", "planar")
TINY = 1e-15  # composed offsets and angles below this are round-off of an exact zero
_DECLARATION = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


@dataclass(frozen=True)
class Inertial:
    """Mass, centre of mass and inertia about the centre of mass, in one frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @classmethod
    def massless(cls) -> Inertial:
        return cls(0.0, np.zeros(3), np.zeros((3, 3)))

    def moved(self, pose: np.ndarray) -> Inertial:
        """The same body seen from a frame where this frame has pose T = [[R, p], [0, 1]]."""
        rotation, offset = pose[:3, :3], pose[:3, 3]
        inertia = rotation @ self.inertia @ rotation.T
        return Inertial(self.mass, rotation @ self.com + offset, (inertia + inertia.T) / 2)


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    damping: float
    limit: dict[str, float]  # lower, upper, velocity, effort as present in <limit>
    line: int | None = None  # of the <joint> element, for messages

    @property
    def pose(self) -> np.ndarray:
        return pose(self.xyz, self.rpy)


@dataclass(frozen=True)
class Body:
    """A moving link of the model: its URDF joint, parent body (-1 = base), origin and inertia."""

    link: str
    joint: UrdfJoint
    parent: int
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    inertial: Inertial


def numeric_rotation(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) of a URDF rpy, in numpy (merging fixed joints)."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def pose(xyz, rpy) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = numeric_rotation(rpy)
    out[:3, 3] = xyz
    return out


def rpy_from_rotation(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll), robust at pitch = ±π/2.

    roll = atan2(R₃₂, R₃₃) (0 at the singularity); then M = R Rx(roll)ᵀ = Rz(yaw) Ry(pitch)
    exactly, whose entries give yaw = atan2(−M₁₂, M₂₂) and pitch = atan2(−M₃₁, M₃₃) without
    dividing by cos(pitch).
    """
    roll = math.atan2(rotation[2, 1], rotation[2, 2])
    rest = rotation @ numeric_rotation((roll, 0.0, 0.0)).T
    yaw = math.atan2(-rest[0, 1], rest[1, 1])
    pitch = math.atan2(-rest[2, 0], rest[2, 2])
    return roll, pitch, yaw


def combine(parts: list[Inertial]) -> Inertial:
    """One rigid body from several in the same frame (formulas in the module docstring).

    The centre of mass is accumulated relative to the first part, so a single part comes out
    bit for bit unchanged. Zero total mass (every part massless: masses are never negative) gives
    a zero body. The arrays may hold sympy expressions (a YAML tree's runtime parameters).
    """
    mass = sum(p.mass for p in parts)
    if all(p.mass == 0 for p in parts):
        return Inertial.massless()
    first = parts[0].com
    com = first + sum(p.mass / mass * (p.com - first) for p in parts)
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        inertia = inertia + p.inertia + p.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return Inertial(mass, com, inertia)


def _parse(text: str) -> tuple[ET.Element, dict[int, int]]:
    """The element tree of `text` by expat (no DTD, no entities: refused before), and the line of
    every element (by id) for messages."""
    parser = expat.ParserCreate()
    lines: dict[int, int] = {}
    stack: list[ET.Element] = []
    roots: list[ET.Element] = []

    def start(tag, attributes):
        element = ET.Element(tag, attributes) if not stack else ET.SubElement(stack[-1], tag, attributes)
        lines[id(element)] = parser.CurrentLineNumber
        if len(lines) > MAX_URDF_ELEMENTS:
            raise UserError(f"more than {MAX_URDF_ELEMENTS} elements", Location("", parser.CurrentLineNumber))
        if not stack:
            roots.append(element)
        stack.append(element)

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    parser.Parse(text, True)
    return roots[0], lines


class _Reader:
    """Typed access to URDF elements; every error names the file, the line and the element."""

    def __init__(self, path: Path):
        self.path = path
        self.lines: dict[int, int] = {}

    def error(self, message: str, hint: str | None = None, element: ET.Element | None = None,
              line: int | None = None) -> UserError:
        return UserError(message, Location(str(self.path), line or self.lines.get(id(element))), hint)

    def root(self) -> tuple[ET.Element, bytes]:
        """The <robot> element and the file's bytes."""
        data = read_input(self.path, MAX_URDF_BYTES, "URDF file")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise self.error(f"the file is not UTF-8 text (byte {exc.start})",
                             line=data.count(b"\n", 0, exc.start) + 1) from None
        declaration = _DECLARATION.search(text)
        if declaration:
            raise self.error("DOCTYPE and ENTITY declarations are not accepted in a URDF (entity expansion is unsafe)",
                             line=text.count("\n", 0, declaration.start()) + 1)
        try:
            root, self.lines = _parse(text)  # the checked text itself, whatever encoding its declaration names
        except expat.ExpatError as exc:
            raise self.error(f"not valid XML: {expat.ErrorString(exc.code)}", line=exc.lineno) from None
        except UserError as exc:
            raise self.error(exc.message, line=exc.location.line) from None
        if root.tag != "robot":
            raise self.error(f"the root element is <{root.tag}>, expected <robot>", element=root)
        return root, data

    def name(self, element: ET.Element, what: str) -> str:
        name = element.get("name")
        if not name:
            raise self.error(f"a <{element.tag}> without a name attribute ({what})", element=element)
        return name

    def numbers(self, element: ET.Element | None, attribute: str, count: int, default: float, owner: str):
        text = element.get(attribute) if element is not None else None
        if text is None:
            return (default,) * count
        try:
            values = tuple(float(v) for v in text.split())
        except ValueError:
            values = ()
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise self.error(f"{owner}: {attribute}=\"{text}\" is not {count} finite number(s)", element=element)
        if any(abs(v) > MAX_MAGNITUDE for v in values):
            raise self.error(f"{owner}: {attribute}=\"{text}\" exceeds the supported magnitude {MAX_MAGNITUDE:g}",
                             "Check the units.", element=element)
        return values

    def number(self, element: ET.Element | None, attribute: str, default: float, owner: str) -> float:
        return self.numbers(element, attribute, 1, default, owner)[0]

    def inertial(self, link: ET.Element, name: str) -> Inertial:
        """<inertial>: I_link = R I Rᵀ with R from its origin rpy; no <inertial> is zero mass."""
        element = link.find("inertial")
        if element is None:
            return Inertial.massless()
        owner = f"link '{name}'"
        mass = self.number(element.find("mass"), "value", 0.0, owner)
        if mass < 0:
            raise self.error(f"{owner} has negative mass {mass!r}", element=element)
        origin = element.find("origin")
        xyz = self.numbers(origin, "xyz", 3, 0.0, owner)
        rpy = self.numbers(origin, "rpy", 3, 0.0, owner)
        tensor = element.find("inertia")
        ixx, iyy, izz, ixy, ixz, iyz = (self.number(tensor, k, 0.0, owner)
                                        for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        return Inertial(mass, np.zeros(3), inertia).moved(pose(xyz, rpy))

    def joint(self, element: ET.Element, locked: bool) -> UrdfJoint:
        name = self.name(element, "joint")
        owner = f"joint '{name}'"
        kind = element.get("type", "")
        if kind in UNSUPPORTED and not locked:
            raise self.error(f"{owner} is {kind}; vsagen supports revolute, continuous, prismatic and fixed joints",
                             f"Lock it (--lock {name}) to fix it at zero.", element)
        if kind not in MOVING and kind not in UNSUPPORTED and kind != "fixed":
            raise self.error(f"{owner} has unknown type '{kind}'", element=element)
        if element.find("mimic") is not None and not locked:
            raise self.error(f"{owner} is a mimic joint, which a kinematic tree with independent joints cannot express",
                             f"Lock it (--lock {name}) to fix it at zero.", element)
        links = []
        for tag in ("parent", "child"):
            item = element.find(tag)
            if item is None or not item.get("link"):
                raise self.error(f"{owner} has no <{tag} link=...>", element=element)
            links.append(item.get("link"))
        origin = element.find("origin")
        axis_element = element.find("axis")  # URDF default: the x axis
        axis = np.array((1.0, 0.0, 0.0) if axis_element is None else self.numbers(axis_element, "xyz", 3, 0.0, owner))
        if kind in MOVING and not locked and np.linalg.norm(axis) < 1e-9:
            raise self.error(f"{owner} has a zero axis", element=element)
        damping = self.number(element.find("dynamics"), "damping", 0.0, owner)
        if damping < 0:
            raise self.error(f"{owner} has negative damping {damping!r}", element=element)
        limit = element.find("limit")
        limits = {k: self.number(limit, k, math.nan, owner) for k in ("lower", "upper", "velocity", "effort")}
        if kind in ("revolute", "prismatic") and limits["lower"] > limits["upper"]:
            raise self.error(f"{owner} has lower limit {limits['lower']:g} above its upper limit {limits['upper']:g}",
                             element=limit)
        return UrdfJoint(name, "fixed" if locked else kind, links[0], links[1],
                         self.numbers(origin, "xyz", 3, 0.0, owner), self.numbers(origin, "rpy", 3, 0.0, owner),
                         tuple(float(a) for a in axis / (np.linalg.norm(axis) or 1.0)), damping,
                         {k: v for k, v in limits.items() if not math.isnan(v)}, self.lines.get(id(element)))


def _root_link(reader: _Reader, links: dict, joints: list[UrdfJoint]) -> str:
    """The single link that is no joint's child; every link must hang below it by one parent joint."""
    parent_joint: dict[str, str] = {}
    for joint in joints:
        for role in ("parent", "child"):
            if getattr(joint, role) not in links:
                raise reader.error(f"joint '{joint.name}': {role} link '{getattr(joint, role)}' does not exist",
                                   line=joint.line)
        if joint.child in parent_joint:
            raise reader.error(f"link '{joint.child}' is the child of two joints ('{parent_joint[joint.child]}' and "
                               f"'{joint.name}'): a closed loop, which a kinematic tree cannot express", line=joint.line)
        parent_joint[joint.child] = joint.name
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        found = f"{len(roots)} root links ({', '.join(repr(r) for r in roots)})" if roots else "no root link"
        raise reader.error(f"the URDF must be one tree with a single root link, found {found}")
    return roots[0]


def _bodies(reader: _Reader, links: dict[str, Inertial], joints: list[UrdfJoint]) -> list[Body]:
    """Walk the tree depth first from the root (children in file order), merging fixed joints."""
    root = _root_link(reader, links, joints)
    children: dict[str, list[UrdfJoint]] = {name: [] for name in links}
    for joint in joints:
        children[joint.parent].append(joint)
    placement = {root: (-1, np.eye(4))}  # link -> (body index, pose in that body's frame)
    heads: list[tuple[str, UrdfJoint, int, np.ndarray]] = []  # per body: link, joint, parent body, parent pose
    stack = list(reversed(children[root]))
    while stack:
        joint = stack.pop()
        owner, frame = placement[joint.parent]
        if joint.type == "fixed":
            placement[joint.child] = (owner, frame @ joint.pose)
        else:
            placement[joint.child] = (len(heads), np.eye(4))
            heads.append((joint.child, joint, owner, frame))
        stack.extend(reversed(children[joint.child]))
    if len(placement) != len(links):
        loop = sorted(set(links) - set(placement))
        raise reader.error(f"links {', '.join(loop)} form a closed loop not connected to the root '{root}'")
    parts: list[list[Inertial]] = [[] for _ in heads]
    for link, (owner, frame) in placement.items():
        if owner >= 0:
            parts[owner].append(links[link].moved(frame))
    return [_body(reader, link, joint, parent, frame, combine(parts[k]))
            for k, (link, joint, parent, frame) in enumerate(heads)]


def _body(reader: _Reader, link: str, joint: UrdfJoint, parent: int, frame: np.ndarray, inertial: Inertial) -> Body:
    where = f"link '{link}' (child of moving joint '{joint.name}')"
    if inertial.mass <= 0:
        raise reader.error(f"{where} has no mass, also with the links fixed to it",
                           "Give it an <inertial> with positive mass, or lock the joint.", line=joint.line)
    a, b, c = np.linalg.eigvalsh(inertial.inertia)
    if a <= 0 or a + b < c - 1e-12 * c:
        raise reader.error(f"{where} has a physically impossible inertia (principal moments {a:g}, {b:g}, {c:g})",
                           "Moments must be positive and satisfy the triangle inequality.", line=joint.line)
    if np.array_equal(frame, np.eye(4)):
        return Body(link, joint, parent, joint.xyz, joint.rpy, inertial)
    placed = frame @ joint.pose
    xyz = tuple(clean(v) for v in placed[:3, 3])
    rpy = tuple(clean(v) for v in rpy_from_rotation(placed[:3, :3]))
    return Body(link, joint, parent, xyz, rpy, inertial)


def clean(value: float) -> float:
    """0 for round-off of an exact zero (below TINY), else the value as a float."""
    return 0.0 if abs(value) < TINY else float(value)


@dataclass(frozen=True)
class UrdfRobot:
    """What a URDF says, merged: the moving bodies in depth-first order and where they came from."""

    name: str  # the robot's name (free text), or the file's stem
    data: bytes  # the file, for its hash
    bodies: tuple[Body, ...]
    merged: tuple[str, ...]  # fixed joints merged into the body they hang from
    locked: tuple[str, ...]  # joints locked at zero and merged, in file order


def read_urdf(path: Path, lock: tuple[str, ...]) -> UrdfRobot:
    """The URDF at `path` with the joints in `lock` fixed at zero (see the module docstring)."""
    reader = _Reader(path)
    root, data = reader.root()
    links: dict[str, Inertial] = {}
    for element in root.findall("link"):
        link = reader.name(element, "link")
        if link in links:
            raise reader.error(f"link '{link}' is declared twice", element=element)
        links[link] = reader.inertial(element, link)
    elements = root.findall("joint")
    declared = [reader.name(e, "joint") for e in elements]
    seen: set[str] = set()
    for element, joint in zip(elements, declared):  # linear: a set, not a scan of the list per joint
        if joint in seen:
            raise reader.error(f"joint '{joint}' is declared twice", element=element)
        seen.add(joint)
    unknown = [j for j in lock if j not in declared]
    if unknown:
        raise reader.error(f"--lock {unknown[0]}: no such joint", f"Joints: {', '.join(declared)}.")
    joints = [reader.joint(e, j in lock) for e, j in zip(elements, declared)]
    bodies = _bodies(reader, links, joints)
    if not bodies:
        raise reader.error("the URDF has no moving joint (revolute, continuous or prismatic)")
    if len(bodies) > MAX_JOINTS:
        raise reader.error(f"{len(bodies)} moving joints, the limit is {MAX_JOINTS}")
    merged = tuple(j.name for j in joints if j.type == "fixed" and j.name not in lock)
    return UrdfRobot(root.get("name") or path.stem, data, tuple(bodies), merged,
                     tuple(j for j in declared if j in lock))
