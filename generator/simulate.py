"""`vsagen simulate`: the generated C controller in closed loop with an independently integrated plant.

The controller is the compiled generated C (`controller`; `computed_torque` for rigid models),
called at a fixed rate with zero-order hold, as firmware calls it. For the direct VSA model the
extension states (k, k̇) are the controller's own and are advanced by the generated
`extension_step`; the physical stiffness command τ_k = k is held over the sample interval.
The antagonistic momentum observer runs as the generated `observer_step`.

The plant is the model's symbolic `dynamics` (built from a possibly mismatched spec: scaled
masses, other runtime parameter values), integrated by CVODES with tight tolerances between
samples; an external torque enters through `dynamics_load` or as M(q)⁻¹ τ_ext on q̈. Errors are
those of the true plant state, never of the noisy measurement.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import sympy

from .ccompile import Library, compile_shared
from .errors import UserError
from .experiment import STIFFNESS_KEY, Experiment
from .model import BuiltModel
from .spec import Explicit, ModelSpec, Tree

PLANT_TOLERANCE = 1e-11
DEFAULT_OBSERVER_GAIN = 50.0
Q_JET = ("q_d", "dq_d", "ddq_d", "q3_d", "q4_d")
STIFFNESS_JET = {"k": ("k_d", "dk_d", "ddk_d"), "sigma": ("sigma_d", "dsigma_d", "ddsigma_d")}


# ---------------------------------------------------------------- the C controller

def compile_library(model: BuiltModel, precision: str, workdir: Path) -> Library:
    """Compile a fresh rendering of the model's C for `precision`. Committed C is never compiled
    (it may be anyone's); where it is current it is byte-identical to this rendering anyway."""
    from .codegen import render
    name = model.spec.name
    files = render(model, precision).as_dict()
    for filename in (f"{name}.c", f"{name}.h"):
        (workdir / filename).write_text(files[filename], encoding="utf-8")
    out = compile_shared(workdir / f"{name}.c", precision, workdir / f"lib{name}_{precision}.so")
    return Library(out, json.loads(files["manifest.json"]))


def committed_note(model: BuiltModel, precision: str, generated: Path) -> str | None:
    """A note when the committed output in `generated` is not what is simulated (absent or stale)."""
    from .check import stale_check
    from .codegen import render
    if not generated.is_dir():
        return None
    result = stale_check(render(model, precision), generated, model.spec.path)
    if result.passed:
        return None
    return f"note: {generated} is not a current {precision} build of the model; simulating a fresh rendering"


# ---------------------------------------------------------------- the plant

def scaled_spec(spec: ModelSpec, factor: float) -> ModelSpec:
    """Every link mass and inertia times `factor` (explicit models: M(q) and N(q, q̇))."""
    if factor == 1.0:
        return spec
    f = sympy.Float(factor)
    robot = spec.robot
    if isinstance(robot, Tree):
        links = tuple(dataclasses.replace(link, mass=f * link.mass, inertia=tuple(f * e for e in link.inertia))
                      for link in robot.links)
        robot = dataclasses.replace(robot, links=links)
    elif isinstance(robot, Explicit):
        robot = dataclasses.replace(robot, mass_matrix=tuple(tuple(f * e for e in row) for row in robot.mass_matrix),
                                    bias=tuple(f * e for e in robot.bias))
    return dataclasses.replace(spec, robot=robot)


def _with_p(args: list, p) -> list:
    return args + [p] if p is not None and p.numel() else args


@dataclass
class Plant:
    """ẋ = plant(x, u, p, τ_ext), integrated over one sample interval by CVODES."""

    model: BuiltModel
    nx: int
    nu: int
    step: ca.Function
    np: int

    def advance(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        out = self.step(x0=x, p=np.concatenate([u, p, tau_ext]))
        return np.array(out["xf"]).ravel()


def build_plant(plant_model: BuiltModel, dt: float, tolerance: float = PLANT_TOLERANCE) -> Plant:
    spec = plant_model.spec
    n, family = spec.n, spec.family
    direct = family == "vsa" and spec.variable_stiffness.stiffness_model == "direct"
    dynamics = plant_model.function("dynamics")
    n_p = len(spec.runtime_parameters)
    nx = 4 * n if direct else dynamics.size1_in(0)
    nu = dynamics.size1_in(1)
    x, u, p, tau_ext = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p), ca.SX.sym("tau_ext", n)
    if plant_model.has("dynamics_load"):
        dx = plant_model.function("dynamics_load")(*_with_p([x, u, tau_ext], p))
    elif family == "rigid":
        dx = dynamics(*_with_p([x, u + tau_ext], p))
    else:
        if direct:  # physical plant: k = τ_k is an input; the rows of q, q̇, θ, θ̇ do not see k̇ or u_k
            xe = ca.vertcat(x, u[n:], ca.SX.zeros(n, 1))
            dx = dynamics(*_with_p([xe, ca.vertcat(u[:n], ca.SX.zeros(n, 1))], p))[:4 * n]
        else:
            dx = dynamics(*_with_p([x, u], p))
        from .rigid_dynamics import rigid_dynamics
        rd = rigid_dynamics(spec)
        qs, ws = ca.SX.sym("q", n), ca.SX.sym("w", n)
        solve = ca.Function("minv", _with_p([qs, ws], rd.p), [rd.inverse_mass_times(qs, ws)])
        dx = ca.vertcat(dx[:n], dx[n:2 * n] + solve(*_with_p([x[:n], tau_ext], p)), dx[2 * n:])
    ode = {"x": x, "p": ca.vertcat(u, p, tau_ext), "ode": dx}
    step = ca.integrator("plant", "cvodes", ode, 0.0, dt, {"abstol": tolerance, "reltol": tolerance,
                                                           "max_num_steps": 100000})
    return Plant(plant_model, nx, nu, step, n_p)


# ---------------------------------------------------------------- result

@dataclass
class Result:
    model: str
    family: str
    precision: str
    experiment: Experiment
    t: np.ndarray  # (N + 1,) sample instants
    x: np.ndarray  # (N + 1, nx) true plant state
    q: np.ndarray
    q_d: np.ndarray
    stiffness: np.ndarray | None  # physical stiffness at the samples
    stiffness_d: np.ndarray | None
    stiffness_error: np.ndarray | None  # relative, per sample interval (ZOH of the command included)
    u: np.ndarray  # (N, nu) controller outputs
    plant_input: np.ndarray  # (N, nu) what the plant receives
    tau_ext: np.ndarray  # (N, n)
    extension: np.ndarray | None  # vsa direct: the controller's (k, k̇), (N + 1, 2n)
    tau_ext_hat: np.ndarray | None  # antagonistic observer
    feedforward: dict
    calls: int
    wall_time: float
    controller_time: float
    plant_time: float
    diverged: str | None = None
    x_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def stiffness_name(self) -> str | None:
        return STIFFNESS_KEY.get(self.family)

    def after_transient(self) -> np.ndarray:
        return self.t >= self.experiment.transient - 1e-12

    def metrics(self) -> dict:
        """Tracking errors after the transient, peaks over the whole run."""
        mask = self.after_transient()[:len(self.q)]
        err = np.abs(self.q - self.q_d)[mask]
        out = {"position_max": float(np.max(err)) if err.size else math.nan,
               "position_rms": float(np.sqrt(np.mean(err ** 2))) if err.size else math.nan,
               "position_max_per_joint": np.max(err, axis=0).tolist() if err.size else [],
               "peak_input": np.max(np.abs(self.plant_input), axis=0).tolist() if len(self.u) else [],
               "calls": self.calls, "wall_time": self.wall_time, "diverged": self.diverged}
        if self.stiffness_error is not None:
            serr = self.stiffness_error[mask[:len(self.stiffness_error)]]
            out["stiffness_max"] = float(np.max(serr)) if serr.size else math.nan
            out["stiffness_rms"] = float(np.sqrt(np.mean(serr ** 2))) if serr.size else math.nan
            out["stiffness_max_per_joint"] = np.max(serr, axis=0).tolist() if serr.size else []
        if self.tau_ext_hat is not None and self.experiment.load is not None and len(self.tau_ext_hat):
            out["observer_error_final"] = float(np.max(np.abs(self.tau_ext_hat[-1] - self.tau_ext[-1])))
        return out

    def failures(self) -> list[str]:
        """What makes `vsagen simulate` exit 1: divergence, or an `expect` bound exceeded."""
        m = self.metrics()
        out = [f"diverged: {self.diverged}"] if self.diverged else []
        for name, bound in self.experiment.expect:
            value = m.get(f"{name}_max", math.nan)
            if not value <= bound:
                out.append(f"max {name} error {value:.3g} exceeds the expected bound {bound:.3g}")
        return out


# ---------------------------------------------------------------- the closed loop

def _jets(experiment: Experiment, family: str, t: np.ndarray, r_q: int) -> tuple[np.ndarray, np.ndarray | None]:
    q_jet = experiment.q.jet(t, 4)[:r_q + 1]
    s_jet = experiment.stiffness.jet(t, 2) if experiment.stiffness is not None else None
    return q_jet, s_jet


def _rest_state(plant_model: BuiltModel, q, dq, ddq, sigma, p, s_guess) -> np.ndarray:
    """Antagonistic models without Ψ⁻¹ (visco-elastic): (p, s) with q̈ = ddq and σ = sigma at ṗ = q̇, ṡ = 0."""
    n = len(q)
    y = ca.SX.sym("y", 2 * n)
    x = ca.vertcat(ca.DM(q), ca.DM(dq), y[:n], ca.DM(dq), y[n:], ca.DM.zeros(n, 1))
    pp = [ca.DM(p)] if len(p) else []
    residual = ca.vertcat(plant_model.function("dynamics")(x, ca.DM.zeros(2 * n, 1), *pp)[n:2 * n] - ddq,
                          plant_model.function("stiffness")(x, *pp) - sigma)
    newton = ca.Function("newton", [y], [residual, ca.jacobian(residual, y)])
    guess = np.concatenate([q, s_guess])
    for _ in range(50):
        r, j = (np.array(v) for v in newton(guess))
        step = np.linalg.solve(j, r.ravel())
        guess = guess - step
        if np.max(np.abs(step)) < 1e-14:
            break
    return np.concatenate([q, dq, guess[:n], dq, guess[n:], np.zeros(n)])


def _initial_state(model: BuiltModel, plant_model: BuiltModel, experiment: Experiment, q_jet0, s_jet0,
                   p_plant) -> np.ndarray:
    errors = dict(experiment.initial_error)
    n = model.spec.n
    zq = [np.array(v, dtype=float) for v in q_jet0[:-1]]
    zq[0] = zq[0] + np.array(errors.get("q", np.zeros(n)))
    if model.spec.family == "rigid":
        return np.concatenate(zq[:2])
    key = STIFFNESS_KEY.get(model.spec.family)
    zs = []
    if key:
        zs = [s_jet0[0] + np.array(errors.get(key, np.zeros(n))), s_jet0[1]]
    pp = [ca.DM(p_plant)] if len(p_plant) else []
    if plant_model.has("psi_inv"):
        x0 = np.array(plant_model.function("psi_inv")(np.concatenate(zq + zs), *pp)).ravel()
    else:
        s_mid = np.array([0.5 * (lo + hi) for lo, hi in model.spec.range("s")])
        x0 = _rest_state(plant_model, zq[0], zq[1], zq[2], zs[0], p_plant, s_mid)
    if not np.all(np.isfinite(x0)):
        raise UserError(f"{model.spec.name}: the initial state for the references at t = 0 is not finite "
                        f"(x0 = {np.round(x0, 6).tolist()}); the transmission cannot realize this position/"
                        "stiffness pair: change the experiment's references")
    return x0


def run(model: BuiltModel, experiment: Experiment, library: Library,
        plant_model: BuiltModel | None = None, progress: Callable[[float], None] | None = None,
        tolerance: float = PLANT_TOLERANCE, progress_every: float = 0.05) -> Result:
    """Closed loop of `library`'s controller with the plant of `plant_model` (default: `model`
    itself, or the experiment's mismatched model) over the experiment."""
    spec = model.spec
    n, family = spec.n, spec.family
    if plant_model is None:
        plant_model = mismatched_plant(model, experiment)
    direct = family == "vsa" and spec.variable_stiffness.stiffness_model == "direct"
    p_ctrl = np.array(model.parameter_defaults, dtype=float)
    overrides = dict(experiment.plant_parameters)
    p_plant = np.array([overrides.get(s.name, v) for s, v in spec.runtime_parameters], dtype=float)
    dt = 1.0 / experiment.rate
    steps = int(round(experiment.duration * experiment.rate))
    t = dt * np.arange(steps + 1)
    r_q = model.chains[0][2] if model.chains else 2
    q_jet, s_jet = _jets(experiment, family, t, r_q)
    key = STIFFNESS_KEY.get(family)
    plant = build_plant(plant_model, dt, tolerance)

    # what the controller and feedforward take, by input name
    law = "computed_torque" if family == "rigid" else "controller"
    law_inputs = [name for name, _, _ in library.functions[law].inputs]
    ff_inputs = [name for name, _, _ in library.functions["feedforward"].inputs] if "feedforward" in library.functions else None

    def jet_value(name: str, i: int):
        if name in Q_JET:
            return q_jet[Q_JET.index(name)][i]
        if key and name in STIFFNESS_JET[key]:
            return s_jet[STIFFNESS_JET[key].index(name)][i]
        if name == "p":
            return p_ctrl
        raise KeyError(name)

    x = _initial_state(model, plant_model, experiment, [v[0] for v in q_jet],
                       [v[0] for v in s_jet] if s_jet is not None else None, p_plant)
    extension = None
    if direct:
        extension = np.zeros((steps + 1, 2 * n))
        extension[0] = x[4 * n:]
        x = x[:4 * n]
    xs = np.zeros((steps + 1, plant.nx))
    xs[0] = x
    us = np.zeros((steps, plant.nu))
    plant_in = np.zeros((steps, plant.nu))
    tau_ext = np.zeros((steps, n))
    load = experiment.load
    if load is not None:
        on = t[:-1] >= load.start - 1e-9 * dt
        if load.end is not None:
            on &= t[:-1] < load.end - 1e-9 * dt
        tau_ext[on] = np.array(load.torque)

    # measurement noise: per state block of the plant
    rng = np.random.default_rng(experiment.seed)
    noise_std = np.zeros(plant.nx)
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    for name, std in experiment.noise:
        block = blocks[name]
        if block.offset >= plant.nx:
            raise UserError(f"{spec.name}: noise on '{name}' is not possible: for the direct VSA model (k, dk) are "
                            "the controller's own extension states, not measurements")
        noise_std[block.offset:block.offset + block.size] = std
    noisy = bool(np.any(noise_std > 0))

    observer = family == "antagonistic" and "observer_step" in library.functions
    tau_hat = np.zeros((steps, n)) if observer else None
    gains = np.array(experiment.observer_gains or (DEFAULT_OBSERVER_GAIN,) * n)
    pc = [p_ctrl] if len(p_ctrl) else []
    stiffness_of = plant_model.function("stiffness") if family == "antagonistic" else None
    pp = [ca.DM(p_plant)] if len(p_plant) else []
    ff_records: dict[str, list] = {}
    ff_names = [o for o, _, _ in library.functions["feedforward"].outputs] if ff_inputs else []
    t_ctrl = t_plant = 0.0
    diverged = None
    started = time.perf_counter()
    calls = 0
    report_every = max(1, int(round(steps * progress_every)))
    done = steps
    for i in range(steps):
        measured = x + rng.standard_normal(plant.nx) * noise_std if noisy else x
        x_ctrl = np.concatenate([measured, extension[i]]) if direct else measured
        tick = time.perf_counter()
        try:
            if family == "rigid":
                args = [measured[:n], measured[n:2 * n]] + [jet_value(name, i) for name in law_inputs[2:]]
            else:
                args = [x_ctrl] + [jet_value(name, i) for name in law_inputs[1:]]
            u = library.call(law, *args)[0]
            calls += 1
            if ff_inputs:
                for name, value in zip(ff_names, library.call("feedforward", *[jet_value(m, i) for m in ff_inputs])):
                    ff_records.setdefault(name, []).append(value)
            if observer:
                if i == 0:
                    p_hat = library.call("observer_init", measured, *pc)[0]
                p_hat, tau_hat[i] = library.call("observer_step", measured, p_hat, gains, [dt], *pc)
        except RuntimeError as exc:
            diverged, done = f"controller call failed at t = {t[i]:.4f} s: {exc}", i
            break
        if not np.all(np.isfinite(u)):
            diverged, done = f"controller output not finite at t = {t[i]:.4f} s", i
            break
        us[i] = u
        if direct:
            k_next, dk_next, tau_k = library.call("extension_step", extension[i, :n], extension[i, n:], u[n:], [dt])
            extension[i + 1] = np.concatenate([k_next, dk_next])
            plant_in[i] = np.concatenate([u[:n], tau_k])
        else:
            plant_in[i] = u
        t_ctrl += time.perf_counter() - tick
        tick = time.perf_counter()
        try:
            x = plant.advance(x, plant_in[i], p_plant, tau_ext[i])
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
    wall = time.perf_counter() - started
    last = done + 1  # samples of xs that hold states
    t_used = t[:last]
    q = xs[:last, :n]
    q_d = q_jet[0][:last]
    stiffness = stiffness_d = stiffness_error = None
    if key:
        stiffness_d = s_jet[0][:last]
        if direct:  # the command k_i is held over [t_i, t_i+1): compare it with k_d at both ends
            held = plant_in[:last - 1, n:]
            stiffness = extension[:last, :n]
            start, end = s_jet[0][:last - 1], s_jet[0][1:last]
            stiffness_error = np.maximum(np.abs(held - start) / start, np.abs(held - end) / end)
        else:
            if family == "vsa":
                stiffness = xs[:last, 4 * n:5 * n]
            else:
                stiffness = np.array([np.array(stiffness_of(xx, *pp)).ravel() for xx in xs[:last]])
            stiffness_error = np.abs(stiffness - stiffness_d) / stiffness_d
    x_names = tuple(f"{b.name}{j + 1}" for b in dict(model.layout)["x"] for j in range(b.size))[:plant.nx]
    u_names = tuple(f"{b.name}{j + 1}" for b in dict(model.layout)["u"] for j in range(b.size))
    if direct:
        u_names = tuple(f"tau{j + 1}" for j in range(n)) + tuple(f"tau_k{j + 1}" for j in range(n))
    return Result(spec.name, family, "float" if library.dtype == np.float32 else "double",
                  experiment, t_used, xs[:last], q, q_d, stiffness, stiffness_d, stiffness_error,
                  us[:done], plant_in[:done], tau_ext[:done], extension[:last] if direct else None,
                  tau_hat[:done] if observer else None,
                  {k: np.array(v[:done]) for k, v in ff_records.items()}, calls, wall, t_ctrl, t_plant, diverged,
                  x_names, u_names)


def mismatched_plant(model: BuiltModel, experiment: Experiment) -> BuiltModel:
    if experiment.mass_scale == 1.0:
        return model
    from .families import build_model
    return build_model(scaled_spec(model.spec, experiment.mass_scale))


# ---------------------------------------------------------------- outputs

def summary(result: Result) -> str:
    m = result.metrics()
    e = result.experiment
    n = result.n
    lines = [f"{result.model}: {e.duration:g} s at {e.rate:g} Hz, {result.precision} controller in the loop, "
             f"plant by CVODES (tol {PLANT_TOLERANCE:g})"]
    extras = []
    if e.mass_scale != 1.0:
        extras.append(f"plant masses x {e.mass_scale:g}")
    if e.plant_parameters:
        extras.append("plant " + ", ".join(f"{k} = {v:g}" for k, v in e.plant_parameters))
    if e.initial_error:
        extras.append("initial error " + ", ".join(f"{k} {list(v)}" for k, v in e.initial_error))
    if e.noise:
        extras.append(f"noise seed {e.seed}: " + ", ".join(f"{k} {max(v):g}" for k, v in e.noise))
    if e.load:
        extras.append(f"load {list(e.load.torque)} N m from {e.load.start:g} s")
    if extras:
        lines.append("  " + "; ".join(extras))
    head = f"  {'after ' + format(e.transient, 'g') + ' s transient':<34}" + "".join(f"{'joint ' + str(j + 1):>11}"
                                                                                  for j in range(n)) + f"{'all':>11}"
    lines.append(head)

    def row(label, per_joint, total):
        return f"  {label:<34}" + "".join(f"{v:>11.3e}" for v in per_joint) + (f"{total:>11.3e}" if total is not None
                                                                                else "")
    err = np.abs(result.q - result.q_d)[result.after_transient()[:len(result.q)]]
    if err.size:
        lines.append(row("max |q - q_d| (rad)", err.max(axis=0), m["position_max"]))
        lines.append(row("rms |q - q_d| (rad)", np.sqrt((err ** 2).mean(axis=0)), m["position_rms"]))
    if result.stiffness_error is not None and "stiffness_max_per_joint" in m and m["stiffness_max_per_joint"]:
        s = result.stiffness_name
        mask = result.after_transient()[:len(result.stiffness_error)]
        serr = result.stiffness_error[mask]
        lines.append(row(f"max |{s} - {s}_d| / {s}_d", serr.max(axis=0), m["stiffness_max"]))
        lines.append(row(f"rms |{s} - {s}_d| / {s}_d", np.sqrt((serr ** 2).mean(axis=0)), m["stiffness_rms"]))
    if len(result.plant_input):
        peak = np.abs(result.plant_input).max(axis=0)
        lines.append(row("peak |tau| (N m)", peak[:n], None))
        if len(peak) > n:
            label = {"vsa": "peak |tau_k| (N m/rad)", "antagonistic": "peak |tau_k| (N m)"}[result.family]
            lines.append(row(label, peak[n:], None))
    if "observer_error_final" in m:
        lines.append(row("observer |tau_ext_hat - tau_ext| end", np.abs(result.tau_ext_hat[-1] - result.tau_ext[-1]),
                         m["observer_error_final"]))
    lines.append(f"  controller calls {result.calls}, wall time {result.wall_time:.2f} s "
                 f"(controller {result.controller_time:.2f} s, plant {result.plant_time:.2f} s)")
    if result.diverged:
        lines.append(f"  DIVERGED: {result.diverged}")
    return "\n".join(lines)


def write_csv(result: Result, path: Path) -> Path:
    n = result.n
    cols = {"t": result.t}
    for j in range(n):
        cols[f"q{j + 1}"] = result.q[:, j]
        cols[f"q_d{j + 1}"] = result.q_d[:, j]
    if result.stiffness is not None:
        s = result.stiffness_name
        for j in range(n):
            cols[f"{s}{j + 1}"] = result.stiffness[:, j]
            cols[f"{s}_d{j + 1}"] = result.stiffness_d[:, j]
    rows = len(result.t)
    for j, name in enumerate(result.x_names):
        cols.setdefault(name, result.x[:, j])
    for j, name in enumerate(result.input_names):
        cols[name] = _pad(result.plant_input[:, j], rows)
    if result.tau_ext_hat is not None:
        for j in range(n):
            cols[f"tau_ext{j + 1}"] = _pad(result.tau_ext[:, j], rows)
            cols[f"tau_ext_hat{j + 1}"] = _pad(result.tau_ext_hat[:, j], rows)
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.12g")
    return path


def _pad(values: np.ndarray, rows: int) -> np.ndarray:
    """Per-interval values (N) on the sample grid (N + 1): the last one is repeated."""
    if len(values) >= rows:
        return values[:rows]
    if len(values) == 0:
        return np.full(rows, np.nan)
    return np.concatenate([values, np.full(rows - len(values), values[-1])])


def _log_floor(values: np.ndarray) -> float:
    """Lower limit of a log axis: exact zeros (a run that starts on the reference) would squash it."""
    positive = values[values > 0]
    return max(1e-12, 0.1 * float(np.percentile(positive, 1))) if positive.size else 1e-12


def write_plots(result: Result, directory: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = result.n
    name = result.model
    t = result.t
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    out = []
    transient = result.experiment.transient

    def save(fig, suffix):
        fig.tight_layout()
        path = directory / f"{name}_{suffix}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        out.append(path)

    def lines(ax, time, actual, reference, label, unit, ref_label="reference"):
        for j in range(n):
            c = colors[j % len(colors)]
            ax.plot(time, actual[:, j], color=c, lw=1.4, label=f"{label}{j + 1}")
            if reference is not None:
                ax.plot(time, reference[:, j], color="k", lw=0.9, ls="--",
                        label=f"{label}{j + 1} {ref_label}" if j == 0 else None)
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=min(n + 1, 4), loc="best")

    fig, ax = plt.subplots(figsize=(8, 4))
    lines(ax, t, result.q, result.q_d, "q", "link position (rad)")
    ax.set_xlabel("t (s)")
    ax.set_title(f"{name}: link positions q (solid) and references q_d (dashed)")
    save(fig, "positions")

    if result.stiffness is not None:
        s = result.stiffness_name
        fig, ax = plt.subplots(figsize=(8, 4))
        lines(ax, t, result.stiffness, result.stiffness_d, s, "joint stiffness (N m/rad)")
        ax.set_xlabel("t (s)")
        ax.set_title(f"{name}: joint stiffness {s} (solid) and references {s}_d (dashed)")
        save(fig, "stiffness")

    rows = 2 if result.stiffness_error is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), sharex=True, squeeze=False)
    err = np.abs(result.q - result.q_d)
    floor = _log_floor(err)
    err = np.maximum(err, floor)
    for j in range(n):
        axes[0, 0].semilogy(t, err[:, j], color=colors[j % len(colors)], lw=1, label=f"|q{j + 1} - q_d{j + 1}|")
    axes[0, 0].set_ylabel("position error (rad)")
    if rows == 2:
        s = result.stiffness_name
        serr = np.maximum(result.stiffness_error, _log_floor(result.stiffness_error))
        ts = t[:len(serr)]
        for j in range(n):
            axes[1, 0].semilogy(ts, serr[:, j], color=colors[j % len(colors)], lw=1, label=f"|{s}{j + 1} - {s}_d| / {s}_d")
        axes[1, 0].set_ylabel("relative stiffness error")
    for ax in axes[:, 0]:
        ax.axvline(transient, color="gray", ls=":", lw=1)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=min(n, 4), loc="best")
    axes[0, 0].set_title(f"{name}: tracking errors (dotted line: end of the transient, {transient:g} s)")
    axes[-1, 0].set_xlabel("t (s)")
    save(fig, "errors")

    if len(result.plant_input):
        tu = t[:len(result.plant_input)]
        nu = result.plant_input.shape[1]
        rows = 2 if nu > n else 1
        fig, axes = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), sharex=True, squeeze=False)
        ff = result.feedforward
        lines(axes[0, 0], tu, result.plant_input[:, :n], ff.get("tau_d"), "tau", "motor torque tau (N m)",
              "feedforward")
        if rows == 2:
            ref, ref_label, label = ff.get("tau_k_d"), "feedforward", "tau_k (N m)"
            if result.extension is not None:  # vsa direct: tau_k is the commanded stiffness
                ref, ref_label, label = result.stiffness_d[:len(tu)], "k_d", "tau_k = k commanded (N m/rad)"
            elif result.family == "vsa":
                label = "stiffness input tau_k"
            lines(axes[1, 0], tu, result.plant_input[:, n:], ref, "tau_k", label, ref_label)
        axes[0, 0].set_title(f"{name}: motor torques (held over each sample interval)")
        axes[-1, 0].set_xlabel("t (s)")
        save(fig, "torques")

    panels = []
    blocks = {}
    for j, xn in enumerate(result.x_names):
        blocks.setdefault(xn.rstrip("0123456789"), []).append(j)
    ff = result.feedforward
    if result.family in ("elastic", "vsa"):
        panels.append(("theta", result.x[:, blocks["theta"]], ff.get("theta_d"), "motor position theta (rad)"))
    if result.family == "antagonistic":
        panels.append(("p", result.x[:, blocks["p"]], ff.get("p_d"), "p = (theta_a - theta_b)/2 (rad)"))
        panels.append(("s", result.x[:, blocks["s"]], ff.get("s_d"), "s = theta_a + theta_b (rad)"))
    if result.extension is not None:
        panels.append(("dk", result.extension[:, n:], None, "extension state dk (N m/rad/s)"))
    if result.tau_ext_hat is not None:
        panels.append(("tau_ext_hat", result.tau_ext_hat, result.tau_ext, "observer estimate (N m)"))
    if panels:
        fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.8 * len(panels)), sharex=True, squeeze=False)
        for ax, (label, actual, ref, unit) in zip(axes[:, 0], panels):
            size = len(actual) if ref is None else min(len(actual), len(ref))
            lines(ax, t[:size], actual[:size], None if ref is None else ref[:size], label, unit,
                  "true load" if label == "tau_ext_hat" else "feedforward")
        kinds = [k for k, present in (("motor", True), ("extension", result.extension is not None),
                                      ("observer", result.tau_ext_hat is not None)) if present]
        axes[0, 0].set_title(f"{name}: {', '.join(kinds)} states (dashed: feedforward" +
                             (", true load" if result.tau_ext_hat is not None else "") + ")")
        axes[-1, 0].set_xlabel("t (s)")
        save(fig, "states")
    return out


