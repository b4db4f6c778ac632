"""The laws stage (DESIGN 9.2): control.laws / control.gains, feedforward_pd and motor_pd, their checks."""

from __future__ import annotations

import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import line_of, mutate, run_bad
from vsagen.laws import with_laws
from vsagen.laws.law import Law
from vsagen.spec.sampling import Sampler
from vsagen.tools.margins import loop_margins
from vsagen.tools.simulate.controller import compile_library
from vsagen.verify.laws import laws as law_checks

PLANAR = ROOT / "models" / "planar2_elastic.yaml"
RIGID = ROOT / "models" / "planar2_rigid.yaml"
ELASTIC_TEXT = PLANAR.read_text(encoding="utf-8")
LAWS_LINE = "  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite, robust_fl]"


def _law(model, name: str) -> Law:
    return next(law for law in model.laws if law.name == name)


@pytest.mark.parametrize("path", [PLANAR, RIGID])
def test_feedforward_pd_is_the_feedforward_plus_the_motor_pd(path):
    """u = τ_d + K_P (θ_d − θ) + K_D (θ̇_d − θ̇) with θ_d, θ̇_d, τ_d of the model's feedforward (rigid: θ = q,
    τ_d the inverse dynamics), at seeded points and gains of the manifest."""
    model = built(path)
    law = _law(model, "feedforward_pd")
    kp, kd = (np.array(dict(law.gains)[key]) for key in ("kp", "kd"))
    sampler, n = Sampler(model.spec, 3), model.spec.n
    elastic = model.spec.family == "elastic"
    for _ in range(5):
        jets = [sampler.range(r) for r in ("q", "dq", "ddq", "q3", "q4")[:5 if elastic else 3]]
        p = sampler.parameters()
        if elastic:
            theta_d, dtheta_d, _, tau_d = (np.array(v).ravel() for v in model.function("feedforward")(*jets, p))
        else:
            theta_d, dtheta_d = jets[0], jets[1]
            tau_d = np.array(model.function("inverse_dynamics")(*jets, p)).ravel()
        x = np.concatenate([sampler.range("q"), sampler.range("dq")] + ([sampler.range("q"), sampler.range("dq")]
                                                                          if elastic else []))
        theta, dtheta = x[n * (2 if elastic else 0):][:n], x[n * (3 if elastic else 1):][:n]
        u = np.array(model.function(law.function)(x, *jets, p)).ravel()
        np.testing.assert_allclose(u, tau_d + kp * (theta_d - theta) + kd * (dtheta_d - dtheta), rtol=1e-12, atol=1e-9)


def test_motor_pd_holds_the_static_solution():
    """motor_pd's equilibrium is the static solution of the model at q_d: q = q_d, θ = q_d + K⁻¹ g(q_d), with
    dynamics(x̄, u(x̄)) = 0; its input is the gravity torque there (Tomei's constant compensation)."""
    model = built(PLANAR)
    law = _law(model, "motor_pd")
    n, p = model.spec.n, np.array(model.parameter_defaults)
    q_d = np.array([0.4, -0.7])
    theta_bar, _, _, tau_bar = (np.array(v).ravel() for v in model.function("feedforward")(
        q_d, *[np.zeros(n)] * 4, p))
    x_bar = np.concatenate([q_d, np.zeros(n), theta_bar, np.zeros(n)])
    u = np.array(model.function(law.function)(x_bar, q_d, p)).ravel()
    np.testing.assert_allclose(u, tau_bar, rtol=1e-12)
    np.testing.assert_allclose(np.array(model.function("dynamics")(x_bar, u, p)).ravel(), 0, atol=1e-10)
    gravity = np.array(model.function("feedforward")(q_d, *[np.zeros(n)] * 4, p)[3]).ravel()
    assert np.linalg.norm(gravity) > 1  # the test point carries a real gravity load


