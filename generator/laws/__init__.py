"""laws stage: the control laws of a model beside its family's own (DESIGN 9.2).

Takes a `BuiltModel` (families), with the laws its spec declares in `control.laws`.
Returns the model with one generated function `controller_<law>` per declared law beyond the family's
own (feedback linearization; computed torque on a rigid arm: `controller`, `computed_torque`) and
their records `BuiltModel.laws` (`law.Law`: kind, the quantities used, the gains and their rules).
May import: errors, version, background, spec, dynamics, linearize, families.
"""

from __future__ import annotations

import dataclasses

from ..errors import UserError
from ..families import build_model as build_family_model
from ..families.model import BuiltModel
from ..families.samples import check_finite
from ..spec.laws import LawDeclaration
from ..spec.schema import ModelSpec
from .gains import pd_gains
from .law import Law
from . import passivity
from .lqr import SCALES, lqr_gain, lqr_law
from .motor_side import motor_side
from .pd import pd_law

KINDS = {"feedforward_pd": "tracking", "motor_pd": "regulation", "lqr": "tracking", "passivity": "tracking"}


def _uses(law: str, side) -> tuple[str, ...]:
    """What the law is built from: its reference function's outputs and the state's channels."""
    at = " at rest" if law == "motor_pd" else ""
    references = ", ".join(name for c in side.channels for name in (c.reference, c.reference_rate, c.nominal))
    return (f"{side.reference.name}{at}: {references}", "x: " + ", ".join(
        f"{c.name}, d{c.name}" for c in side.channels))


def _pd(model: BuiltModel, side, declared: LawDeclaration) -> tuple:
    gains, rules = pd_gains(model, side, declared)
    return pd_law(model, side, declared.name, dict(gains)), gains, rules


def _lqr(model: BuiltModel, side, declared: LawDeclaration) -> tuple:
    k, scales = lqr_gain(model, side, declared)
    gains = (("K", tuple(tuple(float(v) for v in row) for row in k)),) + tuple(
        (key, tuple(float(v) for v in values)) for key, values in scales.items())
    rules = (("K", "dlqr of the ZOH linearization at rest at the design configuration"),) + tuple(
        (key, "given" if declared.gain(key) else f"default {SCALES[key]:g}") for key in scales)
    return lqr_law(model, side, k), gains, rules


def _passivity(model: BuiltModel, side, declared: LawDeclaration) -> tuple:
    why = passivity.applies(model, side)
    if why:
        raise UserError(f"the law passivity does not apply to {model.spec.name}: {why}", declared.location,
                        "Leave it out of control.laws.")
    gains, rules = passivity.passivity_gains(model, side, declared)
    return passivity.passivity_law(model, side, dict(gains)), gains, rules


# each law: (model, its motor side, the declaration) -> (the generated function, its gains, their rules)
BUILDERS = {"feedforward_pd": _pd, "motor_pd": _pd, "lqr": _lqr, "passivity": _passivity}


def with_laws(model: BuiltModel) -> BuiltModel:
    """`model` with the functions and records of its declared laws (none declared: `model` itself)."""
    if not model.spec.laws:
        return model
    functions, laws = [], []
    for declared in model.spec.laws:
        side = motor_side(model)
        if isinstance(side, str):
            raise UserError(f"the law {declared.name} does not apply to {model.spec.name}: {side}", declared.location,
                            "Leave it out of control.laws.")
        function, gains, rules = BUILDERS[declared.name](model, side, declared)
        functions.append(function)
        laws.append(Law(declared.name, functions[-1].name, KINDS[declared.name], _uses(declared.name, side), gains,
                        rules))
    check_finite(dataclasses.replace(model, functions=tuple(functions)))
    return dataclasses.replace(model, functions=model.functions + tuple(functions), laws=tuple(laws))


def build_model(spec: ModelSpec) -> BuiltModel:
    """The family's model (`families.build_model`) with its declared laws."""
    return with_laws(build_family_model(spec))
