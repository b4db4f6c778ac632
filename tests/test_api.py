"""The Python API (`vsagen.api`): load, the CasADi graphs, render, build and check, as its docstring shows."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT
from vsagen import api
from vsagen.verify.ccompile import Library, compile_shared

PLANAR = ROOT / "models" / "planar2_elastic.yaml"


def test_load_build_check_round_trip(tmp_path):
    model = api.load_model(PLANAR)
    out = tmp_path / "planar2_elastic"
    rendered = api.build(model, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(name for name, _ in rendered.files)
    assert rendered.as_dict() == api.render(model).as_dict()
    results = api.check(model, out, samples=2)
    assert results and all(r.passed for r in results), [r.name for r in results if not r.passed]


def test_the_casadi_graph_is_what_the_c_computes(tmp_path):
    """model.function(name) is the graph the C is printed from: both agree at a state."""
    model = api.load_model(PLANAR)
    api.build(model, tmp_path)
    library = Library(compile_shared(tmp_path / "planar2_elastic.c", "double", tmp_path / "lib.so"),
                      json.loads((tmp_path / "manifest.json").read_text()))
    args = [np.random.default_rng(0).uniform(-0.5, 0.5, 8)] + ([np.array(model.parameter_defaults)]
                                                              if model.parameter_defaults else [])
    alpha = model.function("alpha")
    assert isinstance(alpha, ca.Function) and alpha.n_in() == len(args)
    np.testing.assert_allclose(library.call("alpha", *args)[0], np.array(alpha(*args)).ravel(), rtol=1e-12,
                               atol=1e-12)


def test_the_api_docstrings_run(monkeypatch):
    """The examples in vsagen.api's docstrings, from the repository root (where their paths are)."""
    import doctest
    monkeypatch.chdir(ROOT)
    failures, tried = doctest.testmod(api, optionflags=doctest.ELLIPSIS)
    assert tried >= 5 and failures == 0


def test_import_vsagen_exports_the_api(tmp_path):
    import vsagen
    model = vsagen.load(PLANAR)
    assert isinstance(model, vsagen.Model) and model.name == "planar2_elastic" and "alpha" in model.functions
    assert model.manifest["model"] == "planar2_elastic" and model.parameters == {"m2": 1.5}
    out = model.build(tmp_path / "out")
    report = model.check(out, samples=2)
    assert isinstance(report, vsagen.Report) and report.passed and "all" not in str(report).splitlines()[0]
    (out / "planar2_elastic.h").write_text("/* stale */\n")
    assert not model.check(out, samples=2).passed
    with pytest.raises(KeyError, match="has no function 'nonexistent'"):
        model.function("nonexistent")
    with pytest.raises(vsagen.UserError):
        vsagen.load(tmp_path / "missing.yaml")