def test_the_law_checks_pass_and_catch_a_wrong_gain(tmp_path):
    """verify.laws on the compiled planar2_elastic: every identity holds; with the manifest's K_P off by 1 %
    (the C unchanged) the δ-point identity fails."""
    from vsagen.emit.codegen import render
    model = built(PLANAR)
    library = compile_library(render(model), tmp_path)
    results = law_checks(library, model, Sampler(model.spec, 0), 6)
    assert len(results) == 8 and all(r.passed for r in results), results
    law = _law(model, "feedforward_pd")
    wrong = dataclasses.replace(law, gains=(("kp", tuple(1.01 * v for v in dict(law.gains)["kp"])),
                                            ("kd", dict(law.gains)["kd"])))
    broken = dataclasses.replace(model, laws=(wrong,) + model.laws[1:])
    failed = law_checks(library, broken, Sampler(model.spec, 0), 6)
    assert not failed[0].passed and failed[0].error > 1e-6


def test_default_gains_and_given_ones():
    """Defaults (rule R1): K_P = K, K_D = min(1.86 sqrt(K max(M_ii, B)), B / (2T)) with M_ii at home (B, K
    from the dynamics); given omega, zeta replace them by K_P = B ω², K_D = 2 ζ B ω, and the rules say which."""
    from vsagen.dynamics.rigid_dynamics import rigid_dynamics
    model = built(PLANAR)
    law = _law(model, "feedforward_pd")
    b, k = np.array([0.05, 0.03]), np.array([800.0, 500.0])  # planar2_elastic's motor_inertia and stiffness
    rd = rigid_dynamics(model.spec)
    q = ca.SX.sym("q", 2)
    m = np.diag(np.array(ca.Function("M", [q, rd.p], [rd.mass_matrix(q)])(np.zeros(2), model.parameter_defaults)))
    np.testing.assert_allclose(dict(law.gains)["kp"], k, rtol=1e-9)
    np.testing.assert_allclose(dict(law.gains)["kd"], np.minimum(1.86 * np.sqrt(k * np.maximum(m, b)), 500 * b),
                               rtol=1e-9)
    assert dict(law.rules)["kp"].startswith("K_P = K") and "B/(2T)" in dict(law.rules)["kd"]
    spec = dataclasses.replace(model.spec, laws=tuple(
        dataclasses.replace(d, gains=(("omega", (100.0, 50.0)), ("zeta", (0.5, 0.5))))
        for d in model.spec.laws if d.name != "lqr"))
    regained = with_laws(dataclasses.replace(model, spec=spec, laws=(),
                                             functions=tuple(g for g in model.functions
                                                             if not g.name.startswith("controller_")
                                                             or g.name == "controller_continuous")))
    given = _law(regained, "feedforward_pd")
    np.testing.assert_allclose(dict(given.gains)["kp"], b * np.array([100.0, 50.0]) ** 2, rtol=1e-9)
    np.testing.assert_allclose(dict(given.gains)["kd"], b * np.array([100.0, 50.0]), rtol=1e-9)
    assert dict(given.rules)["kp"].endswith("omega given")


def test_lqr_gain_solves_the_riccati_equation():
    """controller_lqr's K is the DLQR gain of the ZOH linearization at rest at home: the Riccati residual of
    its P is at rounding, and the sampled nominal loop x+ = (A_d - B_d K) x is stable."""
    from vsagen.laws.gains import linearization
    from vsagen.laws.motor_side import motor_side
    from vsagen.laws.riccati import dare, zoh
    model = built(PLANAR)
    law = _law(model, "lqr")
    k = np.array(dict(law.gains)["K"])
    a, b = linearization(model, motor_side(model))
    a_d, b_d = zoh(a, b, 1e-3)
    scales = dict(law.gains)
    q = np.diag(1 / np.concatenate([scales[key] for key in ("q_scale", "dq_scale", "motor_scale", "dmotor_scale")]) ** 2)
    r = np.diag(1 / np.array(scales["u_scale"]) ** 2)
    p = dare(a_d, b_d, q, r)
    residual = a_d.T @ p @ a_d - a_d.T @ p @ b_d @ np.linalg.solve(r + b_d.T @ p @ b_d, b_d.T @ p @ a_d) + q - p
    assert np.abs(residual).max() <= 1e-9 * np.abs(p).max()
    np.testing.assert_allclose(k, np.linalg.solve(r + b_d.T @ p @ b_d, b_d.T @ p @ a_d), rtol=1e-9)
    assert np.abs(np.linalg.eigvals(a_d - b_d @ k)).max() < 1


