"""The Slotine–Li adaptive law (`control.adaptive`, `adaptive_step`; issue 23, seeds 003 and 004).

planar2_rigid's payload 30 % heavier than its model (m2 = 1.95 kg against 1.5): after 5 s the
computed-torque law keeps a 1.2e-2 rad error (gravity it does not know), the adaptive law's error is
below 1e-10 and its estimate has converged to the plant's m2 (at rest, gravity alone identifies it),
never leaving [1.5, 2.5] on the way.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT
from vsagen.cli import main

RIGID = ROOT / "models" / "planar2_rigid.yaml"


def _run(tmp_path, capsys, *options):
    code = main(["simulate", str(RIGID), "--plant-param", "m2=1.95", "--duration", "10", "--transient", "5", "-o",
                 str(tmp_path), "--quiet", "--no-plots", "--json", *options])
    assert code in (0, 1)
    return json.loads(capsys.readouterr().out)


def test_the_adaptive_law_removes_the_error_of_a_wrong_payload(tmp_path, capsys):
    plain = max(_run(tmp_path / "plain", capsys)["position_error_max"])
    adaptive = max(_run(tmp_path / "adaptive", capsys, "--adaptive")["position_error_max"])
    assert plain > 1e-2 and adaptive <= plain / 10 and adaptive < 1e-10, (plain, adaptive)
    header = (tmp_path / "adaptive" / "planar2_rigid.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(tmp_path / "adaptive" / "planar2_rigid.csv", delimiter=",", skiprows=1)
    estimate = data[:, header.index("m2_hat")]
    assert estimate[0] == pytest.approx(1.5, rel=1e-2) and abs(estimate[-1] / 1.95 - 1) < 1e-6
    assert np.all(np.isfinite(estimate)) and 1.4 <= estimate.min() and estimate.max() <= 2.5


@pytest.mark.parametrize("replace, message", [
    (("  computed_torque: {omega_n: 20, zeta: 1}\n", "  computed_torque: {omega_n: 20, zeta: 1}\n  adaptive: "
      "{lambda: 20, kd: 20, gamma: [1, 2]}\n"), "expected a list of 1 entries, found 2"),
    (("adaptive: {lambda: 20, kd: 20, gamma: 10}", "adaptive: {lambda: 20, kd: -1, gamma: 10}"), "kd must be positive"),
    (("adaptive: {lambda: 20, kd: 20, gamma: 10}", "adaptive: {lambda: 20, gamma: 10}"), "kd"),
])
def test_bad_adaptive_gains_are_refused(tmp_path, capsys, replace, message):
    text = RIGID.read_text()
    if replace[0].startswith("  computed_torque"):
        text = text.replace("  adaptive: {lambda: 20, kd: 20, gamma: 10}\n", "")
    assert replace[0] in text
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace(replace[0], replace[1]))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.yaml:" in err, err


def test_the_adaptive_law_is_for_rigid_arms_with_runtime_parameters(tmp_path, capsys):
    elastic = (ROOT / "models" / "planar2_elastic.yaml").read_text().replace(
        "  tracking: {poles:", "  adaptive: {lambda: 20, kd: 20, gamma: 10}\n  tracking: {poles:")
    path = tmp_path / "elastic.yaml"
    path.write_text(elastic)
    assert main(["info", str(path)]) == 2
    assert "the adaptive law is for rigid arms" in capsys.readouterr().err
    assert main(["simulate", str(ROOT / "models" / "planar2_elastic.yaml"), "--adaptive", "-o", str(tmp_path)]) == 2
    assert "option --adaptive: planar2_elastic has no adaptive_step" in capsys.readouterr().err
