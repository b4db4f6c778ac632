"""Motor rotors (DESIGN 8.3): the complete model against Pinocchio with one extra joint per rotor,
the reduced model's lumped inertias, and the complete model converging to the reduced one as the
gear ratio grows with the reflected inertia n² I_spin held.

The oracle is built from the model's own tree, joint by joint (placement from origin xyz/rpy,
axis, link inertia at the default runtime parameters); each rotor is a revolute joint about its
joint's axis at its joint's origin, child of the parent link, with inertia I_t (1 − a aᵀ) +
I_s a aᵀ and the rotor mass at its centre (complete), or a body fixed to the parent with mass
and I_t (1 − a aᵀ) only (reduced). With φ = n θ the generalized force on θ is n times that on φ.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy
import yaml
from conftest import ROOT, built
from oracles import committed_library, pinocchio, robots_dir
from test_bad_input import mutate, run_bad
from vsagen.cli import main
from vsagen.verify.results import relative_error

COMPLETE = ROOT / "models" / "planar2_elastic_complete.yaml"
TEXT = COMPLETE.read_text(encoding="utf-8")
STATES = 100


def _value(expr, spec) -> float:
    return float(sympy.sympify(expr).xreplace({s: sympy.Float(v) for s, v in spec.runtime_parameters}))


def oracle(spec, complete: bool, motors: int = 1):
    """Pinocchio model of the tree with its rotors (`motors` per joint); returns (model, per-joint gear
    ratios, the velocity index of [q; φ] entry k in Pinocchio's order, φ set after set)."""
    pin = pinocchio()
    model = pin.Model()
    model.gravity.linear = np.array(spec.robot.gravity)
    rotors = spec.drive.rotors
    ids = []
    for i, link in enumerate(spec.robot.links):  # rotor i, then link i: Pinocchio wants subtrees contiguous
        placement = pin.SE3(pin.rpy.rpyToMatrix(*[_value(e, spec) for e in link.joint.rpy]),
                            np.array([_value(e, spec) for e in link.joint.xyz]))
        parent = 0 if link.parent < 0 else ids[link.parent]
        a = np.array(link.joint.axis).reshape(3, 1)
        mass, spin, transverse = (_value(v[i], spec) for v in (rotors.mass, rotors.spin_inertia,
                                                                rotors.transverse_inertia))
        rotor_inertia = transverse * (np.eye(3) - a @ a.T) + (spin * a @ a.T if complete else 0)
        if complete:
            for k in range(motors):
                rotor = model.addJoint(parent, pin.JointModelRevoluteUnaligned(a.ravel()), placement, f"rotor{k}_{i}")
                model.appendBodyToJoint(rotor, pin.Inertia(mass, np.zeros(3), rotor_inertia), pin.SE3.Identity())
        elif parent > 0:
            model.appendBodyToJoint(parent, pin.Inertia(mass, np.zeros(3), rotor_inertia), placement)
        joint = model.addJoint(parent, pin.JointModelRevoluteUnaligned(a.ravel()), placement, link.joint.name)
        ixx, iyy, izz, ixy, ixz, iyz = (_value(e, spec) for e in link.inertia)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        model.appendBodyToJoint(joint, pin.Inertia(_value(link.mass, spec), np.array([_value(e, spec) for e in link.com]),
                                                   inertia), pin.SE3.Identity())
        ids.append(joint)
    names = [link.joint.name for link in spec.robot.links] + ([f"rotor{k}_{i}" for k in range(motors)
                                                                for i in range(spec.n)] if complete else [])
    order = np.array([model.joints[model.getJointId(name)].idx_v for name in names])
    return model, np.array([_value(g, spec) for g in rotors.gear_ratio]), order


def expected_rate(spec, model, ratios, order, x, tau, complete: bool):
    """[q̇; q̈; θ̇; θ̈] of the elastic model on Pinocchio's dynamics (link damping D q̇ added)."""
    pin = pinocchio()
    n = spec.n
    q, dq, theta, dtheta = np.split(x, 4)
    if spec.variable_stiffness is not None:  # vsa direct: u = [tau; tau_k], k = tau_k
        tau, stiffness = np.split(tau, 2)
        motor_damping = np.array([_value(e, spec) for e in spec.variable_stiffness.motor_damping])
    else:
        stiffness = np.array([_value(e, spec) for e in spec.transmission.stiffness])
        motor_damping = np.array([_value(e, spec) for e in spec.transmission.motor_damping])
    friction = np.array([_value(link.joint.damping, spec) for link in spec.robot.links])
    data = model.createData()
    spring = stiffness * (theta - q)
    def ours(pinocchio_order):  # Pinocchio's vector in the order [q; φ]
        return pinocchio_order[order] if pinocchio_order.ndim == 1 else pinocchio_order[np.ix_(order, order)]

    def theirs(ours_order):
        out = np.empty_like(ours_order)
        out[order] = ours_order
        return out
    if complete:
        qa, va = theirs(np.concatenate([q, ratios * theta])), theirs(np.concatenate([dq, ratios * dtheta]))
        mass = pin.crba(model, data, qa)
        mass = ours(np.triu(mass) + np.triu(mass, 1).T)
        force = np.concatenate([spring - friction * dq, (tau - spring - motor_damping * dtheta) / ratios])
        acc = np.linalg.solve(mass, force - ours(pin.nle(model, data, qa, va)))
        return np.concatenate([dq, acc[:n], dtheta, acc[n:] / ratios])
    mass = pin.crba(model, data, theirs(q))
    mass = ours(np.triu(mass) + np.triu(mass, 1).T)
    ddq = np.linalg.solve(mass, spring - friction * dq - ours(pin.nle(model, data, theirs(q), theirs(dq))))
    inertia = ratios ** 2 * np.array([_value(e, spec) for e in spec.drive.rotors.spin_inertia])
    return np.concatenate([dq, ddq, dtheta, (tau - spring - motor_damping * dtheta) / inertia])


def _states(spec, seed):
    rng = np.random.default_rng(seed)
    for _ in range(STATES):
        q = rng.uniform(-np.pi, np.pi, spec.n)
        x = np.concatenate([q, rng.uniform(-3, 3, spec.n), q + rng.uniform(-0.05, 0.05, spec.n),
                            rng.uniform(-3, 3, spec.n)])
        yield x, rng.uniform(-20, 20, spec.n)


def _worst(model_path: str | object, text: str | None, complete: bool, tmp_path=None, seed=1, rate=None) -> float:
    """Largest relative difference to Pinocchio over STATES states of `rate` (default: the model's
    CasADi plant, or its dynamics for the reduced model)."""
    if text is not None:
        model_path = tmp_path / "model.yaml"
        model_path.write_text(text, encoding="utf-8")
    model = built(model_path)
    spec = model.spec
    reference, ratios, order = oracle(spec, complete)
    p = [np.array(model.parameter_defaults)] if spec.runtime_parameters else []
    rate = rate or (model.plant if complete else model.function("dynamics"))
    worst = 0.0
    stiffness = np.random.default_rng(seed + 1)
    for x, tau in _states(spec, seed):
        if spec.variable_stiffness is not None:  # and the stiffness input k = tau_k
            tau = np.concatenate([tau, stiffness.uniform(20, 300, spec.n)])
        ours = np.array(rate(x, tau, *p)).ravel()
        worst = max(worst, relative_error(ours, expected_rate(spec, reference, ratios, order, x, tau, complete)))
    return worst


@pytest.mark.parametrize("name", ["planar2_elastic_complete", "panda_elastic_complete", "planar2_vsa_complete"])
def test_complete_plant_is_pinocchio_with_rotor_joints(name):
    """The compiled plant_dynamics of the committed C (the Panda's controller is the reduced model's:
    design_model: reduced) against Pinocchio's CRBA and RNEA on [q; φ], 100 states, 1e-10 relative."""
    library = committed_library(name)
    assert _worst(ROOT / "models" / f"{name}.yaml", None, True,
                  rate=lambda x, tau, *p: library.call("plant_dynamics", x, tau, *p)[0]) <= 1e-10


def test_reduced_model_lumps_rotor_mass_and_transverse_inertia(tmp_path):
    text = mutate(TEXT, "  coupling: complete ", "  coupling: reduced  ")
    text = mutate(text, "tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}", "tracking: {poles: [-25, -25, [-20, 15]]}")
    assert _worst(None, text, False, tmp_path) <= 1e-10


def test_complete_model_converges_to_the_reduced_one_with_the_gear_ratio(tmp_path):
    """n -> inf with n² I_spin = 0.01 kg m² held: the coupling n I_spin = 0.01 / n vanishes; the
    difference of the two models' accelerations falls like 1/n."""
    errors = []
    for ratio in (10, 100, 1000):
        spin = 0.01 / ratio ** 2
        text = mutate(TEXT, "    spin_inertia: 1.0e-4 ", f"    spin_inertia: {spin:.6e} ")
        text = mutate(text, "    gear_ratio: 10\n", f"    gear_ratio: {ratio}\n")
        complete, reduced = tmp_path / f"complete{ratio}.yaml", tmp_path / f"reduced{ratio}.yaml"
        complete.write_text(text, encoding="utf-8")
        reduced.write_text(mutate(mutate(text, "  coupling: complete ", "  coupling: reduced  "),
                                  "tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}",
                                  "tracking: {poles: [-25, -25, [-20, 15]]}"), encoding="utf-8")
        a, b = built(complete), built(reduced)
        worst = 0.0
        for x, tau in _states(a.spec, 5):
            p = [np.array(a.parameter_defaults)]
            worst = max(worst, relative_error(np.array(a.plant(x, tau, *p)).ravel(),
                                              np.array(b.function("dynamics")(x, tau, *p)).ravel()))
        errors.append(worst)
    assert errors[0] > 1e-3 and errors[1] < errors[0] / 5 and errors[2] < errors[1] / 5, errors


@pytest.mark.parametrize("old, new, contains", [
    ("  coupling: complete ", "  coupling: partial ", ("coupling must be one of reduced, complete",)),
    ("  motor_damping: [0.05, 0.05]    # N m s/rad\n", "  motor_damping: [0.05, 0.05]\n  motor_inertia: 0.01\n",
     ("motor_inertia follows from the rotors",)),
    ("    gear_ratio: 10\n", "    gear_ratio: 0\n", ("gear_ratio must be positive",)),
])
def test_bad_rotor_declarations(tmp_path, capsys, old, new, contains):
    run_bad(tmp_path, capsys, mutate(TEXT, old, new), contains=contains)


def test_complete_model_needs_rotors(tmp_path, capsys):
    text = (ROOT / "models" / "planar2_elastic.yaml").read_text(encoding="utf-8")
    text = mutate(text, "  motor_damping: [0.05, 0.05]    # N m s/rad\n",
                  "  motor_damping: [0.05, 0.05]    # N m s/rad\n  coupling: complete\n")
    run_bad(tmp_path, capsys, text, field="elastic.coupling", contains=("needs the rotors",))


def test_reduced_controller_on_the_complete_plant_shows_the_coupling(tmp_path, capsys):
    """`vsagen simulate planar2_elastic_complete --compare planar2_elastic_reduced`: on the complete
    plant at 10 kHz the dynamic-feedback controller of the complete model tracks within its bound
    (measured 5.3e-3 rad over 3 s), the reduced model's controller is off by 3.2 times that."""
    output = tmp_path / "out"
    code = main(["simulate", str(COMPLETE), "--compare", str(ROOT / "models" / "planar2_elastic_reduced.yaml"),
                 "--duration", "2.0", "-o", str(output), "--quiet"])
    out = capsys.readouterr().out
    assert code == 0, out
    ratio = float(out.split("(ratio ")[1].split(")")[0])
    assert ratio > 2.0, out
    assert (output / "planar2_elastic_complete_compare.png").stat().st_size > 10_000


def test_compare_refuses_another_robot(tmp_path, capsys):
    code = main(["simulate", str(COMPLETE), "--compare", str(ROOT / "models" / "planar2_vsa.yaml"),
                 "-o", str(tmp_path / "out"), "--quiet", "--duration", "0.01"])
    err = capsys.readouterr().err
    assert code == 2 and "is not a model of the same plant" in err


def test_import_urdf_writes_rotor_placeholders(tmp_path):
    """`import-urdf --family elastic`: rotors (mass 0, B = 100^2 spin_inertia = tau_max / 300 rad/s^2 per joint)
    and coupling: reduced."""
    path = tmp_path / "ur5.yaml"
    assert main(["import-urdf", str(robots_dir() / "ur_description/urdf/ur5_robot.urdf"), "--family", "elastic",
                 "-o", str(path)]) == 0
    elastic = yaml.safe_load(path.read_text())["elastic"]
    assert elastic["coupling"] == "reduced" and set(elastic["rotors"]) == {"mass", "spin_inertia",
                                                                             "transverse_inertia", "gear_ratio"}
    spec = built(path).spec
    efforts = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]  # the UR5's <limit effort>
    assert [_value(b, spec) for b in spec.transmission.motor_inertia] == pytest.approx([e / 300 for e in efforts],
                                                                                       rel=1e-3)


