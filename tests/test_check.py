"""`vsagen check` on every shipped model, and the checks themselves catching real faults."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import MODELS, ROOT, built
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.emit.writer import write_output
from vsagen.verify.check import run_checks
from vsagen.verify.consistency import richardson
from vsagen.verify.observer import period


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_every_check_passes_on_shipped_models(path):
    model = built(path)
    results = run_checks(model, ROOT / "generated" / model.spec.name, f"models/{path.name}", samples=10)
    failed = [f"{r.name}: {r.error} > {r.tolerance} {r.detail}" for r in results if not r.passed]
    assert not failed, failed
    names = {r.name for r in results}
    linearization = {"top derivatives: alpha + Q u = d/dt z (FD)", "Q = d(top derivatives)/du (FD, vs max|top|)",
                     "linearizing_control, dynamics: tops = v (FD, vs max|alpha|)"}
    family_checks = {"rigid": {"dM/dt - 2C skew (FD)", "inverse(forward(tau)) = tau"},
                     "elastic": linearization | {"psi_inv(psi(x)) = x"},
                     "vsa": linearization | {"psi_inv(psi(x)) = x"},
                     "antagonistic": linearization,
                     "mixed": linearization | {"psi_inv(psi(x)) = x", "compensator dxi = the xi rows of dynamics"},
                     }[model.spec.family]
    if model.zero_dynamics is not None:  # input-output linearization only (visco-elastic joints): no psi_inv
        family_checks = (family_checks - {"psi_inv(psi(x)) = x"}) | {
            "feedforward reproduces the jets (FD, vs max|alpha|)",
            "zero dynamics: reported eigenvalues and tracking poles = closed loop's at 5 equilibria (FD)"}
    assert {"strict compile (double)", "strict compile (float)"} | family_checks <= names
    if model.has("observer_step"):
        assert {"dynamics_load = dynamics + M^-1 tau_ext in the ddq rows",
                f"observer: tau_ext_hat = tau_ext (1 - exp(-L t)), constant load, dt = {period(model):.3g} s (vs load)"
                } <= names
    if model.spec.compensate_load and model.has("psi"):
        law = "controller_continuous" if model.has("controller_continuous") else "controller"
        assert {f"{law} under tau_ext_hat: tops of dynamics_load = v (vs max|alpha|)"} <= names
        if model.has("feedforward"):
            assert "feedforward under tau_ext_hat reproduces the jets of dynamics_load (vs max|alpha|)" in names


def test_check_json_report(tmp_path, capsys):
    path = ROOT / "models" / "planar2_closed_form.yaml"
    assert main(["check", str(path), "--json", "--samples", "2"]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = report["planar2_closed_form"]
    assert all(r["passed"] for r in rows) and any(r["error"] is not None for r in rows)


def test_inconsistent_bias_formula_is_caught(tmp_path):
    """A closed-form N whose Coriolis part does not belong to M fails the split check."""
    source = (ROOT / "models" / "planar2_closed_form.yaml").read_text()
    wrong = source.replace("(2*dq1*dq2 + dq2**2)", "(3*dq1*dq2 + dq2**2)")
    assert wrong != source
    path = tmp_path / "planar2_closed_form.yaml"
    path.write_text(wrong)
    from vsagen.families import build_model
    from vsagen.spec.schema import load_spec
    model = build_model(load_spec(path))
    write_output(render(model), tmp_path / "out")
    results = {r.name: r for r in run_checks(model, tmp_path / "out", str(path), samples=5)}
    assert not results["N - g - C dq linear in dq (friction only)"].passed
    assert results["inverse(forward(tau)) = tau"].passed  # M and N still form a consistent inverse pair
    assert results[f"{tmp_path / 'out'} is current"].passed


def test_stale_output_is_not_compiled(tmp_path):
    """A directory that is not a fresh rendering is never compiled or loaded: check stops there."""
    path = ROOT / "models" / "planar2_rigid.yaml"
    results = run_checks(built(path), tmp_path / "none", str(path), samples=5)
    assert [(r.name, r.passed) for r in results] == [(f"{tmp_path / 'none'} is current", False),
                                                      ("compile, load and numeric checks", False)]


def test_check_where_you_built(tmp_path, capsys):
    """`vsagen check MODEL --output DIR` checks what `vsagen build MODEL -o DIR` wrote; a stale DIR fails
    with the command that rebuilds it; --output with several models is refused."""
    path = ROOT / "models" / "planar2_vsa.yaml"
    out = tmp_path / "a" / "b" / "out"
    assert main(["build", str(path), "-o", str(out)]) == 0
    assert main(["check", str(path), "--output", str(out), "--samples", "2"]) == 0
    assert "all checks passed" in capsys.readouterr().out
    header = out / "planar2_vsa.h"
    header.write_text(header.read_text().replace("#define", "#define  ", 1))
    assert main(["check", str(path), "--output", str(out), "--samples", "2"]) == 1
    printed = capsys.readouterr().out
    assert f"run: vsagen build {path} -o {out}" in printed and "CHECKS FAILED" in printed
    assert main(["check", str(path), str(path), "--output", str(out)]) == 2
    assert "option --output: the directory of one build" in capsys.readouterr().err


def test_richardson_is_fourth_order():
    exact = np.cos(0.3)
    errors = [abs(richardson(lambda t: np.sin(0.3 + t), h) - exact) for h in (1e-1, 5e-2)]
    assert errors[1] < errors[0] / 12  # ratio 16 for O(h^4)


def test_info_prints_layout_and_operation_counts(capsys):
    assert main(["info", str(ROOT / "models" / "planar2_rigid.yaml")]) == 0
    out = capsys.readouterr().out
    assert "x (4): q[0:2], dq[2:4]" in out and "params (1): m2=1.5" in out
    lines = out.splitlines()
    table = lines[lines.index("functions:") + 2:]
    counts = dict(line.split()[:2] for line in table[:[line.split()[0] for line in table].index("total") + 1])
    assert int(counts["mass_matrix"]) == built(ROOT / "models" / "planar2_rigid.yaml").function(
        "mass_matrix").n_instructions()


def test_a_decoupling_off_by_a_tenth_of_a_percent_fails_the_finite_difference_check(monkeypatch):
    """The FD check of Q (measured against the size of the top derivatives it differences) still sees
    Q scaled by 1.001."""
    from vsagen.verify import consistency
    exact = consistency.Chains.q_matrix
    monkeypatch.setattr(consistency.Chains, "q_matrix", lambda self, x, p: 1.001 * exact(self, x, p))
    path = ROOT / "models" / "planar2_elastic.yaml"
    model = built(path)
    results = run_checks(model, ROOT / "generated" / model.spec.name, f"models/{path.name}", samples=5)
    check = next(r for r in results if r.name.startswith("Q = d(top derivatives)/du"))
    assert not check.passed, (check.error, check.tolerance)


def test_a_compile_beyond_its_budget_is_stopped_with_a_message(monkeypatch, capsys):
    """Issue 43 item 8: `check` of a 20-joint chain compiled for more than 9 minutes. The two precisions now
    compile side by side, each within 60 s + 4 x (its size / 40 kB/s); beyond it the compiler is killed
    and the check fails naming the file, its size and the budget."""
    import vsagen.verify.ccompile as ccompile

    monkeypatch.setattr(ccompile, "COMPILE_SECONDS_BASE", 0.0)
    monkeypatch.setattr(ccompile, "COMPILE_SECONDS_PER_BYTE", 1e-9)
    assert main(["check", str(ROOT / "models" / "planar2_rigid.yaml"), "--samples", "2"]) == 1
    out = capsys.readouterr().out
    assert "planar2_rigid.c (0.1 MB) took longer than its budget of 0 s; stopped" in out, out


def _children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (from /proc/<p>/stat: pid (comm) state ppid ...)."""
    import os
    found = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/stat") as stat:
                fields = stat.read().rpartition(")")[2].split()
        except (OSError, ValueError):
            continue
        if entry.isdigit() and int(fields[1]) == pid:
            found.append(int(entry))
    return found


