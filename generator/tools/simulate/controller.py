"""The controller under test: the model's generated C, compiled from a fresh rendering."""

from __future__ import annotations

import json
from pathlib import Path

from ...emit.codegen import RenderedOutput
from ...verify.ccompile import Library, compile_shared
from ...verify.check import stale_check


def compile_library(rendered: RenderedOutput, workdir: Path) -> Library:
    """Compile a fresh rendering of the model's C (`emit.codegen.render`). Committed C is never
    compiled (it may be anyone's); where it is current it is byte-identical to this rendering."""
    files = rendered.as_dict()
    manifest = json.loads(files["manifest.json"])
    name, precision = manifest["model"], rendered.precision
    for filename in (f"{name}.c", f"{name}.h"):
        (workdir / filename).write_text(files[filename], encoding="utf-8")
    out = compile_shared(workdir / f"{name}.c", precision, workdir / f"lib{name}_{precision}.so")
    return Library(out, manifest)


def committed_note(rendered: RenderedOutput, generated: Path, model_path: str) -> str | None:
    """A note when the committed output in `generated` is not what is simulated (absent or stale)."""
    if not generated.is_dir() or stale_check(rendered, generated, model_path).passed:
        return None
    return (f"note: {generated} is not a current {rendered.precision} build of the model; simulating a fresh "
            "rendering")
