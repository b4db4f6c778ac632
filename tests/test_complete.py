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


def test_continuous_closed_loop_tracks_exactly():
    """RK4 at 0.2 ms on the extended dynamics with w = controller(x_e, q_d jet) evaluated at every
    stage (no sample-and-hold): the error from 1e-2 rad decays like the chosen poles, below 1e-8
    after 0.95 s, while the reference moves (its fade-in ends at 1.2 s)."""
    model = built(MODEL)
    experiment = model.spec.experiment
    dynamics, controller, psi_inv = (model.function(name) for name in ("dynamics", "controller", "psi_inv"))
    p = np.array(model.parameter_defaults)

    def jets(t):
        return [j[0] for j in experiment.q.jet(np.array([t]), 6)]
    start = jets(0.0)
    start[0] = start[0] + np.array([0.01, -0.01])
    x, t, dt = np.array(psi_inv(np.concatenate(start[:6]), p)).ravel(), 0.0, 2e-4

    def rate(time, state):
        return np.array(dynamics(state, np.array(controller(state, *jets(time), p)).ravel(), p)).ravel()
    errors = []
    for _ in range(int(round(1.1 / dt))):
        k1 = rate(t, x)
        k2 = rate(t + dt / 2, x + dt / 2 * k1)
        k3 = rate(t + dt / 2, x + dt / 2 * k2)
        k4 = rate(t + dt, x + dt * k3)
        x, t = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
        errors.append((t, float(np.max(np.abs(x[:2] - jets(t)[0])))))
    assert max(e for time, e in errors if time >= 0.95) < 1e-8
    assert max(e for time, e in errors if time <= 0.05) > 1e-3  # it did start from the error


def test_pole_count_must_match_the_extended_relative_degree(tmp_path, capsys):
    text = mutate(TEXT, "tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}", "tracking: {poles: [-25, -25, [-20, 15]]}")
    run_bad(tmp_path, capsys, text, contains=("relative degree 6 after the dynamic extension", "needs 6 poles"))
