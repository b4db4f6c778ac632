"""laws stage: the control laws of a model (DESIGN 9.2).

Takes a `BuiltModel` (families: the model, its derived quantities and the family's own law, feedback
linearization `controller` or a rigid arm's `computed_torque`), with the laws its spec declares in
`control.laws`.
Returns the model with the laws built on it: the sampled form of feedback linearization at a known rate
(`sampled`: `controller`, the continuous law as `controller_continuous`), the Slotine–Li adaptive law of a
rigid arm (`adaptive`: `adaptive_step`), and one generated function `controller_<law>` per declared law
beyond the family's own, with their records `BuiltModel.laws` (`law.Law`: kind, the quantities used,
the gains and their rules).
May import: errors, version, background, spec, dynamics, linearize, families.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..errors import UserError
from ..families import build_model as build_family_model
from ..families.model import OWN_CONTROLLER, BuiltModel, GeneratedFunction, Step, compose
from ..families.samples import check_finite
from ..spec.laws import LawDeclaration
from ..spec.schema import ModelSpec
from .adaptive import with_adaptive
from .estimation import with_parameter_estimator
from .state_estimator import with_state_estimator
from .gains import pd_gains
from .law import Law
from . import composite, passivity, robust_fl
from .lqr import SCALES, lqr_gain, lqr_law
from .motor_side import motor_side
from .sampled import recalled, renamed, with_sampled_controller
from .pd import pd_law

KINDS = {"feedforward_pd": "tracking", "motor_pd": "regulation", "lqr": "tracking", "passivity": "tracking",
         "composite": "tracking", "robust_fl": "tracking"}
# the laws of a linearizing family's own functions (psi, decoupling, controller), not of a motor side
LINEARIZING = ("robust_fl",)


def _uses(law: str, side) -> tuple[str, ...]:
    """What the law is built from: its reference function's outputs and the state's channels."""
    at = " at rest" if law == "motor_pd" else ""
    references = ", ".join(name for c in side.channels for name in (c.reference, c.reference_rate, c.nominal))
    state = "q, dq, dtheta" if law == "composite" else ", ".join(f"{c.name}, d{c.name}" for c in side.channels)
    return f"{side.reference.name}{at}: {references}", f"x: {state}"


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


def _refused(model: BuiltModel, declared: LawDeclaration, why: str) -> UserError:
    return UserError(f"the law {declared.name} does not apply to {model.spec.name}: {why}", declared.location,
                     "Leave it out of control.laws.")


def _applicable(module, gains_of, law_of):
    """A law with a rule of where it applies (`module.applies`), its gains and its function."""
    def build(model: BuiltModel, side, declared: LawDeclaration) -> tuple:
        why = module.applies(model, side)
        if why:
            raise _refused(model, declared, why)
        gains, rules = gains_of(model, side, declared)
        return law_of(model, side, dict(gains)), gains, rules
    return build


# each law: (model, its motor side, the declaration) -> (the generated function, its gains, their rules)
BUILDERS = {"feedforward_pd": _pd, "motor_pd": _pd, "lqr": _lqr,
            "passivity": _applicable(passivity, passivity.passivity_gains, passivity.passivity_law),
            "composite": _applicable(composite, composite.composite_gains, composite.composite_law)}


def _robust_fl(model: BuiltModel, declared: LawDeclaration) -> tuple:
    why = robust_fl.applies(model)
    if why:
        raise _refused(model, declared, why)
    gains, rules = robust_fl.robust_gains(model, declared)
    uses = ("controller: u0", "psi: z", "decoupling: Q")
    return robust_fl.robust_fl_law(model, dict(gains)), gains, rules, uses


def _motor_side_law(model: BuiltModel, declared: LawDeclaration) -> tuple:
    side = motor_side(model)
    if isinstance(side, str):
        raise _refused(model, declared, side)
    return BUILDERS[declared.name](model, side, declared) + (_uses(declared.name, side),)


def with_laws(model: BuiltModel) -> BuiltModel:
    """`model` with the functions and records of its declared laws (none declared: `model` itself)."""
    if not model.spec.laws:
        return model
    functions, laws = [], []
    for declared in model.spec.laws:
        build = _robust_fl if declared.name in LINEARIZING else _motor_side_law
        function, gains, rules, uses = build(model, declared)
        functions.append(function)
        laws.append(Law(declared.name, function.name, KINDS[declared.name], uses, gains, rules))
    check_finite(dataclasses.replace(model, functions=tuple(functions)))
    return dataclasses.replace(model, functions=model.functions + tuple(functions), laws=tuple(laws))


def _calling(name: str, law: GeneratedFunction) -> GeneratedFunction:
    """`name` as `law` itself: a composed law's calls (of the bodies it calls), a plain one's body called once
    (its inputs, outputs and domain conditions); either way its C holds no second copy of the law."""
    if law.steps:
        return dataclasses.replace(renamed(law, name), equation=f"{law.name}: the first of control.laws")
    f = law.function
    inputs = [(f.name_in(i), ca.SX.sym(f.name_in(i), f.sparsity_in(i))) for i in range(f.n_in())]
    step = Step(f, tuple(f.name_in()), tuple(f.name_out()), callee=law.name)

    def guards(values: dict) -> list:
        if law.guard is None:
            return []
        at = [values[n] for n in f.name_in()]
        double, single = law.guard.call(at), (law.float_guard or law.guard).call(at)
        return [(status, {"double": d, "float": s} if law.float_guard is not None else d)
                for status, d, s in zip(law.guard.name_out(), double, single)]
    return compose(name, inputs, [step], list(f.name_out()), f"{law.name}: the first of control.laws", guards)


def with_first_law(model: BuiltModel) -> BuiltModel:
    """`controller` = the first declared law (DESIGN 9.2), the function firmware calls. With another law L
    first, the family's own law is emitted as `controller_feedback_linearization` (the calls of its body
    follow it; computed_torque keeps its name) and `controller` is one call of `controller_<L>`'s body,
    placed after it. Without that (the own law first, or no control.laws) the model is unchanged."""
    first = model.spec.controller_law
    if not first:
        return model
    functions = model.functions
    if model.has("controller"):
        functions = recalled(tuple(renamed(g, OWN_CONTROLLER) if g.name == "controller" else g for g in functions),
                             {"controller": OWN_CONTROLLER})
    target = next(law.function for law in model.laws if law.name == first)
    law = next(g for g in functions if g.name == target)
    alias = _calling("controller", law)
    return dataclasses.replace(model, functions=tuple(
        f for g in functions for f in ((g, alias) if g.name == target else (g,))))


def own_laws(model: BuiltModel) -> BuiltModel:
    """The laws of the family's model: its sampled controller where a rate is known, the adaptive law where
    declared, then the laws of `control.laws` (`with_laws`, on the sampled model: robust_fl adds to its
    continuous law), the first of them `controller` (`with_first_law`)."""
    model = with_parameter_estimator(with_adaptive(model))
    if model.spec.control_rate is not None and model.has("controller"):
        model = with_sampled_controller(model, model.spec.control_rate)
    return with_state_estimator(with_first_law(with_laws(model)))


def build_model(spec: ModelSpec) -> BuiltModel:
    """The family's model (`families.build_model`) with its laws (`own_laws`), built while its analyses run."""
    return build_family_model(spec, extend=own_laws)