def test_rotors_need_a_kinematic_tree(tmp_path, capsys):
    """link1_elastic gives M and N by formulas: there is no link for a rotor to ride on."""
    text = (ROOT / "models" / "link1_elastic.yaml").read_text(encoding="utf-8")
    start = text.index("  motor_inertia:")
    line_end = text.index("\n", start) + 1
    text = text[:start] + "  rotors: {mass: 0.1, spin_inertia: 1.0e-4, transverse_inertia: 0, gear_ratio: 10}\n" \
        + text[line_end:]
    run_bad(tmp_path, capsys, text, field="elastic.rotors", contains=("kinematic tree",))


class _Graphs:
    """Stands in for a compiled library in the plant checks: the model's CasADi graphs by name,
    with `swap` mapping a function name to the graph answered instead."""

    def __init__(self, model, swap=None):
        self.model, self.swap = model, swap or {}

    def call(self, name, *inputs):
        function = self.swap.get(name) or self.model.function(name)
        return [np.array(v).ravel() for v in function.call([np.asarray(a) for a in inputs])]


def _reduced_design(tmp_path):
    text = mutate(TEXT, "  coupling: complete ", "  coupling: complete\n  design_model: reduced\n ")
    text = mutate(text, "tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}", "tracking: {poles: [-25, -25, [-20, 15]]}")
    path = tmp_path / "reduced_design.yaml"
    path.write_text(text, encoding="utf-8")
    return built(path)


