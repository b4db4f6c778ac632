"""The MuJoCo model of a spec's kinematic tree: from the YAML tree (an MjSpec built link by link and
written out as MJCF) or from the URDF the model was imported from, loaded by MuJoCo's own parser.

Either way the links are the tree's bodies only: the transmission (motors, springs, stiffness
actuators) is not MuJoCo's, it is integrated alongside (`plant`). The reduced model's rotors (mass and
transverse inertia lumped into the parent link, `dynamics.rotors.lumped`) become static child bodies
of the parent at the joint's origin. Joint limits, contacts and every other constraint are disabled
(the model asks for none), armature is zero, gravity is the spec's; a joint's viscous damping is
MuJoCo's `damping` (from the YAML, or as MuJoCo reads the URDF's <dynamics>). Capsules from each
body's origin to its children's origins (no mass, no contact) make the arm visible to a renderer.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ...dynamics.rigid_dynamics import MOTORS_PER_JOINT
from ...errors import UserError
from ...spec.expressions import value_at
from ...spec.robot import Tree
from ...spec.schema import ModelSpec
from ...spec.urdf import numeric_rotation

LINK_RADIUS = 0.02  # m, the capsules drawn along the links (scaled down for small arms)


@dataclass(frozen=True)
class Scene:
    """A compiled MuJoCo model whose degrees of freedom are the spec's joints in order (`dof[i]` the
    MuJoCo dof of joint i), the bodies of the spec's links (`body[i]`), and its MJCF."""

    model: mujoco.MjModel
    dof: tuple[int, ...]
    body: tuple[int, ...]
    source: str  # "YAML tree" or the URDF's file name
    mjcf: str
    locked: tuple[str, ...] = ()  # the URDF's movable joints not in the model, fixed at zero


numeric = value_at  # a spec expression (a number or a formula of runtime parameters) at the parameters' values


def quaternion(rotation: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(rotation, dtype=float).ravel())
    return out


def _origin(joint, values: dict) -> dict:
    """A joint's origin as a MuJoCo body pose in its parent: pos = xyz, quat of R(rpy)."""
    return {"pos": [numeric(e, values) for e in joint.xyz],
            "quat": quaternion(numeric_rotation([numeric(e, values) for e in joint.rpy]))}


def _positive_definite(inertia: list[float]) -> list[float]:
    """MuJoCo wants positive principal moments: a point mass or a rod (a semidefinite tensor) gets
    ε = max(1e-12 · the largest moment, 1e-14) kg m² added to its diagonal (as the rotors' spin),
    below every tolerance of M; a positive definite tensor is kept as it is."""
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    moments = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    epsilon = max(1e-12 * moments[-1], 1e-14)
    if moments[0] > epsilon:
        return inertia
    return [v + epsilon for v in inertia[:3]] + inertia[3:]


def _tree_spec(spec: ModelSpec, values: dict) -> mujoco.MjSpec:
    """The links of the YAML tree as MuJoCo bodies: body frame = parent · origin(xyz, rpy), a hinge or
    slide joint at the body origin about `axis` (URDF's convention), inertia about the com in the body
    frame (fullinertia)."""
    ms = mujoco.MjSpec()
    ms.modelname = spec.name
    bodies = []
    for link in spec.robot.links:
        parent = ms.worldbody if link.parent < 0 else bodies[link.parent]
        joint = link.joint
        body = parent.add_body(name=link.name, **_origin(joint, values))
        body.explicitinertial = True
        body.mass = numeric(link.mass, values)
        body.ipos = [numeric(e, values) for e in link.com]
        body.fullinertia = _positive_definite([numeric(e, values) for e in link.inertia])
        body.add_joint(name=joint.name, axis=list(joint.axis), damping=numeric(joint.damping, values),
                       type=mujoco.mjtJoint.mjJNT_HINGE if joint.type == "revolute" else mujoco.mjtJoint.mjJNT_SLIDE)
        bodies.append(body)
    return ms


