"""Variable joint stiffness: the seed's block decoupling matrix, the extension report, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.spec.sampling import Sampler
from vsagen.verify.results import relative_error

DIRECT = ROOT / "models" / "planar2_vsa.yaml"
SECOND = ROOT / "models" / "planar2_vsa_second_order.yaml"
RIGID = ROOT / "models" / "planar2_rigid.yaml"  # the same links: its M(q) is the oracle's


def _evaluate(function, *args):
    out = function.call([np.asarray(a, dtype=float) for a in args])
    return [np.array(o.full()) for o in out]


@pytest.mark.parametrize("path", [DIRECT, SECOND], ids=["direct", "second_order"])
def test_decoupling_has_the_seed_block_form(path):
    """Q = [[M⁻¹ K B⁻¹, −M⁻¹ Φ Γ], [0, Γ]], Φ = diag(q − θ), Γ = 1 (direct) or diag(γ)."""
    model, rigid = built(path), built(RIGID)
    sampler = Sampler(model.spec, seed=4)
    n = model.spec.n
    motor_inertia = np.array([0.05, 0.03])
    wk = 40.0
    for _ in range(50):
        x, p = sampler.state(), sampler.parameters()
        q, theta, k = x[:n], x[2 * n:3 * n], x[4 * n:5 * n]
        m = _evaluate(rigid.function("mass_matrix"), q, p)[0]
        if path == DIRECT:
            gamma = np.ones(n)
        else:
            gamma = wk ** 2 * (1 - 0.2 * np.sin(q - theta) ** 2)
        expected = np.block([[np.linalg.solve(m, np.diag(k / motor_inertia)), -np.linalg.solve(m, np.diag((q - theta) * gamma))],
                             [np.zeros((n, n)), np.diag(gamma)]])
        assert relative_error(_evaluate(model.function("decoupling"), x, p)[0], expected) <= 1e-12


def test_second_order_stiffness_dynamics_is_the_declared_one():
    """The k rows of `dynamics`: k̈ = β + γ τ_k with the YAML's β, γ."""
    model = built(SECOND)
    sampler = Sampler(model.spec, seed=6)
    n, wk, zk = 2, 40.0, 0.7
    for _ in range(20):
        x, u, p = sampler.state(), sampler.value("u", 4), sampler.parameters()
        q, theta, k, dk = x[:n], x[2 * n:3 * n], x[4 * n:5 * n], x[5 * n:]
        beta = -2 * zk * wk * dk - wk ** 2 * k
        gamma = wk ** 2 * (1 - 0.2 * np.sin(q - theta) ** 2)
        dx = _evaluate(model.function("dynamics"), x, u, p)[0].ravel()
        assert relative_error(dx[5 * n:], beta + gamma * u[n:]) <= 1e-12


def test_info_shows_the_extension_steps_and_full_linearization(capsys):
    """The dynamic extension algorithm on the direct model (k = tau_k an input): rank 7 of 14 with
    relative degrees (2, 0), tau_k delayed once, rank 7 again at (3, 1), delayed again: rank 14."""
    assert main(["info", str(ROOT / "models" / "panda_vsa.yaml")]) == 0
    out = capsys.readouterr().out
    names = ", ".join(f"tau_k[{i}]" for i in range(7))
    assert (f"dynamic extension step 1: relative degrees ({', '.join(['2'] * 7 + ['0'] * 7)}), decoupling matrix of "
            f"rank 7 of 14; delayed {names} by 1 integrator(s)") in out
    assert (f"dynamic extension step 2: relative degrees ({', '.join(['3'] * 7 + ['1'] * 7)}), decoupling matrix of "
            f"rank 7 of 14; delayed {', '.join(f'tau_k[{i}]' + chr(39) for i in range(7))} by 1 integrator(s)") in out
    assert "rank after: 14" in out
    assert "output q: relative degree 4 for each of its 7 components" in out
    assert "output k: relative degree 2 for each of its 7 components" in out
    assert "full state linearization: sum of relative degrees 42 = dim x" in out
    degrees = ", ".join(["4"] * 7 + ["2"] * 7)
    assert f"relative degrees ({degrees}); full state linearization, 6n = 42 = dim x_e" in out


def test_second_order_model_needs_no_extension(capsys):
    assert main(["info", str(SECOND)]) == 0
    out = capsys.readouterr().out
    assert "dynamic extension" not in out and "full state linearization" in out


@pytest.mark.parametrize("edit, message, field", [
    (("stiffness_model: direct ", "stiffness_model: linear "), "stiffness_model must be one of direct, second_order",
     "vsa.stiffness_model"),
    (("  motor_inertia: [0.05, 0.03]", "  motor_inertia: [0.05, 0.0]"), "motor_inertia must be positive",
     "vsa.motor_inertia"),
    (("  stiffness_tracking: {poles: [-30, -30]}\n", ""), "missing required field 'stiffness_tracking'",
     "control.stiffness_tracking"),
    (("  stiffness_tracking: {poles: [-30, -30]}", "  stiffness_tracking: {poles: [-30, -30, -30]}"),
     "expected 2 poles", "control.stiffness_tracking.poles"),
    (("  motor_damping: [0.05, 0.05]    # N m s/rad\n", "  motor_damping: [0.05, 0.05]\n  beta: [0, 0]\n"),
     "'beta' belongs to stiffness_model second_order", "vsa.beta"),
])
def test_bad_vsa_input(tmp_path, capsys, edit, message, field):
    source = DIRECT.read_text()
    assert edit[0] in source
    path = tmp_path / "bad.yaml"
    path.write_text(source.replace(edit[0], edit[1]))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and f"field '{field}'" in err and "bad.yaml:" in err
    assert not (tmp_path / "out").exists()


def test_second_order_requires_beta_and_gamma(tmp_path, capsys):
    source = SECOND.read_text()
    start = source.index("  beta:")
    end = source.index("control:")
    path = tmp_path / "bad.yaml"
    path.write_text(source[:start] + source[end:])
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "missing required field 'beta' for stiffness_model second_order" in capsys.readouterr().err


def test_beta_may_not_use_unknown_symbols(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(SECOND.read_text().replace("-2*zk*wk*dk1 - wk**2*k1", "-2*zk*wk*dk1 - wk**2*k3"))
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "unknown symbol 'k3'" in err and "field 'vsa.beta[0]'" in err