def _running(pid: int) -> bool:
    """Whether `pid` exists and is not a zombie (a killed orphan is reaped by whoever adopts it)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rpartition(")")[2].split()[0] not in ("Z", "X")
    except OSError:
        return False


def test_an_interrupted_compile_kills_the_compilers_it_started(tmp_path, monkeypatch):
    """Issue 43 probe (M6): `check` ended by SIGTERM left gcc's cc1 running, orphaned: the interrupt killed
    the compiler driver only. Each driver now leads a process group of its own, killed as a whole: the
    interrupt is injected while the driver's cc1 compiles a C file of 0.9 MB (10-20 s of cc1 here)."""
    import time
    import vsagen.verify.ccompile as ccompile

    source = tmp_path / "slow.c"
    source.write_text("double f(double x) {\n  double y = x;\n" + "".join(
        f"  y = y * 1.0001 + x * {k}.5 / (1.0 + y * y);\n" for k in range(20000)) + "  return y;\n}\n")
    seen = []

    def interrupted(command, source, output, process):
        deadline = time.monotonic() + 30
        while not _children(process.pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        seen.extend(_children(process.pid))
        raise KeyboardInterrupt

    monkeypatch.setattr(ccompile, "_finished", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ccompile.compile_all([(source, "double", tmp_path / "slow.so")])
    assert seen, "the compiler started no program"
    deadline = time.monotonic() + 3  # SIGKILL: at once (cc1 left alone would run for seconds more)
    while any(_running(pid) for pid in seen) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_running(pid) for pid in seen), [open(f"/proc/{p}/cmdline").read() for p in seen if _running(p)]
