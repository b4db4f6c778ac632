"""control.estimate (laws.estimation) and the antagonistic stiffness scale: the springs' κ estimated on line
from the motors' rows, the laws run at the estimate, so a plant with 10 % stiffer springs still gets σ_d."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import line_of, mutate, run_bad
from vsagen.emit.codegen import render
from vsagen.spec.perturbation import uncertain_plant_spec
from vsagen.spec.sampling import Sampler
from vsagen.spec.uncertainty import Uncertainty
from vsagen.tools.simulate.controller import compile_library
from vsagen.verify import estimation as estimation_check

MODEL = ROOT / "models" / "planar2_antagonistic_exponential.yaml"
TEXT = MODEL.read_text(encoding="utf-8")
ESTIMATE = "  estimate: {params: [kappa1, kappa2]}\n"


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    model = built(MODEL)
    return model, compile_library(render(model), tmp_path_factory.mktemp("estimate"))


def test_the_estimate_reaches_the_plants_springs(compiled):
    """On the model's own dynamics at κ = (1.1, 0.92) (RK4, the input held), the compiled estimator started at
    κ = 1 has them after 30 samples of 1 ms within 2e-3: from a sampled state far from rest the motors' spring
    modes (112 rad/s) are excited and the midpoint quotient's (ω T)² / 24 bias shows (`verify.estimation`
    checks at 0.1 ms); κ beyond the checked range is held at its edge."""
    model, library = compiled
    advance = estimation_check.sample_map(model.function("dynamics"), 1e-3)  # 10 RK4 substeps of 0.1 ms
    p_c = np.array(model.parameter_defaults)
    for kappa, expected in (((1.1, 0.92), (1.1, 0.92)), ((1.8, 0.3), (1.5, 0.5))):
        p_star = np.array([p_c[0], *kappa])
        x = Sampler(model.spec, 5).state()
        u = np.array([1.0, -0.5, 0.4, 0.3])
        e = library.call("parameter_estimator_init", x, p_c)[0]
        for _ in range(30):
            x = np.array(advance(x, u, p_star)).ravel()
            e, estimate = library.call("parameter_estimator_step", e, x, u, [1e-3], p_c)
        assert estimate[0] == p_c[0]  # m2 is not estimated: the controller's value passes through
        np.testing.assert_allclose(estimate[1:], expected, rtol=2e-3 if kappa == expected else 1e-12)


def test_the_check_catches_an_estimate_that_misses(compiled, monkeypatch):
    """verify.estimation passes on the model and fails where the plant's κ lies beyond the estimate's range."""
    model, library = compiled
    assert all(r.passed for r in estimation_check.estimation(library, model, Sampler(model.spec, 13), 2))
    monkeypatch.setattr(estimation_check, "OFFSET", (1.8, 0.9))
    failed = estimation_check.estimation(library, model, Sampler(model.spec, 13), 2)
    assert not failed[0].passed and failed[0].error > 0.1


def test_simulate_keeps_the_stiffness_on_stiffer_springs(tmp_path, capsys):
    """simulate with the plant's κ = (1.1, 0.9): the stiffness error stays below 1e-4 with the estimate (in the C
    loop of `--plant c` as in the Python one); the same model without control.estimate misses σ_d by the
    springs' 10 %."""
    from vsagen.cli import main
    argv = ["--plant-param", "kappa1=1.1", "--plant-param", "kappa2=0.9", "--duration", "2", "--no-plots", "--json"]
    assert main(["simulate", str(MODEL), "-o", str(tmp_path / "a")] + argv) == 0
    estimated = json.loads(capsys.readouterr().out)
    path = tmp_path / "plain.yaml"
    path.write_text(mutate(TEXT, ESTIMATE, ""), encoding="utf-8")
    main(["simulate", str(path), "-o", str(tmp_path / "b")] + argv)
    plain = json.loads(capsys.readouterr().out)
    assert max(estimated["stiffness_error_max"]) < 1e-4 < 0.05 < max(plain["stiffness_error_max"])
    assert main(["simulate", str(MODEL), "-o", str(tmp_path / "c"), "--plant", "c"] + argv) == 0  # the C loop too
    in_c = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(in_c["stiffness_error_max"], estimated["stiffness_error_max"], rtol=1e-2, atol=1e-7)


def test_the_plant_scales_the_stiffness_scale():
    """uncertainty.stiffness on an antagonistic arm scales κ (the preset stays, its closed forms hold): the
    plant's σ at stiffness_scale_1 = 1.1 is 1.1 times the model's at the same state."""
    model = built(MODEL)
    plant = uncertain_plant_spec(model.spec, Uncertainty(stiffness=0.1))
    assert plant.spec.antagonistic.preset == "exponential"
    from vsagen.laws import build_model
    stiffness = build_model(plant.spec).function("stiffness")
    x = Sampler(model.spec, 2).state()
    p = np.array(list(model.parameter_defaults) + [1.1, 1.0])
    own = np.array(model.function("stiffness")(x, np.array(model.parameter_defaults))).ravel()
    np.testing.assert_allclose(np.array(stiffness(x, p)).ravel(), own * [1.1, 1.0], rtol=1e-12)


@pytest.mark.parametrize("change, where, message", [
    ("  estimate: {params: [kappa3]}\n", "kappa3", "'kappa3' is not a runtime parameter"),
    ("  estimate: {params: [kappa1, kappa1]}\n", "kappa1]", "'kappa1' is estimated twice"),
    ("  estimate: {params: []}\n", "params: []", "control.estimate.params is empty"),
    ("  estimate: {params: [kappa1], rows: [dtheta]}\n", "dtheta", "'dtheta' is not a rate block"),
    ("  estimate: {params: [kappa1], forgetting_time: 0}\n", "forgetting_time: 0", "forgetting_time must be positive"),
    ("  estimate: {params: [m2]}\n", "estimate: {params: [m2]", "do not depend on m2"),
])
def test_bad_estimate_declarations(tmp_path, capsys, change, where, message):
    text = mutate(TEXT, ESTIMATE, change)
    run_bad(tmp_path, capsys, text, line=line_of(text, where), contains=(message,))
