"""YAML trees with fixed joints, point masses and declared frames (issue 42, item 6).

Seed 003's arm of point masses against its closed form (compiled C of the shipped model); a Panda
with its flange, hand and tool point as fixed links and declared frames against Pinocchio; a
fixed-joint merge equal to import-urdf's merge of the same robot; the error paths.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import ROOT, built
from oracles import committed_library, compiled_alone, pinocchio, robots_dir
from test_bad_input import line_of, mutate, run_bad
from test_urdf import SPLIT
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.spec.urdf import pose
from vsagen.spec.urdf_import import import_urdf
from vsagen.verify.results import relative_error

POINT_MASSES = (ROOT / "models" / "planar2_point_masses.yaml").read_text(encoding="utf-8")
TOLERANCE = 1e-12


def seed_003_torque(q, dq, ddq, a1=0.5, a2=0.4, m1=2.0, m2=1.5, g=9.81) -> np.ndarray:
    """Seed 003: τ = M(q) q̈ + C(q, q̇) q̇ + g(q) of two point masses at the link ends,
    M11 = m1 a1² + m2 (a1² + 2 a1 a2 c2 + a2²), M12 = m2 (a1 a2 c2 + a2²), M22 = m2 a2²,
    C q̇ = m2 a1 a2 s2 [−(2 q̇1 q̇2 + q̇2²); q̇1²],
    g = [(m1 + m2) a1 g c1 + m2 a2 g c12; m2 a2 g c12]."""
    c1, c2, s2, c12 = math.cos(q[0]), math.cos(q[1]), math.sin(q[1]), math.cos(q[0] + q[1])
    m11 = m1 * a1**2 + m2 * (a1**2 + 2 * a1 * a2 * c2 + a2**2)
    m12 = m2 * (a1 * a2 * c2 + a2**2)
    m22 = m2 * a2**2
    h = m2 * a1 * a2 * s2
    return np.array([m11 * ddq[0] + m12 * ddq[1] - h * (2 * dq[0] * dq[1] + dq[1]**2)
                     + (m1 + m2) * a1 * g * c1 + m2 * a2 * g * c12,
                     m12 * ddq[0] + m22 * ddq[1] + h * dq[0]**2 + m2 * a2 * g * c12])


def test_point_masses_inverse_dynamics_equal_seed_003():
    """The compiled inverse_dynamics of models/planar2_point_masses.yaml (no inertia tensors) at 200
    seeded states equals seed 003's closed form within 1e-12 (relative to max(1, |τ|))."""
    library = committed_library("planar2_point_masses")
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(200):
        q, dq, ddq = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-3, 3, 2), rng.uniform(-10, 10, 2)
        worst = max(worst, relative_error(library.call("inverse_dynamics", q, dq, ddq)[0], seed_003_torque(q, dq, ddq)))
    assert worst <= TOLERANCE, worst


def test_point_mass_tool_frames_are_declared(tmp_path):
    """`frames` replaces the default (the leaf: the flange): the flange merged by the fixed joint at
    (a2, 0, 0) of link2 and the tool point 0.1 m further, yawed by 0.5 rad."""
    spec = load_spec(ROOT / "models" / "planar2_point_masses.yaml")
    assert [link.name for link in spec.robot.links] == ["link1", "link2"]
    assert [(f.name, f.link, f.xyz, f.rpy) for f in spec.robot.named] == [("flange", 1, (0.4, 0.0, 0.0), (0.0,) * 3)]
    (_, tcp) = spec.robot.frames
    assert tcp.name == "tcp" and tcp.link == 1
    np.testing.assert_allclose(tcp.xyz, (0.5, 0, 0), atol=1e-15)
    np.testing.assert_allclose(tcp.rpy, (0, 0, 0.5), atol=1e-15)
    without = POINT_MASSES[:POINT_MASSES.index("frames:")] + POINT_MASSES[POINT_MASSES.index("ranges:"):]
    (tmp_path / "default.yaml").write_text(without, encoding="utf-8")
    assert load_spec(tmp_path / "default.yaml").robot.frames == spec.robot.named  # the leaf: the fixed flange
    manifest = json.loads((ROOT / "generated" / "planar2_point_masses" / "manifest.json").read_text())
    assert manifest["frames"] == ["flange", "tcp"]
    library = committed_library("planar2_point_masses")
    q = np.array([0.3, -1.1])
    position, rotation = library.call("forward_kinematics", q)
    tip = np.array([0.5 * math.cos(0.3) + 0.5 * math.cos(-0.8), 0.5 * math.sin(0.3) + 0.5 * math.sin(-0.8), 0])
    np.testing.assert_allclose(np.asarray(position).reshape(3, 2, order="F")[:, 1], tip, atol=1e-15)
    yaw = -0.8 + 0.5
    np.testing.assert_allclose(np.asarray(rotation).reshape(3, 6, order="F")[:2, 3:5],
                               [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]], atol=1e-15)


