"""families stage: one builder per model family (section 3 of DESIGN.md).

Takes a `ModelSpec`.
Returns a `BuiltModel` (`model`): the layout and the CasADi functions of the family (`build_model`).
May import: errors, version, spec, dynamics, linearize.
"""

from __future__ import annotations

from ..errors import Location, UserError
from ..spec.schema import ModelSpec
from . import antagonistic, elastic, rigid, vsa
from .model import BuiltModel
from .samples import check_finite

BUILDERS = {"rigid": rigid.build, "elastic": elastic.build, "vsa": vsa.build, "antagonistic": antagonistic.build}
# Total SX operations of all generated functions. One operation prints as about 25 bytes of C:
# the Panda elastic model is ~72,000; the limit refuses models whose C would pass ~100 MB.
MAX_OPERATIONS = 4_000_000


def build_model(spec: ModelSpec) -> BuiltModel:
    """The family's functions, refused before emission when they are unreasonably large."""
    try:
        model = BUILDERS[spec.family](spec)
    except UserError as exc:  # raised by a builder or the linearize stage: point at the model file
        if exc.location is not None:
            raise
        raise UserError(exc.message, Location(spec.path or spec.source), exc.hint) from None
    total = sum(g.function.n_instructions() for g in model.functions)
    if total > MAX_OPERATIONS:
        largest = max(model.functions, key=lambda g: g.function.n_instructions())
        raise UserError(f"the generated functions would hold {total:,} operations (largest: {largest.name}, "
                        f"{largest.function.n_instructions():,}); the limit is {MAX_OPERATIONS:,}",
                        Location(spec.path or spec.source), "Reduce the number of joints or simplify the expressions.")
    check_finite(model)
    return model
