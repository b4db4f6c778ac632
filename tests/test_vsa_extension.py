"""The direct VSA model from the general dynamic extension algorithm equals the hand-written one.

tests/data/planar2_vsa_hand_extension/ is generated/planar2_vsa/ as committed before the
extension moved into the linearize stage (the extension τ̈_k = u_k written by hand in the vsa
family, with `extension_step`). Every function both builds have, and the old extension_step
against the new compensator_step, agree to 1e-12 at seeded in-domain samples.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT, built
from oracles import committed_library
from vsagen.families.samples import arguments
from vsagen.spec.sampling import Sampler
from vsagen.verify.ccompile import Library, compile_shared
from vsagen.verify.results import relative_error

HAND = ROOT / "tests" / "data" / "planar2_vsa_hand_extension"
SAMPLES = 50
TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def hand(tmp_path_factory) -> Library:
    shared = compile_shared(HAND / "planar2_vsa.c", "double", tmp_path_factory.mktemp("hand") / "libhand.so")
    return Library(shared, json.loads((HAND / "manifest.json").read_text()))


MODEL = ROOT / "models" / "planar2_vsa.yaml"
COMMON = sorted(set(f["name"] for f in json.loads((HAND / "manifest.json").read_text())["functions"])
                & set(f["name"] for f in json.loads((ROOT / "generated" / "planar2_vsa" / "manifest.json").read_text())
                      ["functions"]))


def test_the_hand_written_functions_are_all_still_there():
    assert set(COMMON) >= {"dynamics", "psi", "psi_inv", "alpha", "decoupling", "linearizing_control", "feedforward",
                           "controller"}


@pytest.mark.parametrize("function", COMMON)
def test_function_agrees_with_the_hand_written_extension(hand, function):
    """The hand-written `controller` was the continuous law: today's `controller_continuous`."""
    model = built(MODEL)
    ours = "controller_continuous" if function == "controller" else function
    generated = next(g for g in model.functions if g.name == ours)
    new, sampler = committed_library("planar2_vsa"), Sampler(model.spec, seed=3)
    worst = 0.0
    for _ in range(SAMPLES):
        args = arguments(model, generated, sampler)
        for a, b in zip(hand.call(function, *args), new.call(ours, *args)):
            worst = max(worst, relative_error(b, a))
    assert worst <= TOLERANCE, f"{function}: {worst:.3e}"


def test_compensator_step_is_the_old_extension_step(hand):
    """The same exact ZOH of (k, k̇); the held command τ_k is now k at the middle of the interval
    (the old step held k at its start): k + dt/2 k̇ + dt²/8 u_k."""
    model = built(MODEL)
    n, new, sampler = model.spec.n, committed_library("planar2_vsa"), Sampler(model.spec, seed=4)
    worst = 0.0
    for _ in range(SAMPLES):
        x, w, p = sampler.state(), sampler.value("u", 0), sampler.parameters()
        dt = sampler.value("dt", 1)
        k_next, dk_next, tau_k = hand.call("extension_step", x[4 * n:5 * n], x[5 * n:], w[n:], dt)
        u, xi_next = new.call("compensator_step", x, w, dt, p)
        dk = x[5 * n:]
        worst = max(worst, relative_error(xi_next, np.concatenate([k_next, dk_next])),
                    relative_error(u, np.concatenate([w[:n], tau_k + dt / 2 * dk + dt ** 2 / 8 * w[n:]])))
    assert worst <= TOLERANCE, worst


def test_manifest_names_the_extension():
    manifest = json.loads((ROOT / "generated" / "planar2_vsa" / "manifest.json").read_text())
    assert manifest["extension"] == [
        {"delayed": ["tau_k[0]", "tau_k[1]"], "integrators": 1, "rank_after": 2},
        {"delayed": ["tau_k[0]'", "tau_k[1]'"], "integrators": 1, "rank_after": 4}]
    assert [b["name"] for b in manifest["layout"]["xi"]] == ["k", "dk"]
    assert [b["name"] for b in manifest["layout"]["w"]] == ["tau", "u_k"]