def test_energy_balance_check_catches_a_plant_without_the_coupling(tmp_path):
    """`design_model: reduced`: the reduced model's controller functions, plus the complete model as
    plant_dynamics and energy. The check's energy balance holds for plant_dynamics and fails when the
    reduced model's dynamics (no spin-link coupling) answers in its place; with an extension, the
    plant rows of dynamics are plant_dynamics at the compensator's u."""
    from vsagen.spec.sampling import Sampler
    from vsagen.verify.plant import plant
    model = _reduced_design(tmp_path)
    assert model.spec.drive.design_model == "reduced" and model.has("plant_dynamics")
    assert not model.has("compensator") and len(dict(model.layout)["z"]) == 4  # the reduced model's Ψ
    good = plant(_Graphs(model), model, Sampler(model.spec, 3), 10)
    without = {"plant_dynamics": model.function("dynamics")}
    bad = plant(_Graphs(model, without), model, Sampler(model.spec, 3), 10)
    assert [r.passed for r in good] == [True] and good[0].error < 1e-8
    assert [r.passed for r in bad] == [False] and bad[0].error > 1e-4
    extended = built(COMPLETE)
    rows = plant(_Graphs(extended), extended, Sampler(extended.spec, 3, extended.extra_state), 5)
    assert [r.passed for r in rows] == [True, True]
    broken = plant(_Graphs(extended, without), extended,
                   Sampler(extended.spec, 3, extended.extra_state), 5)
    assert not any(r.passed for r in broken)


