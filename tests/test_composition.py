"""Composed functions (issue 24): the sampled controller and the observer's step are printed as calls.

- The C of `controller` is two calls (the prediction's own body, then `controller_continuous`'s),
  that of `observer_step` a call of `observer_init`'s body and of its update: the law is in the
  file once (the Panda elastic's C: 58,167 -> 47,076 lines, gcc -O2 15 -> 10.6 s).
- Compiled alone (`<MODEL>_SELECT` with only the composed function), the callee's body comes
  along, and the flat call equals the CasADi Function (the composition inlined) at seeded samples.
- The ABI of a composed function reports its values between the calls as sz_w and computes them
  in w (NaN-filled by the loader: a slot read before written would show); a NULL output is skipped,
  a NULL w refused (status 1).
- The prediction's body stores each output when known (no branch, no output held to the end).
- `alpha` and `decoupling` are calls of `alpha_decoupling`'s body with the other's pointer NULL; an
  output's own operations, when many, are computed in its branch (skipped for a NULL pointer).
"""

from __future__ import annotations

import ctypes
import json
import re
import subprocess

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from oracles import assert_calls_equal_function, committed_library, compiled_alone
from vsagen.emit.codegen import render
from vsagen.emit.cprinter import print_body
from vsagen.families.model import Step, compose, make_function, make_functions
from vsagen.families.samples import arguments
from vsagen.spec.sampling import Sampler
from vsagen.verify.ccompile import compiler

MODEL = "planar2_elastic"


def _body(source: str, symbol: str) -> list[str]:
    """The statements of the C function `symbol` (its definition, not a prototype)."""
    match = re.search(rf"^static \w+ void {symbol}\([^)]*\) {{\n(.*?)^}}", source, re.M | re.S)
    assert match, symbol
    return [line.strip() for line in match.group(1).splitlines()]


def test_the_composed_functions_call_their_callees_bodies():
    model = built(ROOT / "models" / f"{MODEL}.yaml")
    files = render(model).as_dict()
    source = files[f"{MODEL}.c"]
    controller = _body(source, f"{MODEL}_controller_body")
    assert [line.split("(")[0] for line in controller] == [f"{MODEL}_controller_step0_body",
                                                            f"{MODEL}_controller_continuous_body"]
    step = _body(source, f"{MODEL}_observer_step_body")
    assert [line.split("(")[0] for line in step] == [f"{MODEL}_observer_init_body", f"{MODEL}_observer_step_step1_body"]
    # the continuous law is defined once, under a guard that the sampled controller also opens
    assert source.count(f"void {MODEL}_controller_continuous_body(") == 2  # the prototype and the definition
    assert f"defined({MODEL.upper()}_WITH_CONTROLLER_CONTINUOUS) || defined({MODEL.upper()}_WITH_CONTROLLER)" in source
    manifest = {f["name"]: f for f in json.loads(files["manifest.json"])["functions"]}
    assert manifest["controller"]["calls"] == [f"{MODEL}_controller_step0_body", f"{MODEL}_controller_continuous_body"]
    assert manifest["controller"]["sz_w"] == 8 + 5 * 2  # x_mid and the five shifted jets of two joints
    assert "calls" not in manifest["controller_continuous"] and manifest["controller_continuous"]["sz_w"] == 0


@pytest.mark.parametrize("selected", [("controller",), ("observer_step",)])
def test_a_composed_function_compiled_alone_equals_its_function(tmp_path, selected):
    model = built(ROOT / "models" / f"{MODEL}.yaml")
    files = render(model).as_dict()
    library = compiled_alone(tmp_path, files, MODEL, selected)
    manifest = json.loads(files["manifest.json"])
    for name in selected:
        assert library.work_sizes(name)[1] == next(f["sz_w"] for f in manifest["functions"] if f["name"] == name) > 0
        assert_calls_equal_function(library, model, name, 5, 1e-12)
    assert not hasattr(library.lib, f"{MODEL}_dynamics_flat")  # what was not selected is not compiled