def write_outputs(result: Result, directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    files = write_plots(result, directory)
    files.append(write_csv(result, directory / f"{result.model}.csv"))
    (directory / f"{result.model}_summary.txt").write_text(summary(result) + "\n")
    files.append(directory / f"{result.model}_summary.txt")
    return files


def temporary_workdir() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="vsagen-simulate-")


def simulate_command(args) -> int:
    """`vsagen simulate`: exit 0 when the run stays finite and meets the experiment's `expect` bounds."""
    import sys
    from . import experiment as experiments
    from .families import build_model
    from .spec import load_spec
    spec = load_spec(Path(args.model))
    model = build_model(spec)
    if not (model.has("controller") or model.has("computed_torque")):
        raise UserError(f"{spec.name}: no controller to simulate")
    ranges = dict(spec.ranges)
    base = spec.experiment or experiments.default(spec.family, spec.n, ranges)
    runtime = tuple(s.name for s, _ in spec.runtime_parameters)
    experiment = experiments.from_arguments(args, base, spec.family, spec.n, runtime, ranges)
    precision = args.precision or spec.precision
    output = Path(args.output) if args.output else Path("simulation") / spec.name
    generated = Path(args.generated) if args.generated else Path("generated") / spec.name
    note = committed_note(model, precision, generated)
    if note:
        print(note, file=sys.stderr)
    if spec.experiment is None and not args.experiment:
        print(f"{spec.name}: the model declares no experiment; running the default (a 0.3 rad move and back"
              + (", a sinusoidal stiffness" if spec.family in experiments.STIFFNESS_KEY else "") + ")")
    interactive = sys.stderr.isatty()

    def progress(fraction: float) -> None:
        text = f"  simulating {spec.name}: {fraction * experiment.duration:7.3f} / {experiment.duration:g} s ({fraction:4.0%})"
        print("\r" + text if interactive else text, end="" if interactive else "\n", file=sys.stderr, flush=True)

    with temporary_workdir() as work:
        started = time.perf_counter()
        library = compile_library(model, precision, Path(work))
        compile_time = time.perf_counter() - started
        steps = experiment.duration * experiment.rate
        long_run = steps >= (2000 if interactive else 20000)
        result = run(model, experiment, library, progress=None if args.quiet or not long_run else progress,
                     progress_every=0.05 if interactive else 0.25)
    if interactive and long_run and not args.quiet:
        print(file=sys.stderr)
    output.mkdir(parents=True, exist_ok=True)
    files = [write_csv(result, output / f"{spec.name}.csv")]
    if not args.no_plots:
        files = write_plots(result, output) + files
    text = summary(result)
    (output / f"{spec.name}_summary.txt").write_text(text + "\n")
    print(text)
    print(f"  compiled the {precision} controller in {compile_time:.1f} s; wrote "
          + ", ".join(str(f) for f in files))
    failures = result.failures()
    for failure in failures:
        print(f"  FAILED: {failure}")
    return 1 if failures else 0