def test_design_on_the_complete_model_refused_when_the_extension_is_out_of_reach(tmp_path, capsys):
    """A 7-joint arm's complete model needs q^(10): the builder says so before the extension runs."""
    text = (ROOT / "models" / "panda_elastic_complete.yaml").read_text(encoding="utf-8")
    text = mutate(text, "  design_model: reduced ", "  design_model: complete ")
    run_bad(tmp_path, capsys, text, contains=("up to order 10 (per joint: 10, 9, 8, 7, 6, 5, 4)",
                                              "at least 21 compensator states", "design_model: reduced"))


def test_design_model_needs_the_complete_coupling(tmp_path, capsys):
    text = mutate(TEXT, "  coupling: complete ", "  coupling: reduced\n  design_model: complete\n ")
    run_bad(tmp_path, capsys, text, field="elastic.design_model", contains=("needs coupling: complete",))


def _antagonistic_rate(spec, reference, ratios, order, x, u):
    """[q̇; q̈; ṗ; p̈; ṡ; s̈] on Pinocchio with two rotor joints per joint, φ_a = n (p + s/2),
    φ_b = n (s/2 − p): the inertia and bias on [q; p; s] are Tᵀ M T and Tᵀ b, and the generalized
    forces those of the transmission, −F(s) g(φ) − D q̇ on the links, τ − F(s) g(−φ) on p and
    (τ_k − h(φ, s)) / 2 on s (f, g, h evaluated from the model's own expressions)."""
    pin = pinocchio()
    n, at = spec.n, spec.antagonistic
    q, dq, p, dp, s, ds = np.split(x, 6)
    tau, tau_k = np.split(u, 2)
    phi = q - p
    ratio = np.diag(ratios)
    transform = np.block([[np.eye(n), np.zeros((n, 2 * n))], [np.zeros((n, n)), ratio, ratio / 2],
                          [np.zeros((n, n)), -ratio, ratio / 2]])

    def each(exprs, **values):
        return np.array([float(e.xreplace({getattr(at, k): sympy.Float(v[i]) for k, v in values.items()}))
                         for i, e in enumerate(exprs)])
    f, g, g_neg, h = each(at.f, s=s), each(at.g, phi=phi), each(at.g, phi=-phi), each(at.h, phi=phi, s=s)
    friction = np.array([_value(link.joint.damping, spec) for link in spec.robot.links])
    forces = np.concatenate([-f * g - friction * dq, tau - f * g_neg, (tau_k - h) / 2])
    data = reference.createData()

    def theirs(ours_order):
        out = np.empty_like(ours_order)
        out[order] = ours_order
        return out
    qa, va = theirs(transform @ np.concatenate([q, p, s])), theirs(transform @ np.concatenate([dq, dp, ds]))
    mass = pin.crba(reference, data, qa)
    mass = (np.triu(mass) + np.triu(mass, 1).T)[np.ix_(order, order)]
    bias = pin.nle(reference, data, qa, va)[order]
    acc = np.linalg.solve(transform.T @ mass @ transform, forces - transform.T @ bias)
    return np.concatenate([dq, acc[:n], dp, acc[n:2 * n], ds, acc[2 * n:]])


