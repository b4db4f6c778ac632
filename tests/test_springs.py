"""Nonlinear elastic springs (`elastic.spring`, `families.spring`; issue 20).

planar2_elastic_cubic has τ_s(φ) = k1 φ + k3 φ³ per joint. With k3 → 0 every function converges to
planar2_elastic's (the linear springs k1): the difference falls with k3, and at k3 = 0 the Newton
inverse gives the linear one to rounding. The spring's domain: a torque at zero deflection, a slope
that is not positive over the deflection range, and both or neither of stiffness and spring are
refused with the field; a Newton inverse that has not converged is the flat API's status 7.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.families.model import GUARD_STATUSES
from vsagen.families.samples import arguments, evaluate
from vsagen.spec.sampling import Sampler
from vsagen.spec.schema import load_spec
from vsagen.tools.simulate.controller import compile_library

CUBIC = ROOT / "models" / "planar2_elastic_cubic.yaml"


def _cubic(tmp_path, scale: float, name: str = "cubic"):
    source = CUBIC.read_text().replace("  k3_1: 2.0e5 ", f"  k3_1: {2.0e5 * scale:g} ").replace(
        "  k3_2: 1.2e5", f"  k3_2: {1.2e5 * scale:g}").replace("name: planar2_elastic_cubic", f"name: {name}")
    path = tmp_path / f"{name}.yaml"
    path.write_text(source)
    return build_model(load_spec(path))


def _largest_difference(linear, cubic) -> float:
    """max over the functions and 5 seeded argument sets of |f_cubic − f_linear| / max(1, |f_linear|)."""
    sampler = Sampler(linear.spec, seed=7)
    worst = 0.0
    # the cubic spring's feedforward inverts τ_s: its τ_d is not affine in m2, and has no regressor
    laws = {law.function for law in linear.laws}  # planar2_elastic's control.laws, which the cubic model leaves out
    missing = {g.name for g in linear.functions if not cubic.has(g.name)} | laws
    assert missing - laws <= {"feedforward_regressor"}, missing
    for generated in linear.functions:
        if generated.name in missing:
            continue
        for _ in range(5):
            args = arguments(linear, generated, sampler)
            for a, b in zip(evaluate(generated.function, args), evaluate(cubic.function(generated.name), args)):
                worst = max(worst, float(np.max(np.abs(b - a), initial=0.0)) / max(1.0, float(np.max(np.abs(a), initial=0))))
    return worst


def test_the_cubic_spring_converges_to_the_linear_one(tmp_path):
    linear = built(ROOT / "models" / "planar2_elastic.yaml")
    differences = [_largest_difference(linear, _cubic(tmp_path, scale, f"cubic{i}"))
                   for i, scale in enumerate((1.0, 1e-2, 1e-4))]
    assert differences[0] > 1e-3, differences  # the cubic term matters at the declared scale
    assert differences[1] < differences[0] / 30 and differences[2] < differences[1] / 30, differences
    assert _largest_difference(linear, _cubic(tmp_path, 0.0, "cubic_zero")) <= 1e-12


@pytest.mark.parametrize("old, new, message", [
    ("500*phi + k3_2*phi**3", "500*phi + k3_2*phi**3 + 0.1", "joint 2: the spring torque at zero deflection is 0.1"),
    ("800*phi + k3_1*phi**3", "800*phi - 2.0e6*phi**3", "joint 1: the spring torque is not strictly increasing"),
    ("  spring: [", "  stiffness: [800.0, 500.0]\n  spring: [", "either as a constant 'stiffness' or as a torque"),
    ("800*phi + k3_1*phi**3", "800*phi + q1*phi**3", "q1"),
    ("  motor_inertia: [0.05, 0.03]    # kg m^2, reflected through the gear\n",
     "  rotors: {mass: 0.4, spin_inertia: 1.0e-4, transverse_inertia: 5.0e-5, gear_ratio: 10}\n  coupling: complete\n",
     "not supported with the complete model"),
])
def test_bad_springs_are_refused(tmp_path, capsys, old, new, message):
    source = CUBIC.read_text()
    assert old in source
    path = tmp_path / "bad.yaml"
    path.write_text(source.replace(old, new, 1))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.yaml:" in err and "elastic" in err and not (tmp_path / "out").exists(), err


def test_a_spring_on_a_mixed_arm_is_refused(tmp_path, capsys):
    source = (ROOT / "models" / "planar3_mixed.yaml").read_text()
    start = source.index("  stiffness:", source.index("\nelastic:"))
    end = source.index("\n", start)
    path = tmp_path / "mixed.yaml"
    path.write_text(source[:start] + "  spring: 800*phi + 1.0e5*phi**3" + source[end:])
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "not supported on mixed arms yet" in capsys.readouterr().err


def test_a_newton_inverse_that_has_not_converged_is_a_status(tmp_path):
    """ψ⁻¹ at a link torque of 1e6 N m: 12 Newton steps from φ₀ = w/k1 = 1250 rad shrink it by about
    2/3 each (the cubic dominates) and stop near 10 rad, far from the root (1.7 rad): status 7."""
    model = built(CUBIC)
    library = compile_library(render(model), tmp_path)
    z = np.zeros(8)
    z[4:6] = [1e6 / 0.6, 0.0]  # q̈ of link 1 large enough that M q̈ + N is about 1e6 N m
    code, _ = library.call_flat("psi_inv", z, np.array(model.parameter_defaults))
    assert code == GUARD_STATUSES["not_converged"]
    z[4:6] = [5.0, -3.0]  # an ordinary acceleration: converged
    code, outputs = library.call_flat("psi_inv", z, np.array(model.parameter_defaults))
    assert code == 0 and np.all(np.isfinite(outputs[0]))
