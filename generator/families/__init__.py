"""families stage: one builder per model family, each returning a `BuiltModel`."""

from __future__ import annotations

from ..model import BuiltModel
from ..spec import ModelSpec
from . import elastic, rigid

BUILDERS = {"rigid": rigid.build, "elastic": elastic.build}


def build_model(spec: ModelSpec) -> BuiltModel:
    return BUILDERS[spec.family](spec)
