"""Declared outputs (`outputs:`): task-space points and joint subsets of the elastic family.

- The flange output of panda_elastic_task is Pinocchio's panda_link8 placement (100 states).
- y = h(q), its jets and the top derivatives: z's first rows are h(q) of the committed C.
- A kinematic singularity (the stretched Panda, the folded planar arm) is SINGULAR_DECOUPLING,
  an unreachable tip is NOT_CONVERGED, never status 0.
- Every bad declaration is a one-line error with file, line and field.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, built
from oracles import committed_library, pinocchio, robots_dir
from test_bad_input import mutate, run_bad
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.families.model import GUARD_STATUSES
from vsagen.spec.schema import load_spec
from vsagen.tools import simulate
from vsagen.verify.results import relative_error

TIP = (ROOT / "models" / "planar2_elastic_tip.yaml").read_text(encoding="utf-8")
PANDA_TASK = ROOT / "models" / "panda_elastic_task.yaml"
SINGULAR, NOT_CONVERGED = GUARD_STATUSES["singular_decoupling"], GUARD_STATUSES["not_converged"]


def _x(q, n):
    """A state at rest with zero deflection."""
    return np.concatenate([q, np.zeros(n), q, np.zeros(n)])


def test_panda_flange_output_is_pinocchios_link8_placement():
    pin = pinocchio()
    library = committed_library("panda_elastic_task")
    spec = load_spec(PANDA_TASK)
    full = pin.buildModelFromUrdf(str(robots_dir() / "panda_description/urdf/panda.urdf"))
    reference = pin.buildReducedModel(full, [full.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")],
                                      pin.neutral(full))
    data, frame = reference.createData(), reference.getFrameId("panda_link8")
    rng = np.random.default_rng(8)
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(*np.array(spec.range("q")).T)
        pin.framesForwardKinematics(reference, data, q)
        z = library.call("psi", _x(q, 7) + np.concatenate([np.zeros(7), rng.normal(size=7), np.zeros(14)]))[0]
        worst = max(worst, relative_error(z[:3], data.oMf[frame].translation), relative_error(z[12:16], q[[2, 4, 5, 6]]))  # z: flange orders 0-3, then joints
    assert worst <= 1e-12, worst


def test_planar_tip_is_the_two_link_formula():
    library = committed_library("planar2_elastic_tip")
    q = np.array([0.3, 1.1])
    z = library.call("psi", _x(q, 2), [1.5])[0]
    tip = [0.5 * np.cos(0.3) + 0.4 * np.cos(1.4), 0.5 * np.sin(0.3) + 0.4 * np.sin(1.4)]
    np.testing.assert_allclose(z[:2], tip, rtol=1e-14)
    np.testing.assert_allclose(z[2:4], 0.0, atol=1e-15)  # at rest


def _flange_on_the_axis_of_joint_1() -> np.ndarray:
    """A Panda pose in the x-z plane (q1 = q3 = q5 = 0) with the flange at x = 0, on the axis of
    joint 1: that joint's column of the position Jacobian vanishes (a shoulder singularity).
    q2 by the secant method on the flange's x from the committed psi."""
    library = committed_library("panda_elastic_task")

    def flange_x(q2):
        return library.call("psi", _x(np.array([0, q2, 0, -1.5, 0, 1.5, 0.3]), 7))[0][0]
    a, b = 0.0, 0.5
    for _ in range(30):
        fa, fb = flange_x(a), flange_x(b)
        if fb == fa:
            break
        a, b = b, b - fb * (b - a) / (fb - fa)
    assert abs(flange_x(b)) < 1e-14
    return np.array([0, b, 0, -1.5, 0, 1.5, 0.3])


