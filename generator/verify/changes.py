"""Which models a set of changed files asks `vsagen check --changed` to check (the pre-commit hook).

A commit can change a model file, its generated/ output, or both, or delete a model and leave its
output behind. The hook passes the changed files that still exist, on every commit; this module maps
them to model files and finds what no file-by-file hook sees:

- `models/<file>.yaml` (or .yml) is a model file when its top-level mapping has a `family` key;
  any other YAML there (an experiment, a CI file) is skipped with a note;
- a file under `<root>/<dir>/` stands for the model `<models>/<source>`, `source` being the model
  file its manifest.json names;
- every `<root>/<dir>/` that is no current build of a model is a problem, whether or not it changed:
  one without a vsagen manifest, one whose manifest is another model's (a copy under another name,
  which no check would compile or compare), one whose model file does not exist (the output of a
  deleted model is stale by definition).

Nothing is compiled or loaded here; each file is read within a size limit, as the spec stage reads.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError
from ..spec.files import read_input
from ..spec.yamlnode import load_file

MAX_FILE = 1 << 20  # bytes of a model file or a manifest read here (the spec stage's limit for YAML)
MODEL_SUFFIXES = (".yaml", ".yml")


@dataclass(frozen=True)
class ChangedModels:
    models: tuple[Path, ...]  # model files to check, each once, in the order first seen
    orphans: tuple[str, ...]  # outputs without their model file: one message each
    skipped: tuple[str, ...]  # changed files that are no model and no output: one note each


def _is_model_file(path: Path) -> bool:
    """A YAML document whose top-level mapping has a `family` key, read by the spec stage's loader (a
    file it refuses counts as a model file: `check` then reports why)."""
    try:
        document = load_file(path)
    except UserError:
        return True
    return document.is_mapping() and any(key.value == "family" for key, _ in document.raw.value)


def _build_of(output: Path) -> tuple[str, str] | None:
    """(model name, model file name) the manifest of an output directory names (None without a readable one)."""
    manifest = output / "manifest.json"
    if not manifest.is_file() or manifest.is_symlink():
        return None
    try:
        data = json.loads(read_input(manifest, MAX_FILE, "manifest"))
        source, model = data.get("source"), data.get("model")
    except (UserError, ValueError, AttributeError):
        return None
    if not (isinstance(source, str) and source and Path(source).name == source and isinstance(model, str)):
        return None
    return model, source


def _problem(output: Path, models: Path) -> str | None:
    """Why a directory under the root is no current build of a model file: no manifest; built under
    another name than its model's (a copy, which nothing would check); its model file deleted."""
    build = _build_of(output)
    if build is None:
        return f"{output}: no vsagen manifest.json: not the build of a model (remove it, or build into it)"
    model, source = build
    if output.name != model:
        return (f"{output}: its manifest is that of {model} (built from {models / source}), whose build is "
                f"{output.parent / model}; a copy under another name is checked by nothing: remove it")
    if not (models / source).is_file():
        return (f"{output}: built from {models / source}, which does not exist (a deleted model's output: delete "
                f"{output} too, or restore the model)")
    return None


def _entry_problem(entry: Path, models: Path) -> str | None:
    """Why an entry of the root is no build: a symbolic link (to a build or anywhere: a second name nothing
    checks), a file (the root holds builds only; git's own files aside), or `_problem`'s reasons."""
    if entry.is_symlink():
        return f"{entry}: a symbolic link; the root holds builds only, each a directory of its own: remove it"
    if not entry.is_dir():
        return None if entry.name.startswith(".git") else f"{entry}: a file; the root holds builds only: remove it"
    return _problem(entry, models)


def _inside(path: Path, directory: Path) -> Path | None:
    """`path` relative to `directory`, None when it is not below it: its directory resolved, not the file
    itself (models/bad.yaml, a link to ../docs/bad.yaml, is a changed model file, which `check` then refuses
    to read through the link; resolving the link made the hook skip it)."""
    try:
        return (Path(os.path.abspath(path)).parent.resolve() / path.name).relative_to(directory.resolve())
    except ValueError:
        return None


def changed_models(paths: list[str], models: Path, root: Path) -> ChangedModels:
    """The model files `paths` (changed files) ask to check, the orphaned outputs under `root`, and
    the changed files that are neither."""
    found: dict[Path, None] = {}
    skipped = []
    for name in paths:
        path = Path(name)
        in_models, in_root = _inside(path, models), _inside(path, root)
        if in_models is not None and path.suffix in MODEL_SUFFIXES and path.is_file():
            if _is_model_file(path):
                found[models / in_models] = None
            else:
                skipped.append(f"{name}: not a model file (no top-level 'family'), skipped")
        elif in_root is not None and len(in_root.parts) >= 2:
            build = _build_of(root / in_root.parts[0])
            if build is not None and _problem(root / in_root.parts[0], models) is None:
                found[models / build[1]] = None
        else:
            skipped.append(f"{name}: neither a model file under {models} nor a build under {root}, skipped")
    orphans = [problem for output in (sorted(root.iterdir()) if root.is_dir() else ())
               if (problem := _entry_problem(output, models))]
    return ChangedModels(tuple(found), tuple(orphans), tuple(skipped))
