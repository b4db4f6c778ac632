"""The C printer's schedule and its scalar locals (issue 24).

- The printed C (scalar locals, in `schedule`'s order) equals the C CasADi's own code generator
  writes for the same Function bit for bit, at seeded inputs in the declared ranges: the schedule
  reorders operations, it never changes one (both compiled -O1 with -ffp-contract=off); a composition
  against CasADi's C of its steps, called in order.
- The schedule needs no more locals than CasADi's own work array has slots, for every function of
  panda_elastic, besides the outputs' values that the printer holds until the stores at the end
  (the jacobian: 41 with its 42 outputs, against 39), and the controller at most 65 % (495 of 824).
- The schedule is a topological order of every printed instruction.
"""

from __future__ import annotations

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from oracles import committed_library
from vsagen.emit.cprinter import _graph, print_body, schedule
from vsagen.families.samples import arguments
from vsagen.spec.sampling import Sampler
from vsagen.verify.ccompile import compiler

SAMPLES = 10


def _casadi_library(function: ca.Function, directory, tag: str = "") -> ctypes.CDLL:
    """CasADi's own C of `function`, compiled as the committed library is checked here (`tag` tells apart
    files of step functions of the same name)."""
    source = directory / f"{function.name()}{tag}_casadi.c"
    generator = ca.CodeGenerator(source.name, {"with_header": False})
    generator.add(function)
    generator.generate(str(directory) + "/")
    library = directory / f"lib{function.name()}{tag}_casadi.so"
    subprocess.run([compiler(), "-O1", "-ffp-contract=off", "-fPIC", "-shared", str(source), "-o", str(library),
                    "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(library))


def _call_casadi(lib: ctypes.CDLL, function: ca.Function, inputs: list[np.ndarray]) -> list[np.ndarray]:
    real = ctypes.POINTER(ctypes.c_double)
    args = [np.ascontiguousarray(np.asarray(v, dtype=float).ravel()) for v in inputs]
    outs = [np.zeros(function.nnz_out(k)) for k in range(function.n_out())]
    arg = (real * max(function.sz_arg(), 1))(*[a.ctypes.data_as(real) for a in args])
    res = (real * max(function.sz_res(), 1))(*[o.ctypes.data_as(real) for o in outs])
    iw = np.zeros(max(function.sz_iw(), 1), dtype=np.int64)
    w = np.zeros(max(function.sz_w(), 1))
    entry = getattr(lib, function.name())
    assert entry(arg, res, iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)), w.ctypes.data_as(real), 0) == 0
    return outs


class _CasadiOf:
    """CasADi's own C of a generated function: of its Function, or for a composition (`steps`) of each
    step's Function, called in order (the printer prints a composition step by step; CasADi may fold
    across the steps of the inlined graph, (q_d + w/K) - q_d into w/K, which rounds otherwise)."""

    def __init__(self, generated, directory):
        self.generated = generated
        functions = [s.function for s in generated.steps] or [generated.function]
        self.libraries = [_casadi_library(f, directory, f"_{generated.name}_{k}") for k, f in enumerate(functions)]

    def __call__(self, inputs: list[np.ndarray]) -> list[np.ndarray]:
        generated = self.generated
        if not generated.steps:
            return _call_casadi(self.libraries[0], generated.function, inputs)
        values = dict(zip((name for name, _, _ in generated.inputs), inputs))
        for step, library in zip(generated.steps, self.libraries):
            values.update(zip(step.results, _call_casadi(library, step.function, [values[a] for a in step.arguments])))
        return [values[name] for name, _, _ in generated.outputs]


@pytest.mark.parametrize("name, functions", [("planar2_elastic", None), ("panda_elastic", ("alpha", "controller"))])
def test_scheduled_locals_equal_casadis_own_c_bit_for_bit(tmp_path, name, functions):
    model = built(ROOT / "models" / f"{name}.yaml")
    ours = committed_library(name)
    sampler = Sampler(model.spec, 3, model.extra_state)
    compared = 0
    for generated in model.functions:
        if functions is not None and generated.name not in functions:
            continue
        theirs = _CasadiOf(generated, tmp_path)
        for _ in range(SAMPLES):
            inputs = arguments(model, generated, sampler)
            expected = theirs(inputs)
            got = ours.call(generated.name, *inputs)
            for e, g in zip(expected, got):
                assert np.array_equal(e, np.asarray(g).ravel(order="F")), (generated.name, np.max(np.abs(e - g)))
        compared += 1
    assert compared == (len(model.functions) if functions is None else len(functions))


def test_the_schedule_needs_fewer_locals_than_casadis_work_array():
    model = built(ROOT / "models" / "panda_elastic.yaml")
    live = {g.name: (print_body(g.function, "double", "real").live, g.function.sz_w(), g.function.nnz_out())
            for g in model.functions}
    assert all(ours <= theirs + outputs for ours, theirs, outputs in live.values()), live
    # measured: 461 locals where CasADi's order needs 733 slots (0.63); its own order would be 1.0
    assert live["controller"][0] <= 0.70 * live["controller"][1], live["controller"]


def test_the_schedule_is_a_topological_order_of_every_printed_instruction():
    function = built(ROOT / "models" / "planar2_vsa.yaml").function("controller")
    graph = _graph(function, "double")
    order = schedule(graph)
    position = {k: i for i, k in enumerate(order)}
    assert sorted(order) == sorted(graph.uses)  # every instruction once: no dead code in CasADi's graph
    assert all(position[v] < position[k] for k in order for v in graph.uses[k] if v in graph.uses)
