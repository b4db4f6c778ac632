"""families stage: one builder per model family (section 3 of DESIGN.md).

Takes a `ModelSpec`.
Returns a `BuiltModel` (`model`): the layout and the CasADi functions of the family (`build_model`); the
laws stage adds its laws on this core while the analyses run on the other (`build_model`'s `extend`).
May import: errors, version, background, spec, dynamics, linearize.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import casadi as ca

from ..background import Background
from ..dynamics.rigid_dynamics import rigid_dynamics
from ..errors import Location, UserError
from ..spec.robot import Tree
from ..spec.schema import ModelSpec
from . import antagonistic, elastic, mixed, rigid, viscoelastic, vsa
from .common import kinematics
from .disturbance import disturbance_analysis
from .fused import with_alpha_decoupling
from .load import split_load
from .model import BuiltModel
from .modes import modal_analysis
from .observer import observer_functions
from .regressors import with_regressors
from .samples import check_finite, check_mass_matrix


def _vsa(spec: ModelSpec) -> BuiltModel:
    """The vsa family; visco-elastic joints (`vsa.spring_damping`) by `families.viscoelastic`."""
    return viscoelastic.build(spec) if spec.variable_stiffness.spring_damping else vsa.build(spec)


BUILDERS = {"rigid": rigid.build, "elastic": elastic.build, "vsa": _vsa, "antagonistic": antagonistic.build,
            "mixed": mixed.build}
# The emitted C is about BYTES_PER_OPERATION bytes per SX operation (measured: 27-28 on the Panda
# models, 37 on the small planar ones). MAX_C_BYTES refuses models whose C the toolchains would
# take too long on: gcc -O2 compiles about 40 kB/s here, arm-none-eabi-gcc -O2 about 7 kB/s
# (the Panda elastic model: 1 MB; a 32-joint elastic chain: about 6 MB).
BYTES_PER_OPERATION = 28
MAX_C_BYTES = 12 << 20
GCC_BYTES_PER_SECOND, CROSS_BYTES_PER_SECOND = 40e3, 7e3
# Before deriving: the functions a model is refused by (those of the check below) have at least
# LEAST_RATIO times the operations of its inverse dynamics τ = M q̈ + N (one RNEA, built in well under
# a second even for 32 joints). The smallest ratios measured on the 28 shipped models and 20- and
# 32-joint spatial chains: rigid 7.1, elastic 22.5, vsa 24.8, antagonistic 27.0, mixed 32.5.
LEAST_RATIO = {"rigid": 6, "elastic": 20, "vsa": 22, "antagonistic": 24, "mixed": 28}


def _too_large(spec: ModelSpec, estimate: float, how: str, detail: str) -> UserError:
    return UserError(f"the generated C would be {how} {estimate / 1e6:.0f} MB ({detail}), beyond the limit of "
                     f"{MAX_C_BYTES / 1e6:.0f} MB: gcc -O2 would take about {estimate / GCC_BYTES_PER_SECOND / 60:.0f} "
                     f"min and a Cortex-M cross build about {estimate / CROSS_BYTES_PER_SECOND / 60:.0f} min",
                     Location(spec.path or spec.source),
                     "Reduce the number of joints, or simplify the expressions (shorter formulas, fewer "
                     "runtime parameters).")


def _early_size_check(spec: ModelSpec) -> None:
    """Refuse, in a second rather than after minutes of derivation, a model whose C is too large even
    by the least ratio of all operations to those of its inverse dynamics (`LEAST_RATIO`)."""
    rd, n = rigid_dynamics(spec), spec.n
    q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
    operations = ca.Function("inverse_dynamics", [q, dq, ddq, rd.p], [rd.inverse(q, dq, ddq)],
                             {"cse": True}).n_instructions()
    least = BYTES_PER_OPERATION * LEAST_RATIO[spec.family] * operations
    if least > MAX_C_BYTES:
        raise _too_large(spec, least, "at least", f"{LEAST_RATIO[spec.family]} x the {operations:,} operations of "
                         "its inverse dynamics, estimated before deriving")


def _with_kinematics(model: BuiltModel) -> BuiltModel:
    """Tree models of every family also get forward_kinematics and jacobian of their frames (`frames`,
    default the leaf links)."""
    spec = model.spec
    if not isinstance(spec.robot, Tree):
        return model
    return dataclasses.replace(model, functions=model.functions + tuple(kinematics(spec, rigid_dynamics(spec))),
                               frames=tuple(frame.name for frame in spec.robot.frames))


def _with_observer(model: BuiltModel) -> BuiltModel:
    """observer_init, observer_step and dynamics_load from the family's link force (`families.observer`)."""
    if model.link_force is None:
        return model
    rd, force = rigid_dynamics(model.spec), model.link_force
    x, u = ca.SX.sym("x", force.size1_in(0)), ca.SX.sym("u", force.size1_in(1))
    functions, layout = observer_functions(rd, x, u, force(x, u, *([rd.p] if rd.p.numel() else [])),
                                           model.function("dynamics"))
    return dataclasses.replace(model, functions=model.functions + tuple(functions),
                               layout=model.layout + (("observer", layout),))


def build_model(spec: ModelSpec, extend: Callable[[BuiltModel], BuiltModel] | None = None) -> BuiltModel:
    """The family's functions, refused before emission when they are unreasonably large; `extend` (the laws
    stage's: the sampled controller, the adaptive law, the declared laws) adds functions of its own on this
    core while the modal and disturbance analyses run on the other, and every function is checked finite."""
    try:
        check_mass_matrix(spec)
        _early_size_check(spec)
        model = _with_kinematics(with_regressors(split_load(BUILDERS[spec.family](spec))))
        model = with_alpha_decoupling(model)
    except UserError as exc:  # raised by a builder or the linearize stage: point at the model file
        if exc.location is not None:
            raise
        raise UserError(exc.message, Location(spec.path or spec.source), exc.hint) from None
    total = sum(g.function.n_instructions() for g in model.functions)
    estimate = BYTES_PER_OPERATION * total
    if estimate > MAX_C_BYTES:
        largest = max(model.functions, key=lambda g: g.function.n_instructions())
        raise _too_large(spec, estimate, "about", f"{total:,} operations; largest: {largest.name}, "
                         f"{largest.function.n_instructions():,}")
    model = _with_observer(model)
    # the analyses (plain data, from ψ, α and dynamics_load) on the second core while this one adds the
    # laws and checks every function (in that order: the same first error as one process)
    analyses = Background(lambda: (modal_analysis(spec), disturbance_analysis(model)))
    try:
        if extend is not None:
            model = extend(model)
        check_finite(model)
    except BaseException:
        analyses.cancel()
        raise
    modes, disturbance = analyses.result()
    return dataclasses.replace(model, modes=modes, disturbance=disturbance)
