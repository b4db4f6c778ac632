"""Regressors of every family and `vsagen identify` (issue 23).

- Y p + τ₀ of `regressor` equals the family's link force F(x, u) at q̈ = dynamics(x, u), and Y p + τ_d0 of
  `feedforward_regressor` the feedforward's τ_d, at 100 seeded points (1e-12 relative): planar2_elastic,
  planar2_vsa (their committed C), and panda_elastic with the masses of links 5–7 as runtime
  parameters (its CasADi graphs, what the C is printed from).
- The round trip: `vsagen simulate` with the plant's parameters 20 % above the model's writes a CSV that
  `vsagen identify` reads; the estimates are the plant's within 1e-6 from the noise-free log, within 1 %
  with 1e-5 rad of position noise (q'' by the Savitzky–Golay filter either way).
- Base parameters: two masses of one link (only their sum is identifiable), a motor inertia (absent
  from the link equation, identified by the motor equations), a parameter entering non-linearly (named, refused).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from conftest import ROOT
from oracles import committed_library
from vsagen.api import load_model
from vsagen.cli import main
from vsagen.families.samples import arguments, evaluate
from vsagen.spec.outputs import PARAMS
from vsagen.spec.sampling import Sampler
from vsagen.tools.identification.data import held_input, savitzky_golay
from vsagen.tools.identification.excite import design
from vsagen.tools.identification.regressor import equation_regressor, structural_base
from vsagen.verify.regressors import regressors

SAMPLES = 100
TOLERANCE = 1e-12
PANDA_MASSES = {"m5": 1.225946, "m6": 1.666555, "m7": 1.4955219999999998}


def panda_payload(tmp_path):
    """panda_elastic with the masses of links 5-7 as runtime parameters."""
    text = (ROOT / "models" / "panda_elastic.yaml").read_text()
    for name, mass in PANDA_MASSES.items():
        assert text.count(f"mass: {mass}\n") == 1
        text = text.replace(f"mass: {mass}\n", f"mass: {name}\n")
    text = text.replace("name: panda_elastic\n", "name: panda_payload\n", 1).replace(
        "gravity: [0, 0, -9.81]\n", f"gravity: [0, 0, -9.81]\nruntime_parameters: {PANDA_MASSES}\n".replace("'", ""), 1)
    path = tmp_path / "panda_payload.yaml"
    path.write_text(text)
    return path


def _relative(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("name", ["planar2_elastic", "planar2_vsa"])
def test_regressors_of_the_committed_c(name):
    model = load_model(ROOT / "models" / f"{name}.yaml")
    assert model.has("regressor") and model.has("feedforward_regressor")
    results = regressors(committed_library(name), model, Sampler(model.spec, 5, model.extra_state), SAMPLES)
    assert len(results) == 2 and all(r.passed and r.error <= TOLERANCE for r in results), results


def test_regressors_of_the_panda_with_three_masses(tmp_path):
    model = load_model(panda_payload(tmp_path))
    sampler = Sampler(model.spec, 7, model.extra_state)
    dynamics, regressor = model.function("dynamics"), model.function("regressor")
    feedforward, linear = model.function("feedforward"), model.function("feedforward_regressor")
    n = model.spec.n
    worst = [0.0, 0.0]
    for _ in range(SAMPLES):
        x, u, p = sampler.state(), sampler.value("u", 0), sampler.parameters()
        ddq = evaluate(dynamics, [x, u, p])[0][n:2 * n]
        y, tau0 = evaluate(regressor, [x[:n], x[n:2 * n], ddq, p])
        worst[0] = max(worst[0], _relative(y @ p + tau0, evaluate(model.link_force, [x, u, p])[0]))
        generated = next(g for g in model.functions if g.name == "feedforward_regressor")
        args = arguments(model, generated, sampler)
        y, tau0 = evaluate(linear, args)
        tau_d = evaluate(feedforward, args)[feedforward.name_out().index("tau_d")]
        worst[1] = max(worst[1], _relative(y @ args[generated.function.name_in().index(PARAMS)] + tau0, tau_d))
    assert max(worst) <= TOLERANCE, worst
    base = structural_base(model)
    assert base.independent == (0, 1, 2) and not base.absent


def _simulate(tmp_path, model_path, plant: dict, controller: dict | None = None):
    options = [f"--plant-param={k}={v}" for k, v in plant.items()]
    options += [f"--controller-param={k}={v}" for k, v in (controller or {}).items()]
    main(["simulate", str(model_path), "-o", str(tmp_path / "run"), "--quiet", "--no-plots", *options])
    return tmp_path / "run" / f"{load_model(model_path).spec.name}.csv"


def _identified(capsys, model_path, log, *options) -> tuple[dict, str]:
    out = log.parent / "identified.yaml"
    assert main(["identify", str(model_path), str(log), "-o", str(out), "--force", *options]) == 0
    text = capsys.readouterr().out
    return yaml.safe_load(out.read_text())["runtime_parameters"], text


def test_identify_recovers_a_payload_20_percent_off(tmp_path, capsys):
    """planar2_elastic's controller keeps m2 = 1.5 (its tracking suffers, the loop stays stable); the plant has 1.8."""
    model = ROOT / "models" / "planar2_elastic.yaml"
    log = _simulate(tmp_path, model, {"m2": 1.8})
    values, text = _identified(capsys, model, log)
    assert abs(values["m2"] / 1.8 - 1) <= 1e-6, text
    assert "condition number" in text and "+20.00 %" in text and "Savitzky-Golay" in text
    noisy, text = _identified(capsys, model, log, "--noise", "q=1e-5", "--noise", "theta=1e-5", "--noise",
                              "dq=1e-3", "--noise", "dtheta=1e-3", "--window", "21")
    assert abs(noisy["m2"] / 1.8 - 1) <= 1e-2 and abs(noisy["m2"] / 1.8 - 1) > 1e-7, text
    # certainty equivalence: the controller called with the estimate tracks as with the true plant
    errors = []
    for estimate in (1.5, values["m2"]):
        assert main(["simulate", str(model), "--plant-param", "m2=1.8", "--controller-param", f"m2={estimate}",
                     "-o", str(tmp_path / "ce"), "--quiet", "--no-plots", "--json"]) in (0, 1)
        errors.append(max(json.loads(capsys.readouterr().out)["position_error_max"]))
    assert errors[0] > 0.1 and errors[1] < 2e-4, errors  # 0.26 rad with the nominal m2, 4.5e-5 with the estimate
    assert main(["simulate", str(model), "--controller-param", "zz=1"]) == 2
    assert "option --controller-param: 'zz' is not a runtime parameter" in capsys.readouterr().err


