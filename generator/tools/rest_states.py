"""The rest configurations of an experiment, where the margins linearize the loop (DESIGN 9.5).

The references without their sines (the configurations they oscillate about) at t = 0 and at the
end of their last move, each held constant: the law's order-0 jet inputs y_d there (q_d, or the
declared outputs' tip_d, …, and the stiffness's k_d or sigma_d) with every higher derivative zero,
and the model's state x0 at rest there (with its compensator states), as `vsagen simulate` starts
a run (`simulate.plant.initial_state`). Two configurations with the same y_d count once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..families.model import BuiltModel
from ..spec import experiment as experiments
from ..spec.experiment import STIFFNESS_KEY, Experiment, Reference
from .simulate.plant import initial_state


@dataclass(frozen=True)
class RestState:
    """A rest configuration: when the reference is there, y_d (the jets named by `jets`, stacked) and x0."""

    time: float
    y_d: np.ndarray
    x0: np.ndarray


def model_experiment(model: BuiltModel) -> Experiment:
    """The experiment `vsagen simulate` runs by default: the model's, else the family's default (a move of
    q: no reference for declared outputs)."""
    spec = model.spec
    if spec.experiment is not None:
        return spec.experiment
    return experiments.default(spec.family, spec.n, dict(spec.ranges),
                               spec.joints("vsa") if spec.transmissions else None)


def _references(model: BuiltModel, experiment: Experiment) -> dict[str, Reference]:
    """The references by output block: q (or the declared outputs) and the stiffness (vsa, antagonistic)."""
    refs = dict(experiment.references) if model.spec.outputs else {"q": experiment.q}
    key = STIFFNESS_KEY.get(model.spec.family)
    if key and experiment.stiffness is not None:
        refs[key] = experiment.stiffness
    return refs


def _rest_times(references: dict[str, Reference]) -> tuple[float, ...]:
    ends = [m.start + m.duration for r in references.values() for m in r.moves]
    return (0.0, max(ends)) if ends else (0.0,)


def _held(model: BuiltModel, experiment: Experiment, references: dict, t: float) -> Experiment:
    """The experiment with every reference held at its sine-free value at t, and nothing else."""
    values = {name: tuple(dataclasses.replace(r, sines=()).jet(np.array([t]), 0)[0, 0]) for name, r in references.items()}
    key = STIFFNESS_KEY.get(model.spec.family)
    return dataclasses.replace(
        experiment, q=Reference(values.get("q", experiment.q.initial)),
        stiffness=Reference(values[key]) if key in values else None,
        references=tuple((name, Reference(values[name])) for name, _ in experiment.references),
        initial_error=(), initial_state=(), mass_scale=1.0, plant_parameters=(), controller_parameters=(),
        load=None, noise=())


def _jets(model: BuiltModel, loop_jets: tuple, held: Experiment) -> np.ndarray:
    """y_d: the law's order-0 jet inputs (q_d, k_d, tip_d, ...) stacked, at the held references."""
    values = {f"{name}_d": np.array(r.initial) for name, r in _references(model, held).items()}
    return np.concatenate([values[name] for name, _ in loop_jets]) if loop_jets else np.zeros(0)


def rest_states(model: BuiltModel, experiment: Experiment, jets: tuple[tuple[str, int], ...],
                p: np.ndarray) -> tuple[RestState, ...]:
    """The experiment's rest configurations (see the module) for the order-0 jet inputs `jets` (name,
    size), the model at its runtime parameters p."""
    references = _references(model, experiment)
    chains = dict(model.chains)
    out: list[RestState] = []
    for t in _rest_times(references):
        held = _held(model, experiment, references, t)
        key = STIFFNESS_KEY.get(model.spec.family) if held.stiffness is not None else None
        s_jet = [v[0] for v in held.stiffness.jet(np.zeros(1), chains.get(key, (2,))[0])] if key else None
        q_jet = [v[0] for v in held.q.jet(np.zeros(1), chains["q"][0] if "q" in chains else 2)]
        y_d = _jets(model, jets, held)
        if not any(np.array_equal(y_d, r.y_d) for r in out):
            out.append(RestState(t, y_d, initial_state(model, model, held, q_jet, s_jet, p)))
    return tuple(out)
