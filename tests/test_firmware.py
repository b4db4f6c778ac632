"""Cortex-M cross builds of every shipped model, run under qemu and compared with the host build.

Targets (DESIGN.md section 4): Cortex-M4F in float on mps2-an386, Cortex-M7 in double on
mps2-an500, both -O2 -Werror with the strict flags. Without the toolchain these tests skip
with the reason locally and fail in CI (CI=true), where .ci/run installs it.

Float tolerance, per output element: the conditioning of the output is measured on the host
double build as its response to rounding the inputs at 2^-24 (random relative perturbations
of every input element, the worst of several draws), s = max |y(x(1 + 2^-24 r)) - y(x)|,
plus one float ulp of the value, 2^-24 |y|. A float evaluation rounds every intermediate
value too, which acts like further perturbations of the same size inside the graph; the
error allowed is FLOAT_FACTOR * s = 16 s. The worst ratio measured on the shipped models under the
default factor is 14.6 (planar2_vsa_complete; Panda elastic 1.4), printed by the test with -s.
Double: <= 1e-12 relative, as in `vsagen check`.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, ROOT, built
from vsagen.cli import main
from vsagen.tools.firmware import (DOUBLE_MATH, TARGETS, build, call_stack, firmware_functions, input_sequence, run,
                                   toolchain_missing, undefined_symbols,)
from vsagen.verify.ccompile import Library, compile_shared
from vsagen.verify.results import relative_error

MISSING = toolchain_missing()
IN_CI = os.environ.get("CI", "").lower() == "true"
FLOAT_FACTOR = 16.0
# planar2_elastic_complete: α and Q are the linearize stage's Lie derivatives along the extended
# flow (no structured form), with cancellations among terms of 1e8 inside (relative degree 6);
# float rounding inside the graph then costs up to 490 x the input-rounding spread (measured on
# the controller): its float build is not fit for firmware, and the model is built in double.
# panda_mixed: the wrist rows of tau_r'' = [M (v - alpha)]_R sum entries several times larger than
# themselves (1.3e5 vs 2.1e4 N m/s^2 measured), a cancellation the per-entry spread underestimates:
# worst error / spread 28 at step 0.
# planar3_mixed: the same kind, in the extended system's decoupling: at step 0 the controller's
# tau[0] = [Q^-1 (v - alpha)]_0 sums 6.5e3, -8.0e3, 1.5e3 and -2.4 into -104.5 (|terms| / |sum| 153),
# so float rounding inside is about 6e-8 * 1.6e4 = 1e-3 while the input spread gives 5e-5: worst
# error / spread 17.0 (5.0 before the jets' a = v' + gamma form rounded the same sums differently).
# panda_elastic: its controller_lqr adds K (x_d - x) with |K| up to 6e4 to the feedforward: the float
# feedforward's own rounding of theta_d (inside the graph, not an input) is amplified by K; at step 1 joint 6
# sums to 2.0e3 N m with an error of 1.09e-2 against a spread-based 1.02e-2: worst error / spread 17.1.
FLOAT_FACTORS = {"planar2_elastic_complete": 1024.0, "panda_mixed": 64.0, "planar3_mixed": 64.0, "panda_elastic": 32.0}
PERTURBATIONS = 8
STACK_TARGETS = {"panda_elastic": 8192, "planar2_elastic": 2048}


@pytest.fixture(scope="module")
def toolchain():
    if MISSING:
        if IN_CI:
            pytest.fail(f"Cortex-M toolchain required in CI: {MISSING}")
        pytest.skip(f"Cortex-M toolchain missing: {MISSING}")


_RUNS: dict = {}


def _build_and_run(path: Path, target: str, workdir: Path):
    model = built(path)
    result = run(build(model, target, workdir))
    precision = TARGETS[target].precision
    host = Library(compile_shared(workdir / f"{model.spec.name}.c", precision, workdir / "host.so", "-O2"),
                   result.manifest)
    return model, result, host


@pytest.fixture(scope="module")
def firmware(toolchain, tmp_path_factory):
    """(model path, target) -> (BuiltModel, FirmwareBuild after the qemu run, host Library).

    The first use builds every model for both targets, as many at once as there are CPUs
    (the compilers run in subprocesses); Panda's controllers take 5-20 s each."""
    if not _RUNS:
        jobs = [(p, t) for p in MODELS for t in sorted(TARGETS) if firmware_functions(built(p))]
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            futures = {job: pool.submit(_build_and_run, *job, tmp_path_factory.mktemp(f"{job[0].stem}-{job[1]}"))
                       for job in jobs}
            for job, future in futures.items():
                _RUNS[job] = future.result()

    def get(path: Path, target: str):
        if (path, target) not in _RUNS:
            pytest.skip(f"{path.stem} has neither controller nor computed_torque")
        return _RUNS[(path, target)]
    return get


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_m7_double_matches_host(firmware, path):
    model, result, host = firmware(path, "m7")
    sequence = input_sequence(model, "double")
    for name in result.functions:
        assert result.status[name] == [0] * sequence.steps, f"{name} status"
        for step, args in enumerate(sequence.inputs[name]):
            status, outputs = host.call_flat(name, *args)
            assert status == 0
            expected = np.concatenate([o.ravel(order="F") for o in outputs])
            assert relative_error(result.outputs[name][step], expected) <= 1e-12, f"{name} step {step}"


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_m4f_float_matches_host_within_conditioning(firmware, path):
    model, result, host_float = firmware(path, "m4f")
    _, _, host_double = firmware(path, "m7")
    sequence = input_sequence(model, "float")
    rng = np.random.default_rng(3)
    worst, factor = 0.0, FLOAT_FACTORS.get(path.stem, FLOAT_FACTOR)
    for name in result.functions:
        assert result.status[name] == [0] * sequence.steps, f"{name} status"
        for step, args in enumerate(sequence.inputs[name]):
            flat = lambda lib, a: np.concatenate([o.ravel(order="F") for o in lib.call_flat(name, *a)[1]])
            exact = flat(host_double, args)
            spread = np.zeros_like(exact)
            for _ in range(PERTURBATIONS):
                perturbed = [a * (1 + 2.0 ** -24 * rng.uniform(-1, 1, a.shape)) for a in args]
                spread = np.maximum(spread, np.abs(flat(host_double, perturbed) - exact))
            tolerance = factor * (spread + 2.0 ** -24 * np.abs(exact))
            for label, value in (("qemu", result.outputs[name][step]), ("host float", flat(host_float, args))):
                error = np.abs(value - exact)
                assert np.all(error <= tolerance), (f"{label} {name} step {step}: error {error} > {tolerance}, exact {exact}")
                worst = max(worst, float(np.max(error / tolerance * factor)))
    print(f"{path.stem}: worst float error / conditioning scale = {worst:.2f} (allowed {factor:g})")


