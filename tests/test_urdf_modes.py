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
from test_bad_input import mutate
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
