"""`simulate --plant c`: the run of `loop.run` with the whole loop in C (`tools.closed_loop`): the same
setup (plant model and parameters, initial state, load, reference jets), the same `Result`; only the
loop differs — the law, observer and compensator are called from C, the plant input is clipped at the
model's `limits`, and the plant advances by S fixed RK4 steps per sample instead of CVODES."""

from __future__ import annotations

import time

import numpy as np

from ...emit.codegen import RenderedOutput
from ...errors import UserError
from ...families.model import BuiltModel
from ...laws.adaptive import ESTIMATE
from ...spec.experiment import Experiment
from ...verify.ccompile import Library
from ..closed_loop.compiled import ClosedLoop, LoopRun, compile_source
from ..closed_loop.harness import STATUS, LoopLayout, harness_source, layout
from ..closed_loop.steps import default_substeps, fastest_mode, within_budget
from .loop import Controller, Setup, Trace, prepare, result_of, signal_names
from .signals import noise_std
from .metrics import Result
from .plant import plant_ode


def input_bounds(model: BuiltModel, u_names: tuple[str, ...], nu: int) -> tuple[np.ndarray, np.ndarray]:
    """(u_min, u_max) of the nu plant inputs from the model's `limits` (±∞ where none): |v_i| ≤ ū_i, a mixed
    arm's τ_r on the link torque τ of its rigid joint."""
    bound = np.full(nu, np.inf)
    for limit in model.spec.limits:
        stem = "tau" if limit.name == "tau_r" else limit.name
        for joint, value in zip(limit.joints, limit.bound):
            if f"{stem}{joint + 1}" in u_names[:nu]:
                bound[u_names.index(f"{stem}{joint + 1}")] = value
    return -bound, bound


def law_rows(controller: Controller, lay: LoopLayout, steps: int) -> np.ndarray:
    """(N, n_row): the law's reference inputs at every sample (`LoopLayout.rows`, column-major entries)."""
    rows = np.zeros((steps, lay.n_row))
    for i in range(steps):
        values = [np.ravel(np.asarray(controller.jet_value(name, i), dtype=float), order="F") for name, _ in lay.rows]
        rows[i] = np.concatenate(values) if values else rows[i]
    return rows


def c_loop(model: BuiltModel, library: Library, rendered: RenderedOutput, setup: Setup, optimize: str = "-O2"
           ) -> tuple[ClosedLoop, object]:
    """The compiled loop of `library`'s law on the plant of `setup` (cached by its source's sha256)."""
    controller, spec = setup.controller, model.spec
    if controller.law == "adaptive_step":
        raise UserError(f"{spec.name}: --plant c does not run the adaptive law (its estimate is a state of the "
                        "law's own, not covered by the C loop yet)", hint="Leave out --plant c with --adaptive.")
    plant = plant_ode(setup.plant_model)
    lay = layout(spec.name, rendered.precision, library.functions, controller.law, controller.observer,
                 controller.compensate, plant, spec.n, controller.xi_size, controller.lead)
    files = rendered.as_dict()
    source = harness_source(lay, library.functions, files[f"{spec.name}.c"], files[f"{spec.name}.h"], plant,
                            setup.sensing.for_c())
    return ClosedLoop(compile_source(source, rendered.precision, optimize), lay), plant


def run_c(model: BuiltModel, experiment: Experiment, library: Library, rendered: RenderedOutput,
          plant_model: BuiltModel | None = None, substeps: int | None = None, optimize: str = "-O2") -> Result:
    """`loop.run` with the loop in C; `substeps` RK4 steps per sample (default `steps.default_substeps`
    at the plant's fastest mode at the initial state); `optimize` the compiler's level."""
    setup = prepare(model, experiment, library, plant_model)
    controller, steps = setup.controller, setup.steps
    loop, plant = c_loop(model, library, rendered, setup, optimize)
    lay = loop.layout
    dt = 1.0 / experiment.rate
    if substeps is None:
        substeps = default_substeps(fastest_mode(plant, [setup.x0], np.zeros(lay.nu), setup.p_plant), dt)
    within_budget(steps, substeps)
    _, u_names = signal_names(model, lay.nx, controller.direct)
    u_min, u_max = input_bounds(model, u_names, lay.nu)
    x0 = np.concatenate([setup.x0, controller.extension[0]]) if controller.xi_size else setup.x0
    rows, std = law_rows(controller, lay, steps), noise_std(model, experiment, lay.nx)
    started = time.perf_counter()
    out = loop.run(x0, controller.p, setup.p_plant, rows, setup.tau_ext, dt, substeps, u_min, u_max, controller.gains,
                   std, experiment.seed)
    wall = time.perf_counter() - started
    _record(setup, out)
    clipped = int(np.count_nonzero(out.clipped))
    description = f"C loop, RK4, {substeps} substep{'s' * (substeps != 1)}" + (f", input clipped in {clipped} samples" if clipped else "")
    trace = Trace(out.x, out.u, out.plant_u, out.done, _diverged(out, setup.t), wall, out.controller_seconds,
                  out.plant_seconds, description)
    return result_of(model, experiment, library, setup, trace)


def _record(setup: Setup, out: LoopRun) -> None:
    """The controller's records of the run: the compensator states, the observer's and the estimators'
    estimates, the law's calls and the feedforward at every sample done (evaluated here: it does not act on
    the loop)."""
    controller, done = setup.controller, out.done
    if controller.xi_size:
        controller.extension[:done + 1] = out.xi
    if controller.observer:
        controller.tau_hat[:done] = out.tau_hat
    if setup.sensing.active:
        setup.sensing.x_hat[:done] = out.x_hat
    for name, k in controller.params.recorded:  # the parameter estimate the laws ran with
        controller.ff_records[f"{ESTIMATE}:{name}"] = list(out.params[:done, k])
    for i in range(done):  # at the params the law ran with there
        controller.p_run = out.params[i] if controller.params.active else controller.p
        controller.record_feedforward(i)
    controller.calls = done + (1 if out.status[0] in (3, 4) else 0)  # the law ran at that sample


def _diverged(out: LoopRun, t: np.ndarray) -> str | None:
    what, sample, code = out.status
    if not what:
        return None
    if what == 4:
        return f"plant state diverged at t = {t[sample + 1]:.4f} s (sample {sample})"
    return f"{STATUS[what]} returned status {code} at t = {t[sample]:.4f} s (sample {sample})"
