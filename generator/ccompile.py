"""Compile generated C with the strict flags and call it through ctypes.

`Library.call` goes through CasADi's external ABI (arg/res pointer arrays);
`Library.call_flat` through the flat firmware API with its status code.
"""

from __future__ import annotations

import ctypes
import shutil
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


def compile_shared(source: Path, precision: str, output: Path, optimize: str = "-O1") -> Path:
    """Compile one generated .c into a shared library with the strict warning flags."""
    command = [compiler(), *strict_flags(precision), optimize, "-fPIC", "-shared", str(source), "-o", str(output), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise CompileError(f"{' '.join(command)}\n{result.stderr}")
    return output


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

    def _buffers(self, info: FunctionInfo, inputs):
        args = [np.ascontiguousarray(np.asarray(v, dtype=self.dtype).reshape(r, c).ravel(order="F"))
                for v, (_, r, c) in zip(inputs, info.inputs, strict=True)]
        outs = [np.full(r * c, 12345.0, dtype=self.dtype) for _, r, c in info.outputs]
        return args, outs

    def _shape(self, info: FunctionInfo, outs) -> list[np.ndarray]:
        return [o.reshape(c, r).T.astype(float) if c > 1 else o.astype(float)
                for o, (_, r, c) in zip(outs, info.outputs)]

    def call(self, name: str, *inputs) -> list[np.ndarray]:
        info = self.functions[name]
        args, outs = self._buffers(info, inputs)
        pointer = ctypes.POINTER(self.real)
        arg = (pointer * len(args))(*[a.ctypes.data_as(pointer) for a in args])
        res = (pointer * len(outs))(*[o.ctypes.data_as(pointer) for o in outs])
        fn = getattr(self.lib, info.symbol)
        fn.restype = ctypes.c_int
        status = fn(arg, res, None, None, 0)
        if status != 0:
            raise RuntimeError(f"{info.symbol} returned {status}")
        return self._shape(info, outs)

    def call_flat(self, name: str, *inputs) -> tuple[int, list[np.ndarray]]:
        """Status and outputs of the flat API; outputs start as 12345 to show if they were touched."""
        info = self.functions[name]
        args, outs = self._buffers(info, inputs)
        pointer = ctypes.POINTER(self.real)
        fn = getattr(self.lib, info.symbol + "_flat")
        fn.restype = ctypes.c_int
        status = fn(*[a.ctypes.data_as(pointer) for a in args], *[o.ctypes.data_as(pointer) for o in outs])
        return status, self._shape(info, outs)
