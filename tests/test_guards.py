"""Run-time guards of the generated C: the flat API refuses inputs outside the domain.

Each case gives a status (see the header's <MODEL>_ERR_* codes) and leaves the outputs as
they were (the harness fills them with 12345 before the call).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.emit.codegen import render
from vsagen.emit.writer import write_output
from vsagen.laws import build_model
from vsagen.families.model import GUARD_STATUSES
from vsagen.spec.sampling import Sampler
from vsagen.spec.schema import load_spec
from vsagen.verify.ccompile import Library, compile_shared

NONFINITE_INPUT, NONFINITE_OUTPUT = 1, 2


def _library(model, workdir) -> Library:
    write_output(render(model), workdir)
    name = model.spec.name
    shared = compile_shared(workdir / f"{name}.c", "double", workdir / f"lib{name}.so")
    return Library(shared, json.loads((workdir / "manifest.json").read_text()))


@pytest.fixture(scope="module")
def vsa(tmp_path_factory):
    """planar2_vsa_second_order with γ that vanishes at a deflection q − θ = 0.5."""
    source = (ROOT / "models" / "planar2_vsa_second_order.yaml").read_text()
    text = source.replace('gamma: ["wk**2*(1 - 0.2*sin(q1 - theta1)**2)", "wk**2*(1 - 0.2*sin(q2 - theta2)**2)"]',
                          'gamma: ["wk**2*(1 - 2*(q1 - theta1))", "wk**2*(1 - 2*(q2 - theta2))"]')
    assert text != source
    workdir = tmp_path_factory.mktemp("vsa")
    path = workdir / "vsa_guarded.yaml"
    path.write_text(text.replace("name: planar2_vsa_second_order", "name: vsa_guarded"))
    model = build_model(load_spec(path))
    return model, _library(model, workdir / "out")


def _untouched(outputs) -> bool:
    return all(np.all(o == 12345.0) for o in outputs)


def _x(sampler, n, k=None, deflection=None):
    x = sampler.state()
    if k is not None:
        x[4 * n:5 * n] = k
    if deflection is not None:
        x[2 * n:3 * n] = x[:n] - deflection
    return x


@pytest.mark.parametrize("function", ["linearizing_control", "controller", "controller_continuous"])
@pytest.mark.parametrize("k, deflection, status", [
    (0.0, None, "nonpositive_stiffness"), (-5.0, None, "nonpositive_stiffness"),
    (100.0, 0.5, "singular_decoupling"), (100.0, 0.5 + 1e-13, "singular_decoupling"),
])
def test_vsa_guards(vsa, function, k, deflection, status):
    model, library = vsa
    n = model.spec.n
    sampler = Sampler(model.spec, seed=41)
    generated = next(g for g in model.functions if g.name == function)
    args = [sampler.value(name, r * c) for name, r, c in generated.inputs]
    args[0] = _x(sampler, n, k=np.array([k, 150.0]), deflection=None if deflection is None else
                 np.array([deflection, 0.01]))
    code, outputs = library.call_flat(function, *args)
    assert code == GUARD_STATUSES[status], (function, k, deflection, code)
    assert _untouched(outputs)
    args[0] = _x(sampler, n, k=np.array([120.0, 150.0]), deflection=np.array([0.01, 0.02]))
    code, outputs = library.call_flat(function, *args)
    assert code == 0 and not _untouched(outputs)


def test_sampled_controller_guards_the_predicted_middle_too(vsa):
    """k = 1e-3 > 0 at the sample but k + (T/2) k̇ < 0 at the middle of the hold (T = 1 ms, k̇ = −10/s):
    controller_continuous evaluates, the sampled `controller` (which divides by k there) refuses."""
    model, library = vsa
    n = model.spec.n
    sampler = Sampler(model.spec, seed=45)
    generated = next(g for g in model.functions if g.name == "controller")
    args = [sampler.value(name, r * c) for name, r, c in generated.inputs]
    args[0] = _x(sampler, n, k=np.array([1e-3, 150.0]), deflection=np.array([0.01, 0.02]))
    args[0][5 * n:6 * n] = [-10.0, 0.0]
    assert library.call_flat("controller_continuous", *args)[0] == 0
    code, outputs = library.call_flat("controller", *args)
    assert code == GUARD_STATUSES["nonpositive_stiffness"] and _untouched(outputs)


@pytest.mark.parametrize("function", ["linearizing_control", "controller", "controller_continuous", "feedforward",
                                      "psi_inv", "psi",
                                      "alpha", "decoupling", "dynamics"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_nonfinite_in_each_input(vsa, function, bad):
    model, library = vsa
    sampler = Sampler(model.spec, seed=43)
    generated = next(g for g in model.functions if g.name == function)
    for k, (name, _, _) in enumerate(generated.inputs):
        args = [sampler.value(nm, r * c) for nm, r, c in generated.inputs]
        if name == "x":
            args[k] = _x(sampler, model.spec.n, k=np.array([120.0, 150.0]), deflection=np.array([0.01, 0.02]))
        args[k][-1] = bad
        code, outputs = library.call_flat(function, *args)
        assert code == NONFINITE_INPUT, (function, name, code)
        assert _untouched(outputs)


def test_feedforward_refuses_nonpositive_stiffness_reference(vsa):
    model, library = vsa
    sampler = Sampler(model.spec, seed=45)
    generated = next(g for g in model.functions if g.name == "feedforward")
    args = [sampler.value(name, r * c) for name, r, c in generated.inputs]
    names = [name for name, _, _ in generated.inputs]
    args[names.index("k_d")][1] = 0.0
    code, outputs = library.call_flat("feedforward", *args)
    assert code == GUARD_STATUSES["nonpositive_stiffness"] and _untouched(outputs)


@pytest.fixture(scope="module")
def exponential(tmp_path_factory):
    model = built(ROOT / "models" / "planar2_antagonistic_exponential.yaml")
    return model, _library(model, tmp_path_factory.mktemp("exp"))


def test_exponential_feedforward_outside_domain(exponential):
    """σ_d ≤ c |T_d| has no real (p_d, s_d): tanh(c φ) = −c w/σ would need |·| ≥ 1."""
    model, library = exponential
    n = model.spec.n
    q_jet = [np.array([0.2, 0.1]), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)]
    sigma_jet = [np.array([1.0, 1.0]), np.zeros(n), np.zeros(n)]  # gravity torque ~ 10 N m > σ/c = 0.5
    no_load = np.zeros(n)  # tau_ext_hat (the model compensates the load)
    code, outputs = library.call_flat("feedforward", *q_jet, *sigma_jet, no_load, np.array(model.parameter_defaults))
    assert code == GUARD_STATUSES["outside_domain"] and _untouched(outputs)
    sigma_jet[0] = np.array([120.0, 120.0])
    code, outputs = library.call_flat("feedforward", *q_jet, *sigma_jet, no_load, np.array(model.parameter_defaults))
    assert code == 0


def test_exponential_cosh_overflow_is_a_status(exponential):
    """A huge deflection c (q − p) overflows cosh/sinh: non-finite result, status, no garbage."""
    model, library = exponential
    n = model.spec.n
    x = np.concatenate([np.array([0.1, 0.2]), np.zeros(n), np.array([-400.0, 0.2]), np.zeros(n),
                        np.array([2.0, 2.0]), np.zeros(n)])
    code, outputs = library.call_flat("psi", x, np.array(model.parameter_defaults))
    assert code == NONFINITE_OUTPUT and _untouched(outputs)
    code, outputs = library.call_flat("controller", x, *[np.zeros(n)] * 5, np.array([100.0, 100.0]),
                                      np.zeros(n), np.zeros(n), np.zeros(n), np.array(model.parameter_defaults))
    assert code != 0 and _untouched(outputs)


def test_cubic_singular_point_is_refused(tmp_path):
    """Cubic f(s) = a1 s² + a2 s + a3 has f'(s) = 0 at s = −a2/(2 a1) = −1: Q is singular there."""
    model = built(ROOT / "models" / "planar2_antagonistic_cubic.yaml")
    library = _library(model, tmp_path)
    n = model.spec.n
    x = np.concatenate([np.array([0.1, 0.2]), np.zeros(n), np.array([0.05, 0.2]), np.zeros(n),
                        np.array([-1.0, 1.0]), np.zeros(n)])
    code, outputs = library.call_flat("linearizing_control", x, np.zeros(2 * n), np.array(model.parameter_defaults))
    assert code == GUARD_STATUSES["singular_decoupling"] and _untouched(outputs)


def test_custom_newton_not_converging_is_refused(tmp_path):
    source = (ROOT / "models" / "planar2_antagonistic_quadratic.yaml").read_text()
    custom = source.replace("  transmission: quadratic        # f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2\n"
                            "  preset_parameters: {a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}\n",
                            "  transmission: custom\n  f: 20*s + 10\n  g: phi + phi**3\n  h: s**2\n"
                            "  newton: {iterations: 1, tolerance: 1e-14}\n")
    path = tmp_path / "custom.yaml"
    path.write_text(custom.replace("name: planar2_antagonistic_quadratic", "name: newton_once"))
    model = build_model(load_spec(path))
    library = _library(model, tmp_path / "out")
    n = model.spec.n
    q_jet = [np.array([0.2, 0.1]), np.zeros(n), np.array([3.0, -2.0]), np.zeros(n), np.zeros(n)]
    sigma_jet = [np.array([30.0, 35.0]), np.zeros(n), np.zeros(n)]
    code, outputs = library.call_flat("feedforward", *q_jet, *sigma_jet, np.array(model.parameter_defaults))
    assert code == GUARD_STATUSES["not_converged"] and _untouched(outputs)
