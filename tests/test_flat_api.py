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

from conftest import MODELS, ROOT
from oracles import committed_libraries, committed_library
from vsagen.model import GUARD_STATUSES, STIFFNESS_MIN
from vsagen.sampling import Sampler
from vsagen.spec import load_spec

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
    spec = load_spec(ROOT / "models" / f"{name}.yaml")
    sampler = Sampler(spec, seed)
    info = committed_library(name).functions[function]
    return spec, [sampler.value(n, r * c) for n, r, c in info.inputs]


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


# ---- near-singular stiffness --------------------------------------------------------------------

TINY = (1e-300, 2.2250738585072014e-308, 1e-310, 5e-324, 1e-12, STIFFNESS_MIN, 0.0, -0.0)


def _stiffness_slots(family: str, n: int, function: str, inputs) -> list[tuple[int, slice]]:
    """(input index, slice) of every stiffness value an input carries: vsa k in x and z, k_d;
    antagonistic σ in z and sigma_d."""
    names = [input_name for input_name, _, _ in inputs]
    slots = []
    if family == "vsa":
        for block in ("x", "z"):
            if block in names:
                slots.append((names.index(block), slice(4 * n, 5 * n)))
        if "k_d" in names:
            slots.append((names.index("k_d"), slice(0, n)))
        if function == "extension_step":  # k is integrated there, never divided by
            slots = []
    elif family == "antagonistic":
        if "z" in names:
            slots.append((names.index("z"), slice(-2 * n, -n)))
        if "sigma_d" in names:
            slots.append((names.index("sigma_d"), slice(0, n)))
    return slots


STIFFNESS_CASES = [(name, f["name"]) for name in NAMES for f in _manifest(name)["functions"]
                   if _manifest(name)["family"] in ("vsa", "antagonistic")]


@pytest.mark.parametrize("name, function", STIFFNESS_CASES, ids=[f"{m}-{f}" for m, f in STIFFNESS_CASES])
def test_stiffness_to_zero_gives_a_status(libraries, name, function):
    library = libraries[name]
    manifest = _manifest(name)
    spec, nominal = _nominal(name, function, seed=9)
    guarded = function in ("psi_inv", "linearizing_control", "feedforward", "controller")
    slots = _stiffness_slots(manifest["family"], manifest["n"], function, library.functions[function].inputs)
    # in x of dynamics, psi, alpha, decoupling (vsa) a vanishing spring is a valid state
    divides = guarded and not (manifest["family"] == "antagonistic" and function in ("linearizing_control",
                                                                                     "controller"))
    for k, where in slots:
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
            assert code in (0, NONFINITE_OUTPUT)
            assert (code == 0 and all(np.all(np.isfinite(o)) for o in outputs)) or _untouched(outputs)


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
