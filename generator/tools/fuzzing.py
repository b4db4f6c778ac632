"""libFuzzer targets and sanitizer builds of the generated C (issue 9, the run-time side).

`render_harness` turns a model's manifest (plus nominal inputs drawn inside the declared
ranges and, when known, the domain statuses each function may return) into the C source of a
fuzz harness (templates/fuzz_harness.c.j2) that drives every flat-API function of the model:
the first input byte picks the function, the second the flags (0xFF: NULL work), then every
input element is decoded from a mode byte and its payload (nominal, raw IEEE bits, a special
constant such as NaN, ±Inf, ±0, subnormals, DBL_MAX; scaled nominal values; small and
subnormal integers). The harness asserts the flat API's contract on every call and aborts on
a violation, so libFuzzer (or the standalone replay main) reports it as a crash.

The same source builds two ways: `build_fuzzer` with clang `-fsanitize=fuzzer,address,undefined
-fno-sanitize-recover=undefined` for libFuzzer, and `build_standalone` with
`-fsanitize=address,undefined -fno-sanitize-recover=all` and a main() that replays a pack file
of crafted inputs (`crafted_inputs`: the nominal call, NULL work, and every input element set
to each of EDGE_VALUES in turn) — the guard and NaN cases in C, under the sanitizers.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..emit.codegen import _environment
from ..emit.escape import FreeText
from ..families.model import GUARD_STATUSES, BuiltModel
from ..spec.sampling import Sampler

FUZZ_FLAGS = ("-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=undefined")
SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer")
# The generated C is kept at -O0: clang -O1 with UBSan takes minutes on the Panda files
# (measured: panda_rigid > 300 s at -O1, 10 s at -O0) and the checks do not need speed.
OPTIMIZE = "-O0"
HARNESS_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-g")
MODEL_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-g")

# Special constants the mode-2 byte indexes (C literals per precision).
SPECIALS = {
    "double": ["NAN", "-NAN", "INFINITY", "-INFINITY", "0.0", "-0.0", "0x1p-1074", "-0x1p-1074", "0x1p-1030",
               "0x1p-1022", "-0x1p-1022", "1e-300", "-1e-300", "1e-150", "1e150", "1e300", "-1e300",
               "0x1.fffffffffffffp+1023", "-0x1.fffffffffffffp+1023", "0x1p-52", "1.0", "-1.0"],
    "float": ["NAN", "-NAN", "INFINITY", "-INFINITY", "0.0f", "-0.0f", "0x1p-149f", "-0x1p-149f", "0x1p-140f",
              "0x1p-126f", "-0x1p-126f", "1e-37f", "-1e-37f", "1e-19f", "1e19f", "1e37f", "-1e37f",
              "0x1.fffffep+127f", "-0x1.fffffep+127f", "0x1p-23f", "1.0f", "-1.0f"],
}
# Values the crafted inputs put into each input element in turn: non-finite (must give status
# 1), and zeros, subnormals, tiny and huge values (k -> 0+, sigma -> 0, overflow; must give a
# status, or status 0 with finite outputs).
NONFINITE_VALUES = (math.nan, math.inf, -math.inf)
EDGE_VALUES = NONFINITE_VALUES + (0.0, -0.0, 5e-324, -5e-324, 1e-310, 1e-300, -1e-300, 1e300, -1e300,
                                  1.7976931348623157e308, -1.7976931348623157e308)
NULL_WORK_FLAG = 0xFF
HEADER = 2  # function index, flags


class FuzzError(RuntimeError):
    pass


def clang() -> str | None:
    for name in ("clang", "clang-14", "clang-15", "clang-16"):
        if shutil.which(name):
            return name
    return None


_MISSING: dict[str, str | None] = {}


def fuzzer_missing(workdir: Path) -> str | None:
    """Why libFuzzer targets cannot be built here (None when a test program links and runs)."""
    if "reason" in _MISSING:
        return _MISSING["reason"]
    cc = clang()
    reason = None
    if cc is None:
        reason = "clang not found (apt-get install clang libclang-rt-14-dev)"
    else:
        workdir.mkdir(parents=True, exist_ok=True)
        source = workdir / "probe.c"
        source.write_text("#include <stddef.h>\n#include <stdint.h>\n"
                          "int LLVMFuzzerTestOneInput(const uint8_t* d, size_t n);\n"
                          "int LLVMFuzzerTestOneInput(const uint8_t* d, size_t n) { (void)d; (void)n; return 0; }\n")
        result = subprocess.run([cc, *FUZZ_FLAGS, str(source), "-o", str(workdir / "probe")],
                                capture_output=True, text=True)
        if result.returncode != 0:
            reason = (f"{cc} cannot link -fsanitize=fuzzer (the libFuzzer runtime is in libclang-rt-14-dev): "
                      f"{result.stderr.strip()[-300:]}")
    _MISSING["reason"] = reason
    return reason


# ---- the harness --------------------------------------------------------------------------------

def _dtype(precision: str):
    return np.float32 if precision == "float" else np.float64


def _literal(value: float, precision: str) -> str:
    return float(value).hex() + ("f" if precision == "float" else "")


def nominal_inputs(model: BuiltModel, manifest: dict, seed: int = 7) -> dict[str, list[float]]:
    """Per function, one point inside the declared ranges (the Sampler's; z = Psi(x) of a sampled
    state), flattened and rounded to the precision."""
    sampler = Sampler(model.spec, seed, model.extra_state)
    dtype = _dtype(manifest["precision"])
    nominal = {}
    for f in manifest["functions"]:
        values = [sampler.value(i["name"], i["rows"] * i["cols"]) for i in f["inputs"]]
        names = [i["name"] for i in f["inputs"]]
        if "z" in names and model.has("psi"):
            psi = model.function("psi")
            state = [sampler.value(psi.name_in(k), psi.nnz_in(k)) for k in range(psi.n_in())]
            values[names.index("z")] = np.asarray(psi(*state)).ravel()
        nominal[f["name"]] = [float(v) for v in np.concatenate(values).astype(dtype)] if values else []
    return nominal


def domain_statuses(model: BuiltModel) -> dict[str, list[str]]:
    """The domain statuses (4-7) each function's guard can return."""
    return {g.name: [g.guard.name_out(k) for k in range(g.guard.n_out())] if g.guard is not None else []
            for g in model.functions}