@pytest.mark.parametrize("name", ["panda_elastic_task", "planar2_elastic_tip"])
def test_kinematic_singularity_is_singular_decoupling(name):
    """The Panda with its flange on the axis of joint 1; the planar arm stretched (q2 = 0)."""
    q = _flange_on_the_axis_of_joint_1() if name == "panda_elastic_task" else np.array([0.4, 0.0])
    library = committed_library(name)
    n = len(q)
    extra = [[1.5]] if name == "planar2_elastic_tip" else []
    code, _ = library.call_flat("linearizing_control", _x(q, n), np.ones(n), *extra)
    assert code == SINGULAR
    inputs = [name_ for name_, _, _ in library.functions["controller"].inputs]
    jets = [np.zeros(r * c) for name_, r, c in library.functions["controller"].inputs[1:len(inputs) - len(extra)]]
    code, _ = library.call_flat("controller", _x(q, n), *jets, *extra)
    assert code == SINGULAR
    code, _ = library.call_flat("linearizing_control", _x(q + 0.3, n), np.ones(n), *extra)
    assert code == 0


def test_unreachable_tip_is_not_converged():
    """|tip| = 1.2 m > l1 + l2 = 0.9 m: no q has h(q) = y_0, Newton's residual stays large."""
    library = committed_library("planar2_elastic_tip")
    z = np.concatenate([[1.2, 0.0], np.zeros(6)])
    code, _ = library.call_flat("psi_inv", z, np.array([0.2, 0.8]), [1.5])
    assert code == NOT_CONVERGED


def test_psi_inv_finds_the_branch_next_to_the_guess():
    """Elbow up and elbow down reach the same tip; the guess picks one."""
    library = committed_library("planar2_elastic_tip")
    for q in (np.array([0.2, 1.0]), np.array([1.2, -1.0])):
        z = library.call("psi", _x(q, 2), [1.5])[0]
        x = library.call("psi_inv", z, q + 0.05, [1.5])[0]
        np.testing.assert_allclose(x, _x(q, 2), atol=1e-10)


OUTPUT_LINE = "  - {name: tip, frame: link2, point: [l2, 0, 0], axes: [x, y]}"


@pytest.mark.parametrize("new, field, contains", [
    ("  - {name: tip, frame: link9, point: [l2, 0, 0], axes: [x, y]}", "outputs[0].frame", ("unknown frame 'link9'",)),
    ("  - {name: tip, frame: link2, point: [l2, 0, 0], axes: [x, x]}", "outputs[0].axes[1]", ("listed twice",)),
    ("  - {name: tip, frame: link2, point: [l2, 0, 0]}", "outputs", ("3 components but the model has 2",)),
    ("  - {name: tip, frame: link2, axes: [x]}", "outputs", ("1 components but the model has 2",)),
    ("  - {name: x, joints: [j1, j2]}", "outputs[0].name", ("reserved",)),
    ("  - {name: tip, joints: [j1, j3]}", "outputs[0].joints[1]", ("unknown joint 'j3'",)),
    ("  - {name: tip, joints: [j1, j2], frame: link2}", "outputs[0]", ("exactly one of",)),
    ("  - {name: tip, joints: [j1, j2], axes: [x]}", "outputs[0].axes", ("belongs to a frame output",)),
    ("  - {name: a, joints: [j1]}\n  - {name: b, joints: [j1]}", "outputs", ("joint j1 is in two joint outputs",)),
    ("  - {name: a, joints: [j1]}\n  - {name: a, joints: [j2]}", "outputs[1]", ("used twice",)),
    ("  - {name: a, joints: [j1]}\n  - {name: A, joints: [j2]}", "outputs[1]", ("differing in case only",)),
    ("  - {name: q, joints: [j2, j1]}", "outputs[0]", ("reference input 'q_d'", "the family's functions")),
    ("  - {name: a, joints: [j1]}\n  - {name: da, joints: [j2]}", "outputs[1]", ("reference input 'da_d'",
                                                                              "output 'a'")),
])
def test_bad_output_declarations(tmp_path, capsys, new, field, contains):
    text = mutate(TIP, OUTPUT_LINE, new)
    run_bad(tmp_path, capsys, text, field=field, contains=contains)


def test_outputs_of_another_family_are_refused(tmp_path, capsys):
    base = (ROOT / "models" / "planar2_antagonistic_cubic.yaml").read_text(encoding="utf-8")
    text = base + "outputs:\n  - {name: a, joints: [j1, j2]}\n"
    run_bad(tmp_path, capsys, text, field="outputs", contains=("not yet for 'antagonistic'",))


