"""The sampled closed loop: at t_i = i dt the generated C controller reads the (noisy) plant
state and the reference jets, its output is held over [t_i, t_i+1) (ZOH), and the plant is
integrated across the interval with the external load of the experiment."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...laws.adaptive import ESTIMATE
from ...families.load import LOAD_INPUT
from ...families.model import BuiltModel
from ...laws.sampled import CONTINUOUS
from ...spec.experiment import STIFFNESS_KEY, Experiment
from ...spec.outputs import PARAMS, component_names, jet_names
from ...verify.ccompile import Library
from ..feedforward import heun_step
from ..sampled_map import law_label
from .estimate import ParameterEstimate
from .sensing import Sensing
from .signals import load_torques, noise_std, reference_jets
from .metrics import Result, run_units
from .plant import PLANT_TOLERANCE, Plant, build_plant, initial_state, mismatched_plant, offset_state

DEFAULT_OBSERVER_GAIN = 50.0


class Controller:
    """The generated functions a firmware loop calls, fed by input name: the control law
    (`controller` or `computed_torque`), `feedforward` (recorded), the antagonistic momentum
    observer, and the direct VSA model's `compensator_step` with its states (k, k̇)."""

    def __init__(self, model: BuiltModel, experiment: Experiment, library: Library, t: np.ndarray):
        spec = model.spec
        self.library, self.n, self.family, self.dt = library, spec.n, spec.family, 1.0 / experiment.rate
        # k = τ_k held by the compensator: the direct vsa model, and a mixed arm's vsa joints
        self.direct = spec.variable_stiffness is not None and spec.variable_stiffness.stiffness_model == "direct"
        self.xi_size = sum(b.size for b in dict(model.layout).get("xi", ()))  # compensator states, kept here
        chosen = dict(experiment.controller_parameters)
        self.p = np.array([chosen.get(s.name, v) for s, v in spec.runtime_parameters], dtype=float)
        estimated = spec.estimation.params if spec.estimation else ()
        self.params, self.p_run = ParameterEstimate(library, spec.runtime_names, estimated, self.p, self.dt), self.p
        self.jets = reference_jets(model, experiment, t)
        r_q = dict(model.chains)["q"][0] if "q" in dict(model.chains) else 2
        self.q_jet, self.q_names = experiment.q.jet(t, r_q), jet_names("q", r_q)
        self.lead = spec.sensors.delay if spec.sensors is not None else 0
        self.key = STIFFNESS_KEY.get(self.family) if experiment.stiffness is not None else None
        r_s = dict(model.chains).get(self.key, (2,))[0]  # 2, or what a dynamic extension reached
        self.s_jet = experiment.stiffness.jet(t, r_s) if experiment.stiffness is not None else None
        self.s_names = jet_names(self.key, r_s) if self.key else ()
        self.law = "adaptive_step" if experiment.adaptive else experiment.law or next(
            law for law in ("controller", "computed_torque") if law in library.functions)
        self.law_inputs = [name for name, _, _ in library.functions[self.law].inputs]
        self.ff_inputs = ([name for name, _, _ in library.functions["feedforward"].inputs]
                          if "feedforward" in library.functions else None)
        self.ff_names = [o for o, _, _ in library.functions["feedforward"].outputs] if self.ff_inputs else []
        self.ff_records: dict[str, list] = {}
        # the momentum observer runs where the experiment has a load, gives observer gains or compensates
        self.compensate = experiment.compensate_load
        self.observer = "observer_step" in library.functions and (experiment.load is not None or self.compensate
                                                                  or experiment.observer_gains is not None)
        self.observer_held = self.observer and library.functions["observer_step"].inputs[1][0] == "u"
        self.last_u = None
        self.gains = np.array(experiment.observer_gains or (DEFAULT_OBSERVER_GAIN,) * self.n)
        self.tau_hat = np.zeros((len(t) - 1, self.n)) if self.observer else None
        self.p_hat = self.estimate_params = None  # the observer's state; the adaptive law's π̂
        self.p_names = spec.runtime_names
        self.extension = np.zeros((len(t), self.xi_size)) if self.xi_size else None
        self.q_guess = np.array(experiment.guess) if experiment.guess is not None else None
        self.phi_d = None  # a visco-elastic feedforward's deflection state (`families.viscoelastic`)
        self.calls = 0

    def start(self, x0: np.ndarray) -> np.ndarray:
        """The plant's part of the initial state x0; the compensator states ξ (the direct VSA model's
        k, k̇), the last entries of x0, are the controller's own."""
        if self.q_guess is not None:
            self.q_guess = x0[:self.n].copy()
        if not self.xi_size:
            return x0
        self.extension[0] = x0[len(x0) - self.xi_size:]
        return x0[:len(x0) - self.xi_size]

    def jet_value(self, name: str, i: int):
        """The law's input `name` at sample i; a reference at t_(i+d) with a sensor delay d (the law acts then)."""
        ahead = min(i + self.lead, len(self.q_jet[0]) - 1)
        if name in self.jets:
            return self.jets[name][ahead]
        if name in self.q_names:
            return self.q_jet[self.q_names.index(name)][ahead]
        if name in self.s_names:
            return self.s_jet[self.s_names.index(name)][ahead]
        if name == PARAMS:
            return self.p_run
        if name == "q_guess":  # the feedforward's inverse kinematics starts from its previous solution
            return self.q_guess
        if name == "phi_d":
            return self.phi_d
        if name == LOAD_INPUT:  # the estimate at this sample, or none: the law of the uncompensated model
            return self.tau_hat[i] if self.compensate else np.zeros(self.n)
        raise KeyError(name)

    def estimate(self, i: int, x_model: np.ndarray) -> None:
        """τ̂_ext at sample i: the observer starts at the first sample and then takes each next one
        (with the input held over the interval before it, where its model needs that)."""
        pc = [self.p_run] if len(self.p) else []
        if i == 0:
            self.p_hat = self.library.call("observer_init", x_model, *pc)[0]
            return
        held = [self.last_u] if self.observer_held else []
        self.p_hat, self.tau_hat[i] = self.library.call("observer_step", x_model, *held, self.p_hat, self.gains,
                                                        [self.dt], *pc)

    def command(self, i: int, measured: np.ndarray) -> np.ndarray:
        """u at sample i from the measured plant state (RuntimeError when a call fails)."""
        n, self.p_run = self.n, self.params.update(i, measured, self.last_u, self.ff_records)
        if self.observer:
            self.estimate(i, np.concatenate([measured, self.extension[i]]) if self.xi_size else measured)
        if self.law == "adaptive_step":  # the estimate is the law's own state, from the controller's params on
            self.estimate_params = self.p if self.estimate_params is None else self.estimate_params
            args = ([measured[:n], measured[n:2 * n]] + [self.jet_value(name, i) for name in self.law_inputs[2:5]]
                    + [[self.dt], self.estimate_params])
            u, self.estimate_params = self.library.call(self.law, *args)
            for name, value in zip(self.p_names, self.estimate_params):  # recorded as the law's output
                self.ff_records.setdefault(f"{ESTIMATE}:{name}", []).append(value)
            self.calls += 1
            self.last_u = u
            return u
        if self.law == "computed_torque":
            args = [measured[:n], measured[n:2 * n]] + [self.jet_value(name, i) for name in self.law_inputs[2:]]
        else:
            x_ctrl = np.concatenate([measured, self.extension[i]]) if self.xi_size else measured
            args = [x_ctrl] + [self.jet_value(name, i) for name in self.law_inputs[1:]]
        u = self.library.call(self.law, *args)[0]
        self.calls += 1
        self.record_feedforward(i)
        self.last_u = u
        return u

    def record_feedforward(self, i: int) -> None:
        """The feedforward's outputs at sample i, recorded (its inverse kinematics' next guess kept)."""
        if not self.ff_inputs:
            return
        values = self.feedforward(i)
        for name, value in zip(self.ff_names, values):
            self.ff_records.setdefault(name, []).append(value)
        if self.q_guess is not None:
            self.q_guess = values[self.ff_names.index("q_d")]

    def feedforward(self, i: int) -> list:
        """The feedforward's outputs at sample i. A deflection state φ_d (visco-elastic joints) starts at
        the quasi-static φ_static of the first sample and advances by Heun's rule (`tools.feedforward`)."""
        def call(k):
            return self.library.call("feedforward", *[self.jet_value(m, k) for m in self.ff_inputs])
        if "phi_d" not in self.ff_inputs:
            return call(i)
        rate = self.ff_names.index("dphi_d")
        if self.phi_d is None:
            self.phi_d = np.zeros(self.n)
            self.phi_d = call(i)[self.ff_names.index("phi_static")]
        values = call(i)
        if i + 1 < len(self.q_jet[0]):
            def rate_at_next(predicted):
                self.phi_d = predicted  # which call(i + 1) reads
                return call(i + 1)[rate]
            self.phi_d = heun_step(self.phi_d, self.dt, values[rate], rate_at_next)
        return values

    def plant_input(self, i: int, u: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """What the plant receives over [t_i, t_i+1); a model with a dynamic compensator advances it
        (the generated compensator_step: exact for its integrator chains) with w = u held."""
        if not self.xi_size:
            return u
        pc = [self.p] if len(self.p) else []
        plant_u, xi_next = self.library.call("compensator_step", np.concatenate([measured, self.extension[i]]), u,
                                             [self.dt], *pc)
        self.extension[i + 1] = xi_next
        return plant_u


def tracked_outputs(model: BuiltModel, controller: Controller) -> tuple[ca.Function | None, np.ndarray]:
    """What a run tracks: None and q_d (y = q), or y(x[, p]) = h(q) (Ψ's order-0 rows; x with ξ) and y_d."""
    if not model.spec.outputs:
        return None, controller.q_jet[0]
    declared = [o.name for o in model.spec.outputs]  # (a vsa model's stiffness k is tracked on its own)
    rows = [k for k, e in enumerate(model.z_map) if e["order"] == 0 and e["output"] in declared]
    psi = model.function("psi")
    args = [ca.SX.sym(psi.name_in(k), psi.sparsity_in(k)) for k in range(psi.n_in())]
    y_d = np.concatenate([controller.jets[jet_names(name, 0)[0]] for name in declared], axis=1)
    return ca.Function("tracked", args, [psi(*args)[rows]], psi.name_in(), ["y"]), y_d


def _tracked(model: BuiltModel, controller: Controller, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y, y_d) at the samples (`tracked_outputs`)."""
    output, y_d = tracked_outputs(model, controller)
    if output is None:
        return xs[:, :model.spec.n], y_d
    p = [ca.DM(controller.p)] if len(controller.p) else []
    xs = np.concatenate([xs, controller.extension[:len(xs)]], axis=1) if controller.xi_size else xs  # ξ: the law's
    return np.array([np.array(output(x, *p)).ravel() for x in xs]), y_d


def _stiffness(model: BuiltModel, plant_model: BuiltModel, controller: Controller, xs: np.ndarray,
               plant_in: np.ndarray, p_plant: np.ndarray, last: int):
    """(stiffness, reference, relative error) at the samples, or Nones without a stiffness output.
    For the direct VSA model the command k_i is held over [t_i, t_i+1): it is compared with k_d
    at both ends of the interval."""
    if not controller.key:
        return None, None, None
    n, family = model.spec.n, model.spec.family
    reference = controller.s_jet[0][:last]
    if controller.direct:
        held = plant_in[:last - 1, n:]
        start, end = controller.s_jet[0][:last - 1], controller.s_jet[0][1:last]
        error = np.maximum(np.abs(held - start) / start, np.abs(held - end) / end)
        # the direct model keeps (k, k̇) as its first compensator states; otherwise the held command
        series = controller.extension[:last, :reference.shape[1]] if model.spec.drive.design_model != "complete" \
            else np.vstack([held, held[-1:]])
        return series, reference, error
    if family == "vsa":
        stiffness = xs[:last, 4 * n:5 * n]
    else:
        pp = [ca.DM(p_plant)] if len(p_plant) else []
        stiffness_of = plant_model.function("stiffness")
        stiffness = np.array([np.array(stiffness_of(x, *pp)).ravel() for x in xs[:last]])
    return stiffness, reference, np.abs(stiffness - reference) / reference


def signal_names(model: BuiltModel, nx: int, direct: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names of the plant's states and inputs (with a compensator the plant input is u, not w)."""
    layout = dict(model.layout)
    x_names = tuple(f"{b.name}{j + 1}" for b in layout["x"] for j in range(b.size))[:nx]
    u_names = tuple(f"{b.name}{j + 1}" for b in layout["u"] for j in range(b.size))
    n = model.spec.n
    if direct:  # the plant input: τ of every joint, τ_k of the vsa joints
        stiffness = model.spec.joints("vsa")
        u_names = tuple(f"tau{j + 1}" for j in range(n)) + tuple(f"tau_k{j + 1}" for j in stiffness)
    elif model.plant is not None:
        u_names = tuple(f"tau{j + 1}" for j in range(n))
    return x_names, u_names


@dataclass
class Setup:
    """What a run starts from, whatever integrates its plant: the plant model and its parameters, the
    samples, the controller (its jets and records), the plant's initial state and the load."""

    plant_model: BuiltModel
    p_plant: np.ndarray
    t: np.ndarray
    controller: Controller
    x0: np.ndarray  # the plant's part of the initial state (the compensator's ξ0 is the controller's)
    tau_ext: np.ndarray  # (N, n) over each sample interval
    sensing: Sensing | None = None  # the sensors and the estimator (`sensing`), where the model declares them

    @property
    def steps(self) -> int:
        return len(self.t) - 1


def prepare(model: BuiltModel, experiment: Experiment, library: Library, plant_model: BuiltModel | None = None
            ) -> Setup:
    """The run's plant (default: `model` itself, or the experiment's mismatched model), samples,
    controller, initial state and load."""
    spec = model.spec
    if model.has(CONTINUOUS) and experiment.rate != spec.control_rate:
        raise ValueError(f"{spec.name}: the sampled-data controller was built for {spec.control_rate:g} Hz, the loop "
                         f"runs at {experiment.rate:g} Hz (with_sampled_controller builds it for the run's rate)")
    plant_model = plant_model or mismatched_plant(model, experiment)
    overrides = dict(experiment.plant_parameters)
    p_plant = np.array([overrides.get(s.name, v) for s, v in plant_model.spec.runtime_parameters], dtype=float)
    steps = int(round(experiment.duration * experiment.rate))
    t = np.arange(steps + 1) * (1.0 / experiment.rate)
    controller = Controller(model, experiment, library, t)
    x0 = initial_state(model, plant_model, experiment, [v[0] for v in controller.q_jet],
                       [v[0] for v in controller.s_jet] if controller.s_jet is not None else None, p_plant)
    x = controller.start(offset_state(model, x0, experiment.initial_state))
    sensing = Sensing(model, plant_model, library, p_plant, controller.p, steps, experiment.seed)
    return Setup(plant_model, p_plant, t, controller, x, load_torques(experiment, t, spec.n), sensing)


@dataclass
class Trace:
    """What a loop recorded: states (N + 1, nx) and inputs (N, nu) of `done` samples, why it stopped."""

    xs: np.ndarray
    us: np.ndarray
    plant_in: np.ndarray
    done: int
    diverged: str | None
    wall: float
    t_ctrl: float
    t_plant: float
    description: str


def run(model: BuiltModel, experiment: Experiment, library: Library,
        plant_model: BuiltModel | None = None, progress: Callable[[float], None] | None = None,
        tolerance: float = PLANT_TOLERANCE, progress_every: float = 0.05,
        plant_builder: Callable[[BuiltModel, float, np.ndarray], Plant] | None = None) -> Result:
    """Closed loop of `library`'s controller with the plant of `plant_model` (default: `model`
    itself, or the experiment's mismatched model) over the experiment; `plant_builder(plant_model, dt,
    p_plant)` another integrator of it (`tools.mujoco_plant`: MuJoCo's links), else CVODES."""
    setup = prepare(model, experiment, library, plant_model)
    dt, steps, t, p_plant, controller = 1.0 / experiment.rate, setup.steps, setup.t, setup.p_plant, setup.controller
    plant = plant_builder(setup.plant_model, dt, p_plant) if plant_builder else build_plant(setup.plant_model, dt,
                                                                                            tolerance)
    x = setup.x0
    xs, us, plant_in = np.zeros((steps + 1, plant.nx)), np.zeros((steps, plant.nu)), np.zeros((steps, plant.nu))
    xs[0] = x
    rng = np.random.default_rng(experiment.seed)
    std = noise_std(model, experiment, plant.nx)
    noisy = bool(np.any(std > 0))
    t_ctrl = t_plant = 0.0
    diverged, done = None, steps
    started = time.perf_counter()
    report_every = max(1, int(round(steps * progress_every)))
    for i in range(steps):
        measured = setup.sensing.observe(i, x, x + rng.standard_normal(plant.nx) * std if noisy else x)
        tick = time.perf_counter()
        try:
            u = controller.command(i, measured)
        except RuntimeError as exc:
            diverged, done = f"controller call failed at t = {t[i]:.4f} s: {exc}", i
            break
        if not np.all(np.isfinite(u)):
            diverged, done = f"controller output not finite at t = {t[i]:.4f} s", i
            break
        us[i] = u
        plant_in[i] = controller.plant_input(i, setup.sensing.hold(u), measured)
        t_ctrl += time.perf_counter() - tick
        tick = time.perf_counter()
        try:
            x = plant.advance(x, plant_in[i], p_plant, setup.tau_ext[i])
        except RuntimeError as exc:
            diverged, done = f"plant integration failed at t = {t[i]:.4f} s: {' '.join(str(exc).split())[:200]}", i
            break
        t_plant += time.perf_counter() - tick
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e8:
            diverged, done = f"plant state diverged at t = {t[i + 1]:.4f} s", i
            break
        xs[i + 1] = x
        if progress is not None and (i + 1) % report_every == 0:
            progress((i + 1) / steps)
    trace = Trace(xs, us, plant_in, done, diverged, time.perf_counter() - started, t_ctrl, t_plant, plant.description)
    return result_of(model, experiment, library, setup, trace)


def result_of(model: BuiltModel, experiment: Experiment, library: Library, setup: Setup, trace: Trace) -> Result:
    """The run's `Result` from what its loop recorded."""
    spec, controller, done = model.spec, setup.controller, trace.done
    last = done + 1  # samples of xs that hold states
    xs, t = trace.xs, setup.t
    stiffness, stiffness_d, stiffness_error = _stiffness(model, setup.plant_model, controller, xs, trace.plant_in,
                                                         setup.p_plant, last)
    x_names, u_names = signal_names(model, xs.shape[1], controller.direct)
    y, y_d = _tracked(model, controller, xs[:last])
    result = Result(spec.name, spec.family, "float" if library.dtype == np.float32 else "double",
                  experiment, t[:last], xs[:last], y, y_d[:last],
                  stiffness, stiffness_d, stiffness_error,
                  trace.us[:done], trace.plant_in[:done], setup.tau_ext[:done],
                  controller.extension[:last] if controller.direct else None,
                  controller.tau_hat[:done] if controller.observer else None,
                  {k: np.array(v[:done]) for k, v in controller.ff_records.items()}, controller.calls, trace.wall,
                  trace.t_ctrl, trace.t_plant, trace.diverged, x_names, u_names,
                  component_names(spec.outputs, spec.joint_names), law_label(model, controller.law),
                  trace.description, run_units(spec))
    if setup.sensing.active:  # x̂ against the state it estimates, per block, after the transient
        result.estimation_error = setup.sensing.estimation_error(xs[:last], dict(model.layout)["x"],
                                                                 result.after_transient())
    return result