# The URDF elements MuJoCo is given, per parent: the kinematics and the inertia. Visual and collision
# elements (MuJoCo would look for the meshes), materials, transmissions, gazebo and MuJoCo's own
# <mujoco> extension (<compiler>, <option>, <size memory="60G"/>: a pull request's settings of the
# simulator) are dropped.
URDF_ELEMENTS = {"robot": {"link", "joint"}, "link": {"inertial"}, "inertial": {"origin", "mass", "inertia"},
                 "joint": {"origin", "parent", "child", "axis", "limit", "dynamics"}}


def _keep_only(element: ET.Element, allowed: dict[str, set[str]]) -> None:
    """Remove every child of `element` (recursively) that `allowed` does not list for its parent's tag."""
    for child in list(element):
        if child.tag in allowed.get(element.tag, set()):
            _keep_only(child, allowed)
        else:
            element.remove(child)


def urdf_text(path: Path, joints: tuple[str, ...]) -> tuple[str, tuple[str, ...]]:
    """The URDF's links and joints only (`URDF_ELEMENTS`), and every
    movable joint not among the model's `joints` made fixed (locked at zero, as import-urdf --lock
    does); and the names of those."""
    from ...spec.urdf import _Reader  # the checked parser: no DTD, no entities, bounded size

    root, _ = _Reader(path).root()
    _keep_only(root, URDF_ELEMENTS)
    locked = []
    for joint in root.iter("joint"):
        if joint.get("type") not in ("fixed", None) and joint.get("name") not in joints:
            joint.set("type", "fixed")
            locked.append(joint.get("name"))
    return ET.tostring(root, encoding="unicode"), tuple(locked)


def _urdf_spec(path: Path, joints: tuple[str, ...], mass_scale: float) -> tuple[mujoco.MjSpec, tuple[str, ...]]:
    """MuJoCo's reading of the URDF (its fixed joints fused as import-urdf merges them), each body's
    mass and inertia times `mass_scale` (the experiment's mismatch); and the joints locked."""
    text, locked = urdf_text(path, joints)
    try:
        ms = mujoco.MjSpec.from_string(text)
    except ValueError as exc:
        raise UserError(f"MuJoCo cannot load {path.name}: {exc}") from None
    for body in ms.bodies[1:]:
        body.mass *= mass_scale
        body.inertia = [mass_scale * v for v in body.inertia]
        if not np.any(np.isnan(body.fullinertia)):
            body.fullinertia = [mass_scale * v for v in body.fullinertia]
    for joint in ms.joints:  # MuJoCo's URDF reader sets the limits; the model asks for none
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.armature = 0.0
    return ms, locked


def _add_rotors(ms: mujoco.MjSpec, spec: ModelSpec, values: dict) -> None:
    """The reduced model's rotors: per joint (two per antagonistic joint) a static body of the parent
    at the joint's origin, mass m_r at it and inertia I_t (1 − a aᵀ) (the spin is the motor's B, not the
    links')."""
    rotors = spec.drive.rotors
    if rotors is None or spec.drive.design_model != "reduced":
        return
    for i, link in enumerate(spec.robot.links):
        mass, transverse = numeric(rotors.mass[i], values), numeric(rotors.transverse_inertia[i], values)
        if link.parent < 0 or (mass == 0.0 and transverse == 0.0):
            continue  # a rotor on the fixed base moves nothing
        parent = ms.body(spec.robot.links[link.parent].name)
        axis = np.asarray(link.joint.axis, dtype=float)
        # MuJoCo wants a positive definite inertia: a spin of 1e-12 I_t (at least 1e-14 kg m²) stands in for the
        # zero about the axis, below every tolerance of M (its entries include the links', far larger)
        along = np.outer(axis, axis)
        inertia = transverse * (np.eye(3) - along) + max(1e-12 * transverse, 1e-14) * along
        for k in range(MOTORS_PER_JOINT[spec.family]):
            body = parent.add_body(name=f"rotor{k + 1}_{link.name}", **_origin(link.joint, values))
            body.explicitinertial = True
            body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # (MjSpec's default ipos is not zero)
            body.mass = max(mass, 1e-12)  # MuJoCo wants a positive mass; 1e-12 kg is below every tolerance
            body.fullinertia = [inertia[i, j] for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]


