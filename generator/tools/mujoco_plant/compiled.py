"""A CasADi Function as compiled C called through ctypes with fixed buffers: the plant's per-stage
call costs a few microseconds instead of the tens a CasADi call from Python costs."""

from __future__ import annotations

import ctypes
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ...verify.ccompile import CompileError, compiler

_REAL_P = ctypes.POINTER(ctypes.c_double)


class CompiledFunction:
    """f(*inputs) -> the outputs as flat arrays (views of buffers the next call overwrites)."""

    def __init__(self, function: ca.Function, directory: Path | None = None):
        self._keep = tempfile.TemporaryDirectory(prefix="vsagen-mujoco-") if directory is None else None
        where = Path(self._keep.name if self._keep else directory)
        name = function.name()
        source = where / f"{name}.c"
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "double"})
        generator.add(function)
        generator.generate(str(where) + "/")
        library = where / f"lib{name}.so"
        command = [compiler(), "-O2", "-fPIC", "-shared", str(source), "-o", str(library), "-lm"]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            raise CompileError(f"{' '.join(command)}\n{result.stderr}")
        self._lib = ctypes.CDLL(str(library))
        self._call = getattr(self._lib, name)
        self._call.restype = ctypes.c_int
        self.inputs = [np.zeros(function.nnz_in(k)) for k in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(k)) for k in range(function.n_out())]
        self._arg = (_REAL_P * max(1, len(self.inputs)))(*[a.ctypes.data_as(_REAL_P) for a in self.inputs])
        self._res = (_REAL_P * max(1, len(self.outputs)))(*[a.ctypes.data_as(_REAL_P) for a in self.outputs])
        self._iw = np.zeros(max(1, function.sz_iw()), dtype=np.int64)
        self._w = np.zeros(max(1, function.sz_w()))
        self._iw_p = self._iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong))
        self._w_p = self._w.ctypes.data_as(_REAL_P)
        dense = all(function.sparsity_in(k).is_dense() for k in range(function.n_in())) and all(
            function.sparsity_out(k).is_dense() for k in range(function.n_out()))
        if not dense:
            raise ValueError(f"{name}: CompiledFunction takes dense inputs and outputs only")

    def __call__(self, *values) -> list[np.ndarray]:
        for buffer, value in zip(self.inputs, values):
            buffer[:] = value
        if self._call(self._arg, self._res, self._iw_p, self._w_p, 0) != 0:
            raise RuntimeError("the compiled function failed")
        return self.outputs
