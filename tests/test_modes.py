"""Modal analysis (`families.modes`): the elastic modes against an independent linearization, and the
recommended control rate with its warning."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from test_bad_input import mutate
from vsagen.cli import main


def _undamped(tmp_path, name: str):
    text = (ROOT / "models" / f"{name}.yaml").read_text(encoding="utf-8").replace("damping: 0.003", "damping: 0.0")
    text = text.replace("damping: d1}", "damping: 0.0}").replace("damping: d2}", "damping: 0.0}")
    text = text.replace("  motor_damping: 0.2\n", "  motor_damping: 0.0\n").replace(
        "  motor_damping: [0.05, 0.05]    # N m s/rad\n", "  motor_damping: 0.0\n")
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return built(path)


def _linearized_eigenvalues(model, configuration: int = 0) -> np.ndarray:
    """Eigenvalues of A = ∂f/∂x of the generated `dynamics` at the static equilibrium of a configuration
    (θ = q + K⁻¹ g(q) by psi_inv, τ = K (θ − q)), by CasADi's Jacobian of the graph."""
    n, modes = model.spec.n, model.modes
    q = np.array(modes["configurations"][configuration])
    p = [np.array(model.parameter_defaults)] if model.spec.runtime_parameters else []
    stiffness = np.array([float(k) for k in model.spec.transmission.stiffness])
    gravity = np.array(model.function("psi_inv")(np.concatenate([q, np.zeros(3 * n)]), *p)).ravel()
    x = np.concatenate([q, np.zeros(n), gravity[2 * n:3 * n], np.zeros(n)])
    tau = stiffness * (x[2 * n:3 * n] - q)
    dynamics = model.function("dynamics")
    state = ca.SX.sym("x", 4 * n)
    jacobian = ca.Function("A", [state], [ca.jacobian(dynamics(state, tau, *p), state)])
    assert np.max(np.abs(np.array(dynamics(x, tau, *p)))) < 1e-9  # an equilibrium
    return np.linalg.eigvals(np.array(jacobian(x)))


@pytest.mark.parametrize("name", ["panda_elastic", "planar2_elastic"])
def test_modes_match_the_eigenvalues_of_the_linearized_dynamics(tmp_path, name):
    """Undamped model: the eigenvalues of the linearized generated `dynamics` are ±iω, and the upper n
    of ω/2π are the reported elastic modes (1e-8 relative)."""
    model = _undamped(tmp_path, name)
    n, modes = model.spec.n, model.modes
    eigenvalues = _linearized_eigenvalues(model)
    elastic = sorted(eigenvalues, key=abs)[2 * n:]  # the upper half: the elastic modes, ±iω (undamped)
    assert max(abs(e.real) for e in elastic) < 1e-6 * max(abs(e) for e in elastic)
    omegas = np.sort(np.abs(eigenvalues))[::2]  # each pair once (the lower ones may be real: gravity)
    expected = np.array(modes["frequencies_hz"][0])
    assert np.allclose(omegas[n:] / (2 * np.pi), expected, rtol=1e-8, atol=1e-8), (omegas / (2 * np.pi), expected)


@pytest.mark.parametrize("name", ["panda_elastic", "planar2_elastic"])
def test_damped_poles_are_the_eigenvalues_of_the_linearized_dynamics(name):
    """The shipped (damped: joint and motor damping) models: every reported pole, |λ| = 2π hz and
    Re λ = −ζ |λ|, is an eigenvalue of the linearized generated `dynamics` (1e-7 relative), at every
    configuration, and every eigenvalue away from 0 is reported (one of each complex pair)."""
    model = built(ROOT / "models" / f"{name}.yaml")
    for configuration, poles in enumerate(model.modes["poles"]):
        eigenvalues = _linearized_eigenvalues(model, configuration)
        reported = [2 * np.pi * pole["hz"] * complex(-pole["zeta"], np.sqrt(max(1 - pole["zeta"] ** 2, 0.0)))
                    for pole in poles]
        for value in reported:
            assert np.min(np.abs(eigenvalues - value)) < 1e-7 * abs(value), (value, eigenvalues)
        upper = [e for e in eigenvalues if abs(e) > 1e-9 and e.imag >= 0]
        assert len(upper) == len(poles), (upper, poles)
    assert all(pole["joint"] in model.spec.joint_names for poles in model.modes["poles"] for pole in poles)


