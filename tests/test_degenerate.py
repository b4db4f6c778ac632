"""Degenerate and extreme models: refused at the door with a message (exit 2, file:line, field,
nothing written), or handled (one-joint models, huge URDFs) — never a traceback or a late failure."""

from __future__ import annotations

import textwrap
import xml.etree.ElementTree as ET

import pytest
from conftest import ROOT
from vsagen.cli import main

RIGID = (ROOT / "models" / "planar2_rigid.yaml").read_text(encoding="utf-8")
CLOSED = (ROOT / "models" / "planar2_closed_form.yaml").read_text(encoding="utf-8")
ELASTIC = (ROOT / "models" / "planar2_elastic.yaml").read_text(encoding="utf-8")
VSA = (ROOT / "models" / "planar2_vsa.yaml").read_text(encoding="utf-8")
CUBIC = (ROOT / "models" / "planar2_antagonistic_cubic.yaml").read_text(encoding="utf-8")
SECOND_ORDER = (ROOT / "models" / "planar2_vsa_second_order.yaml").read_text(encoding="utf-8")
VISCOUS = (ROOT / "models" / "planar2_antagonistic_viscous.yaml").read_text(encoding="utf-8")


def mutate(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def refused(tmp_path, capsys, text: str, *needles: str, command: str = "build") -> str:
    path = tmp_path / "model.yaml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    argv = {"build": ["build", str(path), "-o", str(out)], "check": ["check", str(path), "--root", str(tmp_path)],
            "info": ["info", str(path)]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"vsagen: error: {path}:") and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    assert not out.exists()
    return err


# --- one joint ---------------------------------------------------------------------------------

ONE_JOINT = {
    "explicit": """
        name: link1_rigid
        family: rigid
        parameters: {I: 0.031, MgL: 0.8}
        explicit:
          mass_matrix: [["I"]]
          bias: ["MgL*sin(q1)"]
        control:
          computed_torque: {omega_n: 20, zeta: 1}
        """,
    "tree": """
        name: pendulum
        family: rigid
        gravity: [0, 0, -9.81]
        links:
          - name: l1
            parent: base
            joint: {name: j1, type: revolute, axis: [0, 1, 0]}
            mass: 1.0
            com: [0.3, 0, 0]
            inertia: {ixx: 0.001, iyy: 0.01, izz: 0.01}
        control:
          computed_torque: {omega_n: 20, zeta: 1}
        """,
}


@pytest.mark.parametrize("kind", sorted(ONE_JOINT))
def test_one_joint_rigid_models_pass_check(tmp_path, capsys, kind):
    path = tmp_path / "model.yaml"
    path.write_text(textwrap.dedent(ONE_JOINT[kind]), encoding="utf-8")
    assert main(["build", str(path), "-o", str(tmp_path / "generated" / path.stem)]) in (0,)
    name = "link1_rigid" if kind == "explicit" else "pendulum"
    (tmp_path / "generated" / path.stem).rename(tmp_path / "generated" / name)
    assert main(["check", str(path), "--root", str(tmp_path / "generated"), "--samples", "3"]) == 0
    assert "all checks passed" in capsys.readouterr().out


# --- magnitudes ----------------------------------------------------------------------------------

@pytest.mark.parametrize("text,field", [
    (mutate(RIGID, "omega_n: 20", "omega_n: 1e200"), "control.computed_torque.omega_n"),
    (mutate(RIGID, "omega_n: 20", "omega_n: 1.0e7"), "control.computed_torque.omega_n"),
    (mutate(RIGID, "mass: m1", "mass: 1e308"), "links[0].mass"),
    (mutate(RIGID, "  m1: 2.0 ", "  m1: 1.0e-320 "), "parameters.m1"),
    (mutate(RIGID, "  I2: 0.02", "  I2: 1e10*1e10"), "parameters.I2"),
    (mutate(ELASTIC, "motor_inertia: [0.05, 0.03]", "motor_inertia: [1.0e-320, 0.03]"), "elastic.motor_inertia[0]"),
    (mutate(ELASTIC, "poles: [-25, -25, [-20, 15]]", "poles: [-1.0e100, -25, [-20, 15]]"), "control.tracking.poles[0]"),
    (mutate(ELASTIC, "poles: [-25, -25, [-20, 15]]", "poles: [-25, -25, [-20, 1.0e8]]"), "control.tracking.poles[2][1]"),
], ids=["omega_n 1e200", "omega_n 1e7", "mass 1e308", "denormal parameter", "parameter product", "motor inertia",
        "pole -1e100", "pole imaginary 1e8"])
def test_extreme_magnitudes_are_refused(tmp_path, capsys, text, field):
    refused(tmp_path, capsys, text, f"field '{field}'")


