"""Independent oracles: Pinocchio (numeric, from the `pin` wheel) and example-robot-data's URDFs.

Both are declared test dependencies; when missing, a test fails saying so (never skips).
"""

from __future__ import annotations

import atexit
import json
import shutil
import sysconfig
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from vsagen.families.samples import arguments
from vsagen.spec.sampling import Sampler
from vsagen.verify.ccompile import Library, compile_shared

INSTALL = "pip install '.[test]' (pin and example-robot-data are test dependencies)"
ROOT = Path(__file__).resolve().parent.parent


def pinocchio():
    try:
        import pinocchio as pin
    except ImportError as exc:
        pytest.fail(f"Pinocchio is not importable ({exc}); {INSTALL}")
    return pin


def robots_dir() -> Path:
    """example-robot-data's robots/, in the cmeel prefix next to Pinocchio or in site-packages."""
    prefixes = [Path(pinocchio().__file__).resolve().parents[4],
                Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"]
    for prefix in prefixes:
        robots = prefix / "share" / "example-robot-data" / "robots"
        if robots.is_dir():
            return robots
    pytest.fail(f"example-robot-data not found under {', '.join(map(str, prefixes))}; {INSTALL}")


# Source size from which the session cache compiles at -O0: gcc -O1 takes 23 s on the 1 MB
# Panda VSA file, -O0 7 s; results are the same (IEEE, no contraction on x86-64).
LARGE_SOURCE = 256 * 1024
_LIBRARIES: dict[str, Library] = {}
_LOCKS: dict[str, threading.Lock] = {}
_GUARD = threading.Lock()


def committed_library(name: str, workdir: Path | None = None) -> Library:
    """The committed generated/<name>/ C, compiled with the strict flags and loaded, once per session
    (into `workdir` the first time, else a temporary directory removed at exit). Thread-safe."""
    with _GUARD:
        lock = _LOCKS.setdefault(name, threading.Lock())
    with lock:
        if name not in _LIBRARIES:
            directory = ROOT / "generated" / name
            source = directory / f"{name}.c"
            if workdir is None:
                workdir = Path(tempfile.mkdtemp(prefix=f"vsagen-{name}-"))
                atexit.register(shutil.rmtree, workdir, True)
            optimize = "-O0" if source.stat().st_size >= LARGE_SOURCE else "-O1"
            shared = compile_shared(source, "double", workdir / f"lib{name}.so", optimize)
            _LIBRARIES[name] = Library(shared, json.loads((directory / "manifest.json").read_text()))
        return _LIBRARIES[name]


def committed_libraries(names, workers: int = 2) -> dict[str, Library]:
    """Several committed libraries, the missing ones compiled in parallel."""
    with ThreadPoolExecutor(workers) as pool:
        return dict(zip(names, pool.map(committed_library, names)))


def compiled_alone(directory: Path, files: dict[str, str], model: str, selected: tuple[str, ...]) -> Library:
    """A rendering's C compiled into `directory` with only `selected` (<MODEL>_SELECT and one
    <MODEL>_WITH_<FN> each: a composed function brings the bodies it calls) and loaded."""
    flags = ["SELECT"] + [f"WITH_{n.upper()}" for n in selected]
    defines = "".join(f"#define {model.upper()}_{flag}\n" for flag in flags)
    (directory / f"{model}.h").write_text(files[f"{model}.h"])
    source = directory / f"{model}.c"
    source.write_text(defines + files[f"{model}.c"])
    return Library(compile_shared(source, "double", directory / f"lib{model}.so"), json.loads(files["manifest.json"]))


def assert_calls_equal_function(library: Library, model, name: str, seed: int, tolerance: float, samples: int = 5):
    """The flat call and the ABI call (its w NaN-filled by the loader) of `name` equal its CasADi
    Function at seeded inputs inside the domain."""
    generated = model.generated(name)
    sampler = Sampler(model.spec, seed, model.extra_state)
    for _ in range(samples):
        inputs = arguments(model, generated, sampler)
        expected = [np.array(v) for v in generated.function.call([ca.DM(np.asarray(a)) for a in inputs])]
        status, flat = library.call_flat(name, *inputs)
        assert status == 0
        for e, got in [*zip(expected, flat), *zip(expected, library.call(name, *inputs))]:
            np.testing.assert_allclose(got, e.reshape(got.shape, order="F"), rtol=tolerance, atol=tolerance)
