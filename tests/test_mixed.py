"""Mixed arms (DESIGN 8.7): rigid, elastic and vsa joints in one robot.

planar3_mixed (joint 1 vsa, joint 2 elastic, joint 3 rigid) and panda_mixed (elastic joints 1-4,
rigid 5-7): the layout and manifest, Pinocchio on the Panda's link dynamics, the limit K → ∞ of an
elastic joint, and the schema's error paths. `vsagen check` and `simulate` run on both through
the model-wide tests (test_check, test_simulate).
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from oracles import committed_library, pinocchio, robots_dir
from test_bad_input import mutate, run_bad
from vsagen.spec.sampling import Sampler
from vsagen.verify.results import relative_error

PLANAR = ROOT / "models" / "planar3_mixed.yaml"
TEXT = PLANAR.read_text(encoding="utf-8")


def test_layout_and_manifest_say_which_joint_is_where():
    manifest = json.loads((ROOT / "generated" / "planar3_mixed" / "manifest.json").read_text())
    assert manifest["transmissions"] == ["vsa", "elastic", "rigid"]
    x = {b["name"]: (b["offset"], b["size"]) for b in manifest["layout"]["x"]}
    assert x == {"q": (0, 3), "dq": (3, 3), "theta": (6, 2), "dtheta": (8, 2), "k": (10, 1), "dk": (11, 1),
                 "tau_r": (12, 1), "dtau_r": (13, 1)}
    assert [b["name"] for b in manifest["layout"]["u"]] == ["tau", "ddtau_r", "u_k"]
    assert [(e["output"], e["order"]) for e in manifest["top_map"]] == [("q", 4)] * 3 + [("k", 2)]
    assert manifest["extension"] == [{"delayed": ["tau_k[0]", "tau[2]"], "integrators": 2, "rank_after": 4}]
    static = next(line for line in manifest["linearization"] if line.startswith("static feedback"))
    assert "relative degrees (2, 2, 2, 0)" in static and "rank 2 of 4" in static


def test_panda_mixed_link_dynamics_match_pinocchio():
    """q̈ of the compiled dynamics = ABA(q, q̇, S − D q̇) with S = K (θ − q) on joints 1-4 and the
    compensator's link torques τ_r on joints 5-7; θ̈ = (τ − K (θ − q) − D_m θ̇) / B; 100 states, 1e-10."""
    pin = pinocchio()
    full = pin.buildModelFromUrdf(str(robots_dir() / "panda_description/urdf/panda.urdf"))
    locked = [full.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
    reference = pin.buildReducedModel(full, locked, pin.neutral(full))
    data = reference.createData()
    model = built(ROOT / "models" / "panda_mixed.yaml")
    library = committed_library("panda_mixed")
    stiffness, inertia = np.array([6000.0, 6000.0, 5000.0, 5000.0]), np.array([0.4, 0.4, 0.3, 0.3])
    sampler = Sampler(model.spec, 23, model.extra_state)
    worst = 0.0
    for _ in range(100):
        x, u = sampler.state(), sampler.value("u", 0)
        q, dq, theta, dtheta, tau_r = x[:7], x[7:14], x[14:18], x[18:22], x[22:25]
        link = np.concatenate([stiffness * (theta - q[:4]), tau_r]) - np.asarray(reference.damping) * dq
        ddq = pin.aba(reference, data, q, dq, link)
        ddtheta = (u[:4] - stiffness * (theta - q[:4]) - 0.2 * dtheta) / inertia
        dx = library.call("dynamics", x, u)[0]
        worst = max(worst, relative_error(dx[7:14], ddq), relative_error(dx[18:22], ddtheta),
                    relative_error(dx[25:28], u[4:7]))
    assert worst <= 1e-10, worst


def _with_stiffness(tmp_path, stiffness: float):
    path = tmp_path / f"k{stiffness:g}.yaml"
    path.write_text(mutate(TEXT, "  stiffness: 500.0 ", f"  stiffness: {stiffness:g} "), encoding="utf-8")
    return built(path)


def test_an_elastic_joint_with_growing_stiffness_approaches_the_rigid_one(tmp_path):
    """Joint 2 of planar3_mixed with K = 1e3 … 1e6 (B fixed) against the arm with joint 2 rigid and
    the motor's inertia B and damping D_m on its axis (what a stiff transmission leaves):
    - feedforward: τ_d,2 − (B q̈_d,2 + D_m q̇_d,2) → the rigid joint's link torque, θ_d,2 → q_d,2;
    - forward dynamics: from the static deflection, 0.3 s under the same constant torques, q(t) of
      the elastic arm → q(t) of the rigid one. Both errors fall roughly like 1/K."""
    rigid_text = mutate(TEXT, "  transmissions: [vsa, elastic, rigid]", "  transmissions: [vsa, rigid, rigid]")
    rigid_text = rigid_text[:rigid_text.index("elastic:                         #")] + rigid_text[
        rigid_text.index("vsa:                             #"):]
    (tmp_path / "rigid.yaml").write_text(rigid_text, encoding="utf-8")
    rigid = built(tmp_path / "rigid.yaml")
    inertia, damping = 0.03, 0.05
    experiment = rigid.spec.experiment
    jets = [j[0] for j in experiment.q.jet(np.array([1.1]), 4)] + [j[0] for j in experiment.stiffness.jet(
        np.array([1.1]), 2)]
    ff_rigid = dict(zip(["theta_d", "dtheta_d", "tau_d", "tau_r_d", "dtau_r_d", "ddtau_r_d", "u_k_d"],
                        (np.array(v).ravel() for v in rigid.function("feedforward")(*jets))))
    feedforward_errors, trajectory_errors = [], []
    for stiffness in (1e3, 1e4, 1e5, 1e6):
        model = _with_stiffness(tmp_path, stiffness)
        names = [model.function("feedforward").name_out(i) for i in range(model.function("feedforward").n_out())]
        ff = dict(zip(names, (np.array(v).ravel() for v in model.function("feedforward")(*jets))))
        motor_share = inertia * jets[2][1] + damping * jets[1][1]
        feedforward_errors.append(max(abs(ff["tau_d"][1] - motor_share - ff_rigid["tau_r_d"][0]),
                                      abs(ff["theta_d"][1] - jets[0][1])))
        trajectory_errors.append(_trajectory_gap(model, rigid, stiffness, inertia, damping))
    for errors in (feedforward_errors, trajectory_errors):
        print("K = 1e3 ... 1e6:", ", ".join(f"{e:.2e}" for e in errors))
        assert errors[0] > 1e-4 and all(b < a / 5 for a, b in zip(errors, errors[1:])), errors


def _trajectory_gap(model, rigid, stiffness: float, inertia: float, damping: float) -> float:
    """max |q_elastic(t) − q_rigid(t)| over 0.3 s from rest at q0 with constant plant inputs (CVODES)."""
    q0, k = np.array([0.2, 0.4, -0.3]), 150.0
    tau = ca.DM([1.0, 2.0, 0.3])  # joints 1, 2: motor torques; joint 3: link torque
    times = list(np.linspace(0.005, 0.3, 60))
    options = {"abstol": 1e-12, "reltol": 1e-10}
    state = ca.SX.sym("x", 10)
    elastic = ca.integrator("elastic", "cvodes", {"x": state, "ode": model.plant(state, ca.vertcat(tau, k))}, 0,
                            times, options)
    small = ca.SX.sym("x", 8)  # joint 2 rigid: its link torque is τ_2 − B q̈_2 − D_m q̇_2
    free = rigid.plant(small, ca.vertcat(ca.DM.zeros(3, 1), k))
    columns = ca.horzcat(*[rigid.plant(small, ca.vertcat(e, k))[3:6] - free[3:6] for e in np.eye(3)])
    coupled = ca.DM.eye(3) + columns[:, 1] @ ca.DM([[0.0, inertia, 0.0]])
    ddq = ca.solve(coupled, free[3:6] + columns @ (tau - ca.vertcat(0, damping * small[4], 0)))
    motor = rigid.plant(small, ca.vertcat(tau, k))[6:8]  # joint 1's vsa motor, under its torque
    stiff = ca.integrator("stiff", "cvodes", {"x": small, "ode": ca.vertcat(small[3:6], ddq, motor)}, 0, times,
                          options)
    rest = np.array(model.function("psi_inv")(np.concatenate([q0, np.zeros(9), [k, 0.0]]))).ravel()
    a = np.array(elastic(x0=rest[:10])["xf"])[:3]
    b = np.array(stiff(x0=np.concatenate([q0, np.zeros(3), rest[6:7], [0.0]]))["xf"])[:3]
    return float(np.max(np.abs(a - b)))


@pytest.mark.parametrize("old, new, field, contains", [
    ("  transmissions: [vsa, elastic, rigid]", "  transmissions: [vsa, elastic, stiff]", "mixed.transmissions[2]",
     "must be one of rigid, elastic, vsa"),
    ("  transmissions: [vsa, elastic, rigid]", "  transmissions: [rigid, rigid, rigid]", "mixed.transmissions[0]",
     "use family rigid"),
    ("  transmissions: [vsa, elastic, rigid]", "  transmissions: [vsa, rigid, rigid]", "elastic",
     "no joint is elastic"),
    ("  stiffness_model: direct        # k = tau_k", "  stiffness_model: second_order", "vsa.stiffness_model",
     "stiffness_model direct"),
    ("  transmissions: [vsa, elastic, rigid]", "  transmissions: [vsa, elastic]", "mixed.transmissions",
     "3"),
])
def test_bad_mixed_declarations(tmp_path, capsys, old, new, field, contains):
    run_bad(tmp_path, capsys, mutate(TEXT, old, new), field=field, contains=(contains,))


def test_mixed_section_needs_the_mixed_family(tmp_path, capsys):
    text = (ROOT / "models" / "planar2_elastic.yaml").read_text(encoding="utf-8") + \
        "mixed:\n  transmissions: [elastic, rigid]\n"
    run_bad(tmp_path, capsys, text, field="mixed", contains=("belongs to the mixed family",))


def test_import_urdf_mixed_writes_a_model_that_builds_and_checks(tmp_path):
    """A UR5 (not a shipped model) with elastic shoulder joints, a vsa elbow and a rigid wrist."""
    from vsagen.cli import main
    out = tmp_path / "ur5_mixed.yaml"
    urdf = robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    assert main(["import-urdf", str(urdf), "--family", "mixed", "--elastic", "shoulder_pan_joint,shoulder_lift_joint",
                 "--vsa", "elbow_joint", "-o", str(out)]) == 0
    model = built(out)
    assert model.spec.joint_kinds == ("elastic", "elastic", "vsa", "rigid", "rigid", "rigid")
    assert main(["build", str(out), "-o", str(tmp_path / "gen" / "ur5")]) == 0
    assert main(["check", str(out), "--root", str(tmp_path / "gen")]) == 0


@pytest.mark.parametrize("extra, contains", [
    (["--elastic", "no_such_joint"], "no moving joint of that name"),
    (["--elastic", "elbow_joint", "--vsa", "elbow_joint"], "already elastic"),
    ([], "needs --elastic or --vsa"),
])
def test_import_urdf_mixed_errors(tmp_path, capsys, extra, contains):
    from vsagen.cli import main
    urdf = robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    code = main(["import-urdf", str(urdf), "--family", "mixed", "-o", str(tmp_path / "m.yaml")] + extra)
    err = capsys.readouterr().err
    assert code == 2 and contains in err and "Traceback" not in err and not (tmp_path / "m.yaml").exists()
