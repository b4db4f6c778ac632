"""The stage packages import downward only, as their docstrings declare; modules stay short."""

from __future__ import annotations

import ast
import textwrap
import tomllib

from conftest import ROOT
from layering import declared, violations

GENERATOR = ROOT / "generator"
STAGES = ("spec", "dynamics", "linearize", "families", "laws", "emit", "verify", "tools")
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80


def test_generator_imports_follow_the_declared_layers():
    assert violations(GENERATOR, "vsagen") == []


def test_declared_layers_point_downward_only():
    """Every stage may import only stages before it (and the base modules errors, version, background,
    progress)."""
    allowed = declared(GENERATOR)
    for k, stage in enumerate(STAGES):
        assert allowed[stage] <= {"errors", "version", "background", "progress", *STAGES[:k]}, stage
    assert allowed["errors"] == allowed["version"] == allowed["background"] == allowed["progress"] == set()


def _tree(root, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")


def test_an_upward_import_is_caught(tmp_path):
    _tree(tmp_path, {
        "base.py": '"""Base.\n\nMay import: nothing.\n"""\n',
        "low/__init__.py": '"""Low.\n\nMay import: base.\n"""\n',
        "low/a.py": "from ..base import x\nfrom . import b\n",
        "low/b.py": "def f():\n    from ..high.c import g  # upward, inside a function\n",
        "high/__init__.py": '"""High.\n\nMay import: base, low.\n"""\n',
        "high/c.py": "from ..low import a\nfrom ..low.b import f\nimport pkg.base\n",
        "side/__init__.py": '"""Side.\n\nMay import: base.\n"""\n',
        "side/d.py": "from pkg.high import c  # sideways by absolute name\n",
        "bare.py": "from .low import a\n",  # declares nothing
    })
    found = violations(tmp_path, "pkg")
    assert len(found) == 4, found
    assert any(p.startswith("low/b.py:2: low imports high") for p in found)
    assert any(p.startswith("side/d.py:1: side imports high") for p in found)
    assert "bare: its docstring declares no 'May import:' line" in found
    assert any(p.startswith("bare.py:1: bare imports low") for p in found)


def test_no_module_over_the_line_limits():
    long_modules, long_functions = [], []
    for path in sorted(GENERATOR.rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        if len(source.splitlines()) > MAX_MODULE_LINES:
            long_modules.append(f"{path.relative_to(GENERATOR)}: {len(source.splitlines())} lines")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long_functions.append(f"{path.relative_to(GENERATOR)}:{node.lineno} {node.name}: {length} lines")
    assert long_modules == [] and long_functions == []


def test_every_package_is_installed():
    """Each directory of generator/ with an __init__.py is in pyproject's package list (a package left out
    is missing from the installed command, which a test run from the source tree would not notice)."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(("vsagen",) + path.parent.relative_to(GENERATOR).parts)
             for path in GENERATOR.rglob("__init__.py")}
    assert found - listed == set(), found - listed