def test_a_composed_abi_call_skips_a_null_output_and_refuses_a_null_w():
    model = built(ROOT / "models" / f"{MODEL}.yaml")
    library = committed_library(MODEL)
    info = library.functions["observer_step"]
    inputs = arguments(model, model.generated("observer_step"), Sampler(model.spec, 3, model.extra_state))
    args, outs = library._buffers(info, inputs)
    pointer = ctypes.POINTER(library.real)
    arg = (pointer * len(args))(*[a.ctypes.data_as(pointer) for a in args])
    res = (pointer * len(outs))(pointer(), outs[1].ctypes.data_as(pointer))  # p_hat_next not wanted
    w = library._work(library.work_sizes("observer_step")[1])
    entry = getattr(library.lib, info.symbol)
    assert entry(arg, res, None, w.ctypes.data_as(pointer), 0) == 0
    expected = library.call("observer_step", *inputs)[1]
    np.testing.assert_array_equal(outs[1], expected)
    assert entry(arg, res, None, None, 0) == 1  # w is needed (sz_w > 0): refused, not dereferenced


def test_compose_inlines_the_steps_and_a_given_output_body_stores_in_place():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y", 2)
    square = ca.Function("square", [x], [x * x, ca.sum1(x)])
    scale = ca.Function("scale", [x, y], [3 * x[0] * y])
    steps = [Step(square, ("x",), ("~sq", "~sum")), Step(scale, ("~sq", "x"), ("y",))]
    composed = compose("f", [("x", x)], steps, ["y"], "y = 3 x0^2 x")
    assert composed.steps == tuple(steps)
    assert np.allclose(np.array(composed.function(ca.DM([2.0, 5.0]))).ravel(), [24.0, 60.0])
    with pytest.raises(AssertionError, match="redefines"):
        compose("g", [("x", x)], [Step(square, ("x",), ("x", "~sum"))], ["x"], "")
    printed = print_body(square, "double", "casadi_real", outputs_given=True)
    assert not any(line.startswith("if (") for line in printed.lines)
    stored = [k for k, line in enumerate(printed.lines) if line.startswith("r0[")]
    assert stored and stored[0] < len(printed.lines) - 3  # the squares are stored before the sum is formed


def test_make_functions_reduces_their_union_once_and_prints_as_each_reduced_alone():
    """One cse over the outputs of several functions (`make_functions`): each Function then has the
    operations, the order and the C of its own cse (the graphs hold duplicates within and across)."""
    x, v = ca.SX.sym("x", 3), ca.SX.sym("v", 3)

    def terms():  # built afresh each time: equal values, distinct nodes
        return ca.vertcat(*[ca.sin(x[i]) * ca.cos(x[(i + 1) % 3]) + x[i] ** 2 for i in range(3)])
    definitions = [("a", [("x", x)], [("a", terms() + terms())], "a = 2 t(x)"),
                   ("b", [("x", x), ("v", v)], [("b", terms() * v), ("c", ca.dot(terms(), v))], "b = t(x) v",
                    [("outside_domain", v[0] + 1)])]
    together = make_functions(definitions)
    for made, alone, d in zip(together, [make_function(*d) for d in definitions], definitions):
        raw = ca.Function("raw", [s for _, s in d[1]], [ca.densify(e) for _, e in d[2]])
        assert made.function.n_instructions() == alone.function.n_instructions() < raw.n_instructions()
        assert print_body(made.function, "double", "real") == print_body(alone.function, "double", "real")
        assert (made.guard is None) == (alone.guard is None)
        assert made.guard is None or print_body(made.guard, "double", "real") == print_body(alone.guard, "double", "real")


