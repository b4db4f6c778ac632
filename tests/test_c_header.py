"""The header's scalar types and the sampled law's rate (issue 42, items 1 and 2).

- Every header typedefs its own `<model>_real` / `<model>_int` and defines no `casadi_real`: a double
  model (planar2_elastic) and a float one (link1_elastic) share one C99 and one C++17 translation
  unit under -Wall -Wextra -Werror (and the float warnings), both libraries linked, each function's
  result equal to its CasADi graph; a double array passed to the float model fails to compile.
- `<model>_controller_checked(dt, ...)`: at the built period bit for bit `controller_flat`, at
  another one (or NaN) `<MODEL>_ERR_RATE_MISMATCH` with the outputs untouched, in both precisions.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import vsagen
from vsagen.emit.rate_check import RATE_MISMATCH, RATE_TOLERANCE
from vsagen.families.samples import arguments
from vsagen.spec.sampling import Sampler
from vsagen.verify.ccompile import FLOAT_FLAGS, Library, compile_shared, compiler

ROOT = Path(__file__).resolve().parent.parent
MODELS = {"planar2_elastic": "double", "link1_elastic": "float"}
TU_FUNCTION = "psi"  # called from the shared translation unit (well conditioned in float: ~1e-7)
TU_TOLERANCE = {"double": 1e-12, "float": 1e-5}
STRICT = ("-Wall", "-Wextra", "-Werror", *FLOAT_FLAGS)


@pytest.fixture(scope="module")
def builds(tmp_path_factory) -> dict[str, tuple[vsagen.Model, Path, Library]]:
    """Each model rendered in its precision of MODELS and compiled once: (model, directory, library)."""
    directory = tmp_path_factory.mktemp("two-precisions")
    out = {}
    for name, precision in MODELS.items():
        model = vsagen.load(ROOT / "models" / f"{name}.yaml")
        files = model.render(precision).as_dict()
        for file in (f"{name}.c", f"{name}.h"):
            (directory / file).write_text(files[file])
        shared = compile_shared(directory / f"{name}.c", precision, directory / f"lib{name}.so")
        out[name] = (model, directory, Library(shared, json.loads(files["manifest.json"])))
    return out


def _inputs(model: vsagen.Model, name: str, precision: str, seed: int = 3) -> list[np.ndarray]:
    dtype = np.float32 if precision == "float" else np.float64
    built = model.built
    return [np.asarray(a, dtype=float) for a in
            arguments(built, built.generated(name), Sampler(built.spec, seed, built.extra_state), dtype)]


def _c_array(name: str, values: np.ndarray, real: str, precision: str) -> str:
    suffix = "f" if precision == "float" else ""
    return f"static {real} {name}[{values.size}] = {{{', '.join(float(v).hex() + suffix for v in values.ravel())}}};"


def _program(builds, language: str) -> str:
    """Calls `TU_FUNCTION` of every model from one translation unit and prints the outputs as hex."""
    lines = [f'#include "{name}.h"' for name in MODELS] + ["#include <stdio.h>", "int main(void) {", "  int status = 0;"]
    for name, precision in MODELS.items():
        model, _, library = builds[name]
        real = f"{name}_real"
        info = library.functions[TU_FUNCTION]
        for (arg, _, _), value in zip(info.inputs, _inputs(model, TU_FUNCTION, precision)):
            lines.append("  " + _c_array(f"{name}_{arg}", value, real, precision))
        outputs = [(o, r * c) for o, r, c in info.outputs]
        lines += [f"  static {real} {name}_{o}[{size}];" for o, size in outputs]
        lines.append(f"  static {real} {name}_work[{name.upper()}_SZ_WORK_MAX];")
        call = ", ".join([f"{name}_{a}" for a, _, _ in info.inputs] + [f"{name}_{o}" for o, _ in outputs]
                         + [f"{name}_work"])
        lines.append(f"  status |= {name}_{TU_FUNCTION}_flat({call});")
        for o, size in outputs:
            cast = "(double)" if precision == "float" else ""
            lines.append(f'  for (int i = 0; i < {size}; ++i) printf("{name} %a\\n", {cast}{name}_{o}[i]);')
    lines += ['  printf("status %d\\n", status);', "  return 0;", "}"]
    return "\n".join(lines) + "\n"


def _cxx() -> str:
    for name in ("c++", "g++", "clang++"):
        if shutil.which(name):
            return name
    pytest.fail("no C++ compiler (c++, g++ or clang++)")


def _compile(builds, source: Path, language: str) -> subprocess.CompletedProcess:
    directory = builds["planar2_elastic"][1]
    tool, standard = (compiler(), "-std=c99") if language == "c" else (_cxx(), "-std=c++17")
    libraries = [f"-l{name}" for name in MODELS]
    return subprocess.run([tool, standard, "-Wpedantic", *STRICT, f"-I{directory}", str(source), "-o",
                           str(source.with_suffix("")), f"-L{directory}", *libraries, f"-Wl,-rpath,{directory}",
                           "-lm"], capture_output=True, text=True)


@pytest.mark.parametrize("language", ["c", "cpp"])
def test_headers_of_two_precisions_share_a_translation_unit(builds, tmp_path, language):
    source = tmp_path / f"both.{language}"
    source.write_text(_program(builds, language))
    compiled = _compile(builds, source, language)
    assert compiled.returncode == 0, compiled.stderr
    lines = subprocess.run([str(source.with_suffix(""))], capture_output=True, text=True, check=True).stdout.split("\n")
    assert "status 0" in lines
    for name, precision in MODELS.items():
        model = builds[name][0]
        got = np.array([float.fromhex(line.split()[1]) for line in lines if line.startswith(f"{name} ")])
        graph = model.function(TU_FUNCTION)  # the CasADi graph the C was printed from
        expected = np.concatenate([np.array(v).ravel(order="F") for v in
                                   graph.call([ca.DM(a) for a in _inputs(model, TU_FUNCTION, precision)])])
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(got, expected, rtol=TU_TOLERANCE[precision],
                                   atol=TU_TOLERANCE[precision] * scale)
    header = (builds["link1_elastic"][1] / "link1_elastic.h").read_text()
    assert "typedef float link1_elastic_real;" in header and "casadi_real\n" not in header
    assert "#define casadi_real" not in header and "#define casadi_int" not in header


@pytest.mark.parametrize("language", ["c", "cpp"])
def test_werror_refuses_a_double_array_for_the_float_model(builds, tmp_path, language):
    """Where both headers once declared the float model with the first header's `casadi_real`."""
    source = tmp_path / f"wrong.{language}"
    source.write_text(_program(builds, language).replace(
        "static link1_elastic_real link1_elastic_x[", "static planar2_elastic_real link1_elastic_x["))
    compiled = _compile(builds, source, language)
    assert compiled.returncode != 0
    assert "link1_elastic_psi_flat" in compiled.stderr or "link1_elastic_x" in compiled.stderr, compiled.stderr
    assert "incompatible" in compiled.stderr or "cannot convert" in compiled.stderr, compiled.stderr


