"""`vsagen import-urdf`: Pinocchio as the oracle, rejected inputs, fixed-joint merging, determinism.

pin and example-robot-data are declared test dependencies (`pip install -e '.[test]'`): when
they are missing the oracle tests fail with a message saying so, they are never skipped.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from oracles import pinocchio, robots_dir
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.spec.urdf import pose, rpy_from_rotation
from vsagen.spec.urdf_import import import_urdf
from vsagen.verify.ccompile import Library, compile_shared
from vsagen.verify.results import relative_error

ORACLE_TOLERANCE = 1e-9
ORACLE_STATES = 100
ROBOTS = {  # name -> (URDF below example-robot-data/robots, joints locked at zero)
    "panda": ("panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", ()),
}
def symmetric(upper: np.ndarray) -> np.ndarray:
    """Pinocchio's crba fills the upper triangle only."""
    return np.triu(upper) + np.triu(upper, 1).T


# quantity -> (inputs of the generated function, Pinocchio's value; damping D q̇ added by hand)
QUANTITIES = {
    "mass_matrix": (("q",), lambda pin, m, d, s: symmetric(pin.crba(m, d, s["q"]))),
    "bias": (("q", "dq"), lambda pin, m, d, s: pin.nle(m, d, s["q"], s["dq"]) + m.damping * s["dq"]),
    "inverse_dynamics": (("q", "dq", "ddq"),
                         lambda pin, m, d, s: pin.rnea(m, d, s["q"], s["dq"], s["ddq"]) + m.damping * s["dq"]),
    "forward_dynamics": (("q", "dq", "tau"),
                         lambda pin, m, d, s: pin.aba(m, d, s["q"], s["dq"], s["tau"] - m.damping * s["dq"])),
}


@dataclass(frozen=True)
class Oracle:
    spec: object
    library: Library
    reference: object  # pinocchio.Model, joints reduced like our --lock
    order: np.ndarray  # our joint i is Pinocchio's velocity index order[i]
    library_path: Path

    def states(self, seed: int):
        """Seeded states inside the model's declared ranges."""
        rng = np.random.default_rng(seed)
        for _ in range(ORACLE_STATES):
            yield {key: rng.uniform(*np.array(self.spec.range(key)).T) for key in ("q", "dq", "ddq", "tau")}

    def worst(self, quantity: str, seed: int) -> float:
        pin = pinocchio()
        inputs, theirs = QUANTITIES[quantity]
        data = self.reference.createData()
        worst = 0.0
        for ours in self.states(seed):
            state = {key: np.empty(len(self.order)) for key in ours}
            for key, value in ours.items():
                state[key][self.order] = value
            expected = np.asarray(theirs(pin, self.reference, data, state))
            expected = expected[np.ix_(self.order, self.order)] if expected.ndim == 2 else expected[self.order]
            actual = self.library.call(quantity, *[ours[key] for key in inputs])[0]
            worst = max(worst, relative_error(actual, expected))
        return worst


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def oracle(request, tmp_path_factory) -> Oracle:
    """The imported robot compiled once per module, next to Pinocchio's model of the same URDF."""
    pin = pinocchio()
    relative, lock = ROBOTS[request.param]
    urdf = robots_dir() / relative
    workdir = tmp_path_factory.mktemp(request.param)
    model_path = workdir / f"{request.param}.yaml"
    model_path.write_text(import_urdf(urdf, "rigid", request.param, lock), encoding="utf-8")
    spec = load_spec(model_path)
    for filename, text in render(build_model(spec)).files:
        (workdir / filename).write_text(text, encoding="utf-8")
    shared = compile_shared(workdir / f"{spec.name}.c", "double", workdir / f"lib{spec.name}.so")
    library = Library(shared, json.loads((workdir / "manifest.json").read_text()))
    full = pin.buildModelFromUrdf(str(urdf))
    reference = pin.buildReducedModel(full, [full.getJointId(j) for j in lock], pin.neutral(full)) if lock else full
    assert reference.nq == reference.nv == spec.n
    assert sorted(reference.names[1:]) == sorted(spec.joint_names)
    order = np.array([reference.joints[reference.getJointId(j)].idx_v for j in spec.joint_names])
    return Oracle(spec, library, reference, order, shared)


