"""The Python API: the pipeline as four calls, what the `vsagen` command runs.

    import vsagen.api as api
    model = api.load("models/planar2_vsa.yaml")      # spec -> families: the CasADi functions
    alpha = model.function("alpha")                   # a casadi.Function, the graph the C is printed from
    api.build(model, "out/planar2_vsa")               # emit: render and write atomically
    assert all(r.passed for r in api.check(model, "out/planar2_vsa"))   # verify

May import: errors, version, spec, dynamics, linearize, families, emit, verify.
"""

from __future__ import annotations

from pathlib import Path

from .emit.codegen import RenderedOutput
from .emit.codegen import render as _render
from .emit.writer import write_output
from .families import build_model
from .families.model import BuiltModel
from .spec.schema import load_spec
from .verify.check import run_checks
from .verify.results import CheckResult


def load(path: str | Path) -> BuiltModel:
    """Read, validate and build the model file at `path` (raises `errors.UserError` for bad input)."""
    return build_model(load_spec(Path(path)))


def default_directory(model: BuiltModel) -> Path:
    """Where `build` writes and `check` looks by default: generated/<model>/."""
    return Path("generated") / model.spec.name


def render(model: BuiltModel, precision: str | None = None) -> RenderedOutput:
    """The text of every generated file, in `precision` (default: the model's); nothing is written."""
    return _render(model, precision)


def build(model: BuiltModel, out_dir: str | Path | None = None, precision: str | None = None,
          force: bool = False) -> RenderedOutput:
    """Render and write `out_dir` (default generated/<model>/) atomically; returns what was written."""
    rendered = _render(model, precision)
    write_output(rendered, Path(out_dir) if out_dir is not None else default_directory(model), force=force)
    return rendered


def check(model: BuiltModel, out_dir: str | Path | None = None, seed: int = 0, samples: int = 20) -> list[CheckResult]:
    """Every check of `vsagen check` on the output in `out_dir` (default generated/<model>/)."""
    directory = Path(out_dir) if out_dir is not None else default_directory(model)
    return run_checks(model, directory, model.spec.path or model.spec.source, seed=seed, samples=samples)
