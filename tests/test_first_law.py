"""`controller` = the first declared law (DESIGN 9.2): with another law first, the family's own law is
emitted as controller_feedback_linearization (its rate check follows it) and `controller` is that law."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
from conftest import ROOT, built
from test_bad_input import mutate
from vsagen.emit.codegen import render
from vsagen.spec.sampling import Sampler
from vsagen.tools.sampled_map import model_laws
from vsagen.tools.simulate.controller import compile_library
from vsagen.verify.laws import laws as law_checks

PLANAR = ROOT / "models" / "planar2_elastic.yaml"
RIGID = ROOT / "models" / "planar2_rigid.yaml"
LAWS_LINE = "  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite, robust_fl]"


def _variant(tmp_path, source, old: str, new: str, name: str):
    text = mutate(source.read_text(encoding="utf-8"), old, new)
    text = text.replace(f"name: {source.stem}\n", f"name: {name}\n", 1)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return built(path)


def test_the_first_declared_law_is_controller(tmp_path):
    """laws: [feedforward_pd, feedback_linearization, lqr] on planar2_elastic: the compiled `controller` is
    controller_feedforward_pd bit for bit, feedback linearization is controller_feedback_linearization (the
    shipped model's sampled `controller`, to rounding), the rate check guards it, the manifest and the law
    lists follow the declared order, and the check of the identity fails on a record naming another law."""
    model = _variant(tmp_path, PLANAR, LAWS_LINE, "  laws: [feedforward_pd, feedback_linearization, lqr]", "first")
    names = [g.name for g in model.functions]
    assert {"controller", "controller_feedback_linearization", "controller_continuous", "controller_feedforward_pd",
            "controller_lqr"} <= set(names) and names.count("controller") == 1
    assert names.index("controller") == names.index("controller_feedforward_pd") + 1
    rendered = render(model)
    manifest = json.loads(rendered.as_dict()["manifest.json"])
    assert manifest["controller"] == "feedforward_pd"
    assert [(law["name"], law["function"]) for law in manifest["laws"]] == [
        ("feedforward_pd", "controller_feedforward_pd"), ("feedback_linearization", "controller_feedback_linearization"),
        ("lqr", "controller_lqr")]
    assert manifest["rate_check"]["symbol"] == "first_controller_feedback_linearization_checked"
    assert "first_controller_feedback_linearization_checked(" in rendered.as_dict()["first.h"]
    assert model_laws(model) == (("feedforward_pd", "controller"), ("feedback_linearization",
                                 "controller_feedback_linearization"), ("lqr", "controller_lqr"))
    library = compile_library(rendered, tmp_path)
    shipped = built(PLANAR).function("controller")
    sampler = Sampler(model.spec, 3)
    for _ in range(4):
        x, p = sampler.state(), sampler.parameters()
        values = [sampler.value(name, rows) for name, rows, _ in library.functions["controller"].inputs[1:-1]]
        assert np.array_equal(library.call("controller", x, *values, p)[0],
                              library.call("controller_feedforward_pd", x, *values, p)[0])
        expected = np.array(shipped(x, *values, p)).ravel()
        got = library.call("controller_feedback_linearization", x, *values, p)[0]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    results = law_checks(library, model, Sampler(model.spec, 0), 4)
    assert results[0].name.startswith("controller = controller_feedforward_pd") and all(r.passed for r in results)
    wrong = dataclasses.replace(model, spec=dataclasses.replace(model.spec, law_names=("lqr", "feedforward_pd")))
    assert not law_checks(library, wrong, Sampler(model.spec, 0), 4)[0].passed


def test_the_own_law_undeclared_and_on_a_rigid_arm(tmp_path):
    """laws: [lqr] alone: `controller` is controller_lqr and feedback linearization is still generated, listed
    last; a rigid arm with feedforward_pd first gets a `controller` beside computed_torque, which keeps its name."""
    elastic = _variant(tmp_path, PLANAR, LAWS_LINE, "  laws: [lqr]", "lqr_only")
    manifest = json.loads(render(elastic).as_dict()["manifest.json"])
    assert [law["function"] for law in manifest["laws"]] == ["controller_lqr", "controller_feedback_linearization"]
    assert elastic.generated("controller").steps == elastic.generated("controller_lqr").steps
    rigid = _variant(tmp_path, RIGID, "laws: [computed_torque, feedforward_pd, motor_pd, lqr]",
                     "laws: [feedforward_pd, computed_torque]", "rigid_first")
    assert rigid.has("controller") and rigid.own_law == "computed_torque"
    assert model_laws(rigid) == (("feedforward_pd", "controller"), ("computed_torque", "computed_torque"))
