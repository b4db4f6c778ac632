"""The laws stage's composite and robust_fl laws (DESIGN 9.2): their gains, identities, refusals and checks; passivity's
gains held to the coupled loop."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import line_of, mutate, run_bad
from vsagen.laws import robust_fl, with_laws
from vsagen.spec.sampling import Sampler
from vsagen.tools.simulate.controller import compile_library
from vsagen.verify.laws import laws as law_checks

PLANAR = ROOT / "models" / "planar2_elastic.yaml"
ELASTIC_TEXT = PLANAR.read_text(encoding="utf-8")
LAWS_LINE = "  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite, robust_fl]"
UNCERTAINTY_LINE = "uncertainty: {mass: 0.2, stiffness: 0.1, motor_inertia: 0.1}\n"


def _law(model, name: str):
    return next(law for law in model.laws if law.name == name)


def _relawed(model, name: str, gains: tuple) -> object:
    """The model with its laws rebuilt, `name` declared with `gains`."""
    spec = dataclasses.replace(model.spec, laws=tuple(dataclasses.replace(d, gains=gains) if d.name == name else d
                                                      for d in model.spec.laws))
    kept = tuple(g for g in model.functions if not g.name.startswith("controller_") or g.name == "controller_continuous")
    return with_laws(dataclasses.replace(model, spec=spec, laws=(), functions=kept))


def test_composite_gains_follow_the_time_scale_rule():
    """ω_e = √(K (1/M_ii + 1/B)) at the design configuration; ω_s = min(tracking magnitude, min ω_e / 4),
    K_P = ω_s², K_D = 2 ω_s; K_v = 2·0.7·B ω_e capped at B/(2T) (planar2_elastic's B, K; T = 1 ms)."""
    from vsagen.dynamics.rigid_dynamics import rigid_dynamics
    from vsagen.laws.gains import design_configuration
    model = built(PLANAR)
    gains = dict(_law(model, "composite").gains)
    b, k = np.array([0.05, 0.03]), np.array([800.0, 500.0])
    rd = rigid_dynamics(model.spec)
    q = ca.SX.sym("q", 2)
    m = np.diag(np.array(ca.Function("M", [q, rd.p], [rd.mass_matrix(q)])(design_configuration(model.spec),
                                                                           model.parameter_defaults)))
    elastic = np.sqrt(k * (1 / m + 1 / b))
    magnitude = max(abs(c) for c in model.spec.gains.coefficients[0]) ** 0.25
    slow = min(magnitude, elastic.min() / 4)
    np.testing.assert_allclose(gains["kp"], slow ** 2, rtol=1e-9)
    np.testing.assert_allclose(gains["kd"], 2 * slow, rtol=1e-9)
    np.testing.assert_allclose(gains["kv"], np.minimum(1.4 * b * elastic, 500 * b), rtol=1e-9)


def test_composite_at_the_reference_is_the_rigid_computed_torque():
    """At x_d = (q_d, q̇_d, θ_d, θ̇_d) of the feedforward: u = (M(q_d) + B) q̈_d + N(q_d, q̇_d) + D_m q̇_d, and u
    does not read θ (shifting θ leaves u unchanged), while θ̇ enters through −K_v only."""
    from vsagen.dynamics.rigid_dynamics import rigid_dynamics
    model = built(PLANAR)
    gains = dict(_law(model, "composite").gains)
    rd, n, p = rigid_dynamics(model.spec), 2, np.array(model.parameter_defaults)
    sampler = Sampler(model.spec, 5)
    q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
    inverse = ca.Function("inverse", [q, dq, ddq, rd.p], [rd.inverse(q, dq, ddq)])
    for _ in range(3):
        jets = [sampler.range(r) for r in ("q", "dq", "ddq", "q3", "q4")]
        theta_d, dtheta_d, _, _ = (np.array(v).ravel() for v in model.function("feedforward")(*jets, p))
        x_d = np.concatenate([jets[0], jets[1], theta_d, dtheta_d])
        u = np.array(model.function("controller_composite")(x_d, *jets, p)).ravel()
        rigid = np.array(inverse(jets[0], jets[1], jets[2], p)).ravel() + np.array([0.05, 0.03]) * jets[2] \
            + 0.05 * jets[1]
        np.testing.assert_allclose(u, rigid, rtol=1e-12, atol=1e-10)
        shifted = x_d + np.concatenate([np.zeros(2 * n), [0.1, -0.2], [0.3, 0.4]])
        u_shifted = np.array(model.function("controller_composite")(shifted, *jets, p)).ravel()
        np.testing.assert_allclose(u_shifted, rigid - np.array(gains["kv"]) * [0.3, 0.4], rtol=1e-12, atol=1e-10)


def test_lyapunov_solution_of_the_tracking_polynomial():
    """P of Aᵀ P + P A = −I for the companion matrix of planar2_elastic's polynomials: the residual and P > 0."""
    model = built(PLANAR)
    for _, _, r, _ in robust_fl.components(model):
        coefficients = tuple(c[0] for c in model.spec.gains.coefficients)
        a = np.eye(r, k=1)
        a[-1] = -np.array(coefficients)
        p = robust_fl.lyapunov(coefficients)
        np.testing.assert_allclose(a.T @ p + p @ a, -np.eye(r), atol=1e-9)
        assert np.all(np.linalg.eigvalsh(p) > 0)


def test_robust_fl_with_rho_zero_is_feedback_linearization():
    """Given rho = 0, controller_robust_fl equals the continuous feedback-linearization law at seeded x, jets."""
    model = _relawed(built(PLANAR), "robust_fl", (("rho", (0.0,)),))
    law = _law(model, "robust_fl")
    assert dict(law.gains)["rho"] == (0.0,) and dict(law.rules)["rho"] == "given"
    sampler, p = Sampler(model.spec, 2), np.array(model.parameter_defaults)
    for _ in range(4):
        x = sampler.state()
        jets = [sampler.range(r) for r in ("q", "dq", "ddq", "q3", "q4")]
        np.testing.assert_allclose(np.array(model.function("controller_robust_fl")(x, *jets, p)),
                                   np.array(model.function("controller_continuous")(x, *jets, p)), rtol=1e-13)


def test_robust_fl_rho_comes_from_the_uncertainty_section():
    """The derived rho grows with the declared uncertainty (and its rule says so); the term is active: off the
    reference the law differs from feedback linearization."""
    model = built(PLANAR)
    law = _law(model, "robust_fl")
    rho = dict(law.gains)["rho"][0]
    assert rho > 0 and "uncertain plant at rest" in dict(law.rules)["rho"]
    narrow = dataclasses.replace(model.spec, uncertainty=dataclasses.replace(model.spec.uncertainty, mass=0.05,
                                                                             stiffness=0.02, motor_inertia=0.02))
    rebuilt = _relawed(dataclasses.replace(model, spec=narrow), "robust_fl", ())
    assert 0 < dict(_law(rebuilt, "robust_fl").gains)["rho"][0] < 0.5 * rho


def test_the_checks_catch_a_wrong_composite_or_robust_gain(tmp_path):
    """verify.laws on the compiled planar2_elastic: with the manifest's K_v (composite) or rho (robust_fl) off by
    5 % (the C unchanged), their identity fails."""
    from vsagen.emit.codegen import render
    model = built(PLANAR)
    library = compile_library(render(model), tmp_path)
    for name, key in (("composite", "kv"), ("robust_fl", "rho")):
        law = _law(model, name)
        wrong = dataclasses.replace(law, gains=tuple((k, tuple(1.05 * v for v in values) if k == key else values)
                                                     for k, values in law.gains))
        broken = dataclasses.replace(model, laws=(wrong,))
        failed = law_checks(library, broken, Sampler(model.spec, 0), 6)
        assert not failed[0].passed and failed[0].error > 1e-6, (name, failed)


def test_composite_refused_on_a_vsa_arm(tmp_path, capsys):
    text = (ROOT / "models" / "planar2_vsa.yaml").read_text(encoding="utf-8")
    text = text.replace("control:\n", "control:\n  laws: [feedback_linearization, composite]\n", 1)
    run_bad(tmp_path, capsys, text, line=line_of(text, "  laws: ["),
            contains=("the law composite does not apply", "the stiffness of a vsa or antagonistic joint is a state"))


@pytest.mark.parametrize("change, where, message", [
    (LAWS_LINE + "\n  gains: {robust_fl: {rho: -1}}", "rho: -1", "rho must be at least 0"),
    (LAWS_LINE + "\n  gains: {robust_fl: {epsilon: 0}}", "epsilon: 0", "epsilon must be positive"),
    (LAWS_LINE + "\n  gains: {robust_fl: {rho: [1, 2, 3]}}", "laws: [", "one number, or one per output block (q)"),
    (LAWS_LINE + "\n  gains: {composite: {kv: 0}}", "kv: 0", "kv must be positive"),
])
def test_bad_robust_declarations(tmp_path, capsys, change, where, message):
    text = mutate(ELASTIC_TEXT, LAWS_LINE, change)
    run_bad(tmp_path, capsys, text, line=line_of(text, where), contains=(message,))


def test_robust_fl_needs_an_uncertainty_or_a_rho(tmp_path, capsys):
    """Without the uncertainty section the derived rho has no source: exit 2 at the law; a given rho builds."""
    text = mutate(ELASTIC_TEXT, UNCERTAINTY_LINE, "")
    run_bad(tmp_path, capsys, text, line=line_of(text, "  laws: ["),
            contains=("rho comes from the model's uncertainty section", "give control.gains.robust_fl.rho"))
    from vsagen.cli import main
    path = tmp_path / "given.yaml"
    path.write_text(mutate(text, LAWS_LINE, LAWS_LINE + "\n  gains: {robust_fl: {rho: 1000, epsilon: 10}}"),
                    encoding="utf-8")
    assert main(["build", str(path), "-o", str(tmp_path / "g")]) == 0


def test_passivity_gains_are_held_to_the_coupled_loop(tmp_path):
    """An imported UR10 (light wrist links against heavy motors): the per-joint placement alone leaves the coupled
    loop at the design configuration unstable (a growing mode); the law halves ω₁ until every mode of the sampled
    loop decays within 1 s, says so in its rule, and tracks the nominal experiment."""
    from oracles import robots_dir
    from vsagen.cli import main
    from vsagen.laws import build_model, passivity
    from vsagen.laws.gains import linearization, two_mass
    from vsagen.laws.motor_side import motor_side
    from vsagen.spec.schema import load_spec
    path = tmp_path / "ur10.yaml"
    assert main(["import-urdf", str(robots_dir() / "ur_description/urdf/ur10_robot.urdf"), "--family", "elastic",
                 "-o", str(path)]) == 0
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace("\ncontrol:\n", "\ncontrol:\n  laws: [feedback_linearization, passivity]\n", 1),
                    encoding="utf-8")
    model = build_model(load_spec(path))
    law = _law(model, "passivity")
    assert "halved 1x for the coupled loop" in dict(law.rules)["kt"]
    side = motor_side(model)
    a, b = linearization(model, side)
    joint = two_mass(model, side)[0]
    damping = -joint.inertia * np.diag(a[3 * 6:, 3 * 6:])
    slow = 2 * np.array(model.spec.gains.coefficients[0]) ** 0.25
    unhalved = passivity._placed(joint, damping, slow)
    assert passivity.coupled_decay(a, b, 1000.0, unhalved, joint.spring) < 0
    gains = {key: np.array(values) for key, values in law.gains}
    assert passivity.coupled_decay(a, b, 1000.0, gains, joint.spring) >= 1.0
    assert main(["simulate", str(path), "--law", "passivity", "--no-plots", "--quiet", "-o", str(tmp_path / "s")]) == 0
