"""A YAML tree's fixed joints merged away as `vsagen import-urdf` merges a URDF's, and its frames.

With T_bc the pose of a link c fixed (through one or more fixed joints) to the moving body b,

    T_bc = T_ba · T_origin(xyz, rpy),    T = [[R, p], [0, 1]],  R = Rz(yaw) Ry(pitch) Rx(roll),

c's inertial data go into b by `urdf.combine` (the parallel-axis theorem about the combined
centre of mass), the moving joints below c are re-parented to b with origin T_bc · T_origin,
and c's frame stays a named frame (b, T_bc). Links fixed to the base drop out (they do not
move). The origins taking part in a merge are numbers (runtime parameters are not merged:
a composed rotation of symbols is not a URDF rpy); masses and inertias may be expressions.

`frames` (top level) lists the frames forward_kinematics and jacobian give: a link, a named
frame, or an offset {name, link, origin: {xyz, rpy}} from one of them (a tool point), composed
to (link, T_link,frame). Without it: the frames of the leaf links as the file writes them, moving
or fixed (the tool of a serial arm; a tree without fixed joints: its leaf links).
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass

import numpy as np

from .robot import Frame, Link
from .scope import Expr, Scope, check_identifier, vector
from .urdf import Inertial, clean, combine, pose, rpy_from_rotation
from .yamlnode import Node


def _number(value: Expr) -> Expr:
    """A constant (a float, or a folded formula without symbols) as a float; an expression unchanged."""
    return float(value) if isinstance(value, float) or not value.free_symbols else value


def _inertial(link: Link) -> Inertial:
    """A link's (m, c, I_c) as urdf.py's Inertial: float arrays, or object arrays of expressions."""
    mass, com, inertia = _number(link.mass), [_number(v) for v in link.com], [_number(v) for v in link.inertia]
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    dtype = float if all(isinstance(v, float) for v in (mass, *com, *inertia)) else object
    return Inertial(mass, np.array(com, dtype=dtype),
                    np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=dtype))


def _expr(value) -> Expr:
    return clean(value) if isinstance(value, (float, np.floating)) else value


def _with_inertial(link: Link, inertial: Inertial) -> Link:
    i = inertial.inertia
    return dataclasses.replace(link, mass=_expr(inertial.mass), com=tuple(_expr(v) for v in inertial.com),
                               inertia=tuple(_expr(i[r, c]) for r, c in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))))


def _frame(name: str, body: int, placed: np.ndarray) -> Frame:
    return Frame(name, body, tuple(clean(v) for v in placed[:3, 3]),
                 tuple(clean(v) for v in rpy_from_rotation(placed[:3, :3])))


@dataclass(frozen=True)
class Merged:
    """A tree with its fixed joints merged away."""

    links: tuple[Link, ...]  # the moving links, parents re-indexed, fixed links' inertial data merged in
    named: tuple[Frame, ...]  # the frames of the links merged into them
    on_base: tuple[str, ...]  # the links fixed to the base
    leaves: tuple[Frame, ...]  # the frames of the file's leaf links (moving or fixed), in file order


def merge(raw: list[Link]) -> Merged:
    """`raw` holds every link of the file in order, parents first, with parent indices into `raw`."""
    placement: list[tuple[int, np.ndarray]] = []  # per raw link: (moving body, pose in its frame)
    bodies: list[Link] = []
    parts: list[list[Inertial]] = []
    named: list[Frame] = []
    on_base: list[str] = []
    for link in raw:
        owner, frame = placement[link.parent] if link.parent >= 0 else (-1, np.eye(4))
        if link.joint.type == "fixed":
            placed = frame @ pose(link.joint.xyz, link.joint.rpy)
            placement.append((owner, placed))
            if owner < 0:
                on_base.append(link.name)
                continue
            parts[owner].append(_inertial(link).moved(placed))
            named.append(_frame(link.name, owner, placed))
            continue
        joint = link.joint
        if not np.array_equal(frame, np.eye(4)):
            placed = _frame(joint.name, owner, frame @ pose(joint.xyz, joint.rpy))
            joint = dataclasses.replace(joint, xyz=placed.xyz, rpy=placed.rpy)
        placement.append((len(bodies), np.eye(4)))
        bodies.append(dataclasses.replace(link, parent=owner, joint=joint))
        parts.append([_inertial(link)])
    links = tuple(body if len(p) == 1 else _with_inertial(body, combine(p)) for body, p in zip(bodies, parts))
    frames = {f.name: f for f in named} | {link.name: Frame(link.name, i) for i, link in enumerate(links)}
    parents = {link.parent for link in raw}
    leaves = tuple(frames[link.name] for i, link in enumerate(raw) if i not in parents and link.name in frames)
    return Merged(links, tuple(named), tuple(on_base), leaves)


def numbers(scope: Scope, node: Node, what: str) -> tuple[float, float, float]:
    """Three numbers (constant parameters fold to numbers; a runtime parameter is refused)."""
    values = tuple(_number(v) for v in vector(scope, node, 3))
    if not all(isinstance(v, float) for v in values):
        raise node.error(f"{what} must be numbers or formulas of constant parameters, not of runtime parameters",
                         "Move the parameter to 'parameters'.")
    return values


def _origin(scope: Scope, node: Node | None) -> np.ndarray:
    if node is None:
        return np.eye(4)
    fields = node.mapping(("xyz", "rpy"))
    xyz = numbers(scope, fields["xyz"], "a frame's origin xyz") if "xyz" in fields else (0.0,) * 3
    rpy = numbers(scope, fields["rpy"], "a frame's origin rpy") if "rpy" in fields else (0.0,) * 3
    return pose(xyz, rpy)


def _known(node: Node, links: tuple[Link, ...], named: tuple[Frame, ...], on_base: tuple[str, ...]) -> Frame:
    """The link or named frame `node` names; an unknown name gets a did-you-mean."""
    name = node.string()
    frames = {link.name: Frame(link.name, i) for i, link in enumerate(links)} | {f.name: f for f in named}
    if name in frames:
        return frames[name]
    if name in on_base:
        raise node.error(f"link '{name}' is fixed to the base: its frame does not move")
    close = difflib.get_close_matches(name, list(frames), n=1)
    raise node.error(f"unknown frame '{name[:64]}'; links and named frames: {', '.join(frames)}",
                     f"Did you mean '{close[0]}'?" if close else None)


def declared(scope: Scope, node: Node | None, merged: Merged) -> tuple[Frame, ...]:
    """The `frames` section (see the module docstring), or the leaf links' frames without one."""
    if node is None:
        return merged.leaves
    links, named, on_base = merged.links, merged.named, merged.on_base
    items = node.sequence()
    if not items:
        raise node.error("'frames' must list at least one frame", "Remove it for the leaf links' frames.")
    taken = {link.name for link in links} | {f.name for f in named} | set(on_base)
    out: list[Frame] = []
    for item in items:
        if not item.is_mapping():
            frame = _known(item, links, named, on_base)
        else:
            fields = item.mapping(("name", "link", "origin"), ("name", "link"))
            name = check_identifier(fields["name"], "frame name")
            if name in taken or name == "base":
                raise fields["name"].error(f"frame name '{name}' is already a link's or a frame's name")
            taken.add(name)
            base = _known(fields["link"], links, named, on_base)
            frame = _frame(name, base.link, pose(base.xyz, base.rpy) @ _origin(scope, fields.get("origin")))
        if frame.name in {f.name for f in out}:
            raise item.error(f"frame '{frame.name}' is listed twice")
        out.append(frame)
    return tuple(out)
