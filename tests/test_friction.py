"""Motor friction (`elastic.motor_friction`, `vsa.motor_friction`; issue 20): B θ̈ + S + D_m θ̇ + f(θ̇) = τ.

The feedforward adds f(θ̇_d) to τ_d and nothing else; the sampled-data controller on the plant with
friction tracks at least 10x better than the controller of the same arm without it (measured on
planar2_elastic with 0.5/0.3 N m Coulomb friction: 4.6e-5 rad vs 0.42 rad; panda_elastic_friction
7.6e-4 rad vs 1.2 rad). `vsagen check` (every shipped model, tests/test_check.py) runs the FD
checks through the plant with friction, the feedforward's jets among them. Friction that is not
zero at rest or not dissipative, and friction on a mixed arm or the complete model, is refused.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.tools import simulate
from vsagen.tools.simulate.controller import compile_library

LINEAR = ROOT / "models" / "planar2_elastic.yaml"
DAMPING = "  motor_damping: [0.05, 0.05]    # N m s/rad\n"
FRICTION = DAMPING + "  motor_friction: [0.5*tanh(dtheta/0.05), 0.3*tanh(dtheta/0.05)]\n"


def _with_friction(tmp_path, friction: str = FRICTION, source: str | None = None):
    text = (source or LINEAR.read_text())
    assert DAMPING in text
    path = tmp_path / "friction.yaml"
    path.write_text(text.replace(DAMPING, friction, 1).replace("name: planar2_elastic\n", "name: friction\n", 1))
    return path


def test_the_feedforward_adds_the_friction_of_the_motor_velocity(tmp_path):
    plain, model = built(LINEAR), build_model(load_spec(_with_friction(tmp_path)))
    jets = [np.array([0.3, -0.2]), np.array([0.4, -0.1]), np.array([-1.0, 2.0]), np.array([3.0, 1.0]),
            np.array([5.0, -4.0])]
    p = list(plain.parameter_defaults)
    before = [np.array(v).ravel() for v in plain.function("feedforward")(*jets, *p)]
    after = [np.array(v).ravel() for v in model.function("feedforward")(*jets, *p)]
    np.testing.assert_allclose(after[:3], before[:3], rtol=1e-14)  # θ_d, θ̇_d, θ̈_d: the links do not see it
    dtheta_d = after[1]
    np.testing.assert_allclose(after[3] - before[3], np.array([0.5, 0.3]) * np.tanh(dtheta_d / 0.05), rtol=1e-12)


@pytest.mark.parametrize("name", ["planar2_elastic", "planar2_vsa"])
def test_compensated_friction_tracks_ten_times_better(tmp_path, name):
    """planar2_vsa (k = tau_k, the dynamic extension): 1.6e-5 rad with friction compensation, 0.17 rad
    for planar2_vsa's controller on the plant with friction."""
    plain = built(ROOT / "models" / f"{name}.yaml")
    source = (ROOT / "models" / f"{name}.yaml").read_text().replace(f"name: {name}\n", "name: planar2_elastic\n")
    model = build_model(load_spec(_with_friction(tmp_path, source=source)))
    experiment = model.spec.experiment.with_options(duration=2.5)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with_friction = simulate.run(model, experiment, compile_library(render(model), tmp_path / "a"))
    without = simulate.run(plain, experiment, compile_library(render(plain), tmp_path / "b"), plant_model=model)
    a, b = with_friction.metrics()["position_max"], without.metrics()["position_max"]
    assert with_friction.diverged is None and a <= 2e-4 and b >= 10 * a, (a, b)


@pytest.mark.parametrize("friction, message", [
    (DAMPING + "  motor_friction: 0.1 + 0.5*tanh(dtheta/0.05)\n", "joint 1: the motor friction at rest is 0.1"),
    (DAMPING + "  motor_friction: [0.5*tanh(dtheta/0.05), -0.3*tanh(dtheta/0.05)]\n",
     "joint 2: the motor friction is not dissipative"),
    (DAMPING + "  motor_friction: 0.5*tanh(q1/0.05)\n", "q1"),
])
def test_bad_friction_is_refused(tmp_path, capsys, friction, message):
    path = _with_friction(tmp_path, friction)
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "friction.yaml:" in err and "elastic.motor_friction" in err, err
    assert not (tmp_path / "out").exists()


def test_vsa_friction_is_validated_in_its_section(tmp_path, capsys):
    source = (ROOT / "models" / "planar2_vsa.yaml").read_text()
    path = _with_friction(tmp_path, DAMPING + "  motor_friction: 0.1 + 0.5*tanh(dtheta/0.05)\n", source)
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "joint 1: the motor friction at rest is 0.1" in err and "vsa.motor_friction" in err, err


def test_friction_with_the_complete_model_is_refused(tmp_path, capsys):
    path = _with_friction(tmp_path, source=(ROOT / "models" / "planar2_elastic_complete.yaml").read_text().replace(
        "name: planar2_elastic_complete\n", "name: planar2_elastic\n"))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "motor friction is not supported with the complete model yet" in capsys.readouterr().err