def _add_links_geometry(ms: mujoco.MjSpec, scale: float) -> None:
    """A capsule from every body's origin to each child's (a leaf body: to twice its centre of mass, its
    `tip`), a sphere at each joint; massless, no contact."""
    radius = LINK_RADIUS * scale
    for root in ms.worldbody.bodies:  # the fixed base: a darker post from the world origin to the first joint
        if np.linalg.norm(root.pos) > 1e-9:
            ms.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *root.pos],
                                  size=[1.5 * radius, 0, 0], contype=0, conaffinity=0, rgba=[0.3, 0.32, 0.38, 1.0])
    for body in ms.bodies[1:]:
        common = dict(contype=0, conaffinity=0, mass=0.0, density=0.0, rgba=[0.55, 0.6, 0.7, 1.0])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.5 * radius, 0, 0], **common)
        offsets = [np.asarray(child.pos, dtype=float) for child in body.bodies] or [tip(np.asarray(body.ipos))]
        for offset in offsets:
            if np.linalg.norm(offset) > 1e-9:
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *offset], size=[radius, 0, 0],
                              **common)


def tip(com: np.ndarray) -> np.ndarray:
    """Where a leaf link is drawn to and its end-effector point is taken, in its frame: 2 c (a slender
    link's far end), or the frame origin for a centre of mass at it."""
    return 2.0 * com if np.linalg.norm(com) > 1e-6 else np.zeros(3)


def _add_lighting(ms: mujoco.MjSpec) -> None:
    """For a renderer: a light-grey gradient sky, a headlight and a light from above (no physics)."""
    ms.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                   rgb1=[1.0, 1.0, 1.0], rgb2=[0.75, 0.8, 0.88], width=64, height=64)
    ms.visual.headlight.ambient = [0.35, 0.35, 0.35]
    ms.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    ms.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)


def _reach(ms: mujoco.MjSpec) -> float:
    return max([float(np.linalg.norm(b.pos)) for b in ms.bodies[1:]] + [0.1])


def build_scene(spec: ModelSpec, values: dict, urdf: Path | None = None, mass_scale: float = 1.0) -> Scene:
    """The MuJoCo model of `spec`'s links at the runtime parameters `values` (symbol -> number): from
    the YAML tree, or from `urdf` (then its joints and links are found by the spec's names; its masses
    and inertias times `mass_scale`)."""
    if not isinstance(spec.robot, Tree):
        raise UserError(f"{spec.name}: --plant mujoco needs a kinematic tree ('links'); this model gives M(q) "
                        "and N(q, dq) by formulas")
    joints = tuple(link.joint.name for link in spec.robot.links)
    ms, locked = (_tree_spec(spec, values), ()) if urdf is None else _urdf_spec(urdf, joints, mass_scale)
    ms.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    ms.compiler.discardvisual = False  # (MuJoCo's URDF default would drop the drawing geoms)
    ms.option.gravity = list(spec.robot.gravity)
    ms.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT) | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    _add_links_geometry(ms, min(1.0, _reach(ms) / 0.3))
    _add_rotors(ms, spec, values)
    _add_lighting(ms)
    try:
        model = ms.compile()
    except ValueError as exc:  # e.g. a body of zero mass with a child joint, an inertia with A + B < C
        raise UserError(f"MuJoCo cannot compile the model of {urdf.name if urdf else spec.name}: "
                        f"{str(exc).splitlines()[0][:200]}") from None
    names = [model.joint(j).name for j in range(model.njnt)]
    missing = [link.joint.name for link in spec.robot.links if link.joint.name not in names]
    extra = sorted(set(names) - {link.joint.name for link in spec.robot.links})
    if missing or extra:
        raise UserError(f"{spec.name}: the joints of {urdf.name if urdf else 'the MuJoCo model'} are not the model's: "
                        f"missing {missing or 'none'}, not in the model {extra or 'none'}",
                        hint="Give the URDF the model was imported from.")
    dof = tuple(int(model.jnt_dofadr[names.index(link.joint.name)]) for link in spec.robot.links)
    body = tuple(int(model.jnt_bodyid[names.index(link.joint.name)]) for link in spec.robot.links)
    return Scene(model, dof, body, urdf.name if urdf else "YAML tree", ms.to_xml(), locked)
