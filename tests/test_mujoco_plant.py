"""`vsagen simulate --plant mujoco` (issue 21): the generated controller against MuJoCo's link dynamics.

MuJoCo's model of the links is built from the YAML tree or read by MuJoCo's own URDF parser; before
the loop its M(q) and bias are compared with vsagen's at 50 states (measured 1e-15 to 2e-14), and a
link whose inertia disagrees is named. In the loop the transmission is the model's, the links are
MuJoCo's (mj_forward), and the whole state advances by RK4: the tracking error stays within 2x of
the internal (CVODES) plant's (measured ratios 1.007 panda_elastic, 1.002 planar2_vsa, 1.002
planar2_antagonistic_exponential). The animation is a GIF that shows the arm (pixels of the link
colour, frames that differ as it moves).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, built
from oracles import committed_library, robots_dir
from test_bad_input import mutate
from vsagen.cli import main
from vsagen.errors import UserError
from vsagen.spec.schema import load_spec
from vsagen.tools import simulate

# the package first: it sets MUJOCO_GL=egl, which MuJoCo reads when it is imported (CI installs mujoco: no skip)
if not os.environ.get("CI"):
    pytest.importorskip("vsagen.tools.mujoco_plant.scene")
from vsagen.tools.mujoco_plant.animation import write_animation  # noqa: E402
from vsagen.tools.mujoco_plant.consistency import compare  # noqa: E402
from vsagen.tools.mujoco_plant.plant import MujocoPlantBuilder, rk4  # noqa: E402
from vsagen.tools.mujoco_plant.scene import build_scene  # noqa: E402

PANDA_URDF = "panda_description/urdf/panda.urdf"
UR5_URDF = "ur_description/urdf/ur5_robot.urdf"
CONSISTENCY = 1e-9  # relative, M and bias at 50 states (issue 21)


def _values(spec):
    values = {symbol: value for symbol, value in spec.runtime_parameters}
    return values, np.array(list(values.values()))


@pytest.mark.parametrize("name, urdf", [("panda_elastic", None), ("panda_vsa", None), ("planar2_vsa", None),
                                        ("planar2_elastic_reduced", None), ("panda_elastic", PANDA_URDF),
                                        ("ur5_elastic", UR5_URDF), ("planar3_mixed", None),
                                        ("planar2_point_masses", None)])
def test_mujoco_has_the_models_mass_matrix_and_bias(name, urdf):
    """M(q) and bias (Coriolis, gravity and joint damping) of MuJoCo's scene = vsagen's, 50 states."""
    spec = load_spec(ROOT / "models" / f"{name}.yaml")
    values, p = _values(spec)
    scene = build_scene(spec, values, robots_dir() / urdf if urdf else None)
    report = compare(spec, scene, p, values, samples=50)
    assert report.samples == 50 and report.agrees
    assert report.mass_matrix_error <= CONSISTENCY and report.bias_error <= CONSISTENCY, report.lines()
    assert report.links == () and report.damping == ()
    if urdf == PANDA_URDF:
        assert scene.locked == ("panda_finger_joint1", "panda_finger_joint2")


def test_a_wrong_inertia_in_the_yaml_is_flagged_by_link_name(tmp_path):
    """panda_link5's izz (0.0096 in the URDF) written as 0.02 in the YAML: the URDF's MuJoCo model
    disagrees, the report names panda_link5 and no other link."""
    source = (ROOT / "models" / "panda_elastic.yaml").read_text()
    start = source.index("- name: panda_link5")
    block = source[start:source.index("- name: panda_link6")]
    izz = block[block.index("izz: "):].split(",")[0]
    path = tmp_path / "panda_wrong.yaml"
    path.write_text(source[:start] + block.replace(izz, "izz: 0.02") + source[start + len(block):])
    spec = load_spec(path)
    values, p = _values(spec)
    report = compare(spec, build_scene(spec, values, robots_dir() / PANDA_URDF), p, values)
    assert not report.agrees and report.mass_matrix_error > 1e-3
    assert [name for name, _ in report.links] == ["panda_link5"], report.lines()
    text = "\n".join(report.lines())
    assert "warning" in text and "link 'panda_link5'" in text and "inertia about the frame origin" in text


def test_a_wrong_joint_origin_is_reported_as_kinematics(tmp_path):
    source = (ROOT / "models" / "panda_elastic.yaml").read_text()
    path = tmp_path / "panda_moved.yaml"
    path.write_text(mutate(source, "xyz: [0.0, -0.316, 0.0]", "xyz: [0.0, -0.336, 0.0]"))
    spec = load_spec(path)
    values, p = _values(spec)
    report = compare(spec, build_scene(spec, values, robots_dir() / PANDA_URDF), p, values)
    assert not report.agrees and report.links == ()
    assert "the kinematics (joint origins or axes) differ" in report.lines()[-1]


def test_rk4_is_fourth_order():
    """ẋ = −x from 1 over 1 s: the error of n steps falls by 2⁴ when n doubles."""
    errors = [abs(rk4(lambda x: -x, np.array([1.0]), 1.0 / n, n)[0] - np.exp(-1.0)) for n in (8, 16)]
    assert 15.0 <= errors[0] / errors[1] <= 17.0, errors


def test_the_mujoco_plant_integrates_as_cvodes_does():
    """Open loop, the same held inputs: MuJoCo's links + the transmission by RK4 (4 steps per ms) and
    the model's dynamics by CVODES agree over 0.2 s (measured 1e-9 rad)."""
    from vsagen.tools.simulate.plant import build_plant
    model = built(ROOT / "models" / "planar2_vsa.yaml")
    p = np.array(model.parameter_defaults)
    internal, mj = build_plant(model, 1e-3), MujocoPlantBuilder(substeps=4)(model, 1e-3, p)
    x = np.array([0.3, -0.2, 0.0, 0.0, 0.31, -0.19, 0.0, 0.0])  # q, dq, theta, dtheta (direct: k is an input)
    u = np.array([5.0, 1.0, 100.0, 60.0])  # tau, k
    a, b = x.copy(), x.copy()
    for _ in range(200):
        a, b = internal.advance(a, u, p, np.zeros(2)), mj.advance(b, u, p, np.array([0.0, 0.0]))
    assert np.max(np.abs(a - x)) > 1e-2  # it moved
    assert np.max(np.abs(a[:4] - b[:4])) <= 1e-7, np.max(np.abs(a[:4] - b[:4]))