def test_manifest_and_info_give_the_modes_and_the_rate_rule(capsys):
    manifest = json.loads((ROOT / "generated" / "panda_elastic" / "manifest.json").read_text())
    modes = manifest["modes"]
    assert len(modes["configurations"]) == 4 and all(len(f) == 7 for f in modes["frequencies_hz"])
    fastest = max(max(f) for f in modes["frequencies_hz"] + modes["locked_motor_hz"])
    assert modes["recommended_rate_hz"] == np.ceil(2 * np.pi * fastest / 0.3)
    assert "omega_max / 0.3" in modes["rule"] and modes["fastest_pole_rad_s"] == pytest.approx(20.0, rel=1e-3)  # a 4-fold root: ~eps^(1/4)
    assert "modes" not in json.loads((ROOT / "generated" / "planar2_rigid" / "manifest.json").read_text())
    assert main(["info", str(ROOT / "models" / "panda_elastic.yaml")]) == 0
    assert "recommended control rate >= 2507 Hz" in capsys.readouterr().out


def test_build_warns_when_the_experiment_rate_is_below_the_recommended_one(tmp_path, capsys):
    text = (ROOT / "models" / "planar2_elastic.yaml").read_text(encoding="utf-8")
    path = tmp_path / "slow.yaml"
    # (without the motor-side laws: at 100 Hz no passivity gains stabilize the 20-30 Hz elastic modes, refused)
    text = mutate(text, "  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite, robust_fl]",
                  "  laws: [feedback_linearization, robust_fl]")
    path.write_text(mutate(text, "  rate: 1000\n", "  rate: 100\n"), encoding="utf-8")
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "warning: the control rate 100 Hz is below the recommended" in out and "compensates the hold" in out
    assert main(["build", str(ROOT / "models" / "planar2_elastic.yaml"), "-o", str(tmp_path / "ok")]) == 0
    assert "warning" not in capsys.readouterr().out


def test_control_rate_must_be_a_positive_rate(tmp_path, capsys):
    from test_bad_input import run_bad
    text = (ROOT / "models" / "panda_elastic.yaml").read_text(encoding="utf-8")
    run_bad(tmp_path, capsys, mutate(text, "  rate: 1000                     # Hz", "  rate: 0                     # Hz"),
            field="control.rate", contains=("rate must be in (0, 1e6] Hz",))


def _planar(tmp_path, name: str, old: str = "", new: str = "", drop_experiment: bool = False):
    text = (ROOT / "models" / "planar2_elastic.yaml").read_text(encoding="utf-8")
    if old:
        text = mutate(text, old, new)
    if drop_experiment:
        text = text[:text.index("\nexperiment:")] + "\n"
    path = tmp_path / f"{name}.yaml"
    path.write_text(text.replace("name: planar2_elastic", f"name: {name}"), encoding="utf-8")
    return path


def test_the_control_rate_comes_from_control_rate_else_the_experiment(tmp_path):
    """planar2_elastic declares no control.rate: its experiment's 1000 Hz is the control rate, so
    `controller` is the sampled law and the manifest says so; control.rate wins over the experiment's;
    with neither, the model has only the continuous `controller`."""
    manifest = json.loads((ROOT / "generated" / "planar2_elastic" / "manifest.json").read_text())
    assert manifest["controller"] == "sampled" and manifest["control_rate_hz"] == 1000.0
    names = [f["name"] for f in manifest["functions"]]
    assert names.index("controller") + 1 == names.index("controller_continuous")
    assert "T = 1/1000 s" in manifest["functions"][names.index("controller")]["equation"]
    declared = built(_planar(tmp_path, "declared", "control:\n", "control:\n  rate: 4000\n"))
    assert declared.spec.control_rate == 4000.0 and declared.has("controller_continuous")
    bare = built(_planar(tmp_path, "bare", drop_experiment=True))
    assert bare.spec.control_rate is None and bare.has("controller") and not bare.has("controller_continuous")


def test_simulate_rebuilds_the_sampled_law_for_the_run_rate(tmp_path, capsys):
    """control.rate 4000 with the experiment at 1 kHz: the run uses the law for 1 kHz (and --rate on a
    model without any rate builds one); `--continuous` reports the continuous law."""
    declared = _planar(tmp_path, "declared", "control:\n", "control:\n  rate: 4000\n")
    bare = _planar(tmp_path, "bare", drop_experiment=True)
    for path, extra, law in ((declared, [], "sampled"), (declared, ["--continuous"], "continuous"),
                             (bare, ["--rate", "1000"], "sampled"), (bare, [], "continuous")):
        main(["simulate", str(path), "-o", str(tmp_path / "out"), "--duration", "0.3", "--quiet", "--no-plots",
              "--json"] + extra)
        out, err = capsys.readouterr()
        report = json.loads(out)
        assert report["controller"] == law and report["rate"] == 1000.0 and not report["diverged"], (path, extra)
        assert ("no control rate" in err) == (path == bare and not extra), err