def test_antagonistic_complete_plant_is_pinocchio_with_two_rotor_joints_per_joint():
    """The compiled plant_dynamics of planar2_antagonistic_complete against Pinocchio (100 states, 1e-10
    relative): the seed's H_a, H_b coupling of both motors' rotors, in the (p, s) coordinates."""
    model = built(ROOT / "models" / "planar2_antagonistic_complete.yaml")
    spec = model.spec
    library = committed_library(spec.name)
    reference, ratios, order = oracle(spec, True, motors=2)
    rng = np.random.default_rng(4)
    params = [np.array(model.parameter_defaults)] if spec.runtime_parameters else []
    worst = 0.0
    for _ in range(STATES):
        q = rng.uniform(-np.pi, np.pi, spec.n)
        x = np.concatenate([q, rng.uniform(-3, 3, spec.n), q - rng.uniform(-0.3, 0.3, spec.n), rng.uniform(-3, 3, spec.n),
                            rng.uniform(1, 3, spec.n), rng.uniform(-2, 2, spec.n)])
        u = np.concatenate([rng.uniform(-20, 20, spec.n), rng.uniform(-5, 5, spec.n)])
        ours = library.call("plant_dynamics", x, u, *params)[0]
        worst = max(worst, relative_error(ours, _antagonistic_rate(spec, reference, ratios, order, x, u)))
    assert worst <= 1e-10


def test_antagonistic_design_on_the_complete_model_is_refused(tmp_path, capsys):
    text = (ROOT / "models" / "planar2_antagonistic_complete.yaml").read_text(encoding="utf-8")
    text = mutate(text, "  design_model: reduced ", "  design_model: complete ")
    run_bad(tmp_path, capsys, text, field="antagonistic.design_model",
            contains=("not available", "design_model: reduced"))
