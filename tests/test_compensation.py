"""Load compensation (`control.compensate_load`, `families.load`; issue 19).

- The compensated model keeps every other function as it was (same inputs, same values) and gives
  controller, feedforward and computed_torque the input tau_ext_hat before p.
- `vsagen check`'s compensation checks (`verify.compensation`) hold on every family and catch a
  feedforward that ignores the estimate.
- Closed loop at 1 kHz with a load step of [0.5, -0.3] N m, the observer (L = 50/s) feeding the
  compensated laws, on planar2_antagonistic_exponential, planar2_vsa and planar2_elastic, the
  reference held after its move: at the end the position error is <= 1e-5 rad and >= 100x smaller
  than without the compensation, the stiffness error <= 1e-4 relative. Measured (4 s, load from
  2 s): elastic 4.1e-15 rad vs 0.885 rad without; the figures of the others in the issue's note.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.families.load import LOAD_INPUT
from vsagen.families.samples import arguments, evaluate
from vsagen.spec.sampling import Sampler
from vsagen.spec.schema import load_spec
from vsagen.tools.simulate.controller import compile_library
from vsagen.verify.compensation import COMPENSATION_TOLERANCE, compensation

FAMILIES = ["planar2_rigid", "planar2_elastic", "planar2_vsa", "planar2_vsa_second_order", "planar2_antagonistic_cubic",
            "planar2_antagonistic_viscous", "planar3_mixed", "planar2_elastic_tip", "planar2_elastic_reduced"]
COMPENSATED = ("controller", "controller_continuous", "feedforward", "computed_torque", "feedforward_regressor")


def compensated(name: str):
    """The model with control.compensate_load; a rigid arm without its control.laws (a motor-side law of a
    compensated rigid arm is refused: its inverse dynamics takes no load estimate)."""
    spec = built(ROOT / "models" / f"{name}.yaml").spec
    laws = () if spec.family == "rigid" else spec.laws
    return build_model(dataclasses.replace(spec, compensate_load=True, laws=laws))


@pytest.mark.parametrize("name", FAMILIES)
def test_only_the_compensated_laws_take_the_estimate(name):
    plain, model = built(ROOT / "models" / f"{name}.yaml"), compensated(name)
    if plain.spec.family == "rigid":  # (compared without its laws: see `compensated`)
        plain = dataclasses.replace(plain, functions=tuple(g for g in plain.functions if not any(
            g.name == law.function for law in plain.laws)), laws=())
    laws = {law.function for law in plain.laws}  # a law on the feedforward takes its load input too
    assert [g.name for g in plain.functions] == [g.name for g in model.functions]
    sampler = Sampler(plain.spec, seed=3, extra=plain.extra_state)
    for before, after in zip(plain.functions, model.functions):
        names = [n for n, _, _ in before.inputs]
        if before.name in COMPENSATED or before.name in laws:
            at = len(names) - (1 if names[-1] == "params" else 0)
            assert [n for n, _, _ in after.inputs] == names[:at] + [LOAD_INPUT] + names[at:], after.name
        else:
            assert after.inputs == before.inputs, after.name
        args = arguments(plain, before, sampler)
        loaded = args[:at] + [np.zeros(plain.spec.n)] + args[at:] if before.name in set(COMPENSATED) | laws else args
        for a, b in zip(evaluate(before.function, args), evaluate(after.function, loaded)):
            np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13, err_msg=after.name)


@pytest.mark.parametrize("name", ["planar2_vsa", "planar2_elastic_tip", "planar2_antagonistic_cubic"])
def test_two_runtime_parameters(tmp_path, name):
    """A second runtime parameter (the joint-2 friction d2): p = [m2, d2] ahead of the load inside the
    builder, [m2, d2] outside; the compensated laws pass the check, the rest equals the plain model."""
    source = (ROOT / "models" / f"{name}.yaml").read_text()
    assert "  d2: 0.1\n" in source and "runtime_parameters:\n" in source
    source = source.replace("  d2: 0.1\n", "", 1).replace("runtime_parameters:\n", "runtime_parameters:\n  d2: 0.1\n", 1)
    path = tmp_path / f"{name}.yaml"
    path.write_text(source)
    plain = build_model(load_spec(path))
    model = build_model(dataclasses.replace(plain.spec, compensate_load=True))
    assert len(plain.spec.runtime_parameters) == 2
    assert [n for n, _, _ in model.functions[0].inputs][-1] == "params" and model.functions[0].inputs[-1][1] == 2
    sampler = Sampler(plain.spec, seed=5, extra=plain.extra_state)
    for before in plain.functions:
        if before.name not in COMPENSATED:
            args = arguments(plain, before, sampler)
            for a, b in zip(evaluate(before.function, args), evaluate(model.function(before.name), args)):
                np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13, err_msg=before.name)
    results = compensation(compile_library(render(model), tmp_path), model, Sampler(model.spec, 4, model.extra_state), 3)
    assert all(r.passed for r in results), [(r.name, r.error) for r in results]


def test_the_estimate_moves_the_feedforward_by_the_spring_equilibrium():
    """elastic: θ_d = q_d + K⁻¹(M q̈_d + N − τ̂_ext), so θ_d moves by −K⁻¹ τ̂_ext and τ_d by −τ̂_ext."""
    model = compensated("planar2_elastic")
    feedforward = model.function("feedforward")
    jets = [np.array([0.3, -0.2]), np.array([0.1, 0.4]), np.array([-1.0, 2.0]), np.array([3.0, 1.0]),
            np.array([5.0, -4.0])]
    load, p = np.array([0.5, -0.3]), list(model.parameter_defaults)
    plain = [np.array(v).ravel() for v in feedforward(*jets, np.zeros(2), *p)]
    loaded = [np.array(v).ravel() for v in feedforward(*jets, load, *p)]
    stiffness = np.array([float(k) for k in model.spec.transmission.stiffness])
    np.testing.assert_allclose(loaded[0] - plain[0], -load / stiffness, rtol=1e-12)
    np.testing.assert_allclose(loaded[1:3], plain[1:3], rtol=1e-12)  # θ̇_d, θ̈_d: the load is constant
    np.testing.assert_allclose(loaded[3] - plain[3], -load, rtol=1e-12)


@pytest.mark.parametrize("name", ["planar2_rigid", "planar2_elastic", "planar2_vsa", "planar2_antagonistic_viscous",
                                  "planar3_mixed", "planar2_elastic_tip"])
def test_compensated_laws_are_the_loaded_plants(tmp_path, name):
    model = compensated(name)
    library = compile_library(render(model), tmp_path)
    if not model.has("psi"):  # the rigid joint-space model: computed torque under the load (verify.consistency)
        from vsagen.verify.consistency import rigid
        results = [r for r in rigid(library, model, Sampler(model.spec, 4), 5) if "under tau_ext_hat" in r.name]
    else:
        results = compensation(library, model, Sampler(model.spec, 4, model.extra_state), 5)
    assert results and all(r.passed for r in results), [(r.name, r.error) for r in results]


def test_a_feedforward_that_ignores_the_estimate_is_caught(tmp_path):
    model = compensated("planar2_vsa")
    generated = next(g for g in model.functions if g.name == "feedforward")
    symbols = generated.function.sx_in()
    at = [n for n, _, _ in generated.inputs].index(LOAD_INPUT)
    ignoring = ca.Function("feedforward", symbols, generated.function.call(
        symbols[:at] + [ca.DM.zeros(model.spec.n)] + symbols[at + 1:]), generated.function.name_in(),
        generated.function.name_out())
    broken = dataclasses.replace(model, functions=tuple(dataclasses.replace(g, function=ignoring)
                                                        if g.name == "feedforward" else g for g in model.functions))
    results = compensation(compile_library(render(broken), tmp_path), broken, Sampler(model.spec, 4, model.extra_state), 3)
    feedforward = next(r for r in results if r.name.startswith("feedforward"))
    assert not feedforward.passed and feedforward.error > 1e3 * COMPENSATION_TOLERANCE


HELD = """experiment:
  duration: 4.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: [0.0, 0.0]
      moves:
        - {to: [0.8, -0.6], start: 0.5, duration: 1.0}
