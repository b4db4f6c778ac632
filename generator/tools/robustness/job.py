"""What every run of a robustness study shares (`Job`: the loop's C source, the reference rows, the
load, the bounds) and what one run adds (`Run`: the plant's parameters, its initial state, its noise
seed), prepared on the client.

Each plant starts where its own model is at the reference at t = 0 (Ψ⁻¹ of the plant at its
parameters, as `simulate` starts a mismatched plant), the compensator states ξ at the controller's;
the law keeps the model's nominal runtime parameters.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...emit.codegen import RenderedOutput
from ...families.model import BuiltModel
from ...spec.experiment import Experiment
from ...spec.perturbation import Sample
from ...verify.ccompile import functions_from_manifest
from ..closed_loop.harness import LoopLayout, harness_source, layout
from ..closed_loop.steps import default_substeps, fastest_mode
from ..simulate.c_loop import input_bounds, law_rows
from ..simulate.loop import Setup, prepare, signal_names, tracked_outputs
from ..simulate.signals import noise_std
from ..simulate.plant import initial_state, offset_state, plant_ode


@dataclass(frozen=True)
class Job:
    """The inputs every run shares: the loop (its C source, compiled once per worker, and layout), the
    per-sample rows of the law and the load, the saturation, the tracked signal and where it is judged."""

    source: str
    sha256: str  # of the source: the workers' cache key
    layout: LoopLayout
    rows: np.ndarray  # (N, n_row)
    tau_ext: np.ndarray  # (N, n)
    dt: float
    substeps: int
    u_min: np.ndarray
    u_max: np.ndarray
    gains: np.ndarray  # the observer's (n,)
    noise_std: np.ndarray  # (nx,)
    p_ctrl: np.ndarray
    tracked: str  # casadi.Function.serialize() of y(x[, p]) (tracked_outputs), "" for y = q
    y_d: np.ndarray  # (N + 1, ny) the reference of y
    judged_from: int  # the first sample after the transient
    stiffness: str = ""  # "input" (the direct vsa model's held command), "state" (`stiffness_of`), or none
    stiffness_of: str = ""  # serialized s(x, p_plant) of the plant state, for "state"
    s_d: np.ndarray | None = None  # (N + 1, m) the stiffness reference


@dataclass(frozen=True)
class Run:
    """One plant: its sample's index, p_plant and noise seed, and its initial state (plant state, then ξ0)."""

    index: int
    p_plant: np.ndarray
    x0: np.ndarray
    noise_seed: int


class Signatures:
    """What the loop's setup reads of a compiled library, without compiling one: the generated
    functions' signatures (from the manifest) and the precision's dtype."""

    def __init__(self, rendered: RenderedOutput):
        self.functions = functions_from_manifest(json.loads(rendered.as_dict()["manifest.json"]))
        self.dtype = np.float32 if rendered.precision == "float" else np.float64


def stiffness_signal(model: BuiltModel, plant_model: BuiltModel, controller) -> tuple[str, str, np.ndarray | None]:
    """How a run's stiffness is read (as `simulate`'s summary reads it): the direct vsa model's command
    held on the plant input; the vsa state k; the plant's own `stiffness` of its state and parameters
    (antagonistic pairs, mixed arms), at the plant's parameters, not the model's."""
    if not controller.key:
        return "", "", None
    s_d = np.asarray(controller.s_jet[0], dtype=float)
    if controller.direct:
        return "input", "", s_d
    n = model.spec.n
    if model.spec.family == "vsa":
        x = ca.SX.sym("x", plant_ode(plant_model).size1_in(0))
        p = ca.SX.sym("p", len(plant_model.spec.runtime_parameters))
        return "state", ca.Function("stiffness", [x, p], [x[4 * n:5 * n]]).serialize(), s_d
    stiffness = plant_model.function("stiffness")
    x = ca.SX.sym("x", stiffness.size1_in(0))
    p = ca.SX.sym("p", len(plant_model.spec.runtime_parameters))
    return "state", ca.Function("stiffness", [x, p], [stiffness(*([x, p] if stiffness.n_in() > 1 else [x]))]
                                ).serialize(), s_d


def prepare_job(model: BuiltModel, experiment: Experiment, rendered: RenderedOutput, plant_model: BuiltModel,
                substeps: int | None = None) -> tuple[Job, Setup]:
    """The shared inputs of a study of `model`'s law (rendered as `rendered`) on `plant_model` (the plant
    spec with the uncertain quantities as parameters), and the nominal run's setup. `substeps` RK4 steps
    per sample, default `steps.default_substeps` at the nominal plant's fastest mode at the start."""
    setup = prepare(model, experiment, Signatures(rendered), plant_model)
    controller, name = setup.controller, model.spec.name
    plant = plant_ode(plant_model)
    lay = layout(name, rendered.precision, controller.library.functions, controller.law, controller.observer,
                 controller.compensate, plant, model.spec.n, controller.xi_size, controller.lead)
    files = rendered.as_dict()
    source = harness_source(lay, controller.library.functions, files[f"{name}.c"], files[f"{name}.h"], plant,
                            setup.sensing.for_c())
    dt = 1.0 / experiment.rate
    if substeps is None:
        substeps = default_substeps(fastest_mode(plant, [setup.x0], np.zeros(lay.nu), setup.p_plant), dt)
    u_min, u_max = input_bounds(model, signal_names(model, lay.nx, controller.direct)[1], lay.nu)
    tracked, y_d = tracked_outputs(model, controller)
    job = Job(source, hashlib.sha256(source.encode()).hexdigest(), lay, law_rows(controller, lay, setup.steps),
              setup.tau_ext, dt, substeps, u_min, u_max, np.asarray(controller.gains, dtype=float),
              noise_std(model, experiment, lay.nx), np.asarray(controller.p, dtype=float),
              tracked.serialize() if tracked is not None else "", np.asarray(y_d, dtype=float),
              int(np.searchsorted(setup.t, experiment.transient - 1e-9 * dt)),
              *stiffness_signal(model, plant_model, controller))
    return job, setup


def runs_of(model: BuiltModel, experiment: Experiment, setup: Setup, samples: list[Sample]) -> list[Run]:
    """Each sample's run, from its plant's state at the reference (`simulate.plant.initial_state`)."""
    controller = setup.controller
    q0 = [v[0] for v in controller.q_jet]
    s0 = [v[0] for v in controller.s_jet] if controller.s_jet is not None else None
    out = []
    for sample in samples:
        x0 = initial_state(model, setup.plant_model, experiment, q0, s0, sample.values)
        out.append(Run(sample.index, np.asarray(sample.values, dtype=float),
                       np.asarray(offset_state(model, x0, experiment.initial_state), dtype=float), sample.noise_seed))
    return out
