"""Declared outputs (`outputs:`): which functions of q the control laws linearize and track.

A model may replace its family's default output y = q by blocks of joint positions and task-
space positions, y = h(q) (DESIGN 8.1):

    outputs:
      - {name: tip, frame: link2, point: [l2, 0, 0], axes: [x, y]}   # p = p_link + R_link point
      (`frame` may also name a named or declared frame of the tree, `point` then in that frame)
      - {name: wrist, joints: [j3, j5, j6, j7]}

Blocks are stacked in the order given; their dimensions must add up to the number of joint
torques n (the decoupling matrix is square), so a task-space block of dimension d < n needs
n − d joint outputs beside it: the user says which joints keep their own reference. A vsa model
keeps its stiffness output k after the declared blocks.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import numpy as np

from .robot import Explicit, Tree
from .scope import MAX_IDENTIFIER, Expr, Scope, check_identifier, vector
from .urdf import numeric_rotation
from .yamlnode import Node

AXES = ("x", "y", "z")
# the runtime-parameter input of every generated function (and the manifest's layout of it); `p` is
# the antagonistic family's state block p = (θ_α − θ_β)/2
PARAMS = "params"
# names the generated functions already use for inputs, or the layout for its vectors
RESERVED = ("x", "u", PARAMS, "p", "v", "z", "w", "xi", "y", "q_guess", "dt", "tau", "theta", "dtheta")
MAX_OUTPUT_NAME = MAX_IDENTIFIER - 8  # room for the jet input names dd<name>_d, <name>4_d
# names the families' feedforward and their other output chain (vsa k) already give their
# arguments: a declared output's reference jets must not be one of them (nor another output's)
TAKEN_JET_NAMES = ("q_d", "dq_d", "theta_d", "dtheta_d", "ddtheta_d", "tau_d", "tau_k_d", "u_k_d",
                   "k_d", "dk_d", "ddk_d")
DEGREE = {"rigid": 2, "elastic": 4, "vsa": 4}  # the relative degree of the family's q chain


def jet_names(output: str, degree: int) -> tuple[str, ...]:
    """The reference-jet inputs of an output of relative degree r: y_d, dy_d, ddy_d, y3_d, …, y<r>_d."""
    return tuple((f"{output}_d", f"d{output}_d", f"dd{output}_d")[j] if j < 3 else f"{output}{j}_d"
                 for j in range(degree + 1))


@dataclass(frozen=True)
class JointOutput:
    """y = q[joints]."""

    name: str
    joints: tuple[int, ...]

    @property
    def size(self) -> int:
        return len(self.joints)


@dataclass(frozen=True)
class FrameOutput:
    """y = (p_link(q) + R_link(q) point)[axes]: a point fixed in a link's frame, in base coordinates."""

    name: str
    link: int
    point: tuple[Expr, Expr, Expr]
    axes: tuple[int, ...]

    @property
    def size(self) -> int:
        return len(self.axes)


Output = JointOutput | FrameOutput


def _names(node: Node, allowed: tuple[str, ...], what: str) -> list[tuple[str, Node]]:
    items = node.sequence()
    if not items:
        raise node.error(f"{what} must not be empty")
    names = [(item.string(), item) for item in items]
    seen: set[str] = set()
    for name, item in names:
        if name not in allowed:
            raise item.error(f"unknown {what[:-1]} '{name[:MAX_IDENTIFIER]}'; known: {', '.join(allowed)}")
        if name in seen:
            raise item.error(f"'{name}' is listed twice")
        seen.add(name)
    return names