@pytest.mark.parametrize("quantity", sorted(QUANTITIES))
def test_generated_c_matches_pinocchio(oracle, quantity):
    worst = oracle.worst(quantity, seed=sorted(QUANTITIES).index(quantity))
    assert worst <= ORACLE_TOLERANCE, f"{oracle.spec.name} {quantity}: relative error {worst:.3e}"


KINEMATICS_TOLERANCE = 1e-12


def test_forward_kinematics_and_jacobian_match_pinocchio(oracle):
    """The leaf link's frame (the tool flange of the arm) at 100 seeded states: position and
    rotation against framePlacement, the jacobian against computeFrameJacobian in
    LOCAL_WORLD_ALIGNED (rows [v; omega], base axes at the frame origin), <= 1e-12."""
    pin = pinocchio()
    manifest = json.loads((oracle.library_path.parent / "manifest.json").read_text())
    assert len(manifest["frames"]) == 1, manifest["frames"]
    frame = oracle.reference.getFrameId(manifest["frames"][0])
    data = oracle.reference.createData()
    worst = 0.0
    for ours in oracle.states(seed=41):
        q = np.empty(len(oracle.order))
        q[oracle.order] = ours["q"]
        pin.framesForwardKinematics(oracle.reference, data, q)
        placement = data.oMf[frame]
        jacobian = pin.computeFrameJacobian(oracle.reference, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        position, rotation = oracle.library.call("forward_kinematics", ours["q"])
        ours_jacobian = oracle.library.call("jacobian", ours["q"])[0]
        worst = max(worst, relative_error(position, placement.translation),
                    relative_error(rotation, placement.rotation),
                    relative_error(ours_jacobian, jacobian[:, oracle.order]))
    assert worst <= KINEMATICS_TOLERANCE, f"{oracle.spec.name}: relative error {worst:.3e}"


def test_damping_reaches_the_model(oracle):
    """Pinocchio keeps URDF damping aside (model.damping); the import must put it into N."""
    damping = np.array([link.joint.damping for link in oracle.spec.robot.links], dtype=float)
    np.testing.assert_array_equal(damping, np.asarray(oracle.reference.damping)[oracle.order])


# --- rejected inputs -------------------------------------------------------------------------

def _link(name: str, mass: float | None = 1.0) -> str:
    if mass is None:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="{mass}"/>'
            f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')


def _joint(name: str, kind: str, parent: str, child: str, extra: str = "") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/>{extra}</joint>')


def _robot(*parts: str) -> str:
    return '<?xml version="1.0"?>\n<robot name="t">' + "".join(parts) + "</robot>\n"


BAD_URDFS = {
    "floating": (_robot(_link("a"), _link("b"), _joint("free_j", "floating", "a", "b")), ("free_j", "floating")),
    "planar": (_robot(_link("a"), _link("b"), _joint("plane_j", "planar", "a", "b")), ("plane_j", "planar")),
    "mimic": (_robot(_link("a"), _link("b"), _link("c"), _joint("j1", "revolute", "a", "b"),
                     _joint("j2", "revolute", "b", "c", '<mimic joint="j1"/>')), ("j2", "mimic")),
    "closed loop": (_robot(_link("a"), _link("b"), _link("c"), _link("d"), _joint("j1", "revolute", "a", "b"),
                           _joint("j2", "revolute", "a", "c"), _joint("j3", "revolute", "b", "d"),
                           _joint("j4", "revolute", "c", "d")), ("j4", "'d'", "closed loop")),
    "missing link": (_robot(_link("a"), _joint("j1", "revolute", "a", "ghost")), ("j1", "ghost", "does not exist")),
    "invalid XML": ('<robot name="t"><link name="a"></robot>', ("not valid XML",)),
    "DOCTYPE entity": ('<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY m "1.0">]>\n'
                       + _robot(_link("a"), _link("b"), _joint("j1", "revolute", "a", "b")).split("\n", 1)[1],
                       ("DOCTYPE",)),
    "two roots": (_robot(_link("a"), _link("b"), _link("c"), _joint("j1", "revolute", "a", "b")), ("root", "'c'")),
    "massless moving link": (_robot(_link("a"), _link("b", None), _link("c"), _joint("j1", "revolute", "a", "b"),
                                    _joint("j2", "revolute", "b", "c")), ("j1", "'b'", "no mass")),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_is_one_line_error_and_writes_nothing(case, tmp_path, capsys):
    text, expected = BAD_URDFS[case]
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(text, encoding="utf-8")
    output = tmp_path / "model.yaml"
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(output)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vsagen: error: ") and "Traceback" not in err, err
    for fragment in (str(urdf),) + expected:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    assert not output.exists()


def test_locking_a_mimic_joint_makes_it_importable(tmp_path):
    text, _ = BAD_URDFS["mimic"]
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(text, encoding="utf-8")
    model = tmp_path / "model.yaml"
    model.write_text(import_urdf(urdf, "rigid", None, ("j2",)), encoding="utf-8")
    assert load_spec(model).joint_names == ("j1",)


def test_axis_defaults_to_x_and_damping_is_kept(tmp_path):
    joint = ('<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>'
             '<dynamics damping="0.25"/><limit lower="-1" upper="1" velocity="3" effort="4"/></joint>')
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(_robot(_link("a"), _link("b"), joint), encoding="utf-8")
    model = tmp_path / "model.yaml"
    model.write_text(import_urdf(urdf, "rigid", None, ()), encoding="utf-8")
    spec = load_spec(model)
    (link,) = spec.robot.links
    assert link.joint.axis == (1.0, 0.0, 0.0) and float(link.joint.damping) == 0.25
    assert (spec.range("q"), spec.range("dq"), spec.range("tau")) == (((-1.0, 1.0),), ((-3.0, 3.0),), ((-4.0, 4.0),))


# --- fixed-joint merging ---------------------------------------------------------------------

def _inertial(mass, xyz, inertia, rpy="0 0 0") -> str:
    ixx, iyy, izz, ixy = inertia
    return (f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="0" iyz="0"/></inertial>')


J1 = ('<joint name="j1" type="revolute"><parent link="world"/><child link="body1"/>'
      '<origin xyz="0.1 0.2 0.3" rpy="0.2 -0.1 0.4"/><axis xyz="0.2 0.5 1"/></joint>')
BODY3 = ('<link name="body3">' + _inertial(1.0, "0 0 0.1", (0.01, 0.01, 0.005, 0)) + "</link>")

# body1 and body2, joined by a fixed joint (offset 0.3 along x, yaw pi/2), with body2's inertia
# given in a frame rolled by pi/2; a massless tool frame fixed to body2; j2 hangs from body2.
SPLIT = _robot(
    '<link name="world"/>', J1,
    '<link name="body1">' + _inertial(2.0, "0.1 0 0", (0.01, 0.02, 0.02, 0)) + "</link>",
    '<joint name="weld" type="fixed"><parent link="body1"/><child link="body2"/>'
    '<origin xyz="0.3 0 0" rpy="0 0 1.5707963267948966"/></joint>',
    '<link name="body2">' + _inertial(2.0, "0.1 0 0", (0.01, 0.02, 0.03, 0), rpy="1.5707963267948966 0 0") + "</link>",
    '<joint name="tool_joint" type="fixed"><parent link="body2"/><child link="tool"/><origin xyz="0 0 0.5"/></joint>',
    '<link name="tool"/>',
    '<joint name="j2" type="revolute"><parent link="body2"/><child link="body3"/>'
    '<origin xyz="0.2 0 0" rpy="0 0.3 0"/><axis xyz="0 1 0"/></joint>', BODY3)

# The same robot by hand: in body1's frame body2's centre of mass is (0.3, 0.1, 0) and its
# inertia diag(0.03, 0.01, 0.02); together m = 4 at c = (0.2, 0.05, 0), and the parallel-axis
# terms 2 m_k (|d|² 1 − d dᵀ), d = ±(0.1, 0.05, 0), add [[0.01, -0.02], [-0.02, 0.04]] and 0.05 (zz).
# j2's origin: xyz (0.3, 0, 0) + Rz(pi/2) (0.2, 0, 0), rpy: Rz(pi/2) Ry(0.3).
MERGED = _robot(
    '<link name="world"/>', J1,
    '<link name="body1">' + _inertial(4.0, "0.2 0.05 0", (0.05, 0.07, 0.09, -0.02)) + "</link>",
    '<joint name="j2" type="revolute"><parent link="body1"/><child link="body3"/>'
    '<origin xyz="0.3 0.2 0" rpy="0 0.3 1.5707963267948966"/><axis xyz="0 1 0"/></joint>', BODY3)


def _built(tmp_path: Path, name: str, text: str):
    urdf = tmp_path / f"{name}.urdf"
    urdf.write_text(text, encoding="utf-8")
    model = tmp_path / f"{name}.yaml"
    model.write_text(import_urdf(urdf, "rigid", name, ()), encoding="utf-8")
    return build_model(load_spec(model))


def test_fixed_joint_merge_equals_the_body_written_by_hand(tmp_path):
    split, merged = _built(tmp_path, "split", SPLIT), _built(tmp_path, "merged", MERGED)
    assert [link.name for link in split.spec.robot.links] == ["body1", "body3"]
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        for name in ("mass_matrix", "gravity"):
            a, b = (np.array(m.function(name)(q)) for m in (split, merged))
            assert relative_error(a, b) <= 1e-12, (name, q, a, b)


@pytest.mark.parametrize("pitch", [0.4, math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-9])
def test_rpy_round_trip_also_at_gimbal_lock(pitch):
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = (rng.uniform(-math.pi, math.pi), pitch, rng.uniform(-math.pi, math.pi))
        rotation = pose((0, 0, 0), rpy)[:3, :3]
        again = pose((0, 0, 0), rpy_from_rotation(rotation))[:3, :3]
        assert np.max(np.abs(again - rotation)) <= 1e-14


# --- output ----------------------------------------------------------------------------------

def test_import_is_deterministic_and_loads(tmp_path):
    urdf = robots_dir() / ROBOTS["panda"][0]
    outputs = [tmp_path / "a.yaml", tmp_path / "b.yaml"]
    for output in outputs:
        locks = [arg for joint in ROBOTS["panda"][1] for arg in ("--lock", joint)]
        assert main(["import-urdf", str(urdf), "--family", "rigid", "--name", "panda_rigid", *locks,
                     "-o", str(output)]) == 0
    first, second = (p.read_bytes() for p in outputs)
    assert first == second
    assert first.startswith(b"# Imported by vsagen import-urdf") and b"PLACEHOLDER" in first
    assert yaml.safe_load(first)["imported"]["from"] == "panda.urdf"
    spec = load_spec(outputs[0])
    assert (spec.name, spec.family, spec.n) == ("panda_rigid", "rigid", 7)
    assert spec.range("q")[3] == (-3.0718, -0.0698) and spec.range("tau")[0] == (-87.0, 87.0)


def test_names_become_unique_c_identifiers(tmp_path):
    text = _robot(_link("root"), _link("base"), _link("link-2"), _link("link_2"),
                  _joint("int", "continuous", "root", "base"), _joint("j 2", "prismatic", "base", "link-2"),
                  _joint("j_2", "revolute", "base", "link_2")).replace('name="t"', 'name="My Robot-1"')
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(text, encoding="utf-8")
    model = tmp_path / "model.yaml"
    model.write_text(import_urdf(urdf, "rigid", None, ()), encoding="utf-8")
    spec = load_spec(model)
    assert spec.name == "my_robot_1"
    assert [link.name for link in spec.robot.links] == ["base_2", "link_2", "link_2_2"]
    assert spec.joint_names == ("int_", "j_2", "j_2_2")
    assert spec.range("q")[0] == (-math.pi, math.pi)
