"""Spring damping (`elastic.spring_damping`, `vsa.spring_damping`; issue 20): M q̈ + N = τ_s + D_s φ̇, φ = θ − q.

The damper lets τ reach the jerk: relative degree 3, z = [q; q̇; q̈], zero dynamics of dimension n.
Holding the outputs, θ̇ = q̇ + D_s⁻¹ (M q̈ + N − τ_s(θ − q)), so at rest the zero dynamics have the
eigenvalues −τ_s'(φ_e)/D_s per joint (planar2_elastic_damped: −800/4 = −500/2.5 = −200 1/s). The
generic computation (`linearize.zero_dynamics`: ker ∂Ψ/∂x under the closed loop's Jacobian) is
checked against that closed form with numpy, on a cubic spring too, and on textbook linear systems
with a known transmission zero (a minimum-phase and a non-minimum-phase one). `vsagen check`
(tests/test_check.py runs every shipped model) recomputes the eigenvalues from the compiled C (FD
of the closed loop) and runs the FD checks, the feedforward's among them; simulate tracks within
the experiment's bound (tests/test_simulate.py: measured 3.3e-5 rad at 1 kHz, bound 1e-4).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import mutate, run_bad
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.linearize.engine import ControlAffineSystem, OutputBlock, linearize
from vsagen.linearize.zero_dynamics import ZeroDynamics, describe, zero_dynamics
from vsagen.spec.schema import load_spec
from vsagen.tools import simulate
from vsagen.tools.simulate.controller import compile_library

DAMPED = ROOT / "models" / "planar2_elastic_damped.yaml"
CUBIC = ROOT / "models" / "planar2_elastic_cubic.yaml"
DAMPING_LINE = "  spring_damping: [4.0, 2.5]"
EIGENVALUE_TOLERANCE = 1e-8  # relative, the generic computation against the closed form


def _relative(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.maximum(1.0, np.abs(np.asarray(b)))))


def test_info_reports_degree_three_and_the_zero_dynamics(capsys):
    assert main(["info", str(DAMPED)]) == 0
    out = capsys.readouterr().out
    assert "output q: relative degree 3 for each of its 2 components" in out
    assert "zero dynamics of dimension 2" in out
    assert "zero dynamics linearized at 5 equilibria" in out and "all stable" in out
    model = built(DAMPED)
    assert len(model.z_map) == 6 and not model.has("psi_inv")
    expected = np.array([-800.0 / 4.0, -500.0 / 2.5])
    for values in model.zero_dynamics.eigenvalues:
        assert _relative(np.sort(np.real(values)), np.sort(expected)) <= EIGENVALUE_TOLERANCE
        assert np.all(np.imag(values) == 0)
    assert model.zero_dynamics.residual <= 1e-12


def test_cubic_spring_zero_dynamics_are_minus_its_slope_over_the_damping(tmp_path):
    """τ_s = k1 φ + k3 φ³: at the equilibrium the eigenvalue of joint i is −(k1 + 3 k3 φ_i²)/D_s,i."""
    source = CUBIC.read_text().replace("  motor_damping: [0.05, 0.05]    # N m s/rad\n",
                                       "  motor_damping: [0.05, 0.05]\n  spring_damping: [4.0, 2.5]\n", 1)
    assert "spring_damping" in source and "[-25, -25, [-20, 15]]" in source
    source = source.replace("[-25, -25, [-20, 15]]", "[-25, [-20, 15]]")
    path = tmp_path / "cubic_damped.yaml"
    path.write_text(source.replace("name: planar2_elastic_cubic", "name: cubic_damped"))
    model = build_model(load_spec(path))
    k1, k3, damping = np.array([800.0, 500.0]), np.array([2.0e5, 1.2e5]), np.array([4.0, 2.5])
    for state, values in zip(model.zero_dynamics.states, model.zero_dynamics.eigenvalues):
        phi = np.array(state[4:6]) - np.array(state[0:2])
        assert np.max(np.abs(phi)) > 1e-3  # gravity deflects the springs: the cubic term counts
        expected = -(k1 + 3 * k3 * phi ** 2) / damping
        assert _relative(np.sort(np.real(values)), np.sort(expected)) <= EIGENVALUE_TOLERANCE


VSA_DAMPED = ROOT / "models" / "planar2_vsa_damped.yaml"


def _second_order_damped(tmp_path):
    source = (ROOT / "models" / "planar2_vsa_second_order.yaml").read_text()
    source = mutate(source, "  motor_damping: [0.05, 0.05]\n", "  motor_damping: [0.05, 0.05]\n  spring_damping: [4.0, 2.5]\n")
    path = tmp_path / "vsa2_damped.yaml"
    path.write_text(mutate(mutate(source, "[-25, -25, [-20, 15]]", "[-25, [-20, 15]]"),
                           "name: planar2_vsa_second_order", "name: vsa2_damped"))
    return path


@pytest.mark.parametrize("stiffness_model", ["direct", "second_order"])
def test_vsa_zero_dynamics_are_minus_the_stiffness_over_the_damping(tmp_path, stiffness_model):
    """vsa: S = k (θ − q) + D_s φ̇, so at rest the eigenvalue of joint i is −k_i/D_s,i; y = [q; k] with
    relative degrees 3 and 2 (direct: the k, k̇ extension kept), zero dynamics of dimension n."""
    model = built(VSA_DAMPED) if stiffness_model == "direct" else build_model(load_spec(_second_order_damped(tmp_path)))
    assert dict(model.chains) == {"q": (3, 3), "k": (2, 2)} and not model.has("psi_inv")
    assert model.has("compensator_step") == (stiffness_model == "direct")
    damping = np.array([4.0, 2.5])
    for state, values in zip(model.zero_dynamics.states, model.zero_dynamics.eigenvalues):
        expected = -np.array(state[8:10]) / damping  # x = [q; dq; theta; dtheta; k; dk]
        assert _relative(np.sort(np.real(values)), np.sort(expected)) <= EIGENVALUE_TOLERANCE


def test_second_order_vsa_damping_passes_check(tmp_path):
    """The second-order stiffness model with dampers (not shipped): every check of `vsagen check`."""
    from vsagen.api import build as build_files
    from vsagen.verify.check import run_checks
    model = build_model(load_spec(_second_order_damped(tmp_path)))
    build_files(model, tmp_path / "vsa2_damped", None)
    results = run_checks(model, tmp_path / "vsa2_damped", str(tmp_path / "vsa2_damped.yaml"), samples=5)
    failed = [f"{r.name}: {r.error} > {r.tolerance}" for r in results if not r.passed]
    assert not failed and any(r.name.startswith("zero dynamics") for r in results), failed


@pytest.mark.parametrize("gain, zero", [(2.0, -2.0), (-1.0, 1.0)])
def test_a_transmission_zero_is_the_zero_dynamics(gain, zero):
    """ẋ1 = x2, ẋ2 = u, y = x2 + c x1: Y/U = (s + c)/s², relative degree 1, zero dynamics ẋ1 = −c x1."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    f, g = ca.vertcat(x[1], 0), ca.vertcat(0, 1)
    system = ControlAffineSystem(x, u, ca.SX.sym("p", 0), f, g, (OutputBlock("y", x[1] + gain * x[0]),), ("u",))
    lin = linearize(system, [(np.array([0.3, -0.2]), np.zeros(0))])
    assert lin.zero_dynamics_dimension == 1
    result = zero_dynamics(system, lin, [(np.zeros(2), np.zeros(0))])
    assert abs(result.eigenvalues[0][0] - zero) <= 1e-12
    assert result.unstable == ((0,) if zero > 0 else ())
    assert ("UNSTABLE" in "\n".join(describe(result, 2))) == (zero > 0)