def test_a_parameter_cannot_shadow_pi(tmp_path, capsys):
    refused(tmp_path, capsys, mutate(RIGID, "  d2: 0.1\n", "  d2: 0.1\n  pi: 3.0\n"), "field 'parameters.pi'",
            "constant or function")


# --- stiffness ranges, explicit M, finiteness, unused keys ----------------------------------------

@pytest.mark.parametrize("text,field", [
    (mutate(VSA, "k: [20, 300]", "k: [0, 300]"), "ranges.k"),
    (mutate(VSA, "k: [20, 300]", "k: [-100, 300]"), "ranges.k"),
    (mutate(CUBIC, "sigma: [25, 45]", "sigma: [-10, 70]"), "ranges.sigma"),
], ids=["k from 0", "k negative", "sigma negative"])
def test_stiffness_ranges_must_be_positive(tmp_path, capsys, text, field):
    refused(tmp_path, capsys, text, f"field '{field}'", "must be positive")


def test_explicit_mass_matrix_must_be_positive_definite(tmp_path, capsys):
    text = mutate(CLOSED, '"I2 + m2*lc2**2"]', '"-(I2 + m2*lc2**2)"]')
    refused(tmp_path, capsys, text, "field 'explicit.mass_matrix'", "not positive definite at q = [")


def test_a_model_infinite_at_ordinary_states_is_refused(tmp_path, capsys):
    text = mutate(CLOSED, ' + d2*dq2"', ' + d2*dq2 + 1e-9*(1 + sin(q1) + cos(q2))**100000"')
    refused(tmp_path, capsys, text, "field 'explicit.bias'", "not finite at q = [")


def test_a_tree_model_infinite_at_ordinary_states_is_refused(tmp_path, capsys):
    """The families' graphs are evaluated at sampled in-domain points before anything is emitted."""
    text = mutate(SECOND_ORDER, '"-2*zk*wk*dk1 - wk**2*k1"', '"-2*zk*wk*dk1 - wk**2*k1 + 1e-9*(2 + sin(q1))**100000"')
    refused(tmp_path, capsys, text, "is not finite at", "inside the declared ranges")


def test_newton_on_a_viscous_transmission_is_refused(tmp_path, capsys):
    text = mutate(VISCOUS, "  viscous_damping: [0.5, 0.4]", "  viscous_damping: [0.5, 0.4]\n  newton: {iterations: 20}")
    refused(tmp_path, capsys, text)


# --- files and URDFs -----------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["info", "build"])
def test_an_endless_file_is_refused_without_reading_it(tmp_path, capsys, command):
    """A device is no model file (not a regular file); a sparse regular file of 64 MB is read no further
    than one byte past the 1 MB limit."""
    huge = tmp_path / "huge.yaml"
    with open(huge, "wb") as sparse:
        sparse.truncate(64 << 20)
    for path, message in (("/dev/zero", "is not a regular file"), (str(huge), "larger than the limit")):
        argv = ["info", path] if command == "info" else ["build", path, "-o", "/nonexistent/out"]
        assert main(argv) == 2
        assert message in capsys.readouterr().err


def test_an_endless_urdf_is_refused_without_reading_it(tmp_path, capsys):
    huge = tmp_path / "huge.urdf"
    with open(huge, "wb") as sparse:
        sparse.truncate(64 << 20)
    for path, message in (("/dev/zero", "is not a regular file"), (str(huge), "larger than the limit")):
        assert main(["import-urdf", path, "--family", "rigid", "-o", str(tmp_path / "m.yaml")]) == 2
        assert message in capsys.readouterr().err


def _chain_urdf(fixed: int, extra: str = "") -> str:
    lines = ['<robot name="big">']
    inertial = ('<inertial><mass value="0.1"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" '
                'iyz="0"/></inertial>')
    for name in ("base", "l1", "l2"):
        lines.append(f'<link name="{name}">{inertial}</link>')
    for k, (parent, child) in enumerate((("base", "l1"), ("l1", "l2"))):
        lines.append(f'<joint name="j{k + 1}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                     '<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" '
                     'velocity="2"/></joint>')
    previous = "l2"
    for i in range(fixed):
        lines.append(f'<link name="f{i}">{inertial}</link>')
        lines.append(f'<joint name="fj{i}" type="fixed"><parent link="{previous}"/><child link="f{i}"/>'
                     '<origin xyz="0.001 0 0"/></joint>')
        previous = f"f{i}"
    lines.append(extra)
    lines.append("</robot>")
    return "\n".join(lines)


def test_a_urdf_with_twenty_thousand_fixed_links_imports(tmp_path):
    """Merging and validation are linear: an O(n^2) pass here takes minutes, not seconds."""
    urdf = tmp_path / "big.urdf"
    urdf.write_text(_chain_urdf(20_000), encoding="utf-8")
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(tmp_path / "big.yaml")]) == 0
    assert main(["info", str(tmp_path / "big.yaml")]) == 0


