"""The state terms of the control laws printed once (issue 24, compile time; `vsagen.emit.sharing`).

- A law's cut: the values of x (and p) alone that an operation on another input reads. state_terms
  then the tail equals the law (a small Function by hand and, compiled, the laws of a model).
- planar2_elastic_complete (laws of 3,067-3,265 operations): linearizing_control, the continuous and
  the sampled controller are calls of one state_terms body and their tails, each at most SLACK more
  operations than its own body; the sampled controller's second state_terms call reuses the place in
  w of the first one's terms. Compiled with only one law selected, the shared bodies come along.
- planar2_elastic (laws of 350-470 operations: the cut costs 10-12 % there) is left as it was, and
  so are laws without a value of x and p alone to share.
"""

from __future__ import annotations

import json
import re

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from oracles import assert_calls_equal_function, compiled_alone
from vsagen.emit.codegen import render
from vsagen.emit.sharing import SLACK, STATE_TERMS, cut, share_state_terms, tail
from vsagen.families.model import GeneratedFunction

MODEL = "planar2_elastic_complete"


def test_state_terms_then_the_tail_is_the_law():
    x, v = ca.SX.sym("x", 2), ca.SX.sym("v", 2)
    heavy = ca.sin(x[0]) * ca.cos(x[1])  # x only, read by an operation on v: in the cut
    inner = ca.exp(x[1]) + heavy * heavy  # x only, read by x-only operations and the output
    law = ca.Function("law", [x, v], [ca.vertcat(heavy * v[0] + inner, v[1] - x[0], x[1])], ["x", "v"], ["u"])
    split = cut(law)
    assert len(split.nodes) == 2  # heavy and inner: not sin, cos or exp, not the inputs themselves
    terms = ca.Function("terms", [x], [ca.vertcat(*split.nodes)])
    rest = tail(split, {0: 0, 1: 1}, 2, "law_tail")
    assert not any(rest.instruction_id(k) in (ca.OP_SIN, ca.OP_COS, ca.OP_EXP) for k in range(rest.n_instructions()))
    rng = np.random.default_rng(0)
    for _ in range(5):
        xv, vv = rng.normal(size=2), rng.normal(size=2)
        np.testing.assert_allclose(np.array(rest(terms(xv), xv, vv)), np.array(law(xv, vv)), rtol=1e-15, atol=0)


def _body(source: str, symbol: str) -> list[str]:
    match = re.search(rf"^static \w+ void {symbol}\([^)]*\) {{\n(.*?)^}}", source, re.M | re.S)
    assert match, symbol
    return [line.strip().split("(")[0] for line in match.group(1).splitlines()]


def test_the_laws_of_a_large_model_call_one_state_terms_body():
    model = built(ROOT / "models" / f"{MODEL}.yaml")
    functions, shared = share_state_terms(model.functions)
    bodies = {b.name: b for b in shared}
    terms = bodies[STATE_TERMS].function
    for g in functions:
        if any(s.callee == STATE_TERMS for s in g.steps):
            own = model.function(g.name) if g.name != "controller" else model.generated("controller").steps[0].function
            tails = [s.function for s in g.steps if s.callee != STATE_TERMS]
            assert terms.n_instructions() + tails[0].n_instructions() <= (1 + SLACK) * own.n_instructions()
    source = render(model).as_dict()[f"{MODEL}.c"]
    prefix = f"{MODEL}_"
    assert _body(source, f"{prefix}controller_body") == [
        f"{prefix}state_terms_body", f"{prefix}controller_step0_tail_body", f"{prefix}state_terms_body",
        f"{prefix}controller_continuous_tail_body"]
    assert _body(source, f"{prefix}linearizing_control_body") == [f"{prefix}state_terms_body",
                                                                  f"{prefix}linearizing_control_tail_body"]
    assert source.count(f"void {prefix}state_terms_body(") == 1  # defined once, before every caller
    manifest = {f["name"]: f for f in json.loads(render(model).as_dict()["manifest.json"])["functions"]}
    k = terms.nnz_out(0)
    prediction = model.generated("controller").steps[0].function
    assert manifest["controller"]["sz_w"] == k + sum(prediction.nnz_out(o) for o in range(prediction.n_out()))
    assert manifest["linearizing_control"]["sz_w"] == k


def test_laws_without_state_terms_are_left_as_they_are():
    x, v = ca.SX.sym("x", 2), ca.SX.sym("v", 2)
    laws = tuple(GeneratedFunction(name, ca.Function(name, [x, v], [x + 2 * v], ["x", "v"], ["u"]), "u = x + 2 v")
                 for name in ("linearizing_control", "controller"))
    assert share_state_terms(laws) == (laws, ())


def test_small_laws_are_left_as_they_are():
    model = built(ROOT / "models" / "planar2_elastic.yaml")
    functions, shared = share_state_terms(model.functions)
    assert shared == () and functions == model.functions


@pytest.mark.parametrize("selected", ["linearizing_control", "controller"])
def test_a_law_compiled_alone_with_its_shared_bodies_equals_its_function(tmp_path, selected):
    model = built(ROOT / "models" / f"{MODEL}.yaml")
    library = compiled_alone(tmp_path, render(model).as_dict(), MODEL, (selected,))
    assert_calls_equal_function(library, model, selected, 7, 1e-11)
    assert not hasattr(library.lib, f"{MODEL}_alpha_flat")