def test_an_unstable_zero_dynamics_is_reported():
    result = ZeroDynamics(((0.0,) * 4, (1.0,) * 4), ((), ()), ((-3.0, -1.0), (-2.0 + 1j, 0.5)), 0.0)
    assert result.unstable == (1,)
    lines = describe(result, 2)
    assert "UNSTABLE at 1 of 2 equilibria" in lines[-1] and "-2+1j" in lines[2]


def test_the_check_closes_triple_tracking_poles_and_catches_a_wrong_eigenvalue(tmp_path):
    """Poles (s + 20)³ per joint make J_cl a Jordan block of size 3 per output component, which an FD
    error ε splits by ε^(1/3) (2e-4 here: the former eigenvalue comparison failed); the check compares
    D J_cl with A_c D instead and only the zero dynamics' eigenvalues. A reported eigenvalue off by
    1e-4 relative, or a tracking pole moved, fails it."""
    import dataclasses

    from vsagen.verify.zero_dynamics import closed_loop_jacobians, companion, tracking_residual
    from vsagen.verify.zero_dynamics import zero_dynamics as check_zero_dynamics
    path = tmp_path / "triple.yaml"
    source = mutate(DAMPED.read_text(), "tracking: {poles: [-25, [-20, 15]]}", "tracking: {poles: [-20, -20, -20]}")
    path.write_text(source.replace("name: planar2_elastic_damped", "name: triple"))
    model = build_model(load_spec(path))
    lib = compile_library(render(model, "double"), tmp_path)
    [result] = check_zero_dynamics(lib, model)
    assert result.passed, result.error  # measured 3e-11
    zd = model.zero_dynamics
    wrong = tuple((values[0] * (1 + 1e-4),) + values[1:] for values in zd.eigenvalues)
    doctored = dataclasses.replace(model, zero_dynamics=dataclasses.replace(zd, eigenvalues=wrong))
    [result] = check_zero_dynamics(lib, doctored)
    assert not result.passed and result.error >= 5e-5, result.error
    runtime = np.array(zd.parameters[0][:len(model.spec.runtime_parameters)])
    j_cl, d_psi = closed_loop_jacobians(lib, model, np.array(zd.states[0]), runtime)
    a_c = companion(model)
    assert tracking_residual(j_cl, d_psi, a_c) <= 1e-9  # measured 5e-11
    a_c[4, 0] *= 1.001  # z rows [q; dq; ddq]: joint 1's top row, its P_0 = 20³ = 8000 → 8008
    assert tracking_residual(j_cl, d_psi, a_c) >= 2e-5  # measured 9e-5 (tolerance 1e-6)


