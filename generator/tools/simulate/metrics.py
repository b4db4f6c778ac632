"""The result of a run and its figures: tracking errors after the transient, peaks, the summary table."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...laws.adaptive import ESTIMATE
from ...spec.experiment import STIFFNESS_KEY, Experiment
from .plant import PLANT_TOLERANCE

# The verdict's bounds where the experiment declares no `expect` (README "Verdicts"): max |q − q_d|
# after the transient in rad (m for prismatic joints and task-space outputs), max |k − k_d| / k_d.
DEFAULT_BOUNDS = (("position", 1e-2), ("stiffness", 5e-2))
LAWS = {"sampled": "sampled-data controller (T/2 prediction)", "continuous": "continuous-time controller",
        "computed_torque": "computed-torque controller", "adaptive_step": "Slotine-Li adaptive controller"}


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
    output_names: tuple[str, ...] = ()  # declared outputs: one label per component of y (q, q_d hold y, y_d)
    law: str = "continuous"  # the controller in the loop: sampled (the T/2 prediction), continuous, computed_torque
    plant: str = f"plant by CVODES (tol {PLANT_TOLERANCE:g})"  # what integrated the plant, for the summary
    units: tuple[tuple[str, str], ...] = (("q", "rad"), ("tau", "N m"), ("k", "N m/rad"))  # `run_units`
    estimation_error: dict | None = None  # with sensors: per state block max |x_hat - x| after the transient

    @property
    def tracked(self) -> tuple[str, str]:
        """(symbol, unit) of the tracked output: q (rad, m for prismatic joints), or the declared y."""
        return ("y", "m or rad") if self.output_names else ("q", self.unit("q"))

    def unit(self, quantity: str) -> str:
        """The unit of a per-joint quantity of this run: q, tau or k (see `run_units`)."""
        return dict(self.units)[quantity]

    def labels(self) -> tuple[str, ...]:
        return self.output_names or tuple(f"joint {j + 1}" for j in range(self.n))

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
        if len(self.q):  # at the end of the run: the steady state of a held reference
            out["position_final"] = float(np.max(np.abs(self.q[-1] - self.q_d[-1])))
            if self.stiffness_error is not None and len(self.stiffness_error):
                out["stiffness_final"] = float(np.max(self.stiffness_error[-1]))
        if self.tau_ext_hat is not None and self.experiment.load is not None and len(self.tau_ext_hat):
            out["observer_error_final"] = float(np.max(np.abs(self.tau_ext_hat[-1] - self.tau_ext[-1])))
        return out

    def bounds(self) -> dict:
        """The bounds the verdict uses (after the transient): the experiment's `expect` as declared, else
        `DEFAULT_BOUNDS` (the stiffness bound where the run tracks a stiffness), with their source."""
        if self.experiment.expect:
            return dict(self.experiment.expect) | {"source": "expect"}
        defaults = {name: value for name, value in DEFAULT_BOUNDS
                    if name == "position" or self.stiffness_error is not None}
        return defaults | {"source": "default"}

    def failures(self) -> list[str]:
        """What makes `vsagen simulate` exit 1: divergence, or a bound of `bounds()` exceeded."""
        m = self.metrics()
        out = [f"diverged: {self.diverged}"] if self.diverged else []
        bounds = self.bounds()
        for name, bound in bounds.items():
            if name == "source":
                continue
            value = m.get(f"{name}_max", math.nan)
            if not value <= bound and not (self.diverged and math.isnan(value)):  # (no samples to judge)
                what = "the expected bound" if bounds["source"] == "expect" else "the default bound"
                out.append(f"max {name} error {value:.3g} exceeds {what} {bound:.3g}")
        return out

    def peaks(self) -> np.ndarray:
        """Per joint (output component) the largest |q − q_d| over the whole run, the transient included."""
        return np.max(np.abs(self.q - self.q_d), axis=0) if len(self.q) else np.zeros(0)

    def input_ratios(self, limits) -> dict[str, float]:
        """max |u_i| / ū_i over the run for each input entry with a declared limit (`spec.limits`),
        keyed by the plant input's name (a mixed arm's τ_r is the link torque τ of its rigid joint)."""
        out = {}
        for limit in limits:
            stem = "tau" if limit.name == "tau_r" else limit.name
            for joint, bound in zip(limit.joints, limit.bound):
                name = f"{stem}{joint + 1}"
                if name in self.input_names and len(self.plant_input):
                    out[name] = float(np.max(np.abs(self.plant_input[:, self.input_names.index(name)])) / bound)
        return out


def verdict(result: Result, passed: bool | None = None, scope: str = "") -> str:
    """One line: passed or FAILED (`passed`, default the result's own), against which bounds (the
    experiment's expect, or the defaults); `scope` says what was judged (a sweep: every rate)."""
    bounds = result.bounds()
    symbol, unit = result.tracked
    parts = [f"{'position' if symbol == 'q' else 'output'} {bounds['position']:g} {unit}"] if "position" in bounds else []
    if "stiffness" in bounds:
        parts.append(f"stiffness {bounds['stiffness']:g} (relative)")
    source = "the experiment's expect" if bounds["source"] == "expect" else "the default bounds"
    passed = not result.failures() if passed is None else passed
    return (f"  {'passed' if passed else 'FAILED'}{f' ({scope})' if scope else ''}: {source}, after the transient: "
            + ", ".join(parts))


def summary(result: Result) -> str:
    m = result.metrics()
    e = result.experiment
    n = result.n
    lines = [f"{result.model}: {e.duration:g} s at {e.rate:g} Hz, {result.precision} {LAWS.get(result.law, result.law)} in the loop, "
             f"{result.plant}"]
    extras = []
    if e.mass_scale != 1.0:
        extras.append(f"plant masses x {e.mass_scale:g}")
    if e.plant_parameters:
        extras.append("plant " + ", ".join(f"{k} = {v:g}" for k, v in e.plant_parameters))
    if e.controller_parameters:
        extras.append("controller " + ", ".join(f"{k} = {v:g}" for k, v in e.controller_parameters))
    if e.initial_error:
        extras.append("initial error " + ", ".join(f"{k} {list(v)}" for k, v in e.initial_error))
    if e.initial_state:
        extras.append("initial state offset " + ", ".join(f"{k} {list(v)}" for k, v in e.initial_state))
    if e.noise:
        extras.append(f"noise seed {e.seed}: " + ", ".join(f"{k} {max(v):g}" for k, v in e.noise))
    if e.load:
        extras.append(f"load {list(e.load.torque)} {result.unit('tau')} from {e.load.start:g} s"
                      + (", compensated with the observer's estimate" if e.compensate_load else ""))
    if extras:
        lines.append("  " + "; ".join(extras))
    width = max([11] + [len(label) + 1 for label in result.labels()])
    head = f"  {'after ' + format(e.transient, 'g') + ' s transient':<34}" + "".join(
        f"{label:>{width}}" for label in result.labels()) + f"{'all':>{width}}"
    lines.append(head)
    symbol, unit = result.tracked

    def row(label, per_joint, total):
        return f"  {label:<34}" + "".join(f"{v:>{width}.3e}" for v in per_joint) + (
            f"{total:>{width}.3e}" if total is not None else "")
    err = np.abs(result.q - result.q_d)[result.after_transient()[:len(result.q)]]
    if err.size:
        lines.append(row(f"max |{symbol} - {symbol}_d| ({unit})", err.max(axis=0), m["position_max"]))
        lines.append(row(f"rms |{symbol} - {symbol}_d| ({unit})", np.sqrt((err ** 2).mean(axis=0)), m["position_rms"]))
    if len(result.q):
        peaks = result.peaks()
        lines.append(row(f"peak |{symbol} - {symbol}_d|, whole run", peaks, float(np.max(peaks))))
    if result.stiffness_error is not None and "stiffness_max_per_joint" in m and m["stiffness_max_per_joint"]:
        s = result.stiffness_name
        mask = result.after_transient()[:len(result.stiffness_error)]
        serr = result.stiffness_error[mask]
        lines.append(row(f"max |{s} - {s}_d| / {s}_d", serr.max(axis=0), m["stiffness_max"]))
        lines.append(row(f"rms |{s} - {s}_d| / {s}_d", np.sqrt((serr ** 2).mean(axis=0)), m["stiffness_rms"]))
    if len(result.plant_input):
        peak = np.abs(result.plant_input).max(axis=0)
        lines.append(row(f"peak |tau| ({result.unit('tau')})", peak[:n], None))
        if len(peak) > n:
            label = {"vsa": f"peak |tau_k| ({result.unit('k')})", "mixed": f"peak |tau_k| ({result.unit('k')})",
                     "antagonistic": "peak |tau_k| (N m)"}[result.family]
            lines.append(row(label, peak[n:], None))
    if "observer_error_final" in m:
        lines.append(row("observer |tau_ext_hat - tau_ext| end", np.abs(result.tau_ext_hat[-1] - result.tau_ext[-1]),
                         m["observer_error_final"]))
    estimates = {key.partition(":")[2]: np.asarray(v) for key, v in result.feedforward.items()
                 if key.startswith(ESTIMATE + ":") and len(v)}
    if estimates:
        lines.append("  parameter estimate at the end: " + ", ".join(
            f"{name} = {v[-1]:.6g} (from {v[0]:.6g}, max {np.max(np.abs(v)):.4g})" for name, v in estimates.items()))
    if result.estimation_error is not None:
        lines.append("  estimator: max |x_hat - x| after the transient " + ", ".join(
            f"{name} {value:.3e}" for name, value in result.estimation_error.items()))
    lines.append(f"  controller calls {result.calls}, wall time {result.wall_time:.2f} s "
                 f"(controller {result.controller_time:.2f} s, plant {result.plant_time:.2f} s)")
    if result.diverged:
        lines.append(f"  DIVERGED: {result.diverged}")
    return "\n".join(lines)


def load_summary(compensated: Result, plain: Result) -> str:
    """The errors at the end of the run with the load compensated and without (the same experiment)."""
    a, b = compensated.metrics(), plain.metrics()
    ratio = b["position_final"] / max(a["position_final"], 1e-300)
    lines = [f"  load compensation, at the end ({compensated.t[-1]:g} s): max |q - q_d| {a['position_final']:.3e} "
             f"with, {b['position_final']:.3e} without (ratio {ratio:.3g})"]
    if "stiffness_final" in a and "stiffness_final" in b:
        s = compensated.stiffness_name
        lines.append(f"  max |{s} - {s}_d| / {s}_d {a['stiffness_final']:.3e} with, {b['stiffness_final']:.3e} without")
    if b["diverged"]:
        lines.append(f"  without compensation: DIVERGED: {b['diverged']}")
    return "\n".join(lines)


def run_units(spec) -> tuple[tuple[str, str], ...]:
    """Units of the per-joint quantities of a run: q in rad (m), τ in N m (N), the stiffness k and the
    vsa command τ_k = k in N m/rad (N/m) for revolute (prismatic) joints, over the joints they have."""
    stiffness = spec.joints("vsa") if spec.transmissions else None
    return (("q", spec.unit("rad", "m")), ("tau", spec.unit("N m", "N")),
            ("k", spec.unit("N m/rad", "N/m", stiffness)))
