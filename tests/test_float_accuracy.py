"""The float figures of every function (issue 42, item 7): the graph replayed in float32 rounds as the
float C does, the manifest, header, README and `info` state the figures, `build` warns in one line on
stderr about a float function that keeps fewer than 4 digits, and `check` holds the compiled float C
to the stated figure (and fails a figure that understates it)."""

from __future__ import annotations

import ctypes
import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.emit.codegen import render
from vsagen.emit.cprinter import print_body
from vsagen.families.float_accuracy import FLOAT_UNIT, WARN_DIGITS, float_accuracy, replay_float
from vsagen.verify.ccompile import FLOAT_FLAGS, STRICT_FLAGS, Library, compile_shared, compiler
from vsagen.verify.rounding import FLOAT_FLOOR, ILL_STATED_FACTOR, STATED_FACTOR, stated_checks

ILL = "planar2_elastic_complete"  # its float linearizing_control keeps 1.3 digits (4.7e-2)


def _compiled_float(tmp_path, function: ca.Function):
    """`function` printed for float and compiled with the strict float flags: f(x0, r0)."""
    printed = print_body(function, "float", "float")
    source = tmp_path / "f.c"
    source.write_text("#include <math.h>\nvoid f(const float* x0, float* r0) {\n" + "\n".join(printed.declarations)
                      + "\n" + "\n".join(printed.lines) + "\n}\n")
    library = tmp_path / "libf.so"
    subprocess.run([compiler(), *STRICT_FLAGS, *FLOAT_FLAGS, "-O1", "-fPIC", "-shared", str(source), "-o",
                    str(library), "-lm"], check=True)
    return ctypes.CDLL(str(library)).f


def test_the_float_replay_rounds_every_operation_as_the_float_c(tmp_path):
    """Bit for bit on arithmetic (a rounded product, quotient and sum each), at 64 seeded inputs."""
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(x[0] * x[1] + x[2] / x[0] - 3.7 * x[1], (x[0] - x[1]) ** 2, 1 / x[2], ca.if_else(x[0] < x[1], x[2], 0))
    function = ca.Function("f", [x], [y])
    values = np.random.default_rng(5).uniform(0.5, 3.0, (3, 64)).astype(np.float32)
    (replayed,) = replay_float(function, [values])
    f = _compiled_float(tmp_path, function)
    pointer = ctypes.POINTER(ctypes.c_float)
    for k in range(values.shape[1]):
        xs, out = np.ascontiguousarray(values[:, k]), np.zeros(4, dtype=np.float32)
        f(xs.ctypes.data_as(pointer), out.ctypes.data_as(pointer))
        assert np.array_equal(out, replayed[:, k]), k
    exact = np.array(function(values.astype(float))).astype(np.float32)
    assert not np.array_equal(exact, replayed)  # rounded in float: not the double result


def test_the_manifest_header_and_readme_state_the_figures():
    model = built(ROOT / "models" / "link1_elastic.yaml")
    files = render(model, "float").as_dict()
    stated = json.loads(files["manifest.json"])["float_accuracy"]
    assert stated == float_accuracy(model)  # deterministic: the same figures again
    assert list(stated) == [g.name for g in model.functions]
    for name, a in stated.items():
        assert FLOAT_UNIT <= a["relative_error"] < 1e-5  # link1: 5.8 to 7.2 digits
        assert a["significant_digits"] == round(-np.log10(a["relative_error"]), 1)
        text = f"float: relative error {a['relative_error']:.1e}, {a['significant_digits']} significant digits"
        assert text in files["link1_elastic.h"], name
    assert stated == json.loads(render(model, "double").as_dict()["manifest.json"])["float_accuracy"]
    assert f"| {stated['alpha']['relative_error']:.1e} ({stated['alpha']['significant_digits']}) |" in files["README.md"]


