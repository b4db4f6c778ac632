"""Elastic joints: seed 002's closed forms, Pinocchio as the oracle for the Panda, bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT
from oracles import committed_library, pinocchio, robots_dir
from vsagen.cli import main
from vsagen.errors import UserError
from vsagen.linearize.engine import ControlAffineSystem, OutputBlock, linearize
from vsagen.spec.sampling import Sampler
from vsagen.spec.schema import load_spec
from vsagen.verify.results import relative_error

LINK1 = ROOT / "models" / "link1_elastic.yaml"
PANDA = ROOT / "models" / "panda_elastic.yaml"
I, MGL, K, J = 0.031, 0.8, 31.0, 0.004  # models/link1_elastic.yaml


def seed002(x):
    """Seed 002, single-link flexible joint: z1..z4, a(x), the decoupling IJ/K and Ψ⁻¹."""
    x1, x2, x3, x4 = x
    z3 = -MGL / I * np.sin(x1) - K / I * (x1 - x3)
    z4 = -MGL / I * x2 * np.cos(x1) - K / I * (x2 - x4)
    a = (MGL / I * np.sin(x1) * (x2 ** 2 + MGL / I * np.cos(x1) + K / I)
         + K / I * (x1 - x3) * (K / I + K / J + MGL / I * np.cos(x1)))
    return np.array([x1, x2, z3, z4]), a, K / (I * J)


def seed002_inverse(z):
    z1, z2, z3, z4 = z
    return np.array([z1, z2, z1 + I / K * (z3 + MGL / I * np.sin(z1)),
                     z2 + I / K * (z4 + MGL / I * z2 * np.cos(z1))])


@pytest.fixture(scope="module")
def link1(tmp_path_factory):
    return committed_library("link1_elastic", tmp_path_factory.mktemp("link1"))


def test_link1_matches_seed002_closed_forms(link1):
    sampler = Sampler(load_spec(LINK1), seed=11)
    for _ in range(100):
        x = sampler.state()
        z, a, decoupling = seed002(x)
        assert relative_error(link1.call("psi", x)[0], z) <= 1e-12
        assert relative_error(link1.call("decoupling", x)[0], [decoupling]) <= 1e-12
        assert relative_error(link1.call("alpha", x)[0], [a]) <= 1e-12
        assert relative_error(link1.call("psi_inv", z)[0], seed002_inverse(z)) <= 1e-12
        v = sampler.range("q4")
        assert relative_error(link1.call("linearizing_control", x, v)[0], [I * J / K * (v[0] - a)]) <= 1e-12


@pytest.fixture(scope="module")
def panda(tmp_path_factory):
    """Our Panda elastic C next to Pinocchio's reduced Panda (fingers locked)."""
    pin = pinocchio()
    full = pin.buildModelFromUrdf(str(robots_dir() / "panda_description/urdf/panda.urdf"))
    locked = [full.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
    reference = pin.buildReducedModel(full, locked, pin.neutral(full))
    spec = load_spec(PANDA)
    order = np.array([reference.joints[reference.getJointId(j)].idx_v for j in spec.joint_names])
    assert list(order) == list(range(7))
    return spec, committed_library("panda_elastic", tmp_path_factory.mktemp("panda")), reference


def test_panda_elastic_acceleration_and_jerk_match_pinocchio(panda):
    """q̈ = ABA(q, q̇, K(θ − q) − D q̇) and q^[3] from Pinocchio's analytical ABA derivatives:
    q^[3] = ∂q̈/∂q q̇ + ∂q̈/∂q̇ q̈ + M⁻¹ (K (θ̇ − q̇) − D q̈)."""
    pin = pinocchio()
    spec, library, model = panda
    data = model.createData()
    stiffness = np.array([6000.0, 6000.0, 5000.0, 5000.0, 2500.0, 2500.0, 2500.0])
    damping = np.asarray(model.damping)
    sampler = Sampler(spec, seed=21)
    worst_acc = worst_jerk = 0.0
    for _ in range(100):
        x = sampler.state()
        q, dq, theta, dtheta = np.split(x, 4)
        tau = stiffness * (theta - q) - damping * dq
        ddq = pin.aba(model, data, q, dq, tau)
        pin.computeABADerivatives(model, data, q, dq, tau)
        minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
        q3 = data.ddq_dq @ dq + data.ddq_dv @ ddq + minv @ (stiffness * (dtheta - dq) - damping * ddq)
        z = library.call("psi", x)[0]
        worst_acc = max(worst_acc, relative_error(z[14:21], ddq))
        worst_jerk = max(worst_jerk, relative_error(z[21:28], q3))
    assert worst_acc <= 1e-9, worst_acc
    assert worst_jerk <= 1e-8, worst_jerk


def test_panda_stiffness_in_model_is_the_one_the_oracle_uses():
    spec = load_spec(PANDA)
    assert [float(k) for k in spec.transmission.stiffness] == [6000.0, 6000.0, 5000.0, 5000.0, 2500.0, 2500.0, 2500.0]


@pytest.mark.parametrize("field, value, message", [
    ("stiffness", "[800.0, 0.0]", "stiffness must be positive"),
    ("stiffness", "-5", "stiffness must be positive"),
    ("motor_inertia", "[0.05, -0.03]", "motor_inertia must be positive"),
    ("motor_damping", "-0.1", "motor_damping must be non-negative"),
])
def test_nonpositive_transmission_is_rejected(tmp_path, capsys, field, value, message):
    source = (ROOT / "models" / "planar2_elastic.yaml").read_text()
    lines = [f"  {field}: {value}" if line.startswith(f"  {field}:") else line for line in source.splitlines()]
    path = tmp_path / "bad.yaml"
    path.write_text("\n".join(lines) + "\n")
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and f"field 'elastic.{field}'" in err and "bad.yaml:" in err
    assert not (tmp_path / "out").exists()


def test_elastic_section_required(tmp_path, capsys):
    source = (ROOT / "models" / "planar2_elastic.yaml").read_text()
    path = tmp_path / "bad.yaml"
    path.write_text(source.replace("elastic:\n", "elastik:\n"))
    assert main(["info", str(path)]) == 2
    assert "Did you mean 'elastic'" in capsys.readouterr().err


def test_output_without_relative_degree_is_reported():
    """An output the input never reaches: a clear error naming the output and the inputs."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    system = ControlAffineSystem(x, u, p, ca.vertcat(x[1], -x[0]), ca.vertcat(0, 0),
                                 (OutputBlock("y", x[0]),), ("tau[0]",))
    with pytest.raises(UserError, match=r"output y\[0\] has no relative degree.*tau\[0\]"):
        linearize(system, [(np.array([0.1, 0.2]), np.zeros(0))])


def test_structurally_singular_decoupling_is_named():
    """Two outputs, one input reaching only the first: Q is structurally singular."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    system = ControlAffineSystem(x, u, p, ca.vertcat(0, 0), ca.vertcat(ca.horzcat(1, 0), ca.horzcat(1, 0)),
                                 (OutputBlock("y", x),), ("a", "b"))
    result = linearize(system, [(np.array([0.1, 0.2]), np.zeros(0))])
    assert result.defect and "structurally singular" in result.defect and "inputs that reach no output: b" in result.defect


def test_numerically_singular_decoupling_is_named():
    """Q = [[1, 1], [1, 1]] is structurally regular but singular everywhere."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    system = ControlAffineSystem(x, u, p, ca.vertcat(0, 0), ca.vertcat(ca.horzcat(1, 1), ca.horzcat(1, 1)),
                                 (OutputBlock("y", x),), ("a", "b"))
    result = linearize(system, [(np.array([0.1, 0.2]), np.zeros(0))])
    assert result.defect and "numerically singular at every one of 1 sample points" in result.defect


def test_info_reports_relative_degrees_and_full_linearization(capsys):
    assert main(["info", str(PANDA)]) == 0
    out = capsys.readouterr().out
    assert "output q: relative degree 4 for each of its 7 components" in out
    assert "full state linearization: sum of relative degrees 28 = dim x" in out
