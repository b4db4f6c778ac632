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


# (family, input name) -> the functions that divide by the stiffness the input carries
DIVIDED_BY = {
    ("vsa", "x"): ("linearizing_control", "controller"),
    ("vsa", "z"): ("psi_inv",),
    ("vsa", "k_d"): ("feedforward",),
    ("antagonistic", "z"): ("psi_inv",),
    ("antagonistic", "sigma_d"): ("feedforward",),
    ("mixed", "x"): ("linearizing_control", "controller"),
    ("mixed", "z"): ("psi_inv",),
    ("mixed", "k_d"): ("feedforward",),
}


def _stiffness_at(manifest: dict, input_name: str, size: int) -> list[int]:
    """Where the stiffness (k or σ) sits in an input of `size` entries, from the manifest's layout and
    z_map: x's k block, z's order-0 entries of the stiffness output, all of a k_d or sigma_d reference."""
    key = {"vsa": "k", "antagonistic": "sigma", "mixed": "k"}[manifest["family"]]
    if input_name == "x":
        return [b["offset"] + i for b in manifest["layout"]["x"] if b["name"] == key for i in range(b["size"])]
    if input_name == "z":
        return [k for k, e in enumerate(manifest["z_map"]) if e["output"] == key and e["order"] == 0]
    return list(range(size)) if input_name == f"{key}_d" else []


def _stiffness_slots(manifest: dict, function: str, inputs) -> list[tuple[int, list[int], bool]]:
    """(input index, entries, divided by) of every stiffness an input carries (vsa k, antagonistic σ).
    Where it is not divided by (vsa dynamics, psi, alpha; a reference σ_d in the controller), a
    vanishing stiffness is a valid value and status 0 is right (the compensator only integrates k)."""
    slots = []
    for index, (input_name, rows, cols) in enumerate(inputs):
        where = _stiffness_at(manifest, input_name, rows * cols)
        if where:
            slots.append((index, where, function in DIVIDED_BY.get((manifest["family"], input_name), ())))
    return slots


STIFFNESS_CASES = [(name, f["name"]) for name in NAMES for f in _manifest(name)["functions"]
                   if _manifest(name)["family"] in ("vsa", "antagonistic", "mixed")]


@pytest.mark.parametrize("name, function", STIFFNESS_CASES, ids=[f"{m}-{f}" for m, f in STIFFNESS_CASES])
def test_stiffness_to_zero_gives_a_status(libraries, name, function):
    library = libraries[name]
    manifest = _manifest(name)
    _, nominal = _nominal(name, function, seed=9)
    slots = _stiffness_slots(manifest, function, library.functions[function].inputs)
    for k, where, divides in slots:
        for joint in where:
            for value in TINY:
                args = [a.copy() for a in nominal]
                args[k][joint] = value
                code, outputs = library.call_flat(function, *args)
                if code != 0:
                    assert code in (NONFINITE_OUTPUT, *GUARD_STATUSES.values()), code
                    assert _untouched(outputs)
                    continue
                assert not divides, (function, k, joint, value, "status 0 for a vanishing stiffness")
                assert all(np.all(np.isfinite(o)) for o in outputs)
            # just above the threshold: computed (finite) or refused, never garbage
            args = [a.copy() for a in nominal]
            args[k][joint] = 1e-6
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