def test_build_warns_in_one_line_about_a_float_function_of_few_digits(tmp_path):
    vsagen = [sys.executable, "-m", "vsagen", "build"]
    ill = subprocess.run([*vsagen, str(ROOT / "models" / f"{ILL}.yaml"), "-o", str(tmp_path / "ill"), "--precision",
                          "float"], capture_output=True, text=True)
    assert ill.returncode == 0, ill.stderr
    stated = json.loads((tmp_path / "ill" / "manifest.json").read_text())["float_accuracy"]
    lines = [line for line in ill.stderr.splitlines() if "significant digits" in line]
    figure = stated["linearizing_control"]
    assert len(lines) == 1 and lines[0].startswith(
        f"{ILL}: warning: in float, linearizing_control {figure['significant_digits']:.1f} (relative error "
        f"{figure['relative_error']:.1e})"), ill.stderr
    assert "significant digits" not in ill.stdout
    few = [name for name, a in stated.items() if a["significant_digits"] < WARN_DIGITS]
    assert few and all(name in lines[0] for name in few)
    double = subprocess.run([*vsagen, str(ROOT / "models" / f"{ILL}.yaml"), "-o", str(tmp_path / "double")],
                            capture_output=True, text=True)
    fine = subprocess.run([*vsagen, str(ROOT / "models" / "link1_elastic.yaml"), "-o", str(tmp_path / "fine"),
                           "--precision", "float"], capture_output=True, text=True)
    assert double.returncode == fine.returncode == 0
    assert "significant digits" not in double.stderr + fine.stderr  # a double build, and 5.8 digits at worst


def test_info_shows_the_float_figures():
    info = subprocess.run([sys.executable, "-m", "vsagen", "info", str(ROOT / "models" / f"{ILL}.yaml")],
                          capture_output=True, text=True, check=True).stdout
    row = next(line for line in info.splitlines() if line.strip().startswith("linearizing_control "))
    figure = json.loads((ROOT / "generated" / ILL / "manifest.json").read_text())["float_accuracy"]["linearizing_control"]
    assert f"{figure['relative_error']:.1e}" in row and f"{figure['significant_digits']:.1f}*" in row


def test_check_holds_the_float_c_to_the_stated_figure(tmp_path):
    """On the ill-conditioned model (linearizing_control 4.7e-2): the compiled float C at the figures'
    own points within STATED_FACTOR of every stated figure, and figures a thousand times smaller fail."""
    model = built(ROOT / "models" / f"{ILL}.yaml")
    files = render(model, "float").as_dict()
    for suffix in (".c", ".h"):
        (tmp_path / f"{ILL}{suffix}").write_text(files[f"{ILL}{suffix}"])
    library = Library(compile_shared(tmp_path / f"{ILL}.c", "float", tmp_path / f"lib{ILL}.so", "-O0"),
                      json.loads(files["manifest.json"]))
    stated = json.loads(files["manifest.json"])["float_accuracy"]
    held = {r.name.split()[2]: r for r in stated_checks(model, library, stated)}
    assert set(held) == set(stated) and all(r.passed for r in held.values()), held
    for name, r in held.items():
        factor = STATED_FACTOR if stated[name]["significant_digits"] >= WARN_DIGITS else ILL_STATED_FACTOR
        assert r.tolerance == max(FLOAT_FLOOR, factor * stated[name]["relative_error"]), name
    assert held["linearizing_control"].error > 1e-3  # the compiled C is as ill-conditioned as stated
    understated = {name: {"relative_error": a["relative_error"] / 1e3, "significant_digits": 9.0}
                   for name, a in stated.items()}
    failed = [r.name.split()[2] for r in stated_checks(model, library, understated) if not r.passed]
    assert "linearizing_control" in failed


@pytest.mark.parametrize("name", ["panda_elastic", ILL])
def test_the_committed_manifest_states_every_function(name):
    manifest = json.loads((ROOT / "generated" / name / "manifest.json").read_text())
    assert set(manifest["float_accuracy"]) == {f["name"] for f in manifest["functions"]}