@pytest.mark.parametrize("target", sorted(TARGETS))
@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_stack_within_stated_bound(firmware, path, target):
    model, result, _ = firmware(path, target)
    functions = {f["name"]: f for f in result.manifest["functions"]}
    for name in result.functions:
        symbol = functions[name]["symbol"]
        used = call_stack(result.stack, symbol, functions[name].get("calls", ()))
        assert used <= functions[name]["stack_bound"], f"{name}: {used} B > bound {functions[name]['stack_bound']} B"
        if model.spec.name in STACK_TARGETS:
            assert used <= STACK_TARGETS[model.spec.name], f"{name}: {used} B on {target}"
        assert result.instructions[name] > 0


def test_m4f_object_is_true_single_precision(firmware):
    path = ROOT / "models" / "planar2_elastic.yaml"
    _, result, _ = firmware(path, "m4f")
    undefined = undefined_symbols(result.model_object)
    assert not undefined & set(DOUBLE_MATH), f"double libm calls: {undefined & set(DOUBLE_MATH)}"
    assert {"sinf", "cosf"} <= undefined or "sincosf" in undefined  # GCC may pair sinf and cosf of one argument
    assert not any(s.startswith("__aeabi_d") for s in undefined), "software double arithmetic in the float build"


def test_instruction_counts_are_deterministic(firmware):
    path = ROOT / "models" / "planar2_elastic.yaml"
    _, first, _ = firmware(path, "m7")
    again = run(build(built(path), "m7", first.elf.parent.parent / "again"))
    assert again.instructions == first.instructions
    assert np.array_equal(again.outputs["controller"], first.outputs["controller"])


def test_firmware_report_works_from_any_directory(toolchain, tmp_path):
    """The harness is package data: the command finds it from a directory that has no firmware/ (the
    tests run the installed wheel, `make test`)."""
    import subprocess
    import sys

    import vsagen
    from vsagen.tools.firmware import default_firmware_dir
    assert (default_firmware_dir() / "main.c").is_file() and (default_firmware_dir() / "mps2.ld").is_file()
    if "site-packages" in vsagen.__file__:  # the installed wheel: its own copy, not the source tree's
        assert default_firmware_dir() == Path(vsagen.__file__).resolve().parent / "firmware"
    model = str(ROOT / "models" / "planar2_vsa.yaml")
    result = subprocess.run([sys.executable, "-m", "vsagen", "firmware-report", model, "--targets", "m4f",
                             "--controller-only"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    assert "planar2_vsa on Cortex-M4F" in result.stdout and not (tmp_path / "firmware").exists()


def test_firmware_report_command(toolchain, tmp_path, capsys):
    path = ROOT / "models" / "planar2_rigid.yaml"
    assert main(["firmware-report", str(path), "--targets", "m4f", "--workdir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "planar2_rigid on Cortex-M4F" in out and "computed_torque:" in out and "instructions per call" in out
    assert "max rate" in out and "168 MHz" in out