def test_the_feedforward_deflection_is_the_plants(tmp_path):
    """Simulated: after the transient the plant's θ follows the integrated feedforward θ_d (Heun steps
    of φ̇_d in the loop), and its τ the feedforward τ_d (the controller corrects only the sampling)."""
    model = built(DAMPED)
    lib = compile_library(render(model, "double"), tmp_path)
    result = simulate.run(model, model.spec.experiment.with_options(duration=2.0), lib)
    assert result.failures() == []
    late = slice(1500, None)
    theta = result.x[:-1, 4:6][late]
    theta_d = np.array(result.feedforward["theta_d"])[late]
    # measured 5.1e-6 rad and 4.4e-3 N m (2.6e-4 of max tau_d); the quasi-static deflection in place of
    # the integrated one: 5.2e-5 rad and 0.11 N m
    assert np.max(np.abs(theta - theta_d)) <= 2e-5, np.max(np.abs(theta - theta_d))
    tau_d = np.array(result.feedforward["tau_d"])[late]
    assert np.max(np.abs(result.plant_input[late] - tau_d)) <= 2e-3 * np.max(np.abs(tau_d))


def test_without_the_feedforward_state_the_feedforward_is_the_quasi_static_one():
    """At a reference at rest the quasi-static deflection is the ODE's fixed point: φ̇_d = 0."""
    model = built(DAMPED)
    jet = [np.array([0.4, -0.3]), np.zeros(2), np.zeros(2), np.zeros(2)]
    p = list(model.parameter_defaults)
    feedforward = model.function("feedforward")
    names = feedforward.name_out()
    at_zero = dict(zip(names, (np.array(v).ravel() for v in feedforward(*jet, np.zeros(2), *p))))
    fixed = dict(zip(names, (np.array(v).ravel() for v in feedforward(*jet, at_zero["phi_static"], *p))))
    assert np.max(np.abs(fixed["dphi_d"])) <= 1e-12
    assert np.max(np.abs(at_zero["dphi_d"])) > 1e-3  # away from it the deflection moves


@pytest.mark.parametrize("old, new, message", [
    (DAMPING_LINE, "  spring_damping: [4.0, -2.5]", "spring_damping must be positive for every joint"),
    (DAMPING_LINE, "  spring_damping: [4.0, 0]", "spring_damping must be positive for every joint"),
    (DAMPING_LINE, "  spring_damping: [4.0, q1]", "q1"),
    ("  motor_inertia: [0.05, 0.03]    # kg m^2, reflected through the gear\n",
     "  rotors: {mass: 0.4, spin_inertia: 1.0e-4, transverse_inertia: 5.0e-5, gear_ratio: 10}\n  coupling: complete\n",
     "spring damping is not supported with the complete model"),
    ("ranges:\n", "outputs:\n  - {name: tip, frame: link2, point: [0.4, 0, 0], axes: [x, y]}\nranges:\n",
     "declared outputs are not supported with spring damping"),
    ("  tracking: {poles: [-25, [-20, 15]]}", "  tracking: {poles: [-25, -25, [-20, 15]]}", "expected 3 poles"),
])
def test_bad_damping_is_refused(tmp_path, capsys, old, new, message):
    run_bad(tmp_path, capsys, mutate(DAMPED.read_text(), old, new), contains=(message,))


def test_damping_on_a_mixed_arm_is_refused(tmp_path, capsys):
    source = (ROOT / "models" / "planar3_mixed.yaml").read_text()
    anchor = "  motor_damping: 0.05            # N m s/rad\n"
    assert anchor in source
    run_bad(tmp_path, capsys, mutate(source, anchor, anchor + "  spring_damping: 2.0\n"), field="elastic.spring_damping",
            contains=("spring damping is not supported on mixed arms yet",))


def test_retime_integrates_the_deflection_as_simulate_does(tmp_path):
    """tools.feedforward (one mapaccum of the CasADi graph, used by `vsagen retime`) and the simulate
    loop (the compiled C, sample by sample) take the same Heun steps of φ_d: the same θ_d and τ_d."""
    from vsagen.tools.feedforward import feedforward_along
    from vsagen.tools.retime import experiment_reference
    model = built(DAMPED)
    experiment = model.spec.experiment.with_options(duration=1.0)
    lib = compile_library(render(model, "double"), tmp_path)
    result = simulate.run(model, experiment, lib)
    reference = experiment_reference(model, experiment)
    along = feedforward_along(model, reference.t, reference.jets, np.zeros(2))
    steps = len(result.feedforward["theta_d"])
    for name in ("theta_d", "tau_d"):
        recorded = np.array(result.feedforward[name])
        assert _relative(along[name][:steps], recorded) <= 1e-10, name
