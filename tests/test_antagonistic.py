"""Antagonistic VSA joints: exact feedforward inversion, the custom Newton path, the observer, bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.laws import build_model
from vsagen.spec.sampling import Sampler
from vsagen.spec.schema import load_spec
from vsagen.verify.results import relative_error

PRESETS = ["exponential", "quadratic", "cubic"]
MODELS = {name: ROOT / "models" / f"planar2_antagonistic_{name}.yaml" for name in PRESETS + ["viscous"]}


def _call(function, *args):
    return [np.array(o.full()).ravel(order="F") for o in function.call([np.asarray(a, dtype=float) for a in args])]


def _jets(sampler):
    q_jet = [sampler.range(r) for r in ("q", "dq", "ddq", "q3", "q4")]
    sigma_jet = [sampler.range(r) for r in ("sigma", "dsigma", "ddsigma")]
    return q_jet, sigma_jet


@pytest.mark.parametrize("preset", PRESETS)
def test_feedforward_state_gives_back_the_jets_exactly(preset):
    """At 100 seeded jets: Ψ(x_d) = [q_d; q̇_d; q̈_d; q_d^[3]; σ_d; σ̇_d] and α + Q u_d = [q_d^[4]; σ̈_d]."""
    model = built(MODELS[preset])
    n = model.spec.n
    sampler = Sampler(model.spec, seed=31)
    for _ in range(100):
        q_jet, sigma_jet = _jets(sampler)
        p = sampler.parameters()
        no_load = [np.zeros(n)] if model.spec.compensate_load else []  # tau_ext_hat = 0: the unloaded plant
        p_d, dp_d, s_d, ds_d, tau_d, tau_k_d = _call(model.function("feedforward"), *q_jet, *sigma_jet, *no_load, p)
        x_d = np.concatenate([q_jet[0], q_jet[1], p_d, dp_d, s_d, ds_d])
        assert relative_error(_call(model.function("stiffness"), x_d, p)[0], sigma_jet[0]) <= 1e-10
        z = _call(model.function("psi"), x_d, p)[0]
        assert relative_error(z, np.concatenate(q_jet[:4] + sigma_jet[:2])) <= 1e-10
        alpha = _call(model.function("alpha"), x_d, p)[0]
        q_matrix = _call(model.function("decoupling"), x_d, p)[0].reshape(2 * n, 2 * n, order="F")
        top = alpha + q_matrix @ np.concatenate([tau_d, tau_k_d])
        assert relative_error(top, np.concatenate([q_jet[4], sigma_jet[2]])) <= 1e-9


def test_custom_transmission_newton_matches_the_preset(tmp_path):
    """The quadratic preset written as user expressions goes through the fixed-iteration Newton path."""
    source = MODELS["quadratic"].read_text()
    custom = source.replace("  transmission: quadratic        # f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2\n"
                            "  preset_parameters: {a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}\n",
                            "  transmission: custom\n  f: 20*s + 10\n  g: phi\n  h: s**2 + 0.5*phi**2\n"
                            "  newton: {iterations: 10}\n")
    assert custom != source
    path = tmp_path / "custom.yaml"
    path.write_text(custom.replace("name: planar2_antagonistic_quadratic", "name: custom_quadratic"))
    preset, user = built(MODELS["quadratic"]), build_model(load_spec(path))
    assert [o for o in user.function("feedforward").name_out()][-1] == "residual"
    sampler = Sampler(preset.spec, seed=33)
    for _ in range(50):
        q_jet, sigma_jet = _jets(sampler)
        p = sampler.parameters()
        expected = _call(preset.function("feedforward"), *q_jet, *sigma_jet, p)
        *actual, residual = _call(user.function("feedforward"), *q_jet, *sigma_jet, p)
        for a, e in zip(actual, expected):
            assert relative_error(a, e) <= 1e-9
        assert np.max(np.abs(residual)) <= 1e-10


def test_observer_estimates_a_constant_load_with_first_order_response():
    """τ̂_ext → τ_ext as L/(s + L): the 63.2 % time of each joint is 1/L within 5 %."""
    model = built(MODELS["exponential"])
    n = model.spec.n
    p = np.array([1.5])
    q0 = np.array([0.3, -0.4])
    rest = [q0] + [np.zeros(n)] * 4
    p_d, _, s_d, _, tau_d, tau_k_d = _call(model.function("feedforward"), *rest, np.full(n, 100.0), np.zeros(n),
                                           np.zeros(n), np.zeros(n), p)  # tau_ext_hat = 0: the rest without load
    x = np.concatenate([q0, np.zeros(n), p_d, np.zeros(n), s_d, np.zeros(n)])
    u = np.concatenate([tau_d, tau_k_d])
    tau_ext = np.array([2.0, -1.0])
    gains = np.array([20.0, 40.0])
    dt, steps = 1e-3, 400
    xs, us, ps, ts = ca.SX.sym("x", 6 * n), ca.SX.sym("u", 2 * n), ca.SX.sym("p", 1), ca.SX.sym("te", n)
    ode = {"x": xs, "p": ca.vertcat(us, ps, ts), "ode": model.function("dynamics_load")(xs, us, ts, ps)}
    step = ca.integrator("plant", "cvodes", ode, 0.0, dt, {"abstol": 1e-12, "reltol": 1e-12})
    p_hat = _call(model.function("observer_init"), x, p)[0]  # the first sample; then each next one
    estimates = []
    for _ in range(steps):
        x = np.array(step(x0=x, p=np.concatenate([u, p, tau_ext]))["xf"]).ravel()
        p_hat, tau_hat = _call(model.function("observer_step"), x, p_hat, gains, [dt], p)
        estimates.append(tau_hat)
    estimates = np.array(estimates)
    times = dt * np.arange(1, steps + 1)
    for j in range(n):
        fraction = estimates[:, j] / tau_ext[j]
        target = 1 - np.exp(-1)
        i = int(np.argmax(fraction >= target))  # first sample past 63.2 %, interpolated back
        crossing = times[i - 1] + (target - fraction[i - 1]) / (fraction[i] - fraction[i - 1]) * dt
        assert abs(crossing - 1 / gains[j]) <= 0.05 / gains[j], (j, crossing, 1 / gains[j])
        assert abs(fraction[-1] - 1) <= 0.01


def test_viscous_model_reports_input_output_linearization(capsys):
    assert main(["info", str(MODELS["viscous"])]) == 0
    out = capsys.readouterr().out
    assert "output q: relative degree 3" in out and "output sigma: relative degree 2" in out
    assert "input-output linearization only: sum of relative degrees 10 < dim x = 12; zero dynamics of dimension 2" in out
    assert "psi_inv and feedforward are not generated" in out
    names = {g.name for g in built(MODELS["viscous"]).functions}
    assert "linearizing_control" in names and "controller" in names and "feedforward" not in names


@pytest.mark.parametrize("old, new, message", [
    ("  transmission: quadratic        # f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2\n"
     "  preset_parameters: {a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}\n",
     "  transmission: custom\n  f: 20*s + 10\n  g: phi - 5*phi**3\n  h: s**2\n",
     "g is not strictly increasing over the deflection range"),
    ("  transmission: quadratic        # f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2\n"
     "  preset_parameters: {a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}\n",
     "  transmission: custom\n  f: 20*s + 10\n  g: phi\n  h: s**2 + 1\n",
     "h(0, 0) = 1, must be 0"),
    ("{a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}", "{a1: 0.0, a2: 10.0, b1: 1.0, b2: 0.5}",
     "preset 'quadratic' needs a1 nonzero"),
    ("{a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}", "{a1: 20.0, a2: -100.0, b1: 1.0, b2: 0.5}",
     "f(s) must be positive over the s range"),
    ("{a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}", "{a1: 20.0, a2: 10.0, b1: 1.0}",
     "missing required field 'b2'"),
    ("  transmission: quadratic ", "  transmission: linear ", "transmission must be one of exponential, quadratic, cubic"),
])
def test_bad_transmission(tmp_path, capsys, old, new, message):
    source = MODELS["quadratic"].read_text()
    assert old in source
    path = tmp_path / "bad.yaml"
    path.write_text(source.replace(old, new))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.yaml:" in err and "field 'antagonistic" in err, err
    assert not (tmp_path / "out").exists()


def test_exponential_preset_needs_positive_c(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(MODELS["exponential"].read_text().replace("{a: 1.0, b: 5.0, c: 2.0, d: 0.1}",
                                                              "{a: 1.0, b: 5.0, c: -2.0, d: 0.1}"))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "preset 'exponential' needs c positive (valid range: > 0), found -2" in capsys.readouterr().err


def test_header_documents_motor_coordinates():
    header = (ROOT / "generated" / "planar2_antagonistic_exponential" / "planar2_antagonistic_exponential.h").read_text()
    for text in ("p = (theta_a - theta_b)/2", "s = theta_a + theta_b", "tau = tau_a - tau_b", "tau_k = tau_a + tau_b",
                 "theta_a = s/2 + p", "tau_b = (tau_k - tau)/2"):
        assert text in header, text