# --- the Panda's flange, hand and tool point as fixed links, against Pinocchio ------------------

PANDA_FIXED = """  - name: panda_link8
    parent: panda_link7
    joint: {name: panda_joint8, type: fixed, origin: {xyz: [0, 0, 0.107]}}
  - name: panda_hand
    parent: panda_link8
    joint: {name: panda_hand_joint, type: fixed, origin: {rpy: [0, 0, -0.7853981633974483]}}
  - name: panda_hand_tcp
    parent: panda_hand
    joint: {name: panda_hand_tcp_joint, type: fixed, origin: {xyz: [0, 0, 0.1034]}}
frames:
  - panda_link8
  - panda_hand_tcp
  - {name: tool_point, link: panda_hand, origin: {xyz: [0.01, -0.02, 0.05], rpy: [0.1, 0.2, 0.3]}}
ranges:
"""
TOOL_POINT = ((0.01, -0.02, 0.05), (0.1, 0.2, 0.3))


def test_panda_flange_jacobian_matches_pinocchio(tmp_path):
    """The three declared frames at 100 seeded q: position, rotation (framePlacement) and jacobian
    (computeFrameJacobian, LOCAL_WORLD_ALIGNED) within 1e-12; the massless fixed links leave the
    dynamics as they were (the shipped panda_rigid)."""
    pin = pinocchio()
    text = (ROOT / "models" / "panda_rigid.yaml").read_text(encoding="utf-8")
    path = tmp_path / "panda_flange.yaml"
    path.write_text(mutate(text, "ranges:\n", PANDA_FIXED), encoding="utf-8")
    model = build_model(load_spec(path))
    assert model.frames == ("panda_link8", "panda_hand_tcp", "tool_point")
    library = compiled_alone(tmp_path, dict(render(model).files), "panda_rigid", ("forward_kinematics", "jacobian"))
    full = pin.buildModelFromUrdf(str(robots_dir() / "panda_description/urdf/panda.urdf"))
    lock = [full.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
    reference = pin.buildReducedModel(full, lock, pin.neutral(full))
    hand = reference.getFrameId("panda_hand")
    placement = reference.frames[hand].placement * pin.SE3(pose(*TOOL_POINT)[:3, :3], np.array(TOOL_POINT[0]))
    reference.addFrame(pin.Frame("tool_point", reference.frames[hand].parentJoint, hand, placement,
                                 pin.FrameType.OP_FRAME))
    frames = [reference.getFrameId(name) for name in model.frames]
    order = np.array([reference.joints[reference.getJointId(j)].idx_v for j in model.spec.joint_names])
    data = reference.createData()
    rng = np.random.default_rng(42)
    worst = 0.0
    for _ in range(100):
        ours = rng.uniform(*np.array(model.spec.range("q")).T)
        q = np.empty(len(order))
        q[order] = ours
        pin.framesForwardKinematics(reference, data, q)
        position, rotation = library.call("forward_kinematics", ours)
        jacobian = np.asarray(library.call("jacobian", ours)[0]).reshape(6 * len(frames), -1, order="F")
        for k, frame in enumerate(frames):
            expected = pin.computeFrameJacobian(reference, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:, order]
            worst = max(worst, relative_error(np.asarray(position).reshape(3, -1, order="F")[:, k],
                                              data.oMf[frame].translation),
                        relative_error(np.asarray(rotation).reshape(3, -1, order="F")[:, 3 * k:3 * k + 3],
                                       data.oMf[frame].rotation),
                        relative_error(jacobian[6 * k:6 * k + 6], expected))
    assert worst <= TOLERANCE, worst
    shipped = build_model(load_spec(ROOT / "models" / "panda_rigid.yaml"))
    q = rng.uniform(-1, 1, 7)
    assert relative_error(np.array(model.function("mass_matrix")(q)), np.array(shipped.function("mass_matrix")(q))) \
        <= TOLERANCE


# --- the merge is import-urdf's ------------------------------------------------------------------

SPLIT_YAML = """name: split_yaml
family: rigid
gravity: [0, 0, -9.81]
links:
  - name: body1
    joint: {name: j1, type: revolute, axis: [0.2, 0.5, 1], origin: {xyz: [0.1, 0.2, 0.3], rpy: [0.2, -0.1, 0.4]}}
    mass: 2.0
    com: [0.1, 0, 0]
    inertia: {ixx: 0.01, iyy: 0.02, izz: 0.02}
  - name: body2
    parent: body1
    joint: {name: weld, type: fixed, origin: {xyz: [0.3, 0, 0], rpy: [0, 0, 1.5707963267948966]}}
    mass: 2.0
    com: [0.1, 0, 0]
    inertia: {ixx: 0.01, iyy: 0.03, izz: 0.02}
  - name: tool
    parent: body2
    joint: {name: tool_joint, type: fixed, origin: {xyz: [0, 0, 0.5]}}
  - name: body3
    parent: body2
    joint: {name: j2, type: revolute, axis: [0, 1, 0], origin: {xyz: [0.2, 0, 0], rpy: [0, 0.3, 0]}}
    mass: 1.0
    com: [0, 0, 0.1]
    inertia: {ixx: 0.01, iyy: 0.01, izz: 0.005}
control:
  computed_torque: {omega_n: 20, zeta: 1}
"""


def test_fixed_links_merge_as_import_urdf_merges(tmp_path):
    """SPLIT of tests/test_urdf.py (a weld, a massless tool frame, a joint below the weld) written as
    a YAML tree: M(q) and g(q) equal the imported URDF's within 1e-12 at 20 seeded q, and the tool's
    named frame sits at T_weld · T_tool = (0.3, 0, 0.5), yaw π/2 in body1."""
    (tmp_path / "split.urdf").write_text(SPLIT, encoding="utf-8")
    (tmp_path / "split.yaml").write_text(import_urdf(tmp_path / "split.urdf", "rigid", "split", ()), encoding="utf-8")
    (tmp_path / "split_yaml.yaml").write_text(SPLIT_YAML, encoding="utf-8")
    imported, ours = (build_model(load_spec(tmp_path / f"{name}.yaml")) for name in ("split", "split_yaml"))
    (body1, tool), = [(f.link, f) for f in ours.spec.robot.named if f.name == "tool"]
    assert body1 == 0
    np.testing.assert_allclose(tool.xyz, (0.3, 0, 0.5), atol=1e-15)
    np.testing.assert_allclose(tool.rpy, (0, 0, math.pi / 2), atol=1e-15)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 2)
        for name in ("mass_matrix", "gravity"):
            a, b = (np.array(m.function(name)(q)) for m in (imported, ours))
            assert relative_error(a, b) <= TOLERANCE, (name, q, a, b)