def _output(scope: Scope, node: Node, robot: Tree | Explicit, joint_names: tuple[str, ...]) -> Output:
    fields = node.mapping(("name", "joints", "frame", "point", "axes"), ("name",))
    name = check_identifier(fields["name"], "output name")
    if name in RESERVED or len(name) > MAX_OUTPUT_NAME:
        raise fields["name"].error(f"output name '{name}' is reserved or longer than {MAX_OUTPUT_NAME} characters",
                                   f"Reserved: {', '.join(RESERVED)}.")
    if ("joints" in fields) == ("frame" in fields):
        raise node.error(f"output '{name}' needs exactly one of 'joints' (joint positions) or 'frame' (a point of a link)")
    if "joints" in fields:
        for key in ("point", "axes"):
            if key in fields:
                raise fields[key].error(f"'{key}' belongs to a frame output, not to the joint output '{name}'")
        return JointOutput(name, tuple(joint_names.index(j) for j, _ in _names(fields["joints"], joint_names, "joints")))
    if not isinstance(robot, Tree):
        raise fields["frame"].error("a frame output needs a kinematic tree ('links'); this model gives formulas")
    frame = robot.frame(fields["frame"].string())
    if frame is None:
        known = [link.name for link in robot.links] + [f.name for f in robot.named + robot.frames]
        close = difflib.get_close_matches(fields["frame"].string(), known, n=1)
        raise fields["frame"].error(f"unknown frame '{fields['frame'].string()[:MAX_IDENTIFIER]}'; links and frames: "
                                    f"{', '.join(dict.fromkeys(known))}", f"Did you mean '{close[0]}'?" if close else None)
    point = vector(scope, fields["point"], 3) if "point" in fields else (0, 0, 0)
    if not frame.at_origin:  # a point of a named or declared frame: p_link,frame + R_link,frame point
        point = tuple(np.asarray(frame.xyz) + numeric_rotation(frame.rpy) @ np.array(point, dtype=object))
    axes = tuple(AXES.index(a) for a, _ in _names(fields["axes"], AXES, "axes")) if "axes" in fields else (0, 1, 2)
    return FrameOutput(name, frame.link, point, axes)


def parse(scope: Scope, node: Node | None, robot: Tree | Explicit, joint_names: tuple[str, ...],
          family: str, damped: bool = False) -> tuple[Output, ...]:
    """The declared output blocks (empty: the family's default outputs); not yet for `damped` (visco-elastic)
    transmissions."""
    if node is None:
        return ()
    if damped and family in ("elastic", "vsa"):
        raise node.error("declared outputs are not supported with spring damping yet",
                         "Remove 'outputs' to track q, or remove spring_damping.")
    if family not in ("rigid", "elastic", "vsa"):
        raise node.error(f"declared outputs are supported for the rigid, elastic and vsa families, not yet for "
                         f"'{family}'",
                         "Remove 'outputs' to use the family's outputs (q, and k or sigma).")
    outputs = [_output(scope, item, robot, joint_names) for item in node.sequence()]
    if not outputs:
        raise node.error("'outputs' must list at least one output")
    seen: set[str] = set()
    # compared in upper case: the header's layout macros (<MODEL>_Z_DTIP, …) are upper-cased names
    jets = {name.upper(): "the family's functions" for name in TAKEN_JET_NAMES}
    for o, item in zip(outputs, node.sequence()):
        if o.name.upper() in seen:
            raise item.error(f"output name '{o.name}' is used twice (names differing in case only are the same "
                             "in the generated header)")
        seen.add(o.name.upper())
        for name in jet_names(o.name, DEGREE[family]):
            if name.upper() in jets:
                raise item.error(f"output name '{o.name}' gives the reference input '{name}', a name "
                                 f"{jets[name.upper()]} already use", "Choose another name.")
            jets[name.upper()] = f"output '{o.name}'"
    joints = [j for o in outputs if isinstance(o, JointOutput) for j in o.joints]
    for j in set(joints):
        if joints.count(j) > 1:
            raise node.error(f"joint {joint_names[j]} is in two joint outputs")
    n, size = len(joint_names), sum(o.size for o in outputs)
    if size != n:
        raise node.error(f"the outputs have {size} components but the model has {n} joint torques: the decoupling "
                         "matrix must be square",
                         "Add joint outputs for the inputs the task-space outputs leave free (or drop components).")
    return tuple(outputs)


def component_names(outputs: tuple[Output, ...], joint_names: tuple[str, ...]) -> tuple[str, ...]:
    """One label per component of y: <output>_<axis> or <output>_<joint>."""
    return tuple(label for o in outputs for label in (
        [f"{o.name}_{AXES[a]}" for a in o.axes] if isinstance(o, FrameOutput) else [f"{o.name}_{joint_names[j]}"
                                                                                     for j in o.joints]))
