"""Actuator limits and time scaling (`limits`, `vsagen retime`; issue 20, seed 000).

planar2_vsa's experiment needs up to 17.89 N m on joint 1 (at t = 0.961 s); with |tau| <= 17 N m it
is reported (which joint, when, by how much, for how long) and retimed uniformly, y_c(t) = y(t/c):
c = 1.227 brings the peak to the limit. The retimed jets are checked by the committed C feedforward
of planar2_vsa (the compiled library, not the Python graphs retime used), and their consistency as
jets (each the derivative of the one before) by finite differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT
from oracles import committed_library
from vsagen.cli import main

VSA = ROOT / "models" / "planar2_vsa.yaml"
LIMITS = "limits: {tau: [17, 5]}\n"


def _model(tmp_path, source_path=VSA, limits=LIMITS, name="limited"):
    source = source_path.read_text()
    stem = source_path.stem
    path = tmp_path / f"{name}.yaml"
    path.write_text(source.replace(f"name: {stem}\n", f"name: {name}\n", 1) + limits)
    return path


def _columns(path):
    header = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {name: data[:, k] for k, name in enumerate(header)}


def _stack(columns, name, n=2):
    return np.column_stack([columns[f"{name}{i + 1}"] for i in range(n)])


def test_a_violation_is_reported_and_the_retimed_reference_fits(tmp_path, capsys):
    path = _model(tmp_path)
    assert main(["retime", str(path), "--check"]) == 1
    out = capsys.readouterr().out
    assert ("violated: tau[0] (joint j1): |tau_d| = 17.89 N m at t = 0.961 s, limit 17 N m: 0.8948 N m over "
            "(105.3 %") in out, out
    assert "tau[1]" not in out  # joint 2 stays within its 5 N m
    assert main(["retime", str(path), "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "retimed: time scaled by c = 1.22" in out, out
    retimed = tmp_path / "out" / "limited_retimed.csv"
    columns = _columns(retimed)
    # the committed C feedforward of the same arm along the retimed jets: within the limits, and at them
    library = committed_library("planar2_vsa")
    names = ("q_d", "dq_d", "ddq_d", "q3_d", "q4_d", "k_d", "dk_d", "ddk_d")
    jets = [_stack(columns, name) for name in names]
    p = np.array([1.5])
    tau = np.array([library.call("feedforward", *[j[k] for j in jets], p)[2] for k in range(len(columns["t"]))])
    peak = np.max(np.abs(tau), axis=0) / np.array([17.0, 5.0])
    assert np.all(peak <= 1 + 1e-9) and peak[0] >= 0.999, peak
    assert main(["retime", str(path), "--check", "--jets", str(retimed)]) == 0
    assert "within the limits: peak 100.0 % of the limit of tau[0]" in capsys.readouterr().out


def test_retimed_jets_are_the_slowed_reference(tmp_path):
    """y_c(t) = y(t/c): each jet is the derivative of the one before (central differences), and the
    duration grew by c."""
    path = _model(tmp_path)
    assert main(["retime", str(path), "-o", str(tmp_path)]) == 0
    columns = _columns(tmp_path / "limited_retimed.csv")
    t = columns["t"]
    dt = t[1] - t[0]
    assert abs(t[-1] / 5.0 - 1.227) < 2e-3
    for low, high in (("q_d", "dq_d"), ("dq_d", "ddq_d"), ("ddq_d", "q3_d"), ("k_d", "dk_d"), ("dk_d", "ddk_d")):
        a, b = _stack(columns, low), _stack(columns, high)
        derivative = (a[2:] - a[:-2]) / (2 * dt)
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(derivative - b[1:-1])) <= 1e-4 * scale, (low, high)


def test_a_reference_within_the_limits_is_left_alone(tmp_path, capsys):
    path = _model(tmp_path, limits="limits: {tau: [30, 10]}\n")
    assert main(["retime", str(path), "-o", str(tmp_path / "out")]) == 0
    assert "within the limits: peak" in capsys.readouterr().out
    assert not (tmp_path / "out").exists()


def test_a_limit_below_the_static_torque_cannot_be_retimed(tmp_path, capsys):
    path = _model(tmp_path, limits="limits: {tau: [15, 5]}\n")
    assert main(["retime", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "even 64 times slower" in err and "no time scaling helps" in err and "tau[0]" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("model, limits, message", [
    ("planar2_vsa", "limits: {tau: [17, -5]}\n", "limits must be positive and finite"),
    ("planar2_vsa", "limits: {tau: [17, 5, 3]}\n", "limits.tau"),
    ("planar2_vsa", "limits: {tau_k: 50}\n", "unknown key 'tau_k'"),
    ("planar2_elastic", "limits: {torque: 20}\n", "unknown key 'torque'"),
    ("planar2_elastic_complete", "limits: {tau: 20}\n", "not supported with the complete design model"),
])
def test_bad_limits_are_refused(tmp_path, capsys, model, limits, message):
    path = _model(tmp_path, ROOT / "models" / f"{model}.yaml", limits, "bad")
    assert main(["retime", str(path), "--check"]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.yaml:" in err, err


def test_retime_needs_limits_and_well_formed_jets(tmp_path, capsys):
    assert main(["retime", str(VSA), "--check"]) == 2
    assert "declares no 'limits'" in capsys.readouterr().err
    path = _model(tmp_path)
    jets = tmp_path / "jets.csv"
    jets.write_text("t,q_d1,q_d2\n0,0,0\n0.1,0,0\n")
    assert main(["retime", str(path), "--check", "--jets", str(jets)]) == 2
    assert "missing the column(s) dq_d1, dq_d2" in capsys.readouterr().err
    jets.write_text("t,q_d1\n0.1,0\n0,0\n")
    assert main(["retime", str(path), "--check", "--jets", str(jets)]) == 2
    assert "must increase strictly" in capsys.readouterr().err


@pytest.mark.parametrize("model, limits", [("planar2_elastic_damped", "limits: {tau: [17, 5]}\n"),
                                           ("planar2_antagonistic_exponential", "limits: {tau: [17, 4], tau_k: 2}\n")])
def test_every_kind_of_feedforward_is_retimed(tmp_path, capsys, model, limits):
    """The visco-elastic feedforward with its deflection state, the antagonistic pair (tau, tau_k):
    retimed, then within the limits by --check on the written jets."""
    path = _model(tmp_path, ROOT / "models" / f"{model}.yaml", limits, "kind")
    assert main(["retime", str(path), "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "violated:" in out and "retimed: time scaled by c = " in out, out
    assert main(["retime", str(path), "--check", "--jets", str(tmp_path / "kind_retimed.csv")]) == 0


def test_a_rigid_arm_is_retimed_from_a_csv_of_jets(tmp_path, capsys):
    """No experiment: the reference q_d = a sin(w t) as a CSV; the inverse dynamics is its feedforward,
    and the retimed samples sit at the times c t."""
    path = _model(tmp_path, ROOT / "models" / "planar2_rigid.yaml", "limits: {tau: [25, 8]}\n", "rigid")
    t = np.linspace(0.0, 2.0, 401)
    w, a = 2 * np.pi, np.array([0.8, 1.2])
    jets = {"q_d": np.sin(w * t)[:, None] * a, "dq_d": w * np.cos(w * t)[:, None] * a,
            "ddq_d": -w ** 2 * np.sin(w * t)[:, None] * a}
    columns = {"t": t} | {f"{name}{i + 1}": v[:, i] for name, v in jets.items() for i in range(2)}
    reference = tmp_path / "reference.csv"
    np.savetxt(reference, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns),
               comments="")
    assert main(["retime", str(path), "--jets", str(reference), "-o", str(tmp_path / "out")]) == 0
    out, err = capsys.readouterr()
    assert "violated:" in out and "retimed: time scaled by c = " in out, out
    # issue 43 item 14: values far outside the declared ranges (dq: [-3, 3], ddq: [-10, 10]) are named, not used
    # silently; q_d stays inside [-3.14159, 3.14159]
    assert "warning: " in err and "dq_d2 reaches 7.53982 at t = 0 s, outside its declared range [-3, 3]" in err, err
    assert "ddq_d2 reaches" in err and ": q_d1 reaches" not in err and ": q_d2 reaches" not in err
    retimed = _columns(tmp_path / "out" / "rigid_retimed.csv")
    c = retimed["t"][-1] / 2.0
    assert c > 1 and np.allclose(retimed["t"], c * t, rtol=1e-12)
    np.testing.assert_allclose(retimed["ddq_d2"], jets["ddq_d"][:, 1] / c ** 2, rtol=1e-12, atol=1e-12)
    assert main(["retime", str(path), "--check", "--jets", str(tmp_path / "out" / "rigid_retimed.csv")]) == 0


def test_limits_are_in_newtons_on_a_prismatic_joint(tmp_path, capsys):
    """planar2_elastic with a sliding second joint: its force limit and excess are in N, the revolute
    joint's in N m, in `retime`'s report and `info`'s limit line; `info`'s mode table gives q in rad and m."""
    source = (ROOT / "models" / "planar2_elastic.yaml").read_text().replace(
        "joint: {name: j2, type: revolute, axis: [0, 0, 1]", "joint: {name: j2, type: prismatic, axis: [1, 0, 0]")
    path = tmp_path / "planar2_elastic.yaml"
    path.write_text(source)
    limited = _model(tmp_path, path, "limits: {tau: [30, 0.5]}\n", "planar_rp")
    assert main(["retime", str(limited), "--check"]) == 1
    out = capsys.readouterr().out
    assert "against the limits |tau| <= [30, 0.5] (N m; N for joint 2)" in out, out
    assert "violated: tau[1] (joint j2): |tau_d| = " in out and " N at t = " in out and "limit 0.5 N: " in out, out
    assert main(["info", str(limited)]) == 0
    out = capsys.readouterr().out
    assert "limit: |tau| <= [30, 0.5] (N m; N for joint 2)" in out and "at q = [0, 0] (rad; m for joint 2): " in out
