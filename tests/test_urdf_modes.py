"""import-urdf's per-joint placeholders (stiffness from the inertia each joint carries, motor inertia
from the effort limit, a control rate and an experiment) on arms outside the project, and the damped
poles of the modal analysis (damping ratios, dominant joints, the rate they ask for)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from conftest import ROOT
from oracles import pinocchio, robots_dir
from vsagen.cli import main
from vsagen.families.modes import modal_analysis
from vsagen.spec.control import RATE_PHASE
from vsagen.spec.schema import load_spec
from vsagen.spec.urdf import read_urdf
from vsagen.spec.urdf_inertia import mass_matrix

TRACKING = 1e-2  # rad at 1 kHz with the sampled law: what the issue asks of an imported arm


def iiwa_urdf():
    """The KUKA LBR iiwa 14 of pybullet_data (a declared test dependency; example-robot-data has none)."""
    try:
        import pybullet_data
    except ImportError as exc:
        pytest.fail(f"pybullet_data is not importable ({exc}); pip install '.[test]'")
    from pathlib import Path
    return Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"


ARMS = {"z1": lambda: robots_dir() / "z1_description/urdf/z1.urdf", "iiwa": iiwa_urdf,
        "xarm7": lambda: robots_dir() / "xarm_description/urdf/xarm7.urdf"}


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_numeric_mass_matrix_equals_pinocchio(arm):
    """The spec stage's numpy M(q) (what the stiffness placeholders are sized from) against crba, 1e-12."""
    pin = pinocchio()
    urdf = ARMS[arm]()
    model = pin.buildModelFromUrdf(str(urdf))
    robot = read_urdf(urdf, ())
    rng = np.random.default_rng(4)
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, model.nq)
        upper = pin.crba(model, model.createData(), q)
        expected = np.triu(upper) + np.triu(upper, 1).T
        assert np.max(np.abs(mass_matrix(robot.bodies, list(q)) - expected)) < 1e-12 * np.max(np.abs(expected))


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_imported_elastic_arm_tracks_at_1khz(arm, tmp_path, capsys):
    """`import-urdf --family elastic` with the defaults: per-joint stiffness and motor inertia by the
    written rules, control.rate 1000 and an experiment; the arm's undamped modes where 1 kHz serves them
    (ω T ≤ 0.3); `simulate` at 1 kHz (the sampled law, the first 0.6 s of the move) within 1e-2 rad."""
    path = tmp_path / f"{arm}.yaml"
    assert main(["import-urdf", str(ARMS[arm]()), "--family", "elastic", "--name", arm, "-o", str(path)]) == 0
    document = yaml.safe_load(path.read_text())
    elastic, efforts = document["elastic"], [hi for _, hi in document["ranges"]["tau"]]
    inertia = [100 ** 2 * s for s in elastic["rotors"]["spin_inertia"]]
    assert inertia == pytest.approx([e / 300 for e in efforts], rel=1e-3)
    start = document["experiment"]["reference"]["q"]["initial"]
    m = np.diag(mass_matrix(read_urdf(ARMS[arm](), ()).bodies, start))
    ratio = np.array(elastic["stiffness"]) * (m + inertia) / (m * np.array(inertia))  # = c ω_t², one c for all
    assert np.allclose(ratio, ratio[0], rtol=2e-3) and ratio[0] <= (0.5 * RATE_PHASE * 1000) ** 2 * 1.001
    assert document["control"]["rate"] == 1000.0 and document["experiment"]["rate"] == 1000.0
    placeholders = document["imported"]["placeholders"]
    assert {"stiffness", "motor_inertia", "control.rate", "experiment"} <= set(placeholders)
    assert set(document["imported"]["range_sources"]) == set(document["ranges"])
    modes = modal_analysis(load_spec(path))
    assert 2 * math.pi * max(max(f) for f in modes["frequencies_hz"]) <= RATE_PHASE * 1000
    capsys.readouterr()
    main(["simulate", str(path), "-o", str(tmp_path / "out"), "--duration", "0.6", "--transient", "0.3",
          "--quiet", "--no-plots", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert not report["diverged"] and report["rate"] == 1000.0 and report["controller"] == "sampled"
    assert max(report["position_error_max"]) < TRACKING, report["position_error_max"]


def test_the_recommended_rate_counts_the_damping_pole_of_a_light_link(tmp_path):
    """The xArm 7 as a mixed arm (vsa joint 1, elastic 2, 4, 6, rigid 3, 5, 7; the URDF's damping
    10/5/2 N m s/rad): joint 7 (M_77 ≈ 1.4e-4 kg m²) makes a real pole near D_7 / M_77 ≈ 1.4e4 1/s that
    the undamped pencil misses; the rate counts it (≥ D_7 / M_77 / 0.3), and without the damping it
    falls to the modes' own. Measured: diverges at 1 kHz, tracks at 20 and 50 kHz (README)."""
    urdf = ARMS["xarm7"]()
    path = tmp_path / "xarm_mixed.yaml"
    assert main(["import-urdf", str(urdf), "--family", "mixed", "--vsa", "joint1", "--elastic", "joint2,joint4,joint6",
                 "-o", str(path)]) == 0
    document = yaml.safe_load(path.read_text())
    damping = [link["joint"]["damping"] for link in document["links"]]
    assert damping == [10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 2.0]
    m = mass_matrix(read_urdf(urdf, ()).bodies, document["experiment"]["reference"]["q"]["initial"])
    modes = modal_analysis(load_spec(path))
    fastest = max(modes["poles"][0], key=lambda pole: pole["hz"])
    assert fastest["joint"] == "joint7" and fastest["zeta"] == pytest.approx(1.0, abs=1e-9)
    assert 2 * math.pi * fastest["hz"] >= damping[6] / m[6, 6]
    assert modes["recommended_rate_hz"] >= damping[6] / m[6, 6] / RATE_PHASE
    text = path.read_text()
    for value in (10.0, 5.0, 2.0):
        text = text.replace(f"damping: {value}\n", "damping: 0.0\n")
    undamped = tmp_path / "undamped.yaml"
    undamped.write_text(text)
    assert modal_analysis(load_spec(undamped))["recommended_rate_hz"] < modes["recommended_rate_hz"] / 10


def test_info_names_the_dominant_joint_and_the_one_axis_pairs(capsys):
    """planar2_elastic: every pole with its damping ratio and joint; link1_elastic (one axis, no spring
    damping): seed 004's ω_p = √(K (I + J) / (I J)), ω_z = √(K / I), ζ = 0, and the same pole among the
    damped linearization's."""
    assert main(["info", str(ROOT / "models" / "planar2_elastic.yaml")]) == 0
    out = capsys.readouterr().out
    assert "dominant joint" in out and ", j2" in out and ", j1" in out and "zeta" in out
    modes = modal_analysis(load_spec(ROOT / "models" / "link1_elastic.yaml"))
    axis, (i, k, j) = modes["one_axis"], (0.031, 31.0, 0.004)
    assert axis["omega_p"] == pytest.approx(math.sqrt(k * (i + j) / (i * j)), rel=1e-12)
    assert axis["omega_z"] == pytest.approx(math.sqrt(k / i), rel=1e-12) and axis["zeta_p"] == axis["zeta_z"] == 0
    assert main(["info", str(ROOT / "models" / "link1_elastic.yaml")]) == 0
    assert f"omega_p = {axis['omega_p']:.4g} rad/s" in capsys.readouterr().out


@pytest.mark.parametrize("option, value, message", [("--rate", "0", "--rate 0: the control rate must be in"),
                                                    ("--rate", "nan", "the control rate must be in"),
                                                    ("--mode-hz", "-3", "--mode-hz -3: the placeholder mode"),
                                                    ("--mode-hz", "900", "rate / 2 = 500")])
def test_import_urdf_refuses_a_bad_rate_or_mode(tmp_path, capsys, option, value, message):
    out = tmp_path / "m.yaml"
    code = main(["import-urdf", str(ARMS["z1"]()), "--family", "elastic", option, value, "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err and not out.exists()


def test_mode_hz_and_rate_size_the_placeholders(tmp_path):
    """--mode-hz w: K = c (2π w)² M_ii B / (M_ii + B), the arm's fastest undamped mode at w at the first q;
    --rate 4000 alone: control.rate and experiment rate 4000, the mode 4x faster than at 1 kHz."""
    paths = {}
    for tag, extra in (("mode", ["--mode-hz", "10"]), ("fast", ["--rate", "4000"]), ("default", [])):
        paths[tag] = tmp_path / f"{tag}.yaml"
        assert main(["import-urdf", str(ARMS["iiwa"]()), "--family", "elastic", "-o", str(paths[tag])] + extra) == 0
    modes = modal_analysis(load_spec(paths["mode"]))
    assert max(modes["frequencies_hz"][0] + modes["locked_motor_hz"][0]) == pytest.approx(10.0, rel=2e-2)
    fast, default = (yaml.safe_load(paths[t].read_text()) for t in ("fast", "default"))
    assert fast["control"]["rate"] == fast["experiment"]["rate"] == 4000.0
    assert np.array(fast["elastic"]["stiffness"]) == pytest.approx(16 * np.array(default["elastic"]["stiffness"]),
                                                                   rel=2e-3)