@pytest.mark.parametrize("extra,needle", [
    ('<joint name="j1" type="fixed"><parent link="l2"/><child link="t"/></joint>', "joint 'j1' is declared twice"),
    ('<link name="l1"/>', "link 'l1' is declared twice"),
], ids=["joint", "link"])
def test_urdf_errors_name_the_line(tmp_path, capsys, extra, needle):
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(_chain_urdf(2, extra), encoding="utf-8")
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(tmp_path / "m.yaml")]) == 2
    err = capsys.readouterr().err
    assert f"{urdf}:11:" in err and needle in err, err  # line 11: the element after two fixed links


@pytest.mark.parametrize("attribute,value,needle", [
    ("xyz", "1e308 0 0", "exceeds the supported magnitude"),
    ("axis", "0 0 1e308", "exceeds the supported magnitude"),
    ("limit", "", "lower limit 1 above its upper limit -1"),
], ids=["origin 1e308", "axis 1e308", "lower > upper"])
def test_urdf_geometry_is_validated(tmp_path, capsys, attribute, value, needle):
    root = ET.fromstring(_chain_urdf(0))
    joint = root.find("joint")
    if attribute == "xyz":
        joint.find("origin").set("xyz", value)
    elif attribute == "axis":
        joint.find("axis").set("xyz", value)
    else:
        joint.find("limit").set("lower", "1")
        joint.find("limit").set("upper", "-1")
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(ET.tostring(root))
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(tmp_path / "m.yaml")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and f"{urdf}:5:" in err, err  # line 5: joint j1


# --- messages and leftovers of failed writes -----------------------------------------------------

def test_an_output_below_a_file_is_refused_by_name(tmp_path, capsys):
    (tmp_path / "afile").write_text("mine")
    assert main(["build", str(ROOT / "models" / "planar2_rigid.yaml"), "-o", str(tmp_path / "afile" / "sub")]) == 2
    err = capsys.readouterr().err
    assert f"'{tmp_path / 'afile'}' is not a directory" in err and (tmp_path / "afile").read_text() == "mine"


def test_a_failed_write_removes_the_parents_it_made(tmp_path, capsys, monkeypatch):
    import errno
    import os

    from vsagen.emit import writer

    def full(path, text):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(writer, "_write_durably", full)
    out = tmp_path / "new" / "deeper" / "out"
    assert main(["build", str(ROOT / "models" / "planar2_rigid.yaml"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"vsagen: error: {out}: cannot write the output: No space left on device" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_long_model_name_is_refused_in_a_short_message(tmp_path, capsys):
    err = refused(tmp_path, capsys, mutate(RIGID, "name: planar2_rigid", "name: " + "a" * 260), "field 'name'",
                  "the limit is 63")
    assert len(err) < 200, err


def test_native_output_does_not_reach_standard_output_of_check_json():
    import subprocess
    import sys
    code = ("import os\nfrom vsagen.cli import native_stdout_to_stderr\nwith native_stdout_to_stderr():\n"
            "    os.write(1, b'** On entry to DLASCL parameter number 4 had an illegal value\\n')\nprint('{}')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout == "{}\n" and "DLASCL" in result.stderr


@pytest.mark.parametrize("option", ["--load-start", "--load-end"])
def test_simulate_refuses_a_nan_load_time(tmp_path, capsys, option):
    argv = ["simulate", str(ROOT / "models" / "planar2_rigid.yaml"), "-o", str(tmp_path / "sim"), "--load", "0.1",
            option, "nan", "--no-plots", "--quiet"]
    assert main(argv) == 2
    assert f"option {option}: must be a finite time" in capsys.readouterr().err
    assert not (tmp_path / "sim").exists()


def test_aliases_cannot_multiply_expression_text(tmp_path, capsys):
    """One 3,900-character formula aliased into every entry of a 32-joint M(q): refused at the
    expression budget, before any symbolic work (it once took 119 s and gave 17 MB of C)."""
    n = 32
    entry = " + ".join(f"0.001*cos(q{1 + k % n})" for k in range(260))[:3900].rsplit(" + ", 1)[0]
    rows = "\n".join("    - [" + ", ".join(["*e"] * n) + "]" for _ in range(n))
    text = (f"name: huge\nfamily: rigid\nexplicit:\n  bias: [&e \"{entry}\"" + ", *e" * (n - 1) + "]\n"
            f"  mass_matrix:\n{rows}\ncontrol:\n  computed_torque: {{omega_n: 20, zeta: 1}}\n")
    err = refused(tmp_path, capsys, text, "exceed 256 kB of text")
    assert "alias" in err