def test_passivity_gains_place_the_two_mass_poles():
    """Per joint the closed loop of link m, motor B, spring K, damping D under the four gains,
    s⁴ + ((D + K_D)/B + K_S K/B) s³ + (K/m + K_P/B + (1 + K_T) K/B) s² + (D + K_D) K/(B m) s + K_P K/(B m),
    has the elastic pair at ω₂ = sqrt(K (1/m + 1/B)) with ζ = 0.7 and a double real pole at ω₁, and
    1 + K_T >= 0.5 (joint 1 of planar2_elastic is where the slow pair is lowered to keep it)."""
    from vsagen.laws.gains import linearization, two_mass
    from vsagen.laws.motor_side import motor_side
    model = built(PLANAR)
    side = motor_side(model)
    joint = two_mass(model, side)[0]
    a, _ = linearization(model, side)
    n = model.spec.n
    damping = -joint.inertia * np.diag(a[3 * n:4 * n, 3 * n:4 * n])
    g = {key: np.array(v) for key, v in dict(_law(model, "passivity").gains).items()}
    for i in range(n):
        b, k, m, d = joint.inertia[i], joint.spring[i], joint.link[i], damping[i]
        poly = [1, (d + g["kd"][i]) / b + g["ks"][i] * k / b, k / m + g["kp"][i] / b + (1 + g["kt"][i]) * k / b,
                (d + g["kd"][i]) * k / (b * m), g["kp"][i] * k / (b * m)]
        roots = np.roots(poly)
        w2 = np.sqrt(k * (1 / m + 1 / b))
        pair = roots[np.argmin(np.abs(np.abs(roots) - w2))]
        np.testing.assert_allclose([abs(pair), -pair.real / abs(pair)], [w2, 0.7], rtol=1e-6)
        slow = sorted(roots, key=abs)[:2]
        np.testing.assert_allclose(np.abs(np.imag(slow)), 0, atol=1e-3 * abs(slow[0]))
        np.testing.assert_allclose(slow[0].real, slow[1].real, rtol=1e-3)
        assert 1 + g["kt"][i] >= 0.5 - 1e-12
    assert 1 + g["kt"][0] == pytest.approx(0.5, abs=0.02) and g["kt"][1] > 0


def test_passivity_refused_where_the_joint_torque_has_a_stiffness_state(tmp_path, capsys):
    text = (ROOT / "models" / "planar2_vsa.yaml").read_text(encoding="utf-8")
    text = text.replace("control:\n", "control:\n  laws: [feedback_linearization, passivity]\n", 1)
    run_bad(tmp_path, capsys, text, line=line_of(text, "  laws: ["),
            contains=("the law passivity does not apply", "depends on the stiffness state"))


def test_a_mixed_arms_rigid_joints_servo_their_torque_with_a_link_pd():
    """panda_mixed's feedforward_pd: on a rigid joint j the law commands the compensator's τ_r'' toward
    τ_r,d + K_P,q (q_d − q) + K_D,q (q̇_d − q̇): a link error δq_j moves u by −K_P,τ K_P,q δq_j in that row only,
    and the elastic joints' rows by nothing (their PD is on θ)."""
    model = built(ROOT / "models" / "panda_mixed.yaml")
    law = _law(model, "feedforward_pd")
    g = {key: np.array(v) for key, v in law.gains}
    from vsagen.families.samples import arguments
    generated = model.generated(law.function)
    args = arguments(model, generated, Sampler(model.spec, 5, model.extra_state))
    rigid = model.spec.joints("rigid")
    step = np.zeros_like(args[0])
    step[rigid[0]] = 1e-3
    u0 = np.array(generated.function(*args)).ravel()
    moved = np.array(generated.function(args[0] + step, *args[1:])).ravel()
    nu_elastic = len(model.spec.joints("elastic", "vsa"))
    expected = np.zeros_like(u0)
    expected[nu_elastic] = -g["kp_tau_r"][0] * g["kp_q"][0] * 1e-3
    np.testing.assert_allclose(moved - u0, expected, atol=1e-9 * max(1.0, np.abs(u0).max()))