def test_an_estimate_that_is_no_model_of_the_robot_is_refused(tmp_path, capsys):
    """Issue 43 item 16: a log the model does not describe (here 0.05 rad of noise on q, as a diverged or
    foreign run) gave a negative stiffness and residuals of 3e4 with exit 0; now exit 1, nothing written."""
    model = ROOT / "models" / "planar2_elastic.yaml"
    log = _simulate(tmp_path, model, {"m2": 1.8})
    out = tmp_path / "identified.yaml"
    assert main(["identify", str(model), str(log), "-o", str(out), "--noise", "q=0.05", "--noise", "dq=0.5"]) == 1
    err = capsys.readouterr().err
    assert "vsagen: identification failed:" in err and "nothing written" in err and not out.exists()


def test_the_log_of_a_diverged_run_is_refused(tmp_path, capsys):
    """Issue 43 item 16: simulate writes the CSV of a diverged run (exit 1) and identify read it; the CSV now
    says so above its header (`# diverged: …`) and identify refuses it (exit 2, nothing written)."""
    model = ROOT / "models" / "planar2_elastic.yaml"
    assert main(["simulate", str(model), "-o", str(tmp_path / "run"), "--quiet", "--no-plots",
                 "--mass-scale", "1.5"]) == 1
    log = tmp_path / "run" / "planar2_elastic.csv"
    first, header = log.read_text().split("\n")[:2]
    assert first.startswith("# diverged: ") and header.startswith("t,")
    capsys.readouterr()
    out = tmp_path / "identified.yaml"
    assert main(["identify", str(model), str(log), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "planar2_elastic.csv:1: the log of a diverged run (" in err and "Traceback" not in err
    assert not out.exists()
    # the samples before the divergence, the note removed: read, and the values beyond the declared ranges named
    log.write_text(log.read_text().split("\n", 1)[1])
    main(["identify", str(model), str(log), "-o", str(out)])
    err = capsys.readouterr().err
    assert "warning: " in err and "outside its declared range" in err, err


def test_identify_the_panda_links_5_to_7(tmp_path, capsys):
    """The Panda's feedback linearization is unstable with its distal masses 20 % off (measured: it
    diverges within 0.2 s at 1 and 5 kHz); the logged run is made with a controller called with the
    plant's values (its params input), as an identification experiment needs a stable loop. The
    model's nominal values are what identify starts from and compares with."""
    model = panda_payload(tmp_path)
    plant = {name: 1.2 * value for name, value in PANDA_MASSES.items()}
    log = _simulate(tmp_path, model, plant, plant)  # its experiment: 2 s, every joint moving 0.2 rad
    values, text = _identified(capsys, model, log)
    assert all(abs(values[k] / plant[k] - 1) <= 1e-6 for k in plant), text
    noisy, text = _identified(capsys, model, log, "--noise", "q=1e-5", "--noise", "theta=1e-5", "--noise",
                              "dq=1e-3", "--noise", "dtheta=1e-3", "--window", "21")
    assert all(abs(noisy[k] / plant[k] - 1) <= 1e-2 for k in plant), text


def _planar(tmp_path, replace: dict[str, str], name: str):
    text = (ROOT / "models" / "planar2_elastic.yaml").read_text().replace("name: planar2_elastic\n", f"name: {name}\n")
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def test_base_parameters_of_a_sum_and_a_motor_inertia(tmp_path, capsys):
    """Link 2's mass as m2a + m2b: only the sum is identifiable; motor 1's inertia b1 is absent from the
    link equation and identified by the motor equations. info says so; identify estimates the sum and
    b1 and keeps m2b at its nominal value."""
    path = _planar(tmp_path, {"  m2: 1.5 ": "  m2a: 1.0\n  m2b: 0.5\n  b1: 0.05 ", "mass: m2\n": "mass: m2a + m2b\n",
                              "motor_inertia: [0.05, 0.03]": "motor_inertia: [b1, 0.03]"}, "planar2_split")
    model = load_model(path)
    base, links = structural_base(model), structural_base(model, motors=False)
    assert base.names == ("m2a", "m2b", "b1") and base.independent == (0, 2) and not base.absent
    assert links.independent == (0,) and links.absent == (2,)
    assert base.combination(0) == "m2a + 1 m2b"
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "base parameters (2 base parameters of 3" in out and "    m2a + 1 m2b" in out, out
    assert "and the motor equations of input tau1, linear" in out
    log = _simulate(tmp_path, path, {"m2a": 1.3, "b1": 0.06})
    values, text = _identified(capsys, path, log)
    assert abs(values["m2a"] + values["m2b"] - 1.8) <= 1e-6 and values["m2b"] == 0.5, text
    assert abs(values["b1"] / 0.06 - 1) <= 1e-4, text
    assert "kept at their nominal values: m2b" in text and "input tau1" in text


def _motors(tmp_path, inertia: str = "b1"):
    """planar2_elastic with K₂, B₁, D_m1 and m2 as runtime parameters."""
    return _planar(tmp_path, {"  m2: 1.5 ": "  k2: 500.0\n  b1: 0.05\n  dm1: 0.05\n  m2: 1.5 ",
                              "stiffness: [800.0, 500.0]": "stiffness: [800.0, k2]",
                              "motor_inertia: [0.05, 0.03]": f"motor_inertia: [{inertia}, 0.03]",
                              "motor_damping: [0.05, 0.05]": "motor_damping: [dm1, 0.05]"}, "planar2_motors")


def test_identify_the_motors_stiffness_inertia_and_damping(tmp_path, capsys):
    """All four 20 % off: the link rows give K₂ and m2, the motor rows (B θ'' + K(θ − q) + D_m θ' = τ, the
    held τ weighted as the derivative filter sees it) B₁ and D_m1: within 1e-4 noise-free (measured
    2.4e-5), 1 % with noise (measured 0.5 %: the noisy θ' in D_m θ' biases D_m)."""
    path = _motors(tmp_path)
    plant = {"k2": 600.0, "b1": 0.06, "dm1": 0.06, "m2": 1.8}
    log = _simulate(tmp_path, path, plant, plant)
    values, text = _identified(capsys, path, log)
    assert all(abs(values[k] / plant[k] - 1) <= 1e-4 for k in plant), text
    assert "the motor equations of input tau1, input tau2" in text
    noisy, text = _identified(capsys, path, log, "--noise", "q=1e-5", "--noise", "theta=1e-5", "--noise",
                              "dq=1e-3", "--noise", "dtheta=1e-3", "--window", "21")
    assert all(abs(noisy[k] / plant[k] - 1) <= 1e-2 for k in plant), text


def test_a_motor_parameter_entering_nonlinearly_is_named(tmp_path, capsys):
    model = load_model(_motors(tmp_path, "b1*b1"))
    equations = equation_regressor(model)
    assert equations.n_rows == 2 and equations.motor_note == (
        "the motor equations are not linear in the runtime parameter(s) b1"), equations.motor_note
    assert structural_base(model).absent == (1, 2)  # b1, and dm1 (in the motor equations only)


def test_the_held_input_is_what_the_derivative_filter_sees():
    """v' = u with u held over each interval: v is piecewise linear, and the Savitzky-Golay derivative
    of v at every sample equals the held input weighted by `held_input`, to rounding; the plain
    average of the two intervals around a sample does not."""
    rng, h = np.random.default_rng(3), 1e-3
    u = rng.uniform(-1, 1, (200, 2))
    v = np.vstack([np.zeros((1, 2)), np.cumsum(u[:-1] * h, axis=0)])
    for window in (5, 7, 21):
        m = window // 2
        derivative = savitzky_golay(v, h, window, 1)
        assert np.max(np.abs(derivative - held_input(u, h, window))) <= 1e-12
        average = 0.5 * (u[m - 1:len(u) - m - 1] + u[m:len(u) - m])
        assert np.max(np.abs(derivative - average)) > 1e-2


def test_a_parameter_entering_nonlinearly_is_named(tmp_path, capsys):
    path = _planar(tmp_path, {"mass: m2\n": "mass: m2*m2\n"}, "planar2_square")
    model = load_model(path)
    assert not model.has("regressor")
    assert any("not affine in the runtime parameter(s) m2" in note for note in model.notes)
    log = tmp_path / "log.csv"
    log.write_text("t,q1\n0,0\n0.001,0\n")
    assert main(["identify", str(path), str(log)]) == 2
    assert "not linear in the runtime parameter(s) m2" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("t,q1,q2\n0,0,0\n0.001,0,0\n", "missing the column(s) dq1, dq2, theta1, theta2"),
    ("t,q1,q2,dq1,dq2,theta1,theta2,dtheta1,dtheta2\n" + "".join(f"{t},0,0,0,0,0,0,0,0\n" for t in (0, 0.001, 0.003)),
     "not uniformly spaced"),
    ("t,q1\nx,y\n", "log.csv:2: the value of 't' is not a number"),
    ("# a note\n# another\nt,q1\nx,y\n", "log.csv:4: the value of 't' is not a number"),
    ("t,q1\n", "no rows of numbers after the header"),
    ("t,q1\n0,0\n# diverged: at sample 3\n0.001,0\n", "log.csv:3: a note line (# ...) after the header"),
    ("t,q1,q2,dq1,dq2,theta1,theta2,dtheta1,q2\n" + "".join(f"{k * 0.001},0,0,0,0,0,0,0,0\n" for k in range(50)),
     "log.csv:1: the header has the column name 'q2' twice"),
    ("t,q1,q2,dq1,dq2,theta1,theta2,dtheta1,dtheta2\n" + "".join(f"{k * 0.001},0,{1e300 if k == 7 else 0},0,0,0,0,0,0\n"
                                                              for k in range(50)),
     "log.csv:9: the value of 'q2' is 1e+300; values must be finite and at most 1e+15"),
])
def test_bad_logs_are_refused(tmp_path, capsys, text, message):
    log = tmp_path / "log.csv"
    log.write_text(text)
    assert main(["identify", str(ROOT / "models" / "planar2_elastic.yaml"), str(log)]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "planar2_elastic_identified.yaml").exists()


