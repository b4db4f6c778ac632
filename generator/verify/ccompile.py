"""Compile generated C with the strict flags and call it through ctypes.

`Library.call` goes through CasADi's external ABI (arg/res pointer arrays, a work array of
the size `_work` reports); `Library.call_flat` through the flat firmware API with its status
code and a caller-provided work buffer of `<FN>_SZ_WORK` reals; `Library.call_checked` through
the sampled law's `<model>_controller_checked(dt, ...)` (manifest `rate_check`).
"""

from __future__ import annotations

import ctypes
import shutil
import os
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
FLOAT_FLAGS = ("-Wdouble-promotion", "-Wfloat-conversion")


class CompileError(RuntimeError):
    pass


def compiler() -> str:
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    raise CompileError("no C compiler found (cc, gcc or clang)")


def strict_flags(precision: str) -> tuple[str, ...]:
    return STRICT_FLAGS + (FLOAT_FLAGS if precision == "float" else ())


# The compile budget: gcc -O1 compiles the generated C at about 40 kB/s here (2 cores); a build may take
# four times that, plus a minute, before it is stopped with a message (a 12 MB C, the largest a model
# may have: 21 min).
COMPILE_SECONDS_PER_BYTE, COMPILE_SECONDS_BASE = 4 / 40e3, 60.0


def compile_budget(source: Path) -> float:
    """Seconds a compile of `source` may take (`COMPILE_SECONDS_PER_BYTE`, `COMPILE_SECONDS_BASE`)."""
    return COMPILE_SECONDS_BASE + COMPILE_SECONDS_PER_BYTE * Path(source).stat().st_size


def compile_shared(source: Path, precision: str, output: Path, optimize: str = "-O1") -> Path:
    """Compile one generated .c into a shared library with the strict warning flags (`compile_all`)."""
    built = compile_all([(source, precision, output)], optimize)[0]
    if isinstance(built, CompileError):
        raise built
    return built


def compile_all(jobs: list[tuple[Path, str, Path]], optimize: str = "-O1") -> list[Path | CompileError]:
    """Compile each (source, precision, output) into a shared library, the compilers side by side, each
    within its `compile_budget`; per job the library or why it failed. The compilers' own temporary
    files go beside each output (TMPDIR), so that they leave with its directory even when a compiler is
    killed midway. Each compiler driver leads a process group of its own, with the programs it runs (gcc's
    cc1, as, ld): one over its budget, or all on an interrupt (Ctrl-C, SIGTERM's exception), are killed as
    a group before this returns or the interrupt propagates (killing the driver alone left cc1 running)."""
    started = []
    try:
        for source, precision, output in jobs:
            command = [compiler(), *strict_flags(precision), optimize, "-fPIC", "-shared", str(source), "-o",
                       str(output), "-lm"]
            started.append((command, source, output, subprocess.Popen(
                command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                env=dict(os.environ, TMPDIR=str(Path(output).resolve().parent)))))
        return [_finished(command, source, output, process) for command, source, output, process in started]
    finally:
        for *_, process in started:
            if process.poll() is None:  # not reaped: its pid is still the group's id
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def _finished(command: list[str], source: Path, output: Path, process: subprocess.Popen) -> Path | CompileError:
    budget = compile_budget(source)
    try:
        _, stderr = process.communicate(timeout=budget)
    except subprocess.TimeoutExpired:
        return CompileError(f"compiling {Path(source).name} ({Path(source).stat().st_size / 1e6:.1f} MB) took longer "
                            f"than its budget of {budget:.0f} s; stopped")
    return output if process.returncode == 0 else CompileError(f"{' '.join(command)}\n{stderr}")


@dataclass(frozen=True)
class FunctionInfo:
    name: str
    symbol: str
    inputs: tuple[tuple[str, int, int], ...]
    outputs: tuple[tuple[str, int, int], ...]


def functions_from_manifest(manifest: dict) -> dict[str, FunctionInfo]:
    return {f["name"]: FunctionInfo(
        f["name"], f["symbol"],
        tuple((i["name"], i["rows"], i["cols"]) for i in f["inputs"]),
        tuple((o["name"], o["rows"], o["cols"]) for o in f["outputs"]))
        for f in manifest["functions"]}


