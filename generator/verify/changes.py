"""Which models a set of changed files asks `vsagen check --changed` to check (the pre-commit hook).

A commit can change a model file, its generated/ output, or both, or delete a model and leave its
output behind. The hook passes the changed files that still exist, on every commit; this module maps
them to model files and finds what no file-by-file hook sees:

- `models/<file>.yaml` (or .yml) is a model file when its top-level mapping has a `family` key;
  any other YAML there (an experiment, a CI file) is skipped with a note;
- a file under `<root>/<dir>/` stands for the model `<models>/<source>`, `source` being the model
  file its manifest.json names;
- every `<root>/<dir>/` whose manifest names a model file that does not exist is an orphan: a
  problem (the output of a deleted model is stale by definition), whether or not it changed.

Nothing is compiled or loaded here; each file is read within a size limit, as the spec stage reads.
"""

from __future__ import annotations

import json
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


def _source(output: Path) -> str | None:
    """The model file name the manifest of an output directory names (None without a readable one)."""
    manifest = output / "manifest.json"
    if not manifest.is_file() or manifest.is_symlink():
        return None
    try:
        source = json.loads(read_input(manifest, MAX_FILE, "manifest")).get("source")
    except (UserError, ValueError, AttributeError):
        return None
    return source if isinstance(source, str) and source and Path(source).name == source else None


def _inside(path: Path, directory: Path) -> Path | None:
    """`path` relative to `directory`, None when it is not below it."""
    try:
        return path.resolve().relative_to(directory.resolve())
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
            source = _source(root / in_root.parts[0])
            if source is not None and (models / source).is_file():
                found[models / source] = None
        else:
            skipped.append(f"{name}: neither a model file under {models} nor a build under {root}, skipped")
    orphans = []
    for output in sorted(root.iterdir()) if root.is_dir() else ():
        source = _source(output) if output.is_dir() and not output.is_symlink() else None
        if source is not None and not (models / source).is_file():
            orphans.append(f"{output}: built from {models / source}, which does not exist (a deleted model's "
                           f"output: delete {output} too, or restore the model)")
    return ChangedModels(tuple(found), tuple(orphans), tuple(skipped))
