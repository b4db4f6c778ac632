"""The import layering of a package tree, read with `ast` (nothing is imported).

A unit is a sub-package or a top-level module of the tree. Each unit declares in its docstring
(a package's `__init__.py`, or the module itself) one line `May import: a, b, c.` (or
`May import: nothing.`) naming the units its modules may import besides their own. `violations`
lists every import of another unit that the importer's declaration does not allow, with file and
line, and every unit that declares nothing.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

_DECLARATION = re.compile(r"^May import: (.+?)\.?$", re.MULTILINE)


@dataclass(frozen=True)
class Import:
    file: Path
    line: int
    importer: str  # unit of the importing module
    imported: str  # unit of the imported module ("__init__": the root package itself)


def unit_of(root: Path, path: Path) -> str:
    """`spec` for root/spec/x.py and root/spec/__init__.py; `cli` for root/cli.py; `__init__` for root/__init__.py."""
    parts = path.relative_to(root).with_suffix("").parts
    return parts[0]


def declared(root: Path) -> dict[str, set[str] | None]:
    """Per unit, what its docstring allows (None where it declares nothing)."""
    out: dict[str, set[str] | None] = {}
    for path in sorted(root.iterdir()):
        source = path / "__init__.py" if path.is_dir() else path
        if path.name.startswith((".", "__pycache__")) or source.suffix != ".py" or not source.is_file():
            continue
        match = _DECLARATION.search(ast.get_docstring(ast.parse(source.read_text(encoding="utf-8"))) or "")
        if match is None:
            out[unit_of(root, source)] = None
        else:
            names = {n.strip() for n in match.group(1).split(",")}
            out[unit_of(root, source)] = set() if names == {"nothing"} else names
    return out


def _target(root: Path, path: Path, node: ast.ImportFrom) -> list[tuple[str, ...]]:
    """The dotted targets (relative to root) of a relative `from ... import ...`."""
    package = path.relative_to(root).parent.parts
    base = package[:len(package) - (node.level - 1)]
    module = tuple(node.module.split(".")) if node.module else ()
    if module:
        return [base + module]
    # `from .. import a, b`: each name is a module or package of `base`, else an attribute of it
    return [base + (a.name,) if (root.joinpath(*base, a.name).is_dir()
                                 or root.joinpath(*base, a.name + ".py").is_file()) else base
            for a in node.names]


def imports(root: Path, package_name: str) -> list[Import]:
    """Every import of a module of the tree by a module of the tree (relative, or absolute by `package_name`)."""
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            targets: list[tuple[str, ...]] = []
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                targets = _target(root, path, node)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == package_name:
                targets = [tuple(node.module.split(".")[1:])]
            elif isinstance(node, ast.Import):
                targets = [tuple(a.name.split(".")[1:]) for a in node.names if a.name.split(".")[0] == package_name]
            for target in targets:
                found.append(Import(path, node.lineno, unit_of(root, path), target[0] if target else "__init__"))
    return found


def violations(root: Path, package_name: str) -> list[str]:
    allowed = declared(root)
    problems = [f"{unit}: its docstring declares no 'May import:' line" for unit, names in allowed.items()
                if names is None]
    for item in imports(root, package_name):
        if item.imported == item.importer:
            continue
        permitted = allowed.get(item.importer) or set()
        if item.imported not in permitted:
            problems.append(f"{item.file.relative_to(root)}:{item.line}: {item.importer} imports {item.imported}, "
                            f"which it may not (May import: {', '.join(sorted(permitted)) or 'nothing'})")
    return problems