def harness_context(manifest: dict, nominal: dict[str, list[float]],
                    domains: dict[str, list[str]] | None = None) -> dict:
    precision = manifest["precision"]
    codes = manifest["status_codes"]
    base = [codes["ok"], codes["nonfinite_input"], codes["nonfinite_output"], codes["null_argument"]]
    functions = []
    for f in manifest["functions"]:
        allowed = base + ([codes[s] for s in domains[f["name"]]] if domains is not None
                          else list(GUARD_STATUSES.values()))
        n_in, n_out = len(f["inputs"]), len(f["outputs"])
        args = [f"in[{k}]" for k in range(n_in)] + [f"out[{k}]" for k in range(n_out)] + ["work"]
        values = nominal[f["name"]]
        functions.append({
            "name": f["name"], "flat_symbol": f["flat_symbol"], "call_args": ", ".join(args),
            "n_in": n_in, "n_out": n_out, "sz_work": f["sz_work"],
            "in_sizes": [i["rows"] * i["cols"] for i in f["inputs"]] or [0],
            "out_sizes": [o["rows"] * o["cols"] for o in f["outputs"]] or [0],
            "nominal": [_literal(v, precision) for v in values] or ["0"],
            "allowed": sum(1 << s for s in sorted(set(allowed))),
        })
    return {"banner": FreeText(manifest["generated_by"]), "model": manifest["model"], "precision": precision,
            "functions": functions, "specials": SPECIALS[precision], "n_status": max(codes.values()),
            "max_in": max(f["n_in"] for f in functions), "max_out": max(f["n_out"] for f in functions)}


def render_harness(manifest: dict, nominal: dict[str, list[float]], domains: dict[str, list[str]] | None = None) -> str:
    return _environment().get_template("fuzz_harness.c.j2").render(harness_context(manifest, nominal, domains))


# ---- inputs --------------------------------------------------------------------------------------

def encode(index: int, elements, precision: str = "double", null_work: bool = False) -> bytes:
    """Bytes the harness decodes as: function `index`, each element None (nominal) or a value (raw bits)."""
    pack = "<f" if precision == "float" else "<d"
    out = bytearray([index, NULL_WORK_FLAG if null_work else 0])
    for value in elements:
        out += b"\x00" if value is None else b"\x01" + struct.pack(pack, value)
    return bytes(out)