# --- error paths: exit 2, file, line and field named, nothing written ---------------------------

def test_fixed_joint_with_an_unknown_parent(tmp_path, capsys):
    text = mutate(POINT_MASSES, "    parent: link2\n    joint: {name: flange_mount",
                  "    parent: link9\n    joint: {name: flange_mount")
    run_bad(tmp_path, capsys, text, line=line_of(text, "parent: link9"), field="links[2].parent",
            contains=("parent 'link9' is not a link declared above",))


def test_fixed_joint_with_an_axis(tmp_path, capsys):
    text = mutate(POINT_MASSES, "type: fixed,", "type: fixed, axis: [0, 0, 1],")
    run_bad(tmp_path, capsys, text, field="links[2].joint.axis", contains=("a fixed joint has no axis",))


def test_indefinite_inertia(tmp_path, capsys):
    text = mutate(POINT_MASSES, "    com: [a2, 0, 0]\n", "    com: [a2, 0, 0]\n    inertia: {ixx: 0.01, iyy: -0.01, izz: 0.01}\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "iyy: -0.01"), field="links[1].inertia",
            contains=("not positive semidefinite", "negative principal moment"))


def test_point_mass_on_its_own_axis_makes_m_singular(tmp_path, capsys):
    """m2 at the origin of link2, on j2's axis: M22 = 0 at every q."""
    text = mutate(POINT_MASSES, "    com: [a2, 0, 0]\n", "    com: [0, 0, 0]\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "mass: m2"), field="links[1].mass",
            contains=("M(q) is singular at q = [", "moving joint 'j2'", "link 'link2'"))


