"""Load compensation (`control.compensate_load`): the laws derived for the loaded links.

A family built on `rigid_dynamics(spec, loaded=True)` derives everything for the links under a
constant external joint torque τ̂_ext, M(q) q̈ + N(q, q̇) = F(x, u) + τ̂_ext, with τ̂_ext the last n
entries of p. Since dτ̂_ext/dt = 0 it enters the link-torque jet at order 0 only:

    q̈ = M⁻¹ (F − N + τ̂_ext),   q^[3] = M⁻¹ (Ḟ − w_1),   q^[4] = M⁻¹ (F̈ − w_2),

(w_j as without the load, at the loaded q̈ and q^[3]), so Ψ, α and Q, and with them the
controller, are those of the loaded plant, and the feedforward's link-side equilibrium is
F_d = M(q_d) q̈_d + N(q_d, q̇_d) − τ̂_ext (elastic: θ_d = q_d + K⁻¹(M q̈_d + N − τ̂_ext); the
stiffness channel of vsa and antagonistic joints sees the same F_d). With the estimate exact and
the load constant the compensated laws are exact; a load that varies enters y^(r) through its
derivatives too (relative degree r − 2), which they do not cancel, and the estimate lags by
L/(s + L): there the compensation holds in steady state only.

`split_load` gives `controller`, `feedforward` and `computed_torque` the input `tau_ext_hat`
(before p) and evaluates every other function at τ̂_ext = 0, so their signatures and values stay
those of the model without compensation.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..spec.outputs import PARAMS
from .model import BuiltModel, GeneratedFunction

LOAD_INPUT = "tau_ext_hat"
COMPENSATED = ("controller", "feedforward", "computed_torque")


def _split(f: ca.Function | None, n_runtime: int, n: int, compensated: bool) -> ca.Function | None:
    """f(…, p = [p_runtime; τ̂_ext]) as f(…, [tau_ext_hat,] p_runtime), τ̂_ext = 0 unless `compensated`;
    functions whose p holds no load are returned as they are."""
    if f is None or f.n_in() == 0 or f.name_in(f.n_in() - 1) != PARAMS or f.size1_in(f.n_in() - 1) != n_runtime + n:
        return f
    symbols = f.sx_in()[:-1]
    runtime, load = ca.SX.sym(PARAMS, n_runtime), ca.SX.sym(LOAD_INPUT, n)
    args = symbols + [ca.vertcat(runtime, load if compensated else ca.SX.zeros(n, 1))]
    inputs = symbols + ([load] if compensated else []) + ([runtime] if n_runtime else [])
    names = f.name_in()[:-1] + ([LOAD_INPUT] if compensated else []) + ([PARAMS] if n_runtime else [])
    return ca.Function(f.name(), inputs, f.call(args), names, f.name_out(), {"cse": True})


def split_load(model: BuiltModel) -> BuiltModel:
    """The model of a loaded family with τ̂_ext an input of the compensated laws only (see above)."""
    spec = model.spec
    if not spec.compensate_load:
        return model
    n_runtime, n = len(spec.runtime_parameters), spec.n

    def split(g: GeneratedFunction) -> GeneratedFunction:
        assert not g.steps, f"{g.name}: composed before the load split (its steps would call the unsplit bodies)"
        on = g.name in COMPENSATED
        return dataclasses.replace(g, function=_split(g.function, n_runtime, n, on),
                                   guard=_split(g.guard, n_runtime, n, on),
                                   float_guard=_split(g.float_guard, n_runtime, n, on))
    return dataclasses.replace(model, functions=tuple(split(g) for g in model.functions),
                               plant=_split(model.plant, n_runtime, n, False),
                               link_force=_split(model.link_force, n_runtime, n, False))