@pytest.mark.parametrize("name", ["panda_elastic", "planar2_vsa", "planar2_antagonistic_exponential"])
def test_tracking_on_mujoco_is_within_twice_the_internal_plants(name):
    model = built(ROOT / "models" / f"{name}.yaml")
    library = committed_library(name)
    experiment = model.spec.experiment
    internal = simulate.run(model, experiment, library)
    plant = MujocoPlantBuilder()
    on_mujoco = simulate.run(model, experiment, library, plant_builder=plant)
    assert plant.consistency.agrees and not on_mujoco.diverged and on_mujoco.failures() == []
    ratio = on_mujoco.metrics()["position_max"] / internal.metrics()["position_max"]
    assert ratio <= 2.0, ratio  # measured 1.0016-1.0067
    assert "MuJoCo" in on_mujoco.plant and "RK4" in on_mujoco.plant


def _link_pixels(image: np.ndarray) -> int:
    """Pixels of the links' blue-grey (R < G < B, saturated below the sky's)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return int(np.sum((b - r > 25) & (b > 90) & (b < 215) & (g - r > 5)))


def test_simulate_on_mujoco_writes_the_report_mjcf_and_an_animation_of_the_arm(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["simulate", str(ROOT / "models" / "planar2_vsa.yaml"), "--plant", "mujoco", "--duration", "1.5",
                 "--transient", "0.5", "-o", str(out), "--quiet", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    figures = json.loads(captured.out)
    assert figures["plant"] == "mujoco" and figures["plant_source"] == "YAML tree"
    assert figures["consistency"]["agrees"] and figures["consistency"]["mass_matrix_error"] <= CONSISTENCY
    assert "MuJoCo vs vsagen at 50 states" in captured.err and "RK4" in captured.err
    gif = out / "planar2_vsa_animation.gif"
    assert str(gif) in figures["files"] and gif.stat().st_size > 10000
    mjcf = (out / "planar2_vsa_mujoco.xml").read_text()
    assert '<joint name="j1"' in mjcf and 'constraint="disable"' in mjcf
    from PIL import Image
    frames = []
    with Image.open(gif) as image:
        assert image.n_frames >= 30
        for k in (0, image.n_frames // 2, image.n_frames - 1):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
    assert all(_link_pixels(f) > 500 for f in frames), [_link_pixels(f) for f in frames]
    assert np.mean(np.abs(frames[0].astype(int) - frames[1].astype(int))) > 0.1  # the arm moved
    if os.environ.get("CI"):  # CI installs EGL (libegl1, libgl1-mesa-dri): MuJoCo itself renders
        assert "animation drawn by MuJoCo" in captured.err


def test_the_matplotlib_animation_draws_the_same_bodies(tmp_path):
    spec = load_spec(ROOT / "models" / "panda_elastic.yaml")
    scene = build_scene(spec, {})
    t = np.linspace(0.0, 1.0, 12)
    q = np.tile(np.array(spec.experiment.q.initial), (12, 1))
    q[:, 0] += np.linspace(0.0, 0.6, 12)
    path, used = write_animation(scene.model, scene.dof, t, q, q, tmp_path / "stick.gif", "matplotlib")
    assert used == "matplotlib" and path.stat().st_size > 5000
    from PIL import Image
    with Image.open(path) as image:
        assert image.n_frames == 12


def _refused(argv: list[str], capsys, message: str) -> None:
    """Exit 2, the message, no traceback."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2 and message in err and "Traceback" not in out + err, (code, err)