TIP_LINE = "  - {name: tip, frame: link2, point: [0.4, 0, 0], axes: [x, y]}\n"
TIP_EXPERIMENT = """  guess: [0.3, 1.2]
  transient: 0.5
  reference:
    tip:
      initial: [0.5, 0.5]
      moves:
        - {to: [0.3, 0.6], start: 0.5, duration: 1.0}
"""
EXPERIMENTS = {  # models not shipped: a tip output on the rigid and the vsa planar arms
    "planar2_rigid": TIP_EXPERIMENT + "  initial_error: {tip: [0.01, -0.01]}\n  expect: {position: 1.0e-3}\n",
    "planar2_vsa": TIP_EXPERIMENT + """    k:
      initial: [120, 80]
      sine: {amplitude: [40, 30], frequency: 0.25, start: 0.25, ramp: 0.5}
  initial_error: {tip: [0.01, -0.01], k: [10, 5]}
  expect: {position: 2.0e-3, stiffness: 1.0e-3}
""",
}


@pytest.mark.parametrize("base", sorted(EXPERIMENTS))
def test_a_task_output_on_another_family_builds_checks_and_tracks(base, tmp_path, capsys):
    """Operational-space control of the rigid planar arm, and the vsa arm's tip beside its
    stiffness k: build, every check of `vsagen check` (the Lie-derivative chains of y included),
    and the closed loop meeting its bounds."""
    text = (ROOT / "models" / f"{base}.yaml").read_text(encoding="utf-8")
    text = mutate(text, f"name: {base}\n", "name: tip_model\n")
    text = mutate(text, "  q: [-3.14159, 3.14159]\n", "  q: [[-3.14159, 3.14159], [0.3, 2.8]]\n")
    text = (text[:text.index("experiment:")] if "experiment:" in text else text)
    # (the base's control.laws are motor-side laws of q, which a model of declared outputs refuses)
    text = "".join(line for line in text.splitlines(keepends=True) if not line.startswith("  laws: "))
    text += "outputs:\n" + TIP_LINE + "experiment:\n  duration: 2.0\n" + EXPERIMENTS[base]
    path = tmp_path / "tip_model.yaml"
    path.write_text(text, encoding="utf-8")
    assert main(["build", str(path), "-o", str(tmp_path / "generated" / "tip_model")]) == 0
    assert main(["check", str(path), "--root", str(tmp_path / "generated")]) == 0
    assert "top derivatives: alpha + Q u = d/dt z (FD)" in capsys.readouterr().out
    model = built(path)
    assert [name for name, _ in model.chains] == ["tip"] + (["k"] if base == "planar2_vsa" else [])
    with tempfile.TemporaryDirectory() as work:
        result = simulate.run(model, model.spec.experiment, simulate.compile_library(render(model), Path(work)))
    assert result.failures() == [] and result.output_names == ("tip_x", "tip_y")


def test_simulate_needs_references_for_declared_outputs(tmp_path, capsys):
    """Without an experiment a declared-output model has no reference to track: exit 2 and one line;
    with `--experiment FILE` the references are read for its outputs, and `--initial-error` takes
    an output's name and size."""
    text = TIP[:TIP.index("# `vsagen simulate` default")].replace("control:\n", "control:\n  rate: 1000\n")
    path = tmp_path / "tip.yaml"
    path.write_text(text, encoding="utf-8")
    assert main(["simulate", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "needs an experiment with a reference for each of them (tip)" in err and err.count("\n") == 1
    experiment = tmp_path / "experiment.yaml"
    experiment.write_text(TIP[TIP.index("experiment:"):], encoding="utf-8")
    assert main(["simulate", str(path), "--experiment", str(experiment), "--initial-error", "tip=0.02,0",
                 "--duration", "1.5", "-o", str(tmp_path / "out"), "--no-plots", "--quiet"]) == 0
    assert "initial error tip [0.02, 0.0]" in capsys.readouterr().out
    assert main(["simulate", str(path), "--experiment", str(experiment), "--initial-error", "q=0.02",
                 "-o", str(tmp_path / "out"), "--quiet"]) == 2
    assert "unknown output 'q'; use tip" in capsys.readouterr().err
