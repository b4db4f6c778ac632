"""The feedforward evaluated along a sampled reference (CasADi graphs of the model, not the C).

Inputs by name: the reference jets, the runtime parameters at their defaults, no load estimate
(`tau_ext_hat` = 0); the rigid family's `inverse_dynamics(q, dq, ddq)` stands for its feedforward,
its `tau` as `tau_d`. Two inputs carry state from sample to sample: a declared-output feedforward's
`q_guess` (the previous sample's q_d) and a visco-elastic feedforward's deflection `phi_d`, which
starts at the quasi-static `phi_static` of the first sample and advances by Heun's rule
(`heun_step`, the rule `vsagen simulate` uses too). All samples go through one `Function.map` call,
or with a state one `Function.mapaccum`.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..spec.outputs import PARAMS

RIGID_JETS = {"q": "q_d", "dq": "dq_d", "ddq": "ddq_d"}  # inverse_dynamics' inputs: the reference jets


def reference_jets(model: BuiltModel) -> dict[str, tuple[str, int]]:
    """The feedforward's reference-jet inputs: name -> (output block, derivative order)."""
    if model.spec.family == "rigid":
        return {"q_d": ("q", 0), "dq_d": ("q", 1), "ddq_d": ("q", 2)}
    return dict(model.jet_positions)


def heun_step(phi: np.ndarray, dt: float, rate: np.ndarray, rate_at_next: Callable[[np.ndarray], np.ndarray]):
    """φ_{i+1} = φ_i + dt/2 (φ̇(φ_i, t_i) + φ̇(φ_i + dt φ̇(φ_i, t_i), t_{i+1}))."""
    return phi + dt / 2 * (rate + rate_at_next(phi + dt * rate))


def feedforward_along(model: BuiltModel, t: np.ndarray, jets: dict[str, np.ndarray], guess: np.ndarray
                      ) -> dict[str, np.ndarray]:
    """Every output of the feedforward at every sample, (len(t), size), by name."""
    function = model.function("feedforward" if model.has("feedforward") else "inverse_dynamics")
    count, n = len(t), model.spec.n
    fixed = {PARAMS: np.tile(np.array(model.parameter_defaults, dtype=float), (count, 1)),
             LOAD_INPUT: np.zeros((count, n))}
    names = [RIGID_JETS.get(name, name) if model.spec.family == "rigid" else name for name in function.name_in()]
    outputs = ["tau_d" if model.spec.family == "rigid" else name for name in function.name_out()]
    if "phi_d" not in names and "q_guess" not in names:
        values = function.map(count)(*[(jets | fixed)[name].T for name in names])
        values = values if isinstance(values, (list, tuple)) else [values]
        return {name: np.array(v, dtype=float).T for name, v in zip(outputs, values)}
    return _along_with_state(function, names, outputs, count, t, jets | fixed, guess)


def _along_with_state(function: ca.Function, names: list[str], outputs: list[str], count: int, t: np.ndarray,
                      columns: dict[str, np.ndarray], guess: np.ndarray) -> dict[str, np.ndarray]:
    """The stateful feedforward as one `mapaccum` over the samples: per step the outputs at sample k and
    the state for k + 1 (q_guess ← q_d; φ_d by `heun_step`, its corrector at the inputs of sample k + 1)."""
    states = [name for name in names if name in ("q_guess", "phi_d")]
    sizes = {name: function.size1_in(i) for i, name in enumerate(names)}
    state = {name: ca.MX.sym(name, sizes[name]) for name in states}
    now = {name: ca.MX.sym(name, sizes[name]) for name in names if name not in state}
    following = {name: ca.MX.sym(f"{name}_next", sizes[name]) for name in now}
    dt = ca.MX.sym("dt")

    def evaluate(inputs: dict, values: dict) -> dict:
        return dict(zip(outputs, function(*[values.get(name, inputs.get(name)) for name in names])))
    out = evaluate(now, state)
    after = dict(state)
    if "q_guess" in state:
        after["q_guess"] = out["q_d"]
    if "phi_d" in state:
        after["phi_d"] = heun_step(state["phi_d"], dt, out["dphi_d"],
                                   lambda predicted: evaluate(following, state | {"phi_d": predicted})["dphi_d"])
    step = ca.Function("step", [ca.vertcat(*state.values()), *now.values(), *following.values(), dt],
                       [ca.vertcat(*after.values()), *out.values()])
    start = {"q_guess": np.asarray(guess, dtype=float)}
    if "phi_d" in state:  # the quasi-static deflection of the first sample
        first = evaluate({name: columns[name][0] for name in now}, {**start, "phi_d": np.zeros(sizes["phi_d"])})
        start["phi_d"] = np.array(first["phi_static"], dtype=float).ravel()
    shifted = {name: np.vstack([columns[name][1:], columns[name][-1:]]) for name in now}
    steps = np.append(np.diff(t), 0.0)[None, :]
    results = step.mapaccum("feedforward_along", count)(
        np.concatenate([start[name] for name in states]), *[columns[name].T for name in now],
        *[shifted[name].T for name in now], steps)
    return {name: np.array(v, dtype=float).T for name, v in zip(outputs, results[1:])}
