"""sympy (a quarter of a second to import) is loaded by the first expression of a model file, not by
a model of plain numbers: `vsagen build` of the UR5 elastic never imports it. (The Panda elastic does: its
robust_fl law derives rho on the uncertain plant, whose factors are sympy symbols of the model's formulas.)"""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT

PROBE = """
import sys
from vsagen.cli import main
code = main(["build", sys.argv[1], "-o", sys.argv[2]])
print(code, "sympy" in sys.modules)
"""


def _build_in_a_fresh_process(model: str, out) -> tuple[str, str]:
    result = subprocess.run([sys.executable, "-c", PROBE, str(ROOT / "models" / model), str(out)],
                            capture_output=True, text=True, check=True, timeout=600)
    return tuple(result.stdout.split()[-2:])


def test_a_model_of_numbers_builds_without_sympy(tmp_path):
    assert _build_in_a_fresh_process("ur5_elastic.yaml", tmp_path / "ur5") == ("0", "False")


def test_a_model_with_expressions_loads_it(tmp_path):
    """planar2_vsa's link inertias are formulas of its parameters (m1*l1**2/12): parsed with sympy."""
    assert _build_in_a_fresh_process("planar2_vsa.yaml", tmp_path / "vsa") == ("0", "True")


def test_numbers_and_expressions_convert_alike():
    import casadi as ca
    import sympy
    from vsagen.spec.expressions import parse, to_casadi, value_at
    a = sympy.Symbol("a", real=True)
    assert to_casadi(0.25, {}) == 0.25 and isinstance(to_casadi(0.25, {}), float)
    assert value_at(0.25, {a: 2.0}) == 0.25
    assert value_at(parse("3*a + 1", {"a": a}), {a: 2.0}) == 7.0
    x = ca.SX.sym("x")
    assert float(ca.Function("f", [x], [to_casadi(parse("a*x", {"a": a, "x": sympy.Symbol("x", real=True)}),
                                                  {a: 2.0, sympy.Symbol("x", real=True): x})])(3.0)) == 6.0