def test_noise_beyond_the_door_is_refused_and_a_bom_is_dropped(tmp_path, capsys):
    """--noise q=1e300 made a LinAlgError traceback (issue 43 item 5); a byte-order mark before the header is
    read as UTF-8's, not as part of the name 't'."""
    log = tmp_path / "log.csv"
    columns = "\ufefft,q1,q2,dq1,dq2,theta1,theta2,dtheta1,dtheta2\n"
    log.write_text(columns + "".join(f"{k * 0.001},0,0,0,0,0,0,0,0\n" for k in range(50)), encoding="utf-8")
    assert main(["identify", str(ROOT / "models" / "planar2_elastic.yaml"), str(log), "--noise", "q=1e300"]) == 2
    err = capsys.readouterr().err
    assert "--noise" in err and "at most 1e+15" in err and "Traceback" not in err


def test_identify_needs_runtime_parameters_and_an_odd_window(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("t,q1\n0,0\n0.001,0\n")
    assert main(["identify", str(ROOT / "models" / "link1_elastic.yaml"), str(log)]) == 2
    assert "no runtime parameters to identify" in capsys.readouterr().err
    columns = "t,q1,q2,dq1,dq2,theta1,theta2,dtheta1,dtheta2\n"
    log.write_text(columns + "".join(f"{k * 0.001},0,0,0,0,0,0,0,0\n" for k in range(50)))
    assert main(["identify", str(ROOT / "models" / "planar2_elastic.yaml"), str(log), "--window", "8"]) == 2
    assert "an odd number of samples" in capsys.readouterr().err


def test_excite_designs_a_better_conditioned_run_within_the_ranges(tmp_path, capsys):
    """Three parameters of planar2_elastic (m1, m2, I2): the optimized Fourier series keeps q, dq, ddq
    within 90 % of their ranges, lowers the condition number from the seeded start, and its run
    identifies all three."""
    path = _planar(tmp_path, {"  m2: 1.5 ": "  m1: 2.0\n  m2: 1.5\n  I2: 0.02 ", "  m1: 2.0          # kg\n": "",
                              "  I2: 0.02         # kg m^2 about the centre of mass (z)\n": "",
                              "I1: m1*l1**2/12": "I1: 0.0416667"}, "planar2_three")
    model = load_model(path)
    excitation = design(model, 5, 4.0, 0)
    q, dq, ddq = excitation.jets(np.linspace(0, 4.0, 4001))
    for name, values in (("q", q), ("dq", dq), ("ddq", ddq)):
        lo, hi = np.array(model.spec.range(name)).T
        assert np.all(values >= lo - 1e-9) and np.all(values <= hi + 1e-9), name
    assert excitation.condition < excitation.condition_start
    out = tmp_path / "excitation.yaml"
    assert main(["excite", str(path), "--period", "4", "--periods", "1", "-o", str(out)]) == 0
    assert f"condition number {excitation.condition:.3g}" in capsys.readouterr().out
    plant = {"m1": 2.4, "m2": 1.8, "I2": 0.024}
    options = [f"--{kind}-param={k}={v}" for k, v in plant.items() for kind in ("plant", "controller")]
    assert main(["simulate", str(path), "--experiment", str(out), "-o", str(tmp_path / "run"), "--quiet",
                 "--no-plots", *options]) == 0
    values, text = _identified(capsys, path, tmp_path / "run" / "planar2_three.csv")
    assert all(abs(values[k] / plant[k] - 1) <= 1e-6 for k in plant), text
    assert main(["excite", str(path), "--harmonics", "0"]) == 2


def _mixed_with_m3(tmp_path):
    """planar3_mixed (rigid, elastic, vsa joints) with link 3's mass a runtime parameter."""
    text = (ROOT / "models" / "planar3_mixed.yaml").read_text()
    assert "\n  m3: 0.5\n" in text
    text = text.replace("\n  m3: 0.5\n", "\n")
    text = text.replace("parameters:\n", "runtime_parameters:\n  m3: 0.5\nparameters:\n", 1)
    path = tmp_path / "planar3_mixed.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["planar2_rigid", "planar2_vsa", "planar2_antagonistic_exponential",
                                  "planar2_elastic_damped", "planar3_mixed"])