@pytest.mark.parametrize("args, message", [
    (["--urdf", "x.urdf"], "option --urdf needs --plant mujoco"),
    (["--plant", "mujoco", "--plant-substeps", "1"], "option --plant-substeps: must be in [4, 1000]"),
    (["--plant", "mujoco", "--urdf", "/nonexistent.urdf"], "option --urdf: no file"),
])
def test_bad_plant_options_are_refused(tmp_path, capsys, args, message):
    _refused(["simulate", str(ROOT / "models" / "planar2_vsa.yaml"), "-o", str(tmp_path / "o"), *args], capsys,
             message)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name, message", [
    ("planar2_closed_form", "--plant mujoco needs a kinematic tree"),
    ("planar2_elastic_complete", "the complete model's rotors couple to the links' accelerations"),
])
def test_models_the_mujoco_plant_cannot_carry_are_refused(tmp_path, capsys, name, message):
    _refused(["simulate", str(ROOT / "models" / f"{name}.yaml"), "--plant", "mujoco", "--duration", "0.1",
              "-o", str(tmp_path / "o")], capsys, message)


def test_a_urdf_of_another_robot_is_refused(tmp_path, capsys):
    _refused(["simulate", str(ROOT / "models" / "planar2_vsa.yaml"), "--plant", "mujoco", "--urdf",
              str(robots_dir() / UR5_URDF), "--duration", "0.1", "-o", str(tmp_path / "o")], capsys,
             "are not the model's")


def test_a_rate_sweep_runs_on_mujoco(tmp_path, capsys):
    code = main(["simulate", str(ROOT / "models" / "planar2_elastic.yaml"), "--plant", "mujoco", "--rate", "1000,2000",
                 "--duration", "1", "--transient", "0.5", "-o", str(tmp_path / "o"), "--quiet", "--json"])
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert code == 0 and [r["rate"] for r in runs] == [1000.0, 2000.0], runs
    assert all(r["plant"] == "mujoco" and r["plant_substeps"] >= 4 and r["consistency"]["agrees"] for r in runs)
    assert runs[1]["position_error_max"][0] < runs[0]["position_error_max"][0]  # the faster loop tracks better


def _ur5_urdf(tmp_path, old: str = "", new: str = "") -> Path:
    text = (robots_dir() / UR5_URDF).read_text()
    assert old in text, old
    path = tmp_path / "ur5.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


def test_mujoco_gets_no_extension_element_of_the_urdf(tmp_path):
    """Issue 43 item 7: a URDF's <mujoco> element (<size memory="60G"/>, <compiler>, <option>) is the
    simulator's configuration, not the robot's: it never reaches the MJCF."""
    urdf = _ur5_urdf(tmp_path, "</robot>", '<mujoco><size memory="60G"/><option timestep="1"/></mujoco>'
                                             '<gazebo reference="base_link"/></robot>')
    spec = load_spec(ROOT / "models" / "ur5_elastic.yaml")
    scene = build_scene(spec, {}, urdf)
    assert "memory" not in scene.mjcf and "gazebo" not in scene.mjcf and scene.model.opt.timestep != 1.0
    assert scene.model.njnt == 6


def test_an_inertia_mujoco_cannot_compile_is_a_message(tmp_path):
    """A + B < C principal moments (which the spec stage refuses in a YAML tree): MuJoCo's compile error
    becomes a one-line message naming the URDF, not a ValueError traceback."""
    text = (robots_dir() / UR5_URDF).read_text()
    start = text.index('<inertia ixx=', text.index('name="forearm_link"'))
    end = text.index("/>", start) + 2
    urdf = _ur5_urdf(tmp_path, text[start:end], '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.5"/>')
    with pytest.raises(UserError, match="MuJoCo cannot compile the model of ur5.urdf"):
        build_scene(load_spec(ROOT / "models" / "ur5_elastic.yaml"), {}, urdf)