def test_alpha_is_a_call_of_alpha_decoupling_that_skips_q():
    """alpha_decoupling(x) = (alpha(x), decoupling(x)) from one graph; `alpha`'s C calls its body with
    Q's pointer NULL (`decoupling`'s with alpha's), and the body computes what only Q needs inside Q's
    branch."""
    name = "panda_elastic"
    model = built(ROOT / "models" / f"{name}.yaml")
    fused, alpha, decoupling = (model.function(f) for f in ("alpha_decoupling", "alpha", "decoupling"))
    assert fused.n_instructions() < alpha.n_instructions() + decoupling.n_instructions() - 600  # 6,263 < 7,023
    assert model.generated("alpha").steps[0].callee == "alpha_decoupling"
    sampler = Sampler(model.spec, 11, model.extra_state)
    library = committed_library(name)
    for _ in range(3):
        (x,) = arguments(model, model.generated("alpha"), sampler)
        a, q = (np.array(v) for v in fused(x))
        np.testing.assert_allclose(a, np.array(alpha(x)), rtol=1e-14, atol=1e-14 * np.max(np.abs(a)))
        np.testing.assert_allclose(q, np.array(decoupling(x)), rtol=1e-14, atol=1e-14 * np.max(np.abs(q)))
        status, (c_alpha,) = library.call_flat("alpha", x)
        assert status == 0
        np.testing.assert_allclose(c_alpha.ravel(), a.ravel(), rtol=1e-12, atol=1e-12 * np.max(np.abs(a)))
    source = (ROOT / "generated" / name / f"{name}.c").read_text()
    assert _body(source, f"{name}_alpha_body") == [f"{name}_alpha_decoupling_body(x0, r0, 0);"]
    assert _body(source, f"{name}_decoupling_body") == [f"{name}_alpha_decoupling_body(x0, 0, r0);"]
    body = _body(source, f"{name}_alpha_decoupling_body")
    branch = body.index("if (r1) {")
    assert sum(line.startswith("w") for line in body[branch:]) > 250  # Q's own 289: skipped by `alpha`
    assert len(re.findall(rf"void {name}_alpha_decoupling_body\([^)]*\) {{", source)) == 1  # one definition


def test_an_output_with_many_own_operations_is_computed_in_its_branch(tmp_path):
    """print_body: operations only output 1 reads (≥ BRANCH_MIN_OPERATIONS) sit inside `if (r1)`; a call
    with r1 NULL still computes output 0, and with r1 set both equal the Function."""
    x = ca.SX.sym("x", 2)
    chain = x[1]
    for k in range(40):
        chain = ca.sin(chain) * x[0] + k
    function = ca.Function("two", [x], [x[0] * x[1] + 1, chain], ["x"], ["a", "b"])
    printed = print_body(function, "double", "casadi_real")
    branch = printed.lines.index("if (r1) {")
    assert sum(line.startswith("  w") for line in printed.lines[branch:]) >= 80
    assert not any(line.startswith("  w") for line in printed.lines[:printed.lines.index("if (r0) {")])
    declarations = "\n".join(printed.declarations)
    source = tmp_path / "two.c"
    source.write_text("#include <math.h>\ntypedef double casadi_real;\nvoid two(const casadi_real* x0, casadi_real* r0, "
                      f"casadi_real* r1) {{\n{declarations}\n" + "\n".join(printed.lines) + "\n}\n")
    library = tmp_path / "libtwo.so"
    subprocess.run([compiler(), "-O1", "-fPIC", "-shared", str(source), "-o", str(library), "-lm"], check=True)
    two = ctypes.CDLL(str(library)).two
    real = ctypes.POINTER(ctypes.c_double)
    xs, a, b = np.array([0.7, -0.3]), np.zeros(1), np.zeros(1)
    two(xs.ctypes.data_as(real), a.ctypes.data_as(real), None)
    assert a[0] == float(function(xs)[0])
    two(xs.ctypes.data_as(real), a.ctypes.data_as(real), b.ctypes.data_as(real))
    assert (a[0], b[0]) == (float(function(xs)[0]), float(function(xs)[1]))
