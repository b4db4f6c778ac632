"""`vsagen import-urdf` for every family (issue 22): import -> build -> check on two robots of
example-robot-data, placeholders marked, ranges from the URDF's limits with their sources, the
deflection range τ_max / K of the placeholder stiffness."""

from __future__ import annotations

import pytest
import yaml
from oracles import robots_dir
from vsagen.cli import main

ROBOTS = {"double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
          "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf"}
FAMILIES = {  # tag -> import-urdf options
    "rigid": ["--family", "rigid"],
    "elastic": ["--family", "elastic"],
    "vsa": ["--family", "vsa"],
    "vsa2": ["--family", "vsa", "--stiffness-model", "second_order"],
    "antagonistic": ["--family", "antagonistic"],
    "antagonistic_quadratic": ["--family", "antagonistic", "--transmission", "quadratic"],
    "mixed_rigid_vsa": ["--family", "mixed", "--vsa", "{1}"],  # {0}, {1}: the robot's joints (JOINTS)
    "mixed_elastic_vsa": ["--family", "mixed", "--elastic", "{0}", "--vsa", "{1}"],
}
JOINTS = {"double_pendulum": ("joint1", "joint2"), "asr_twodof": ("J1", "J2")}


@pytest.mark.parametrize("robot", sorted(ROBOTS))
@pytest.mark.parametrize("tag", sorted(FAMILIES))
def test_import_build_check(robot, tag, tmp_path, capsys):
    model = tmp_path / f"{tag}.yaml"
    options = [option.format(*JOINTS[robot]) for option in FAMILIES[tag]]
    assert main(["import-urdf", str(robots_dir() / ROBOTS[robot]), *options, "--name", f"m_{tag}",
                 "-o", str(model)]) == 0
    text = model.read_text()
    assert "PLACEHOLDER" in text
    document = yaml.safe_load(text)
    sources = document["imported"]["range_sources"]
    if tag != "rigid":
        assert "deflection" in document["ranges"] and "placeholder stiffness" in sources["deflection"][0]
    if "vsa" in tag:  # the stiffness ranges are placeholders too, never the schema's silent default
        k = document["ranges"]["k"]  # per joint [K / 10, K], K from the joint's inertia (urdf_families)
        assert all(hi == pytest.approx(10 * lo, rel=1e-3) for lo, hi in k) and sources["k"][0].startswith("placeholder")
    if robot == "asr_twodof":  # its <limit effort="30" velocity="1.0" lower="-3.14" upper="3.14">
        assert document["ranges"]["tau"][0] == [-30.0, 30.0] and sources["tau"][0] == "URDF limit"
        if tag == "elastic":
            bound = round(min(30 / document["elastic"]["stiffness"][0], 0.5), 6)  # tau_max / K, at most 0.5 rad
            assert document["ranges"]["deflection"][0] == [-bound, bound]
    out = tmp_path / "out"
    assert main(["build", str(model), "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", str(model), "--output", str(out), "--samples", "3"]) == 0, capsys.readouterr().out


@pytest.mark.parametrize("options, message", [
    (["--family", "elastic", "--stiffness-model", "direct"], "--stiffness-model chooses the stiffness model of"),
    (["--family", "vsa", "--transmission", "cubic"], "--transmission chooses the preset of --family antagonistic"),
])
def test_family_options_belong_to_their_family(tmp_path, capsys, options, message):
    urdf = str(robots_dir() / ROBOTS["double_pendulum"])
    code = main(["import-urdf", urdf, *options, "-o", str(tmp_path / "m.yaml")])
    assert code == 2 and message in capsys.readouterr().err and not (tmp_path / "m.yaml").exists()
