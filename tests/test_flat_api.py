"""The flat API of every shipped model, through the libraries compiled from the committed C.

- Every function rejects NaN, +Inf and −Inf in each element of each input with status 1 and
  leaves its outputs untouched (`Library.call_flat` prefills them with 12345).
- Near-singular stiffness (vsa k, antagonistic σ → 0⁺: 1e-300, the smallest normal, subnormals,
  zero) gives a domain status, never status 0 with garbage; just above the threshold
  (STIFFNESS_MIN) the result is status 0 with finite outputs, or a status.

Each library is compiled once per session (tests/oracles.py, -O0 for the Panda files).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import MODELS, ROOT, built
from oracles import committed_libraries
from vsagen.families.model import GUARD_STATUSES, STIFFNESS_MIN
from vsagen.families.samples import arguments
from vsagen.spec.sampling import Sampler

NONFINITE_INPUT, NONFINITE_OUTPUT = 1, 2
BAD = (np.nan, np.inf, -np.inf)
NAMES = [p.stem for p in MODELS]


def _manifest(name: str) -> dict:
    return json.loads((ROOT / "generated" / name / "manifest.json").read_text())


CASES = [(name, f["name"]) for name in NAMES for f in _manifest(name)["functions"]]


@pytest.fixture(scope="module")
def libraries():
    return committed_libraries(NAMES)


def _untouched(outputs) -> bool:
    return all(np.all(o == 12345.0) for o in outputs)


def _nominal(name: str, function: str, seed: int = 5):
    """In-domain inputs of `function` (vsagen's own sampler of `check`: z = Psi(x), reference jets and
    q_guess consistent with a sampled state for declared outputs)."""
    model = built(ROOT / "models" / f"{name}.yaml")
    generated = next(g for g in model.functions if g.name == function)
    values = arguments(model, generated, Sampler(model.spec, seed, model.extra_state))
    return model.spec, [np.asarray(v, dtype=float) for v in values]


@pytest.mark.parametrize("name, function", CASES, ids=[f"{m}-{f}" for m, f in CASES])
def test_nonfinite_in_every_element_is_refused(libraries, name, function):
    library = libraries[name]
    _, nominal = _nominal(name, function)
    code, outputs = library.call_flat(function, *nominal)
    assert code == 0 and not _untouched(outputs), f"nominal call: status {code}"
    assert all(np.all(np.isfinite(o)) for o in outputs)
    for k, (input_name, _, _) in enumerate(library.functions[function].inputs):
        for i in range(nominal[k].size):
            for bad in BAD:
                args = [a.copy() for a in nominal]
                args[k].reshape(-1, order="F")[i] = bad
                code, outputs = library.call_flat(function, *args)
                assert code == NONFINITE_INPUT, (input_name, i, bad, code)
                assert _untouched(outputs), (input_name, i, bad)


NULL_ARGUMENT = 3


@pytest.mark.parametrize("name, function", CASES, ids=[f"{m}-{f}" for m, f in CASES])
def test_a_null_pointer_anywhere_is_refused(libraries, name, function):
    """Every input, output and the work pointer passed as NULL: status 3, nothing written (no SEGV)."""
    library = libraries[name]
    _, nominal = _nominal(name, function)
    info = library.functions[function]
    for position in range(len(info.inputs) + len(info.outputs) + 1):
        code, outputs = library.call_flat(function, *nominal, null=position)
        assert code == NULL_ARGUMENT, (position, code)
        assert _untouched(outputs), position


# ---- near-singular stiffness --------------------------------------------------------------------

TINY = (1e-300, 2.2250738585072014e-308, 1e-310, 5e-324, 1e-12, STIFFNESS_MIN, 0.0, -0.0)


# (family, input name) -> where the stiffness sits in it, and the functions that divide by it there
STIFFNESS_INPUTS = {
    ("vsa", "x"): (lambda n: slice(4 * n, 5 * n), ("linearizing_control", "controller")),
    ("vsa", "z"): (lambda n: slice(4 * n, 5 * n), ("psi_inv",)),
    ("vsa", "k_d"): (lambda n: slice(0, n), ("feedforward",)),
    ("antagonistic", "z"): (lambda n: slice(-2 * n, -n), ("psi_inv",)),
    ("antagonistic", "sigma_d"): (lambda n: slice(0, n), ("feedforward",)),
}


def _stiffness_slots(family: str, n: int, function: str, inputs) -> list[tuple[int, slice, bool]]:
    """(input index, slice, divided by) of every stiffness an input carries (vsa k, antagonistic σ).
    Where it is not divided by (vsa dynamics, psi, alpha; a reference σ_d in the controller), a
    vanishing stiffness is a valid value and status 0 is right (the compensator only integrates k)."""
    slots = []
    for index, (input_name, _, _) in enumerate(inputs):
        entry = STIFFNESS_INPUTS.get((family, input_name))
        if entry:
            slots.append((index, entry[0](n), function in entry[1]))
    return slots


STIFFNESS_CASES = [(name, f["name"]) for name in NAMES for f in _manifest(name)["functions"]
                   if _manifest(name)["family"] in ("vsa", "antagonistic")]


@pytest.mark.parametrize("name, function", STIFFNESS_CASES, ids=[f"{m}-{f}" for m, f in STIFFNESS_CASES])
def test_stiffness_to_zero_gives_a_status(libraries, name, function):
    library = libraries[name]
    manifest = _manifest(name)
    _, nominal = _nominal(name, function, seed=9)
    slots = _stiffness_slots(manifest["family"], manifest["n"], function, library.functions[function].inputs)
    for k, where, divides in slots:
        for joint in range(manifest["n"]):
            for value in TINY:
                args = [a.copy() for a in nominal]
                args[k][where][joint] = value
                code, outputs = library.call_flat(function, *args)
                if code != 0:
                    assert code in (NONFINITE_OUTPUT, *GUARD_STATUSES.values()), code
                    assert _untouched(outputs)
                    continue
                assert not divides, (function, k, joint, value, "status 0 for a vanishing stiffness")
                assert all(np.all(np.isfinite(o)) for o in outputs)
            # just above the threshold: computed (finite) or refused, never garbage
            args = [a.copy() for a in nominal]
            args[k][where][joint] = 1e-6
            code, outputs = library.call_flat(function, *args)
            if code == 0:
                assert all(np.all(np.isfinite(o)) for o in outputs)
            else:
                assert code in (NONFINITE_OUTPUT, *GUARD_STATUSES.values()) and _untouched(outputs)


def test_vsa_stiffness_threshold_is_the_documented_status(libraries):
    """k ≤ STIFFNESS_MIN is status 4 (non-positive stiffness), k slightly above it is evaluated."""
    library = libraries["planar2_vsa_second_order"]
    _, args = _nominal("planar2_vsa_second_order", "controller", seed=9)
    for value, expected in ((1e-300, 4), (5e-324, 4), (STIFFNESS_MIN, 4), (0.0, 4), (-1.0, 4), (50.0, 0)):
        x = args[0].copy()
        x[8:10] = value
        code, outputs = library.call_flat("controller", x, *args[1:])
        assert code == expected, (value, code)
        assert (code == 0) != _untouched(outputs)
