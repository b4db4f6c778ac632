"""The signals of a run that do not depend on the loop: the declared outputs' reference jets, the load
torque over each sample interval and the measurement noise per state."""

from __future__ import annotations

import numpy as np

from ...errors import UserError
from ...families.model import BuiltModel
from ...spec.experiment import Experiment
from ...spec.outputs import jet_names


def reference_jets(model: BuiltModel, experiment: Experiment, t: np.ndarray) -> dict[str, np.ndarray]:
    """Declared outputs: every reference-jet input (tip_d, dtip_d, …) at the samples, (len(t), size)."""
    jets = {}
    for name, reference in experiment.references:
        degree = dict(model.chains)[name][0]
        values = reference.jet(t, degree)
        jets |= {jet_name: values[j] for j, jet_name in enumerate(jet_names(name, degree))}
    return jets


def load_torques(experiment: Experiment, t: np.ndarray, n: int) -> np.ndarray:
    """τ_ext over each sample interval: the experiment's load step (zero without one)."""
    dt = 1.0 / experiment.rate
    tau_ext = np.zeros((len(t) - 1, n))
    load = experiment.load
    if load is not None:
        on = t[:-1] >= load.start - 1e-9 * dt
        if load.end is not None:
            on &= t[:-1] < load.end - 1e-9 * dt
        tau_ext[on] = np.array(load.torque)
    return tau_ext


def noise_std(model: BuiltModel, experiment: Experiment, nx: int) -> np.ndarray:
    """Standard deviation of the measurement noise on every plant state (per declared block)."""
    std = np.zeros(nx)
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    for name, value in experiment.noise:
        block = blocks[name]
        if block.offset >= nx:
            raise UserError(f"{model.spec.name}: noise on '{name}' is not possible: for the direct VSA model (k, dk) "
                            "are the controller's own extension states, not measurements")
        std[block.offset:block.offset + block.size] = value
    return std
