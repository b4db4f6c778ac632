"""`vsagen simulate` verdicts and `--initial-state`: exit 1 on divergence or a missed bound (the
experiment's `expect`, else the defaults of 1e-2 rad and 5 %), the bounds in the JSON; physical
state offsets at t = 0 and the whole run's peaks.

Numbers (measured, deterministic: CVODES at 1e-11, no noise):
- planar2_elastic at 50 Hz: the sampled law's plant diverges at t = 0.42 s (the recommended rate is 676 Hz).
- planar2_rigid (no experiment, no expect): computed torque from 0.5 rad off; after the 0.25 s
  transient of a 1 s run 2.0e-2 rad remain (> 1e-2: exit 1); from the reference, 6.3e-5 (the hold; exit 0).
- planar2_elastic, the reference jets at t = 0 with q offset 0.01 rad and the motors at their
  reference (--initial-state q=0.01, --initial-error q=0): the whole run's peak is 4.12e-2 and
  1.81e-1 rad, 18x the offset; --initial-error q=0.01 (the z coordinates: the reference shifted,
  q̈ and q^[3] matching) peaks at the offset itself, 1e-2 rad.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT
from vsagen.cli import main

MODELS = ROOT / "models"


def _simulate(tmp_path, capsys, model, *extra) -> tuple[int, dict, str]:
    code = main(["simulate", str(model), "-o", str(tmp_path), "--quiet", "--no-plots", "--json", *extra])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


def test_a_diverging_run_exits_1(tmp_path, capsys):
    code, report, err = _simulate(tmp_path, capsys, MODELS / "planar2_elastic.yaml", "--rate", "50", "--duration", "1")
    assert code == 1 and report["diverged"] is True and report["passed"] is False
    assert report["failures"][0].startswith("diverged: plant integration failed at t = 0.4200 s")
    assert report["bounds"] == {"position": 2e-4, "source": "expect"}
    assert "FAILED: the experiment's expect" in err


def test_a_model_without_expect_is_judged_by_the_default_bound(tmp_path, capsys):
    """planar2_rigid declares no experiment: 0.5 rad off at t = 0 it misses 1e-2 rad after the transient."""
    model = MODELS / "planar2_rigid.yaml"
    code, report, err = _simulate(tmp_path / "off", capsys, model, "--duration", "1", "--initial-state", "q=0.5")
    assert code == 1 and report["passed"] is False and report["diverged"] is False
    assert report["bounds"] == {"position": 1e-2, "source": "default"}
    assert all(2.0e-2 < e < 2.02e-2 for e in report["position_error_max"]), report["position_error_max"]
    assert report["position_error_peak"] == pytest.approx([0.5, 0.5], abs=1e-12)  # at t = 0
    assert report["failures"] == [f"max position error {max(report['position_error_max']):.3g} exceeds the default "
                                  "bound 0.01"]
    assert "FAILED: the default bounds, after the transient: position 0.01 rad" in err
    code, report, err = _simulate(tmp_path / "on", capsys, model, "--duration", "1")
    assert code == 0 and report["passed"] is True and report["failures"] == []
    assert 1e-5 < max(report["position_error_max"]) < 1e-4 and report["peak_input_ratio"] == {}  # the hold: 6.3e-5
    assert "passed: the default bounds" in err


def test_a_stiffness_output_without_expect_gets_the_default_stiffness_bound(tmp_path, capsys):
    source = (MODELS / "planar2_vsa.yaml").read_text()
    line = next(line for line in source.splitlines(keepends=True) if line.startswith("  expect:"))
    path = tmp_path / "planar2_vsa.yaml"
    path.write_text(source.replace(line, ""))
    code, report, err = _simulate(tmp_path, capsys, path, "--duration", "1.5")
    assert report["bounds"] == {"position": 1e-2, "stiffness": 5e-2, "source": "default"}
    assert code == 0 and report["passed"] is True
    assert "stiffness 0.05 (relative)" in err


def _csv(directory, name) -> dict[str, np.ndarray]:
    lines = (directory / f"{name}.csv").read_text().splitlines()
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return dict(zip(lines[0].split(","), data.T))


def test_initial_state_offsets_the_link_with_the_motors_at_their_reference(tmp_path, capsys):
    """A physical 0.01 rad link error peaks 18x higher than the same error in z coordinates."""
    model = MODELS / "planar2_elastic.yaml"
    common = ("--duration", "1.5", "--transient", "1")
    code, physical, _ = _simulate(tmp_path / "x", capsys, model, *common, "--initial-state", "q=0.01",
                                  "--initial-error", "q=0")
    data = _csv(tmp_path / "x", "planar2_elastic")
    assert data["q1"][0] - data["q_d1"][0] == pytest.approx(0.01, abs=1e-12)
    _, reference, _ = _simulate(tmp_path / "ref", capsys, model, *common, "--initial-error", "q=0")
    base = _csv(tmp_path / "ref", "planar2_elastic")
    for block in ("theta1", "theta2", "dq1", "dtheta2"):  # the other blocks start where the reference puts them
        assert data[block][0] == pytest.approx(base[block][0], abs=1e-12), block
    assert physical["position_error_peak"] == pytest.approx([4.118e-2, 1.814e-1], rel=2e-3)
    assert code == 0 and max(physical["position_error_max"]) < 2e-4  # it recovers within the transient
    _, shifted, _ = _simulate(tmp_path / "z", capsys, model, *common, "--initial-error", "q=0.01")
    assert shifted["position_error_peak"] == pytest.approx([0.01, 0.01], abs=1e-9)
    assert min(physical["position_error_peak"]) > 4 * max(shifted["position_error_peak"])


def test_initial_state_per_component_and_on_the_motors(tmp_path, capsys):
    model = MODELS / "planar2_elastic.yaml"
    _simulate(tmp_path, capsys, model, "--duration", "0.2", "--transient", "0.1", "--initial-error", "q=0",
              "--initial-state", "theta=0.02,-0.03", "--initial-state", "dq=0.5")
    _simulate(tmp_path / "ref", capsys, model, "--duration", "0.2", "--transient", "0.1", "--initial-error", "q=0")
    data, base = _csv(tmp_path, "planar2_elastic"), _csv(tmp_path / "ref", "planar2_elastic")
    offsets = {"theta1": 0.02, "theta2": -0.03, "dq1": 0.5, "dq2": 0.5, "q1": 0.0, "dtheta1": 0.0}
    for block, offset in offsets.items():
        assert data[block][0] - base[block][0] == pytest.approx(offset, abs=1e-12), block


def test_peak_input_ratio_per_limited_input(tmp_path, capsys):
    """DESIGN 9.3: max |u_i| / limit_i over the whole run for the inputs the model limits."""
    path = tmp_path / "limited.yaml"
    path.write_text((MODELS / "planar2_elastic.yaml").read_text() + "limits: {tau: [20, 10]}\n")
    code, report, _ = _simulate(tmp_path, capsys, path, "--duration", "0.5", "--transient", "0.25")
    data = _csv(tmp_path, "planar2_elastic")
    expected = {"tau1": np.max(np.abs(data["tau1"][:-1])) / 20, "tau2": np.max(np.abs(data["tau2"][:-1])) / 10}
    assert report["peak_input_ratio"] == pytest.approx(expected, rel=1e-9)
    assert 0.5 < report["peak_input_ratio"]["tau1"] < 1.0  # 17.9 N m of 20


@pytest.mark.parametrize("args, message", [
    (["--initial-state", "x=1"], "option --initial-state: unknown state block 'x'; use one of q, dq, theta, dtheta"),
    (["--initial-state", "q=1,2,3"], "option --initial-state: expected 1 or 2 values (one per component of q), found 3"),
    (["--initial-state", "q"], "option --initial-state: expected NAME=VALUE, found 'q'"),
    (["--initial-state", "dq=nan"], "option --initial-state: values must be finite"),
])
def test_bad_initial_state(tmp_path, capsys, args, message):
    assert main(["simulate", str(MODELS / "planar2_elastic.yaml"), "-o", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and not (tmp_path / "out").exists()