def test_identify_every_family(tmp_path, capsys, name):
    """The log of each family holds what its link equation needs — a rigid joint's held τ, the vsa
    joints' k (not the compensator's k̇), the antagonistic p and s, a mixed arm's rigid torques as its
    plant input — and identify recovers the plant's mass from 1.5 s of its run."""
    path, parameter = (_mixed_with_m3(tmp_path), "m3") if name == "planar3_mixed" else (
        ROOT / "models" / f"{name}.yaml", "m2")
    truth = 1.2 if parameter == "m3" else 1.6
    plant = {parameter: truth}
    main(["simulate", str(path), "-o", str(tmp_path / "run"), "--quiet", "--no-plots", "--duration", "1.5",
          "--transient", "0.5", *[f"--{kind}-param={parameter}={truth}" for kind in ("plant", "controller")]])
    values, text = _identified(capsys, path, tmp_path / "run" / f"{name}.csv")
    assert abs(values[parameter] / plant[parameter] - 1) <= 1e-5, text


def _with_motor_inertia(tmp_path, name: str) -> tuple:
    """(model file, the parameter, its value): a motor inertia made a runtime parameter; planar3_mixed
    reordered to (rigid, vsa, elastic), so that the elastic motor (theta2 of the model, input tau of
    entry 2) is joint 3's, logged as tau3."""
    text = (ROOT / "models" / f"{name}.yaml").read_text()
    if name == "planar3_mixed":
        edits = {"transmissions: [vsa, elastic, rigid]": "transmissions: [rigid, vsa, elastic]",
                 "  motor_inertia: 0.03 ": "  motor_inertia: b3 ",
                 "\ngravity:": "\nruntime_parameters: {b3: 0.03}\ngravity:"}
        parameter, value = "b3", 0.03
    else:
        old = "motor_inertia: [0.01, 0.008]" if "antagonistic" in name else "motor_inertia: [0.05, 0.03]"
        value = 0.01 if "antagonistic" in name else 0.05
        edits = {old: old.replace(f"[{value}", "[b1"), "  m2: 1.5 ": f"  b1: {value}\n  m2: 1.5 "}
        parameter = "b1"
    for old, new in edits.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path, parameter, value


