"""The complete elastic model (rotor-link coupling S(q), tests/test_rotors.py) and its dynamic
feedback linearization.

planar2_elastic_complete is the synthetic model the extension algorithm must extend more than
once: τ2 reaches q̈ through S, so y = q has relative degrees (2, 2) with a decoupling matrix of
rank 1; the algorithm delays τ2 twice, then (after Isidori's feedback on q1^(4)) τ1 twice, and
reaches relative degrees (6, 6) on 8 + 4 states. In continuous time the linearizing controller
makes the tracking error obey e^(6) + P5 e^(5) + … + P0 e = 0.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import mutate, run_bad

MODEL = ROOT / "models" / "planar2_elastic_complete.yaml"
TEXT = MODEL.read_text(encoding="utf-8")


def test_extension_orders_of_the_complete_model():
    manifest = json.loads((ROOT / "generated" / "planar2_elastic_complete" / "manifest.json").read_text())
    assert manifest["extension"] == [
        {"delayed": ["tau[1]"], "integrators": 1, "rank_after": 1},
        {"delayed": ["tau[1]'"], "integrators": 1, "rank_after": 1},
        {"delayed": ["tau[0]"], "integrators": 1, "rank_after": 1},
        {"delayed": ["tau[0]'"], "integrators": 1, "rank_after": 2}]
    assert manifest["layout"]["xi"] == [{"name": "xi", "offset": 0, "size": 4}]
    assert [e["order"] for e in manifest["top_map"]] == [6, 6] and len(manifest["z_map"]) == 12
    names = {f["name"] for f in manifest["functions"]}
    assert {"compensator", "compensator_step", "psi_inv", "feedforward", "controller"} <= names


@pytest.mark.parametrize("name", ["planar2_elastic_complete", "planar2_vsa_complete"])
def test_continuous_closed_loop_tracks_exactly(name):
    """RK4 at 0.2 ms on the extended dynamics with w = controller_continuous(x_e, reference jets) at
    every stage (no sample-and-hold): the error from 1e-2 rad (and 5 N m/rad of stiffness) decays like
    the chosen poles, below 1e-8 (relative 1e-8 for k) after 0.95 s, while the references move."""
    model = built(ROOT / "models" / f"{name}.yaml")
    experiment, n = model.spec.experiment, model.spec.n
    dynamics, controller, psi_inv = (model.function(name) for name in ("dynamics", "controller_continuous", "psi_inv"))
    p = np.array(model.parameter_defaults)
    degrees = dict(model.chains)
    signals = {"q": experiment.q} | ({"k": experiment.stiffness} if "k" in degrees else {})

    def jets(t):
        return {key: [j[0] for j in signal.jet(np.array([t]), degrees[key][0])] for key, signal in signals.items()}

    def flat(t):
        return [v for values in jets(t).values() for v in values]
    start = jets(0.0)
    start["q"][0] = start["q"][0] + np.array([0.01, -0.01])
    if "k" in start:
        start["k"][0] = start["k"][0] + 5.0
    z0 = np.concatenate([v for key, values in start.items() for v in values[:degrees[key][0]]])
    x, t, dt = np.array(psi_inv(z0, p)).ravel(), 0.0, 2e-4

    def rate(time, state):
        return np.array(dynamics(state, np.array(controller(state, *flat(time), p)).ravel(), p)).ravel()
    errors = []
    compensator = model.function("compensator")
    for _ in range(int(round(1.1 / dt))):
        k1 = rate(t, x)
        k2 = rate(t + dt / 2, x + dt / 2 * k1)
        k3 = rate(t + dt / 2, x + dt / 2 * k2)
        k4 = rate(t + dt, x + dt * k3)
        x, t = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
        error = np.max(np.abs(x[:n] - jets(t)["q"][0]))
        if "k" in signals:  # k = tau_k, the plant input the compensator gives
            w = np.array(controller(x, *flat(t), p)).ravel()
            k = np.array(compensator(x, w, p)[0]).ravel()[n:]
            error = max(error, np.max(np.abs(k - jets(t)["k"][0]) / jets(t)["k"][0]))
        errors.append((t, float(error)))
    assert max(e for time, e in errors if time >= 0.95) < 1e-8
    assert max(e for time, e in errors if time <= 0.05) > 1e-3  # it did start from the error


def test_vsa_complete_extension_orders():
    """planar2_vsa_complete: θ1 needs k2'' through S12 θ2'', so τ1 needs k2^(4): τ_k is delayed four
    times and τ twice, relative degrees 6 (q) and 4 (k) on 8 + 12 states."""
    manifest = json.loads((ROOT / "generated" / "planar2_vsa_complete" / "manifest.json").read_text())
    assert [len(step["delayed"]) for step in manifest["extension"]] == [3, 3, 3, 3]
    assert [e["order"] for e in manifest["top_map"]] == [6, 6, 4, 4] and len(manifest["z_map"]) == 20
    assert manifest["layout"]["xi"] == [{"name": "xi", "offset": 0, "size": 12}]
    assert manifest["coupling"] == manifest["design_model"] == "complete"


def test_pole_count_must_match_the_extended_relative_degree(tmp_path, capsys):
    text = mutate(TEXT, "tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}", "tracking: {poles: [-25, -25, [-20, 15]]}")
    run_bad(tmp_path, capsys, text, contains=("relative degree 6 after the dynamic extension", "needs 6 poles"))


SPATIAL = """\
name: spatial3_complete
family: elastic
description: Three-joint spatial elastic arm, complete model.
gravity: [0, 0, -9.81]
links:
  - name: link1
    parent: base
    joint: {name: j1, type: revolute, axis: [0, 0, 1]}
    mass: 2.0
    com: [0, 0, 0.1]
    inertia: {ixx: 0.02, iyy: 0.02, izz: 0.01}
  - name: link2
    parent: link1
    joint: {name: j2, type: revolute, axis: [0, 1, 0], origin: {xyz: [0, 0, 0.2]}}
    mass: 1.5
    com: [0.2, 0, 0]
    inertia: {ixx: 0.01, iyy: 0.02, izz: 0.02}
  - name: link3
    parent: link2
    joint: {name: j3, type: revolute, axis: [0, 1, 0], origin: {xyz: [0.4, 0, 0]}}
    mass: 1.0
    com: [0.15, 0, 0]
    inertia: {ixx: 0.005, iyy: 0.01, izz: 0.01}
