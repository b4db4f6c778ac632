"""The controller under test: the model's generated C, compiled from a fresh rendering."""

from __future__ import annotations

import json
from pathlib import Path

from ...emit.codegen import render
from ...families.model import BuiltModel
from ...verify.ccompile import Library, compile_shared
from ...verify.check import stale_check


def compile_library(model: BuiltModel, precision: str, workdir: Path) -> Library:
    """Compile a fresh rendering of the model's C for `precision`. Committed C is never compiled
    (it may be anyone's); where it is current it is byte-identical to this rendering anyway."""
    name = model.spec.name
    files = render(model, precision).as_dict()
    for filename in (f"{name}.c", f"{name}.h"):
        (workdir / filename).write_text(files[filename], encoding="utf-8")
    out = compile_shared(workdir / f"{name}.c", precision, workdir / f"lib{name}_{precision}.so")
    return Library(out, json.loads(files["manifest.json"]))


def committed_note(model: BuiltModel, precision: str, generated: Path) -> str | None:
    """A note when the committed output in `generated` is not what is simulated (absent or stale)."""
    if not generated.is_dir():
        return None
    result = stale_check(render(model, precision), generated, model.spec.path)
    if result.passed:
        return None
    return f"note: {generated} is not a current {precision} build of the model; simulating a fresh rendering"