def test_zoh_and_expm_against_closed_forms():
    """exp of a rotation generator is the rotation; ZOH of the double integrator is [[1, T], [0, 1]], [T²/2, T]."""
    from vsagen.laws.riccati import expm, zoh
    w = 3.0
    np.testing.assert_allclose(expm(np.array([[0, -w], [w, 0]])), [[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]],
                               atol=1e-14)
    a_d, b_d = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.1)
    np.testing.assert_allclose(a_d, [[1, 0.1], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(b_d, [[0.005], [0.1]], atol=1e-15)


def test_limits_clip_the_law(tmp_path):
    """A declared torque limit bounds the law's output (sat), entry by entry."""
    from vsagen.laws import build_model
    from vsagen.spec.schema import load_spec
    model_path = tmp_path / "planar2_elastic.yaml"
    model_path.write_text(ELASTIC_TEXT.replace("control:\n", "limits:\n  tau: [3.0, 2.0]\ncontrol:\n", 1),
                          encoding="utf-8")
    model = build_model(load_spec(model_path))
    law = _law(model, "feedforward_pd")
    n = 2
    x = np.concatenate([np.zeros(n), np.zeros(n), np.array([1.0, -1.0]), np.zeros(n)])  # far from θ_d = K⁻¹ g
    u = np.array(model.function(law.function)(x, *[np.zeros(n)] * 5, model.parameter_defaults)).ravel()
    np.testing.assert_allclose(np.abs(u), [3.0, 2.0])


def test_margins_of_motor_pd_cover_tomei_range():
    """Tomei's result on planar2_elastic: motor_pd (PD on θ with constant gravity compensation) keeps the
    sampled loop stable for mass scalings [0.5, 2] and beyond (the margin's caps are 0.1 and 2)."""
    model = built(PLANAR)
    margins = loop_margins(model, names=("mass",), law="controller_motor_pd")
    low, high = dict(margins.intervals)["mass"]
    assert margins.law == "motor_pd" and low <= 0.5 and high >= 2.0 - 1e-9


@pytest.mark.parametrize("change, where, message", [
    (LAWS_LINE.replace("feedforward_pd", "sliding_mode"), "laws: [", "unknown law 'sliding_mode'"),
    (LAWS_LINE.replace("motor_pd", "feedforward_pd"), "laws: [", "the law 'feedforward_pd' is declared twice"),
    ("  laws: []", "laws: [", "control.laws is empty"),
    (LAWS_LINE + "\n  gains: {sliding_mode: {kp: 1}}", "sliding_mode:", "unknown key 'sliding_mode'"),
    (LAWS_LINE + "\n  gains: {passivity: {kt: -1}}", "kt: -1", "kt must be in (-1, 1e+09]"),
    (LAWS_LINE + "\n  gains: {lqr: {kp: 1}}", "kp: 1}", "unknown key 'kp'"),
    (LAWS_LINE + "\n  gains: {motor_pd: {kp: 1, omega: 3}}", "{kp: 1, omega", "kp and kd, or its omega and zeta"),
    (LAWS_LINE + "\n  gains: {motor_pd: {kp: [1, -1]}}", "[1, -1]", "kp must be positive"),
    (LAWS_LINE + "\n  gains: {motor_pd: {omega: 1e9}}", "1e9", "at most 100000"),
    ("  gains: {motor_pd: {kp: 1}}", "gains:", "control.laws, which is not given"),
])
def test_bad_law_declarations(tmp_path, capsys, change, where, message):
    text = mutate(ELASTIC_TEXT, LAWS_LINE, change)
    run_bad(tmp_path, capsys, text, line=line_of(text, where) if text.count(where) == 1 else None, contains=(message,))


@pytest.mark.parametrize("model, reason", [
    ("planar2_elastic_complete", "the complete design model's law commands"),
    ("planar2_elastic_damped", "integrates a deflection state of its own"),
    ("planar2_elastic_tip", "declared outputs"),
    ("planar2_antagonistic_viscous", "it has no feedforward function"),
])
def test_a_law_that_does_not_apply_is_refused_with_the_reason(tmp_path, capsys, model, reason):
    """A model a motor-side law does not cover: exit 2 at the law's name in control.laws, saying why."""
    text = (ROOT / "models" / f"{model}.yaml").read_text(encoding="utf-8")
    text = text.replace("control:\n", "control:\n  laws: [feedback_linearization, feedforward_pd]\n", 1)
    run_bad(tmp_path, capsys, text, line=line_of(text, "  laws: ["), contains=("does not apply", reason))


def test_robustness_runs_every_law(tmp_path):
    """robustness --law all on planar2_elastic: one entry per law, in the model's order, the runs CSV one row
    per law and sample; the motor-side laws stay stable on every plant of ±20 % mass (FL does not)."""
    from vsagen.cli import main
    rc = main(["robustness", str(PLANAR), "--uncertainty", "mass=0.2,stiffness=0.1,motor_inertia=0", "--samples", "6",
               "--workers", "1", "--no-margins", "--no-plots", "-o", str(tmp_path / "r"), "--json"])
    summary = json.loads((tmp_path / "r" / "planar2_elastic_robustness.json").read_text())
    assert list(summary["laws"]) == ["feedback_linearization", "feedforward_pd", "motor_pd", "lqr", "passivity",
                                     "composite", "robust_fl"]
    assert rc == 1 and summary["laws"]["feedback_linearization"]["stable_fraction"] < 1
    for law in ("feedforward_pd", "motor_pd", "lqr", "passivity", "composite"):
        assert summary["laws"][law]["stable_fraction"] == 1.0
        assert summary["laws"][law]["position_error"]["max"] < 0.05
    rows = np.loadtxt(tmp_path / "r" / "planar2_elastic_robustness_runs.csv", delimiter=",", skiprows=1)
    assert sorted(set(rows[:, 0])) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0] and len(rows) == 42


def test_simulate_several_laws(tmp_path, capsys):
    """simulate --law feedforward_pd --law feedback_linearization: the first judged (its CSV, plots and verdict),
    the second reported in the JSON and the text, one figure with a row per law."""
    from vsagen.cli import main
    out = tmp_path / "s"
    rc = main(["simulate", str(PLANAR), "--law", "feedforward_pd", "--law", "feedback_linearization", "--duration",
               "1.5", "--no-plots", "-o", str(out), "--json"])
    captured = capsys.readouterr()
    figures = json.loads(captured.out)
    assert figures["controller"] == "controller_feedforward_pd"
    other = figures["law feedback_linearization"]
    assert max(other["position_error_max"]) < max(figures["position_error_max"])  # FL is exact on the nominal plant
    assert "law feedback_linearization on this plant" in captured.err and rc in (0, 1)
    rc = main(["simulate", str(PLANAR), "--law", "motor_pd", "--law", "feedforward_pd", "--duration", "0.5",
               "-o", str(tmp_path / "p")])
    assert (tmp_path / "p" / "planar2_elastic_laws.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [
    (["--law", "sliding_mode"], "has no law 'sliding_mode'; it has feedback_linearization, feedforward_pd, motor_pd, "
                                "lqr, passivity, composite, robust_fl"),
    (["--law", "motor_pd", "--law", "motor_pd"], "motor_pd is given twice"),
    (["--law", "motor_pd", "--rate", "500,1000"], "not with --adaptive, --compare or a rate sweep"),
])
def test_simulate_law_errors(tmp_path, capsys, argv, message):
    from vsagen.cli import main
    assert main(["simulate", str(PLANAR), "-o", str(tmp_path / "s")] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "s").exists()