def input_count(function: dict) -> int:
    return sum(i["rows"] * i["cols"] for i in function["inputs"])


def max_len(manifest: dict) -> int:
    """Longest useful input: header, then a mode byte and raw payload for every element."""
    real = 4 if manifest["precision"] == "float" else 8
    return HEADER + (1 + real) * max(input_count(f) for f in manifest["functions"])


def crafted_inputs(manifest: dict, values=EDGE_VALUES) -> list[bytes]:
    """Per function: the nominal call, the call with NULL work, each element set to each of `values`."""
    precision = manifest["precision"]
    records = []
    for index, f in enumerate(manifest["functions"]):
        count = input_count(f)
        records.append(encode(index, [None] * count, precision))
        records.append(encode(index, [None] * count, precision, null_work=True))
        for position in range(count):
            for value in values:
                elements = [None] * count
                elements[position] = value
                records.append(encode(index, elements, precision))
    return records


def write_pack(records: list[bytes], path: Path) -> Path:
    with open(path, "wb") as out:
        for record in records:
            out.write(struct.pack("<I", len(record)) + record)
    return path


def write_corpus(records: list[bytes], directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    for k, record in enumerate(records):
        (directory / f"seed{k:05d}").write_bytes(record)
    return directory


# ---- builds and runs -----------------------------------------------------------------------------

def _run(command: list[str], timeout: float, env: dict | None = None) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired as exc:
        raise FuzzError(f"{' '.join(command)}: no exit after {timeout} s") from exc


def _check(command: list[str]) -> None:
    result = _run(command, timeout=900)
    if result.returncode != 0:
        raise FuzzError(f"{' '.join(command)}\n{result.stderr}")


def _clang() -> str:
    cc = clang()
    if cc is None:
        raise FuzzError("clang not found (apt-get install clang libclang-rt-14-dev)")
    return cc


def compile_model(generated: Path, workdir: Path, flags: tuple[str, ...] = SANITIZE_FLAGS,
                  select: tuple[str, ...] = ()) -> Path:
    """The committed generated/<model>/<model>.c as an object, strict warnings, -O0, with `flags`
    (`select`: only these functions, through <MODEL>_SELECT / <MODEL>_WITH_<FN>)."""
    model = generated.name
    upper = model.upper()
    selected = (f"-D{upper}_SELECT", *(f"-D{upper}_WITH_{fn.upper()}" for fn in select)) if select else ()
    workdir.mkdir(parents=True, exist_ok=True)
    obj = workdir / f"{model}{'_fuzz' if flags == FUZZ_FLAGS else ''}.o"
    _check([_clang(), *MODEL_FLAGS, OPTIMIZE, *flags, *selected, "-c", str(generated / f"{model}.c"), "-o", str(obj)])
    return obj


def _link(sources: list[tuple[Path, tuple[str, ...]]], objects: list[Path], output: Path,
          flags: tuple[str, ...]) -> Path:
    cc = _clang()
    compiled = []
    for source, extra in sources:
        obj = output.parent / f"{output.name}_{source.stem}.o"
        _check([cc, *HARNESS_FLAGS, "-O1", *flags, *extra, "-c", str(source), "-o", str(obj)])
        compiled.append(obj)
    _check([cc, *flags, *map(str, compiled), *map(str, objects), "-lm", "-o", str(output)])
    return output


def _harness_file(harness: str, workdir: Path, name: str) -> Path:
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / f"{name}.c"
    path.write_text(harness, encoding="utf-8")
    return path


def build_fuzzer(generated: Path, harness: str, workdir: Path) -> Path:
    """The libFuzzer target: harness + the model, -fsanitize=fuzzer,address,undefined."""
    source = _harness_file(harness, workdir, f"fuzz_{generated.name}")
    obj = compile_model(generated, workdir, FUZZ_FLAGS)
    return _link([(source, (f"-I{generated}",))], [obj], workdir / f"fuzz_{generated.name}", FUZZ_FLAGS)


def build_standalone(generated: Path, harness: str, workdir: Path, model_object: Path | None = None) -> Path:
    """The harness with its replay main(), under ASan+UBSan (no libFuzzer)."""
    source = _harness_file(harness, workdir, f"replay_{generated.name}")
    obj = model_object or compile_model(generated, workdir)
    return _link([(source, (f"-I{generated}", "-DVF_STANDALONE"))], [obj], workdir / f"replay_{generated.name}",
                 SANITIZE_FLAGS)


def build_firmware_replay(generated: Path, fw_data: str, workdir: Path, firmware_dir: Path,
                          model_object: Path | None = None) -> Path:
    """firmware/main.c with a rendered fw_data.h, for the host (-DFW_HOST, firmware/host.c), under ASan+UBSan."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "fw_data.h").write_text(fw_data, encoding="utf-8")
    obj = model_object or compile_model(generated, workdir)
    include = (f"-I{workdir}", f"-I{generated}", "-DFW_HOST")
    return _link([(firmware_dir / "main.c", include), (firmware_dir / "host.c", ())], [obj],
                 workdir / f"fw_{generated.name}", SANITIZE_FLAGS)


def run_firmware_replay(executable: Path, precision: str = "double", timeout: float = 300) -> dict:
    """(function, step) -> (status, output values) from main.c's `out` lines."""
    result = _run([str(executable)], timeout=timeout, env=sanitizer_environment())
    log = result.stdout + result.stderr
    if result.returncode != 0 or "runtime error" in log or "done" not in result.stdout.split():
        raise FuzzError(f"{executable} exited {result.returncode}\n{log[-6000:]}")
    width, unpack = (16, ">d") if precision == "double" else (8, ">f")
    rows = {}
    for line in result.stdout.splitlines():
        fields = line.split()
        if fields and fields[0] == "out":
            values = [struct.unpack(unpack, bytes.fromhex(h.rjust(width, "0")))[0] for h in fields[4:]]
            rows[(fields[1], int(fields[2]))] = (int(fields[3]), values)
    return rows


@dataclass(frozen=True)
class FuzzRun:
    executions: int
    exec_per_second: int
    seconds: float
    log: str


_DONE = re.compile(r"^#(\d+)\s+DONE\b.*?exec/s:\s*(\d+)", re.MULTILINE)
_UNITS = re.compile(r"stat::number_of_executed_units:\s*(\d+)")
_TIME = re.compile(r"Done (\d+) runs in (\d+) second")


def sanitizer_environment() -> dict[str, str]:
    env = dict(os.environ)
    env["ASAN_OPTIONS"] = "abort_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1"
    env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1"
    return env


def run_fuzzer(executable: Path, corpus: Path, max_length: int, runs: int, max_total_time: int, seed: int = 1,
               timeout: float | None = None) -> FuzzRun:
    """Run libFuzzer for at most `runs` executions or `max_total_time` seconds; raise with the log on a crash."""
    command = [str(executable), f"-seed={seed}", f"-runs={runs}", f"-max_total_time={max_total_time}",
               f"-max_len={max_length}", "-timeout=10", "-rss_limit_mb=2048", "-use_value_profile=1",
               "-len_control=0", "-print_final_stats=1", f"-artifact_prefix={executable.parent}/", str(corpus)]
    result = _run(command, timeout=timeout or max_total_time * 4 + 60, env=sanitizer_environment())
    log = result.stdout + result.stderr
    if result.returncode != 0:
        raise FuzzError(f"{' '.join(command)} exited {result.returncode}\n{log[-6000:]}")
    units, done = _UNITS.search(log), _DONE.search(log)
    if not units or not done:
        raise FuzzError(f"no final statistics in the libFuzzer log\n{log[-3000:]}")
    took = _TIME.search(log)
    return FuzzRun(int(units.group(1)), int(done.group(2)), float(took.group(2)) if took else float("nan"), log)


def run_standalone(executable: Path, pack: Path, timeout: float = 300) -> dict[int, int]:
    """Replay a pack file under the sanitizers; the count of each status (raises on any failure)."""
    result = _run([str(executable), str(pack)], timeout=timeout, env=sanitizer_environment())
    log = result.stdout + result.stderr
    if result.returncode != 0 or "runtime error" in log or "ERROR: AddressSanitizer" in log:
        raise FuzzError(f"{executable} {pack} exited {result.returncode}\n{log[-6000:]}")
    counts = {}
    for line in result.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "status":
            counts[int(parts[1])] = int(parts[2])
    return counts