@pytest.mark.parametrize("name, column, tolerance", [("planar3_mixed", "tau3", 1e-5), ("planar2_vsa", "tau1", 1e-4),
                                                     ("planar2_antagonistic_viscous", "tau_k1", 1e-3)])
def test_identify_a_motor_inertia_of_every_family(tmp_path, capsys, name, column, tolerance):
    """The motor rows of a mixed arm read its motors' torques from the plant's columns; the vsa's θ motor;
    an antagonistic pair's two motors (p and s rows, driven by tau and tau_k). Measured: 5e-7, 6e-6,
    7e-5 (the antagonistic q'' carries the filter's error: its link residual is 6.6e-5 N m)."""
    path, parameter, value = _with_motor_inertia(tmp_path, name)
    plant = {parameter: 1.2 * value}
    log = _simulate(tmp_path, path, plant, plant)
    values, text = _identified(capsys, path, log)
    assert abs(values[parameter] / plant[parameter] - 1) <= tolerance, text
    assert f"input {column}" in text


def test_excite_leaves_out_a_stiffness_and_names_it(tmp_path, capsys):
    """Issue 43 item 17: a spring stiffness among the runtime parameters has a zero column in the link
    regressor; the design made J = tr(A⁻¹) a NaN (exit 2, advice that did not apply). Now it shapes the
    excitation for m2, names k2 as not shaped; with k2 alone it refuses, saying why."""
    both = _planar(tmp_path, {"  m2: 1.5 ": "  m2: 1.5\n  k2: 500.0 ", "stiffness: [800.0, 500.0]": "stiffness: [800.0, k2]"},
                   "planar2_k2")
    out = tmp_path / "excitation.yaml"
    assert main(["excite", str(both), "-o", str(out), "--harmonics", "2", "--period", "2"]) == 0
    text = capsys.readouterr().out
    assert "not shaped by the design" in text and text.rstrip().splitlines()[-2].endswith(": k2") and out.exists()
    alone = _planar(tmp_path, {"runtime_parameters:\n  m2: 1.5 ": "runtime_parameters:\n  k2: 500.0\n  m2x: 1.5 ",
                               "mass: m2": "mass: 1.5", "stiffness: [800.0, 500.0]": "stiffness: [800.0, k2]"},
                    "planar2_k2_alone")
    assert main(["excite", str(alone), "-o", str(tmp_path / "other.yaml")]) == 2
    assert "none of the runtime parameters" in capsys.readouterr().err