@pytest.mark.parametrize("name", list(MODELS))
def test_controller_checked_refuses_another_period(builds, name):
    model, directory, library = builds[name]
    precision = MODELS[name]
    period = 1.0 / model.built.spec.control_rate
    header = (directory / f"{name}.h").read_text()
    suffix = "f" if precision == "float" else ""
    assert f"#define {name.upper()}_CONTROL_PERIOD {0.001}{suffix}\n" in header
    assert f"#define {name.upper()}_CONTROL_RATE_HZ 1000.0{suffix}\n" in header
    assert f"#define {name.upper()}_ERR_RATE_MISMATCH {RATE_MISMATCH[1]}\n" in header
    for seed in range(3):
        inputs = _inputs(model, "controller", precision, seed)
        status, expected = library.call_flat("controller", *inputs)
        assert status == 0
        for dt in (period, period * (1 + RATE_TOLERANCE / 4), period * (1 - RATE_TOLERANCE / 4)):
            checked, outputs = library.call_checked(dt, *inputs)
            assert checked == 0 and all(np.array_equal(a, b) for a, b in zip(outputs, expected)), dt
        for dt in (period * (1 + 4 * RATE_TOLERANCE), period * (1 - 4 * RATE_TOLERANCE), 2 * period, 0.0, np.nan):
            checked, outputs = library.call_checked(dt, *inputs)
            assert checked == RATE_MISMATCH[1], dt
            assert all(np.all(o == 12345.0) for o in outputs), dt  # untouched
    assert library.rate_check == {"symbol": f"{name}_controller_checked", "law": "controller", "rate_hz": 1000.0,
                                  "period_s": period, "relative_tolerance": RATE_TOLERANCE, "status": "rate_mismatch"}