def test_unknown_frame_name_gets_a_suggestion(tmp_path, capsys):
    text = mutate(POINT_MASSES, "  - flange\n", "  - flang\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "- flang\n"), field="frames[0]",
            contains=("unknown frame 'flang'", "Did you mean 'flange'?"))


def test_unknown_frame_of_a_tool_point(tmp_path, capsys):
    text = mutate(POINT_MASSES, "link: flange,", "link: link3,")
    run_bad(tmp_path, capsys, text, field="frames[1].link", contains=("unknown frame 'link3'",))


def test_frame_name_taken(tmp_path, capsys):
    text = mutate(POINT_MASSES, "{name: tcp,", "{name: link1,")
    run_bad(tmp_path, capsys, text, field="frames[1].name", contains=("already a link's or a frame's name",))


@pytest.mark.parametrize("old, new, field", [
    ("origin: {xyz: [a2, 0, 0]}}", "origin: {xyz: [a2, 0, w]}}", "links[2].joint.origin.xyz"),
    ("xyz: [0.1, 0, 0], rpy", "xyz: [w, 0, 0], rpy", "frames[1].origin.xyz"),
])
def test_runtime_parameters_are_not_merged(tmp_path, capsys, old, new, field):
    text = mutate(POINT_MASSES, old, new).replace("gravity:", "runtime_parameters:\n  w: 0.1\ngravity:")
    run_bad(tmp_path, capsys, text, field=field, contains=("not of runtime parameters",))


def test_an_output_may_name_a_named_frame(tmp_path):
    """planar2_elastic_tip's tip output (link2's point (l2, 0, 0)) as the origin of a fixed link
    there: the same ψ(x) at seeded states."""
    text = (ROOT / "models" / "planar2_elastic_tip.yaml").read_text(encoding="utf-8")
    fixed = mutate(text, "# The tip Jacobian", "  - name: tip_link\n    parent: link2\n"
                   "    joint: {name: tip_mount, type: fixed, origin: {xyz: [l2, 0, 0]}}\n# The tip Jacobian")
    fixed = mutate(fixed, "frame: link2, point: [l2, 0, 0]", "frame: tip_link")
    (tmp_path / "named.yaml").write_text(fixed, encoding="utf-8")
    shipped, named = built(ROOT / "models" / "planar2_elastic_tip.yaml"), build_model(load_spec(tmp_path / "named.yaml"))
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = rng.uniform(-1, 1, 8)
        a, b = (np.array(m.function("psi")(x, [1.5])) for m in (shipped, named))
        assert relative_error(b, a) <= TOLERANCE, (x, a, b)


def test_a_fixed_payload_merges_with_a_runtime_mass(tmp_path):
    """m2 a runtime parameter and a 0.5 kg point payload fixed at link2's mass point: the merged
    body is the point mass m2 + 0.5 there, seed 003's closed form with that m2, for two values of p."""
    text = mutate(POINT_MASSES, "  m2: 1.5          # kg\n", "")
    text = mutate(text, "gravity:", "runtime_parameters:\n  m2: 1.5\ngravity:")
    text = mutate(text, "frames:\n", "  - name: payload\n    parent: link2\n"
                  "    joint: {name: payload_mount, type: fixed, origin: {xyz: [a2, 0, 0]}}\n    mass: 0.5\nframes:\n")
    (tmp_path / "payload.yaml").write_text(text, encoding="utf-8")
    model = build_model(load_spec(tmp_path / "payload.yaml"))
    assert [f.name for f in model.spec.robot.named] == ["flange", "payload"]
    rng = np.random.default_rng(11)
    for m2 in (1.5, 2.5):
        for _ in range(20):
            q, dq, ddq = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-3, 3, 2), rng.uniform(-10, 10, 2)
            tau = np.array(model.function("inverse_dynamics")(q, dq, ddq, [m2])).ravel()
            assert relative_error(tau, seed_003_torque(q, dq, ddq, m2=m2 + 0.5)) <= TOLERANCE, (m2, q)