def test_excite_writes_no_experiment_simulate_refuses(tmp_path, capsys):
    """Issue 43 item 14: --period 600 --periods 100 wrote a 60,600 s experiment that simulate refused."""
    out = tmp_path / "long.yaml"
    assert main(["excite", str(ROOT / "models" / "planar2_elastic.yaml"), "-o", str(out), "--period", "600",
                 "--periods", "100"]) == 2
    assert "would last 60600 s" in capsys.readouterr().err and not out.exists()


def test_a_log_beyond_the_regressor_budget_is_refused_and_chunks_change_nothing(tmp_path, capsys, monkeypatch):
    """Issue 43 item 8: a 64 MB CSV took 1.9 GB in identify. The rows stay bytes for numpy's parser, the
    equations are evaluated CHUNK samples at a time (the estimate with chunks of 7 samples is the one of a
    single chunk to 1e-12), and a regressor beyond MAX_REGRESSOR_ENTRIES is refused with the samples that fit."""
    import vsagen.tools.identification.estimate as estimate

    model = ROOT / "models" / "planar2_elastic.yaml"
    log = _simulate(tmp_path, model, {"m2": 1.8})
    whole, _ = _identified(capsys, model, log)
    monkeypatch.setattr(estimate, "CHUNK", 7)
    chunked, _ = _identified(capsys, model, log)
    assert abs(chunked["m2"] - whole["m2"]) <= 1e-12 * whole["m2"]
    monkeypatch.setattr(estimate, "MAX_REGRESSOR_ENTRIES", 1000)
    assert main(["identify", str(model), str(log), "-o", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err
    assert "beyond the budget of 1,000 regressor entries (at most 500 samples here)" in err and "Traceback" not in err
    assert not (tmp_path / "x.yaml").exists()


def test_a_header_of_too_many_columns_is_refused_at_once(tmp_path, capsys):
    """The outside re-run of issue 43: the duplicate-name check was quadratic in the header (80k names: 148 s);
    names are counted once, and a header beyond 4096 columns is refused before any row is read."""
    log = tmp_path / "log.csv"
    log.write_text("t,q1,q2," + ",".join(f"x{k}" for k in range(5000)) + "\n0," + "0," * 5001 + "0\n")
    assert main(["identify", str(ROOT / "models" / "planar2_elastic.yaml"), str(log)]) == 2
    assert "log.csv:1: 5003 columns; at most 4096" in capsys.readouterr().err


def test_base_parameters_of_more_parameters_than_equations():
    """The fifth re-run of issue 43: info and excite crashed (IndexError) past 120 runtime parameters, where their
    few seeded samples give fewer regressor rows than columns. At most as many columns as rows are independent."""
    from vsagen.tools.identification.base import base_parameters
    rng = np.random.default_rng(0)
    w = rng.standard_normal((3, 8))
    base = base_parameters(w, tuple(f"p{k}" for k in range(8)))
    assert len(base.independent) == 3 and not base.absent
    np.testing.assert_allclose(w[:, list(base.independent)] @ base.beta,
                               w[:, [j for j in range(8) if j not in base.independent]], atol=1e-12)