STIFFNESS
  initial_error: {q: [0.02, -0.02]}
  load: {start: 2.0, torque: [0.5, -0.3]}
  observer: {gains: 50}
  expect: {position: 0.1}  # the load step's transient while the estimate converges: 4.5e-2 rad (planar2_elastic)
"""
STIFFNESS = {"planar2_elastic": "", "planar2_vsa": "    k: {initial: [120, 80]}\n",
             "planar2_antagonistic_exponential": "    sigma: {initial: [110, 100]}\n"}


@pytest.mark.parametrize("name", list(STIFFNESS))
def test_compensation_removes_the_steady_state_error_of_a_load_step(tmp_path, capsys, name):
    experiment = tmp_path / "held.yaml"
    experiment.write_text(HELD.replace("STIFFNESS\n", STIFFNESS[name]))
    out = tmp_path / "out"
    code = main(["simulate", str(ROOT / "models" / f"{name}.yaml"), "--experiment", str(experiment),
                 "--compensate-load", "--quiet", "--json", "-o", str(out)] + (["--no-plots"] if name != "planar2_vsa"
                                                                              else []))
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["load_compensated"] and not report["diverged"]
    with_, without = max(report["position_error_final"]), max(report["uncompensated"]["position_error_final"])
    assert with_ <= 1e-5 and without >= 100 * with_, (with_, without)
    # (the antagonistic arm also estimates its springs' κ: 1.2e-6 with that estimate's O((ω T)²) bias)
    assert max(report["load_estimate_error_final"]) <= (2e-6 if "antagonistic" in name else 1e-6)
    if name != "planar2_elastic":
        assert max(report["stiffness_error_final"]) <= 1e-4, report["stiffness_error_final"]
    if name == "planar2_vsa":  # both runs in one figure
        assert str(out / f"{name}_load.png") in report["files"] and Path(report["files"][0]).exists()


def test_compensation_needs_the_observer(tmp_path, capsys):
    source = (ROOT / "models" / "planar2_elastic_complete.yaml").read_text()
    path = tmp_path / "complete.yaml"
    path.write_text(source.replace("control:\n", "control:\n  compensate_load: true\n", 1))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "control.compensate_load" in err and "momentum observer" in err and not (tmp_path / "out").exists()
    assert main(["simulate", str(ROOT / "models" / "planar2_elastic_complete.yaml"), "--compensate-load",
                 "-o", str(tmp_path / "sim")]) == 2
    assert "no momentum observer" in capsys.readouterr().err


@pytest.mark.parametrize("value, message", [("yes", "expected true or false, found 'yes'"),
                                            ("1", "expected true or false, found '1'"),
                                            ("[true]", "expected a single value")])
def test_compensate_load_is_a_boolean(tmp_path, capsys, value, message):
    source = (ROOT / "models" / "planar2_elastic.yaml").read_text()
    path = tmp_path / "m.yaml"
    path.write_text(source.replace("control:\n", f"control:\n  compensate_load: {value}\n", 1))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "control.compensate_load" in err and not (tmp_path / "out").exists()