ranges:
  q: [-3.0, 3.0]
  dq: [-3, 3]
  ddq: [-10, 10]
  deflection: [-0.05, 0.05]
  tau: [-50, 50]
elastic:
  stiffness: [800.0, 800.0, 500.0]
  motor_damping: [0.05, 0.05, 0.05]
  rotors: {mass: 0.4, spin_inertia: 1.0e-4, transverse_inertia: 5.0e-5, gear_ratio: 10}
  coupling: complete
control:
  tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}
"""


def test_a_spatial_tree_the_complete_design_does_not_cover_is_refused(tmp_path, capsys):
    """Spatial axes (issue 43, item 15): a yaw-pitch-pitch arm reaches degrees (7, 6, 6), a yaw-pitch pair
    degree 4 with a flat map that needs q^[4]: each a refusal with the reason, exit 2, nothing written —
    not an assertion or a ValueError from the engine."""
    run_bad(tmp_path, capsys, SPATIAL, contains=("relative degrees 7, 6, 6", "not covered yet", "design_model: reduced"))
    pair = SPATIAL.split("  - name: link3")[0] + SPATIAL[SPATIAL.index("ranges:"):]
    pair = mutate(pair, "[800.0, 800.0, 500.0]", "[800.0, 500.0]").replace("[0.05, 0.05, 0.05]", "[0.05, 0.05]")
    pair = mutate(pair, "poles: [-25, -25, -25, -25, [-20, 15]]", "poles: [-25, -25, [-20, 15]]")
    run_bad(tmp_path, capsys, pair, contains=("reaches relative degrees q 4", "flat map", "design_model: reduced"))
