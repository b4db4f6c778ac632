"""Where an external joint torque reaches the outputs (seed 000's disturbance analysis).

With the load as a second input, ẋ = f(x, u) + E(x) τ_ext, E = ∂ dynamics_load / ∂τ_ext = [0; M⁻¹; 0]
(the links only). The rows of z = Ψ(x) are the output derivatives y_i^(j), j < r_i, and α holds
the drift of y_i^(r_i); the load's relative degree ρ_i is the first j + 1 with ∂y_i^(j)/∂x · E ≠ 0
(read at sample points; ∂y/∂x · E in forward mode, one direction per column of E): L_E q = 0,
L_E L_f q = M⁻¹ ≠ 0 gives ρ = 2 for a joint position.

- ρ_i > r_i: the load does not reach y_i^(r_i): static feedback decouples it (a vsa stiffness
  k = τ_k held by the compensator, reached by no link torque).
- ρ_i = r_i: y_i^(r_i) = α + Q u + E_i τ_ext: cancelled exactly by the linearizing control with the
  estimate τ̂_ext (measured-disturbance decoupling).
- ρ_i < r_i: not decouplable (the load enters below the input: an elastic joint's q, ρ = 2 < 4);
  compensable in steady state, through the feedforward's equilibrium with τ̂_ext.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .model import BuiltModel

POINTS, NONZERO = 3, 1e-9


def disturbance_analysis(model: BuiltModel) -> dict | None:
    """Per output component: its relative degree, the load's, and the verdict; None without a load model."""
    if not model.has("dynamics_load"):
        return None
    loaded = model.function("dynamics_load")
    x, u, tau = (ca.SX.sym(name, loaded.size1_in(i)) for i, name in enumerate(("x", "u", "tau_ext")))
    p = [ca.SX.sym(PARAMS, loaded.size1_in(3))] if loaded.n_in() > 3 else []
    if model.has("psi"):
        psi, alpha = model.function("psi"), model.function("alpha")
    else:  # computed torque: z = x = [q; q̇], α = q̈ at τ = 0
        n = model.spec.n
        psi = ca.Function("psi", [x] + p, [x])
        alpha = ca.Function("alpha", [x] + p, [model.function("dynamics")(x, ca.DM.zeros(u.shape), *p)[n:2 * n]])
    load_input = ca.jacobian(loaded(x, u, tau, *p), tau)  # E(x), one forward direction per load entry
    entering = ca.Function("entering", [x, u, tau] + p, [ca.jtimes(psi(x, *p), x, load_input),
                                                         ca.jtimes(alpha(x, *p), x, load_input)])
    sampler = Sampler(model.spec, seed=11, extra=model.extra_state)
    reach_z, reach_top = np.zeros(psi.size1_out(0)), np.zeros(alpha.size1_out(0))
    for _ in range(POINTS):
        args = [sampler.state(), sampler.value("u", 0), sampler.value("tau_ext", 0)] + (
            [sampler.parameters()] if p else [])
        a, b = (np.abs(np.array(m)) for m in entering(*args))
        reach_z = np.maximum(reach_z, a.max(axis=1) / max(a.max(), 1.0))
        reach_top = np.maximum(reach_top, b.max(axis=1) / max(b.max(), 1.0))
    rows = []
    for i, top in enumerate(model.top_map):
        orders = [e["order"] for k, e in enumerate(model.z_map)
                  if (e["output"], e["component"]) == (top["output"], top["component"]) and reach_z[k] > NONZERO]
        rho = min(orders) + 1 if orders else top["order"] + 1 if reach_top[i] > NONZERO else None
        rows.append({"output": top["output"], "component": top["component"], "relative_degree": top["order"],
                     "load_degree": rho, "verdict": _verdict(top["order"], rho)})
    return {"outputs": rows, "rule": "load_degree: the first derivative of the output the external joint torque "
            "enters (null: none up to relative_degree + 1)"}


def _verdict(r: int, rho: int | None) -> str:
    if rho is None or rho > r:
        return "decoupled"
    if rho == r:
        return "cancelled with the estimate"
    return "steady state only"
