"""The closed loop's C compiled once per source (cached by its sha256) and called through ctypes.

The cache is $XDG_CACHE_HOME/vsagen/closed-loop (else ~/.cache/…), the user's own private directory, or a
temporary directory of the process where that cannot be used (VSAGEN_CACHE=0, no home). A library is
compiled beside its final name and renamed into place, so concurrent workers compiling the same source
never load a half-written file.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...verify.ccompile import compile_shared
from .harness import STATUS, LoopLayout

_PROCESS_CACHE: list[tempfile.TemporaryDirectory] = []
SIZES = 13


def cache_directory() -> Path:
    """Where compiled loops are kept (see the module's docstring)."""
    if os.environ.get("VSAGEN_CACHE") != "0":
        try:
            directory = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vsagen" / "closed-loop"
            directory.mkdir(mode=0o700, parents=True, exist_ok=True)
            status = os.lstat(directory)
            if stat.S_ISDIR(status.st_mode) and status.st_uid == os.getuid() and not status.st_mode & 0o077:
                return directory
        except (OSError, RuntimeError, KeyError):
            pass
    if not _PROCESS_CACHE:
        _PROCESS_CACHE.append(tempfile.TemporaryDirectory(prefix="vsagen-closed-loop-"))
    return Path(_PROCESS_CACHE[0].name)


def compile_source(source: str, precision: str, optimize: str = "-O2") -> Path:
    """The shared library of `source` (one translation unit), compiled with `optimize` and the strict
    flags of `precision` unless the cache holds it: `<sha256 of the flags and the source>.so` (IEEE
    arithmetic at every level: -O0 and -O2 give the same numbers, -O0 compiles 5x faster)."""
    key = hashlib.sha256(f"{precision} {optimize}\n{source}".encode()).hexdigest()
    directory = cache_directory()
    library = directory / f"{key}.so"
    if library.is_file():
        return library
    with tempfile.TemporaryDirectory(prefix=f"{key[:12]}-", dir=directory) as work:
        c_file = Path(work) / "closed_loop.c"
        c_file.write_text(source, encoding="utf-8")
        built = compile_shared(c_file, precision, Path(work) / "closed_loop.so", optimize)
        os.replace(built, library)
    return library


@dataclass(frozen=True)
class LoopRun:
    """What one call of the loop gave: `done` samples of states and inputs; `status` (what, sample, code)."""

    x: np.ndarray  # (done + 1, nx)
    xi: np.ndarray  # (done + 1, n_xi)
    u: np.ndarray  # (done, nu_law) the law's output
    plant_u: np.ndarray  # (done, nu) what the plant received (clipped)
    tau_hat: np.ndarray  # (done, n) the observer's estimate (zeros without one)
    params: np.ndarray  # (done, np_ctrl) the params the laws ran with (the parameter estimate; else p_ctrl)
    x_hat: np.ndarray  # (done, nx) the state estimate the law ran at (with sensors; else zeros)
    clipped: np.ndarray  # (done,) entries clipped per sample
    done: int
    status: tuple[int, int, int]
    controller_seconds: float
    plant_seconds: float

    @property
    def failure(self) -> str | None:
        what, sample, code = self.status
        if not what:
            return None
        return f"{STATUS[what]} {'returned status %d' % code if what != 4 else 'diverged'} at sample {sample}"


def _pointer(array: np.ndarray, kind=ctypes.c_double):
    return array.ctypes.data_as(ctypes.POINTER(kind))


class ClosedLoop:
    """A compiled loop. `run` takes the plant's and the controller's parameters, the per-sample rows and
    loads, and returns a `LoopRun`."""

    def __init__(self, library: Path, layout: LoopLayout):
        self.layout = layout
        self.lib = ctypes.CDLL(str(library))
        sizes = (ctypes.c_int * SIZES)()
        getattr(self.lib, f"{layout.symbol}_sizes")(sizes)
        if tuple(sizes) != layout.sizes:
            raise RuntimeError(f"{library}: a loop of sizes {tuple(sizes)}, expected {layout.sizes}")
        self.function = getattr(self.lib, layout.symbol)
        self.function.restype = ctypes.c_int

    def run(self, x0, p_ctrl, p_plant, rows, tau_ext, dt: float, substeps: int, u_min=None, u_max=None,
            gains=None, noise_std=None, seed: int = 0) -> LoopRun:
        """N = len(tau_ext) samples from x0 (the plant state, then ξ0); rows (N, n_row); tau_ext (N, n);
        u_min, u_max (nu,) the saturation (default none); gains (n,) the observer's; noise_std (nx,)."""
        lay = self.layout
        steps = len(tau_ext)

        def vector(value, size, default=0.0):
            out = np.full(size, default) if value is None else np.asarray(value, dtype=float).ravel()
            if out.size != size:
                raise ValueError(f"a vector of {size} entries expected, found {out.size}")
            return np.ascontiguousarray(out, dtype=float)

        inputs = [vector(x0, lay.nx + lay.n_xi), vector(p_ctrl, lay.np_ctrl), vector(p_plant, lay.np_plant),
                  vector(rows, steps * lay.n_row), vector(tau_ext, steps * lay.n), vector(gains, lay.n),
                  vector(noise_std, lay.nx)]
        limits = [vector(u_min, lay.nu, -np.inf), vector(u_max, lay.nu, np.inf)]
        x, xi = np.zeros((steps + 1, lay.nx)), np.zeros((steps + 1, max(lay.n_xi, 1)))
        u, plant_u, tau_hat = np.zeros((steps, lay.nu_law)), np.zeros((steps, lay.nu)), np.zeros((steps, lay.n))
        params, x_hat = np.zeros((steps, max(lay.np_ctrl, 1))), np.zeros((steps, lay.nx))
        clipped, status, timing = np.zeros(max(steps, 1), np.intc), np.zeros(3, np.intc), np.zeros(2)
        done = self.function(*[_pointer(a) for a in inputs[:7]], ctypes.c_ulonglong(seed & (2 ** 64 - 1)),
                             ctypes.c_int(steps), ctypes.c_int(substeps), ctypes.c_double(dt),
                             *[_pointer(a) for a in limits + [x, xi, u, plant_u, tau_hat, params, x_hat]],
                             _pointer(clipped, ctypes.c_int), _pointer(status, ctypes.c_int), _pointer(timing))
        return LoopRun(x[:done + 1], xi[:done + 1, :lay.n_xi], u[:done], plant_u[:done], tau_hat[:done],
                       params[:done, :lay.np_ctrl], x_hat[:done], clipped[:done], done, tuple(int(s) for s in status), float(timing[0]), float(timing[1]))
