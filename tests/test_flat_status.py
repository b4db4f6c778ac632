"""What firmware sees: the flat API's statuses at in-domain inputs, and Newton at each precision.

A custom antagonistic transmission is inverted by a fixed-iteration Newton solve whose
convergence the flat API reports (status 7). Its tolerance is relative to the build's precision
(256 machine epsilons by default), so a float build converges where a double tolerance of 1e-9
never could; `vsagen check` calls the flat API at in-domain samples and fails on any status.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT
from vsagen.emit.codegen import render
from vsagen.emit.writer import write_output
from vsagen.laws import build_model
from vsagen.families.samples import arguments
from vsagen.spec.actuators import NEWTON_EPSILONS, newton_tolerance
from vsagen.spec.sampling import Sampler
from vsagen.spec.schema import load_spec
from vsagen.verify.ccompile import Library, compile_shared
from vsagen.verify.check import run_checks

EXPONENTIAL = (ROOT / "models" / "planar2_antagonistic_exponential.yaml").read_text(encoding="utf-8")
PRESET = ("  transmission: exponential      # f = exp(a s), g = b sinh(c (q - p)), h = d (cosh(c (q - p)) exp(a s) - 1)\n"
          "  preset_parameters: {a: 1.0, b: 5.0, c: 2.0, d: 0.1}\n")
CUSTOM = "  transmission: custom\n  f: exp(s)\n  g: 5*sinh(2*phi)\n  h: 0.1*(cosh(2*phi)*exp(s) - 1)\n"
CALLS = 2000


def custom_model(tmp_path, newton: str = ""):
    assert EXPONENTIAL.count(PRESET) == 1
    text = EXPONENTIAL.replace(PRESET, CUSTOM + newton).replace("name: planar2_antagonistic_exponential",
                                                                 "name: custom_exp")
    path = tmp_path / "custom_exp.yaml"
    path.write_text(text, encoding="utf-8")
    return path, build_model(load_spec(path))


def _library(model, precision: str, directory) -> Library:
    directory.mkdir()
    for name, text in render(model, precision).files:
        (directory / name).write_text(text, encoding="utf-8")
    return Library(compile_shared(directory / "custom_exp.c", precision, directory / "lib.so"),
                   json.loads((directory / "manifest.json").read_text()))


@pytest.mark.parametrize("precision", ["float", "double"])
def test_newton_converges_at_every_valid_input(tmp_path, precision):
    """2,000 random in-domain calls of psi_inv_flat and feedforward_flat all return 0."""
    _, model = custom_model(tmp_path)
    library = _library(model, precision, tmp_path / precision)
    sampler = Sampler(model.spec, seed=11)
    for name in ("psi_inv", "feedforward"):
        generated = next(g for g in model.functions if g.name == name)
        statuses = [library.call_flat(name, *arguments(model, generated, sampler, library.dtype))[0]
                    for _ in range(CALLS)]
        assert statuses == [0] * CALLS, {s: statuses.count(s) for s in set(statuses)}


def test_newton_tolerance_follows_the_precision(tmp_path):
    _, model = custom_model(tmp_path)
    antagonistic = model.spec.antagonistic
    assert newton_tolerance(antagonistic, "float") == pytest.approx(NEWTON_EPSILONS * np.finfo(np.float32).eps)
    assert newton_tolerance(antagonistic, "double") == pytest.approx(NEWTON_EPSILONS * np.finfo(np.float64).eps)
    _, declared = custom_model(tmp_path, "  newton: {tolerance: 1.0e-9}\n")
    assert newton_tolerance(declared.spec.antagonistic, "double") == 1e-9
    assert newton_tolerance(declared.spec.antagonistic, "float") > 1e-9  # never below the float resolution


def test_check_fails_when_the_flat_api_refuses_valid_inputs(tmp_path):
    """Two Newton iterations do not converge: the CasADi graph and the C agree, but firmware would get
    status 7 — the flat-status row of `vsagen check` says so, with the rate and an input."""
    path, model = custom_model(tmp_path, "  newton: {iterations: 2}\n")
    write_output(render(model), tmp_path / "out")
    results = {r.name: r for r in run_checks(model, tmp_path / "out", str(path), samples=5)}
    row = results["C flat API returns 0 at in-domain samples"]
    assert not row.passed
    assert "psi_inv_flat returned 7 in 5 of 5 calls, e.g. at z = [" in row.detail, row.detail
    assert results["C psi_inv = CasADi graph"].passed


def test_check_passes_the_flat_api_of_the_converging_model(tmp_path):
    path, model = custom_model(tmp_path)
    write_output(render(model), tmp_path / "out")
    results = {r.name: r for r in run_checks(model, tmp_path / "out", str(path), samples=5)}
    assert results["C flat API returns 0 at in-domain samples"].passed
    assert results["C float flat API returns 0 at in-domain samples"].passed
