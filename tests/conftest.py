"""Shared fixtures. `pytest --update` rewrites the golden files (generated/) instead of failing."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted((ROOT / "models").glob("*.yaml"))


def pytest_addoption(parser):
    parser.addoption("--update", action="store_true", help="rewrite generated/ golden files from models/")


@pytest.fixture
def update(request) -> bool:
    return request.config.getoption("--update")


_BUILT: dict = {}


def built(path: Path):
    """Spec -> BuiltModel with its declared laws, built once per test session."""
    from vsagen.laws import build_model
    from vsagen.spec.schema import load_spec
    if path not in _BUILT:
        _BUILT[path] = build_model(load_spec(path))
    return _BUILT[path]