class Library:
    """A loaded generated library; values are numpy arrays, matrices column-major in C."""

    def __init__(self, path: Path, manifest: dict):
        self.lib = ctypes.CDLL(str(path))
        self.functions = functions_from_manifest(manifest)
        self.real = ctypes.c_float if manifest["precision"] == "float" else ctypes.c_double
        self.dtype = np.float32 if manifest["precision"] == "float" else np.float64
        self.flat_work = {f["name"]: f["sz_work"] for f in manifest["functions"]}
        self.rate_check = manifest.get("rate_check")

    def _buffers(self, info: FunctionInfo, inputs):
        args = [np.ascontiguousarray(np.asarray(v, dtype=self.dtype).reshape(r, c).ravel(order="F"))
                for v, (_, r, c) in zip(inputs, info.inputs, strict=True)]
        outs = [np.full(r * c, 12345.0, dtype=self.dtype) for _, r, c in info.outputs]
        return args, outs

    def _shape(self, info: FunctionInfo, outs) -> list[np.ndarray]:
        return [o.reshape(c, r).T.astype(float) if c > 1 else o.astype(float)
                for o, (_, r, c) in zip(outs, info.outputs)]

    def work_sizes(self, name: str) -> tuple[int, int]:
        """(sz_iw, sz_w) as the library's `_work` function reports them."""
        fn = getattr(self.lib, self.functions[name].symbol + "_work")
        fn.restype = ctypes.c_int
        sizes = [ctypes.c_longlong(-1) for _ in range(4)]
        if fn(*[ctypes.byref(v) for v in sizes]) != 0:
            raise RuntimeError(f"{name}_work failed")
        return sizes[2].value, sizes[3].value

    def _work(self, size: int) -> np.ndarray:
        # NaN-filled: a function that read a slot before writing it would show up in the results
        return np.full(max(size, 1), np.nan, dtype=self.dtype)

    def call(self, name: str, *inputs) -> list[np.ndarray]:
        info = self.functions[name]
        args, outs = self._buffers(info, inputs)
        sz_iw, sz_w = self.work_sizes(name)
        iw = np.zeros(max(sz_iw, 1), dtype=np.int64)
        w = self._work(sz_w)
        pointer = ctypes.POINTER(self.real)
        arg = (pointer * len(args))(*[a.ctypes.data_as(pointer) for a in args])
        res = (pointer * len(outs))(*[o.ctypes.data_as(pointer) for o in outs])
        fn = getattr(self.lib, info.symbol)
        fn.restype = ctypes.c_int
        status = fn(arg, res, iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)), w.ctypes.data_as(pointer), 0)
        if status != 0:
            raise RuntimeError(f"{info.symbol} returned {status}")
        return self._shape(info, outs)

    def call_flat(self, name: str, *inputs, null: int | None = None) -> tuple[int, list[np.ndarray]]:
        """Status and outputs of the flat API; outputs start as 12345 to show if they were touched.
        `null`: the position (inputs, outputs, work) of a pointer passed as NULL instead."""
        return self._flat(self.functions[name].symbol + "_flat", name, inputs, null, ())

    def call_checked(self, dt: float, *inputs) -> tuple[int, list[np.ndarray]]:
        """Status and outputs of `<model>_controller_checked(dt, <controller_flat's arguments>)`."""
        return self._flat(self.rate_check["symbol"], self.rate_check["law"], inputs, None, (self.real(dt),))

    def _flat(self, symbol: str, name: str, inputs, null: int | None, leading: tuple) -> tuple[int, list[np.ndarray]]:
        info = self.functions[name]
        args, outs = self._buffers(info, inputs)
        pointer = ctypes.POINTER(self.real)
        fn = getattr(self.lib, symbol)
        fn.restype = ctypes.c_int
        work = self._work(self.flat_work[name])
        pointers = [a.ctypes.data_as(pointer) for a in [*args, *outs, work]]
        if null is not None:
            pointers[null] = pointer()
        return fn(*leading, *pointers), self._shape(info, outs)
