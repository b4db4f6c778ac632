"""Float tolerances from Monte-Carlo arithmetic: tight where the computation is well conditioned,
loose (and said so) where it is not, and a float build that computes wrongly still fails."""

from __future__ import annotations

import textwrap

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT
from vsagen.emit.codegen import render
from vsagen.emit.writer import write_output
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.verify import check as check_stage
from vsagen.verify.ccompile import Library
from vsagen.verify.check import run_checks
from vsagen.verify.rounding import FLOAT_EPSILON, FLOAT_FLOOR, RoundingModel


def _spread(expression, x, value):
    f = ca.Function("f", [x], [expression])
    exact = [np.array(f(value)).ravel()]
    return RoundingModel(f).spread([value], exact, FLOAT_EPSILON, np.random.default_rng(0), draws=8)


def test_spread_of_one_rounded_product_is_within_one_epsilon():
    x = ca.SX.sym("x", 2)
    spread = _spread(x[0] * x[1], x, np.array([3.0, 7.0]))
    assert 0 < spread <= FLOAT_EPSILON  # |x y (1 + δ) − x y| / |x y| = |δ| ≤ ε


def test_exact_operations_are_not_perturbed():
    x = ca.SX.sym("x", 1)
    assert _spread(ca.fabs(-x), x, np.array([2.5])) == 0.0


def test_cancellation_has_a_large_spread():
    x = ca.SX.sym("x", 1)
    assert _spread(1e5 * (ca.cos(x) - ca.cos(x + 1e-5)), x, np.array([0.7])) > 1e-3


def _model(tmp_path, text: str):
    path = tmp_path / "model.yaml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    model = build_model(load_spec(path))
    write_output(render(model), tmp_path / "out")
    return path, model


def _chain(n: int) -> str:
    lines = [f"name: chain{n}", "family: elastic", "gravity: [0, -9.81, 0]", "links:"]
    for i in range(n):
        origin = ", origin: {xyz: [0.3, 0, 0]}" if i else ""
        lines += [f"  - name: l{i + 1}", f"    parent: {'base' if i == 0 else f'l{i}'}",
                  f"    joint: {{name: j{i + 1}, type: revolute, axis: [0, 0, 1]{origin}}}",
                  "    mass: 1.0", "    com: [0.15, 0, 0]", "    inertia: {ixx: 0.001, iyy: 0.01, izz: 0.01}"]
    lines += ["elastic:", "  stiffness: 500", "  motor_inertia: 0.1", "control:",
              "  tracking: {poles: [-20, -20, -20, -20]}"]
    return "\n".join(lines) + "\n"


def test_a_long_chain_double_model_passes_because_of_its_float_variant_no_longer(tmp_path):
    """16 joints: the float build errs by more than the former fixed 1e-4 in some function, and
    within the rounding spread of each; every check passes."""
    path, model = _model(tmp_path, _chain(16))
    results = run_checks(model, tmp_path / "out", str(path), samples=3)
    assert all(r.passed for r in results), [(r.name, r.error, r.tolerance) for r in results if not r.passed]
    floats = [r for r in results if r.name.startswith("C float") and r.error is not None]
    assert max(r.error for r in floats) > 1e-4


ILL = """
    name: ill
    family: rigid
    precision: {precision}
    parameters: {{I: 0.031, MgL: 0.8}}
    explicit:
      mass_matrix: [["I"]]
      bias: ["MgL*sin(q1) + 1e5*(cos(q1) - cos(q1 + 1e-5))"]
    control:
      computed_torque: {{omega_n: 20, zeta: 1}}
    """


@pytest.mark.parametrize("precision", ["float", "double"])
def test_an_ill_conditioned_function_is_reported_with_the_reason(tmp_path, precision):
    """A finite difference written into the model: float rounding moves `bias` by percent. A float
    model fails with the reason; a double model passes (its float variant is not what it ships)."""
    path, model = _model(tmp_path, ILL.format(precision=precision))
    row = next(r for r in run_checks(model, tmp_path / "out", str(path), samples=3)
               if r.name.startswith("C float bias"))
    assert "ill-conditioned in single precision" in row.detail
    assert row.passed == (precision == "double")


def test_a_float_build_that_computes_wrongly_fails(tmp_path, monkeypatch):
    path = ROOT / "models" / "planar2_rigid.yaml"
    model = build_model(load_spec(path))
    write_output(render(model), tmp_path / "out")
    call = Library.call

    def off_by_a_thousandth(self, name, *inputs):
        values = call(self, name, *inputs)
        return [v * (1 + 1e-3) for v in values] if self.dtype == np.float32 else values
    monkeypatch.setattr(Library, "call", off_by_a_thousandth)
    rows = [r for r in run_checks(model, tmp_path / "out", str(path), samples=3) if r.name.startswith("C float")
            and "= CasADi graph" in r.name]
    assert rows and not any(r.passed for r in rows if r.error > 0)
    assert all(r.tolerance < 1e-4 for r in rows), [(r.name, r.tolerance) for r in rows]
    assert FLOAT_FLOOR < 1e-5 and check_stage.DOUBLE_TOLERANCE == 1e-12
