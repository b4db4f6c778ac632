"""Independent oracles: Pinocchio (numeric, from the `pin` wheel) and example-robot-data's URDFs.

Both are declared test dependencies; when missing, a test fails saying so (never skips).
"""

from __future__ import annotations

import json
import sysconfig
from pathlib import Path

import pytest

from vsagen.ccompile import Library, compile_shared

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


def committed_library(name: str, workdir: Path) -> Library:
    """The committed generated/<name>/ C, compiled with the strict flags and loaded."""
    directory = ROOT / "generated" / name
    shared = compile_shared(directory / f"{name}.c", "double", workdir / f"lib{name}.so")
    return Library(shared, json.loads((directory / "manifest.json").read_text()))
