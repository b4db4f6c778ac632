"""The `sensors` section and the state estimator (DESIGN 9.3, `laws.state_estimator`): validated, in the
manifest, and the compiled estimator reaching the state from exact measurements (`verify.state_estimator`)."""

from __future__ import annotations

import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import line_of, run_bad
from vsagen.emit.codegen import render
from vsagen.laws.state_estimator import measurement
from vsagen.spec.sampling import Sampler
from vsagen.tools.simulate.controller import compile_library
from vsagen.verify import state_estimator as check

ELASTIC = ROOT / "models" / "planar2_elastic.yaml"
RIGID = ROOT / "models" / "planar2_rigid.yaml"
SENSORS = {"torque": "sensors:\n  theta: {resolution: 1.2e-7}\n  tau_j: {noise: 0.05}\n  delay: 1\n",
           "motors": "sensors:\n  theta: {resolution: 1.2e-7}\n",
           "links": "sensors:\n  theta: {resolution: 1.2e-7}\n  q: {resolution: 1.0e-6}\n  noise: {q: 1.0e-6}\n"}


def _variant(tmp_path, source, sensors: str, name: str):
    text = source.read_text(encoding="utf-8").replace(f"name: {source.stem}\n", f"name: {name}\n", 1)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text + "\n" + sensors, encoding="utf-8")
    return path


@pytest.mark.parametrize("kind", list(SENSORS))
def test_the_estimator_reaches_the_state(tmp_path, kind):
    """planar2_elastic with motor encoders and joint torques (delay 1), motor encoders only, and link encoders:
    the compiled estimator fed exact measurements reaches the state within 1e-4 (relative); the check fails
    when the loop's delay is not the one the estimator was built for."""
    model = built(_variant(tmp_path, ELASTIC, SENSORS[kind], f"s_{kind}"))
    library = compile_library(render(model), tmp_path)
    result = check.state_estimator(library, model, Sampler(model.spec, 14), 2)
    assert result[0].passed, result
    if kind == "torque":
        other = dataclasses.replace(model.spec, sensors=dataclasses.replace(model.spec.sensors, delay=0))
        assert check.state_estimator(library, dataclasses.replace(model, spec=other), Sampler(model.spec, 14), 2)[0]\
            .error > 1e-3


def test_joint_torques_give_the_link_positions_at_once(tmp_path):
    """estimator_init from θ and τ_J = K (θ − q) of a sampled state: q = θ − K⁻¹ τ_J exactly (the rates start at 0);
    the manifest lists what is measured and the layout names meas and the estimator's state."""
    model = built(_variant(tmp_path, ELASTIC, SENSORS["torque"], "s_init"))
    x = Sampler(model.spec, 3).state()
    p = np.array(model.parameter_defaults)
    xs, ps = ca.SX.sym("x", x.size), ca.SX.sym("p", p.size)
    meas = np.array(ca.Function("h", [xs, ps], [measurement(model, xs, [ps])])(x, p)).ravel()
    s = np.array(model.function("estimator_init")(meas, p)).ravel()
    n = model.spec.n
    np.testing.assert_allclose(s[:n], x[:n], atol=1e-12)
    np.testing.assert_allclose(s[2 * n:3 * n], x[2 * n:3 * n], atol=0)
    manifest = json.loads(render(model).as_dict()["manifest.json"])
    assert [m["name"] for m in manifest["sensors"]["measured"]] == ["theta", "tau_j"]
    assert manifest["sensors"]["delay"] == 1 and manifest["sensors"]["estimator"]["spectral_radius"] < 1
    assert [b["name"] for b in manifest["layout"]["meas"]] == ["theta", "tau_j"]
    assert [b["name"] for b in manifest["layout"]["estimator"]] == ["x_hat", "u_held1"]


@pytest.mark.parametrize("source, sensors, where, message", [
    (ELASTIC, "sensors:\n  q: {resolution: 1.0e-6}\n", "  q: {resolution", "missing required field 'theta'"),
    (ELASTIC, "sensors:\n  theta: {resolution: -1}\n", "-1}", "resolution must be positive"),
    (ELASTIC, "sensors:\n  theta: {resolution: 1.0e-6}\n  delay: 6\n", "delay: 6", "delay must be 0 to 5"),
    (ELASTIC, "sensors:\n  theta: {resolution: 1.0e-6}\n  noise: {dq: 1}\n", "dq: 1", "unknown key 'dq'"),
    (ELASTIC, "sensors:\n  theta: {resolution: 1.0e-6}\n  gyro: {noise: 1}\n", "gyro", "unknown key 'gyro'"),
    (RIGID, "sensors:\n  theta: {resolution: 1.0e-6}\n  q: {resolution: 1.0e-6}\n", "q: {", "measure q already"),
    (RIGID, "sensors:\n  theta: {resolution: 1.0e-6}\n  tau_j: {noise: 1}\n", "tau_j", "no transmission"),
    (RIGID, "sensors:\n  theta: {resolution: 1.0e-6}\n", "  theta: {resolution", "the model has none (control.rate"),
])
def test_bad_sensors(tmp_path, capsys, source, sensors, where, message):
    text = source.read_text(encoding="utf-8") + "\n" + sensors
    run_bad(tmp_path, capsys, text, line=line_of(text, where) if text.count(where) == 1 else None, contains=(message,))


def test_simulate_runs_the_sensors_and_the_estimator(tmp_path, capsys):
    """planar2_elastic with motor encoders only (2^19 counts/rev behind a gear of 100) and a delay of 1: the law
    runs at the estimate (tracking as without sensors, 4.5e-5 rad), the estimate's error is reported per block,
    and the C loop of --plant c runs the same sensors, estimator and delay."""
    from vsagen.cli import main
    path = _variant(tmp_path, ELASTIC, SENSORS["motors"] + "  delay: 1\n", "s_loop")
    reports = []
    for plant in ("internal", "c"):
        main(["simulate", str(path), "-o", str(tmp_path / plant), "--no-plots", "--json", "--duration", "2"]
             + (["--plant", "c"] if plant == "c" else []))
        reports.append(json.loads(capsys.readouterr().out))
    for report in reports:
        assert set(report["estimation_error"]) == {"q", "dq", "theta", "dtheta"}
        assert report["estimation_error"]["q"] < 1e-5 and max(report["position_error_max"]) < 2e-4
    np.testing.assert_allclose(reports[1]["position_error_max"], reports[0]["position_error_max"], rtol=0.05)


def test_the_delay_line_holds_the_input_back():
    """Sensing.hold with a delay of 2: the plant gets zeros, then the law's output of two samples before."""
    from vsagen.tools.simulate.sensing import Sensing
    sensing = Sensing.__new__(Sensing)
    sensing.active, sensing.delay, sensing.queue, sensing.last_u = True, 2, [], None
    out = [sensing.hold(np.array([float(k)])) for k in range(5)]
    assert [float(v[0]) for v in out] == [0.0, 0.0, 0.0, 1.0, 2.0] and sensing.last_u[0] == 4.0
