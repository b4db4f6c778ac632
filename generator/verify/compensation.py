"""Checks of the compensated laws (`control.compensate_load`, `families.load`) on compiled code,
against the loaded plant.

The plant under a constant external joint torque τ is ẋ = dynamics_load(x, u, τ); its output
chains are taken here by the linearize engine (`linearize.engine`, Lie derivatives by forward-mode
AD) on the model's own CasADi graph of `dynamics_load`, with τ a parameter and y the order-0 rows
of Ψ, not through the family's structured derivation: Ψ_τ(x), and y^(r) = α_τ(x) + Q_τ(x) u.

- feedforward(jets, τ̂ = τ) gives the state x_d and input u_d of the loaded plant that reproduce
  the jets: Ψ_τ(x_d) = the jets below the top and α_τ(x_d) + Q_τ(x_d) u_d = their top entries
  (the jets are Ψ_τ and α_τ + Q_τ u of a sampled state and input: ones the loaded plant has).
- The controller (the continuous law) at τ̂ = τ linearizes the loaded plant: α_τ(x) + Q_τ(x) u =
  v, v = y_d^(r) + Σ_j P_j (y_d^(j) − Ψ_τ(x)_j).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..laws.sampled import CONTINUOUS
from ..linearize.engine import ControlAffineSystem, OutputBlock, linearize
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import Chains, feedforward_state
from .results import measured, relative_error, worst

ENGINE_POINTS = 3
# the engine's graph (CasADi's VM) against compiled C at the same point; relative to max|alpha|
COMPENSATION_TOLERANCE = 1e-9


def loaded_chains(model: BuiltModel, sampler: Sampler) -> ca.Function:
    """(x, [p; τ]) -> (Ψ_τ, α_τ, Q_τ) of ẋ = dynamics_load(x, u, τ[, p]), by the linearize engine."""
    spec = model.spec
    dynamics, psi = model.function("dynamics_load"), model.function("psi")
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    runtime, load = ca.SX.sym(PARAMS, len(spec.runtime_parameters)), ca.SX.sym("tau_ext", spec.n)
    p = [runtime] if spec.runtime_parameters else []
    flow = dynamics(x, u, load, *p)
    z = psi(x, *p)
    outputs = tuple(OutputBlock(name, ca.vertcat(*[z[k] for k in sorted(
        (k for k, e in enumerate(model.z_map) if e["output"] == name and e["order"] == 0),
        key=lambda k: model.z_map[k]["component"])])) for name, _ in model.chains)
    system = ControlAffineSystem(x, u, ca.vertcat(runtime, load), ca.substitute(flow, u, ca.DM.zeros(u.shape)),
                                 ca.jacobian(flow, u), outputs, tuple(f"u[{i}]" for i in range(u.numel())), flow)
    points = [(sampler.state(), np.concatenate([sampler.parameters(), sampler.value(LOAD_INPUT, spec.n)]))
              for _ in range(ENGINE_POINTS)]
    lin = linearize(system, points)
    degrees = tuple((c.name, c.degrees) for c in lin.chains)
    if lin.defect or degrees != model.chains:
        raise AssertionError(f"the loaded plant's chains {degrees} are not the model's {model.chains}: {lin.defect}")
    return ca.Function("loaded_chains", [x, system.p], [lin.psi, lin.alpha, lin.decoupling])


def compensation(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    chains = Chains(lib, model, sampler)
    loaded = loaded_chains(model, sampler)
    law = CONTINUOUS if model.has(CONTINUOUS) else model.linearizing_law
    n_top = len(model.top_map)

    def at(x, p, load):
        psi, alpha, decoupling = loaded(x, np.concatenate([p, load]))
        return np.array(psi).ravel(), np.array(alpha).ravel(), np.array(decoupling).reshape(n_top, -1)

    def loaded_jets(p, load):
        """Reference jets the loaded plant has: Ψ_τ and α_τ + Q_τ u at a sampled state and input."""
        x, u = sampler.state(), sampler.value("u", 0)
        psi, alpha, decoupling = at(x, p, load)
        top = alpha + decoupling @ u
        out = {}
        for name, degrees in model.chains:
            rows = [k for k, t in enumerate(model.top_map) if t["output"] == name]
            out[name] = [np.array([psi[chains.index[(name, i, j)]] for i in range(len(degrees))])
                         for j in range(degrees[0])] + [top[rows]]
        return out, x

    def feedforward() -> float:
        p, load = sampler.parameters(), sampler.value(LOAD_INPUT, model.spec.n)
        jets, x_sample = loaded_jets(p, load)
        names = [name for name, _, _ in lib.functions["feedforward"].outputs]
        outputs = chains.call("feedforward", *chains.reference("feedforward", jets, x_sample, p, load), p=p)
        x_d, u_d = feedforward_state(model, jets, dict(zip(names, outputs)))
        psi, alpha, decoupling = at(x_d, p, load)
        z_d = np.array([jets[e["output"]][e["order"]][e["component"]] for e in model.z_map])
        top_d = np.array([jets[t["output"]][t["order"]][t["component"]] for t in model.top_map])
        return max(relative_error(psi, z_d), relative_error(alpha + decoupling @ u_d, top_d, alpha))

    def controller() -> float:
        x, _, p = chains.draw()
        load = sampler.value(LOAD_INPUT, model.spec.n)
        jets, x_sample = loaded_jets(p, load)
        psi, alpha, decoupling = at(x, p, load)
        u = chains.call(law, x, *chains.reference(law, jets, x_sample, p, load), p=p)[0]
        return relative_error(alpha + decoupling @ u, chains.tracking(psi, jets), alpha)

    results = [measured(f"{law} under tau_ext_hat: tops of dynamics_load = v (vs max|alpha|)",
                        worst(controller() for _ in range(samples)), COMPENSATION_TOLERANCE)]
    if model.has("feedforward"):  # absent where Ψ is no diffeomorphism (a visco-elastic transmission)
        results.insert(0, measured("feedforward under tau_ext_hat reproduces the jets of dynamics_load (vs max|alpha|)",
                                   worst(feedforward() for _ in range(samples)), COMPENSATION_TOLERANCE))
    return results
