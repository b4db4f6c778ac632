"""`vsagen retime`: a reference against the actuator limits, and its time scaling into them.

The feedforward (the family's `feedforward`; the rigid family's `inverse_dynamics`) along the
reference jets gives the inputs u_d(t) that make the plant follow the reference exactly. A limit
|u_i| ≤ ū_i (`limits`, spec/limits.py) is violated where |u_d,i(t)| > ū_i; each violated entry is
reported with its joint, the time and value of the worst excess, by how much, and for how long.

Time scaling (Hollerbach, "Dynamic scaling of manipulator trajectories", 1984): y_c(t) = y(t/c)
traverses the same path c times slower, with the jets exactly y_c^(j)(t) = y^(j)(t/c) / c^j (an
experiment's reference is evaluated at t/c on the control-rate grid; a CSV reference keeps its
samples at the times c t). Slowing down shrinks every velocity and acceleration term and keeps
the static torques (gravity, the springs' deflection at rest), so the peak ratio
r(c) = max_{i,t} |u_d,i| / ū_i falls towards its static value as c grows. The smallest c with
r(c) ≤ 1 − margin is bracketed by doubling c up to MAX_SCALE and found by bisection to
SCALE_TOLERANCE (relative); a reference whose static torques exceed a limit cannot be retimed
(MAX_SCALE does not suffice), and is refused with the entry that does. The result is checked once more by the
feedforward along the retimed jets, which are written as CSV (`t`, then `<jet><joint>` columns:
q_d1, dq_d1, …), the format `--jets` reads back.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..emit.writer import claim, write_recorded
from ..errors import UserError
from ..families.model import BuiltModel
from ..spec.experiment import STIFFNESS_KEY, Experiment
from ..spec.limits import Limit
from ..spec.schema import ModelSpec
from .feedforward import feedforward_along, reference_jets
from .table import beyond_ranges, read_table, stacked, table_text

MAX_SCALE = 64.0
SCALE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Sampled:
    """A reference as samples: times t (N,) and every jet input of the feedforward, (N, size); from a
    CSV, what of it leaves the model's declared ranges (`table.beyond_ranges`)."""

    t: np.ndarray
    jets: dict[str, np.ndarray]
    beyond: tuple[str, ...] = ()

    def scaled(self, c: float, orders: dict[str, int]) -> Sampled:
        """y(t/c) at the times c t: jet j divided by c^j."""
        return Sampled(self.t * c, {name: value / c ** orders[name] for name, value in self.jets.items()})


@dataclass(frozen=True)
class Violation:
    limit: str
    index: int  # entry of the limited input
    joint: str
    time: float
    value: float
    bound: float
    duration: float  # total time above the bound
    unit: str  # of value and bound: N m, or N for a prismatic joint

    def describe(self) -> str:
        value = abs(self.value)
        return (f"{self.limit}[{self.index}] (joint {self.joint}): |{self.limit}_d| = {value:.4g} {self.unit} at t = "
                f"{self.time:.4g} s, limit {self.bound:.4g} {self.unit}: {value - self.bound:.4g} {self.unit} over "
                f"({100 * value / self.bound:.1f} % of the limit), above it for {self.duration:.4g} s")


def limit_unit(spec: ModelSpec, limit: Limit, joints: tuple[int, ...] | None = None) -> str:
    """The unit of a limited input over `joints` (default all of its joints): a motor torque in N m, a
    force in N where the joint is prismatic (τ, τ_r, and the antagonistic τ_k = τ_α + τ_β, whose motors
    move with the joint); the second-order vsa's τ_k drives the stiffness motor, in N m whatever the joint."""
    if limit.name == "tau_k" and spec.family == "vsa":
        return "N m"
    return spec.unit("N m", "N", limit.joints if joints is None else joints)


def limit_text(spec: ModelSpec, limit: Limit) -> str:
    """|tau| <= [20, 10] N m (the unit in parentheses where revolute and prismatic joints mix)."""
    unit = limit_unit(spec, limit)
    return f"|{limit.name}| <= [{', '.join(f'{b:g}' for b in limit.bound)}] {f'({unit})' if ';' in unit else unit}"


def jet_orders(model: BuiltModel) -> dict[str, int]:
    """Every reference-jet input of the feedforward: its derivative order."""
    return {name: order for name, (_, order) in reference_jets(model).items()}


def experiment_reference(model: BuiltModel, experiment: Experiment, scale: float = 1.0) -> Sampled:
    """The experiment's references on its rate grid over scale × its duration, slowed by `scale`."""
    steps = int(round(experiment.duration * scale * experiment.rate))
    t = np.arange(steps + 1) / experiment.rate
    references = dict(experiment.references) | {"q": experiment.q}
    key = STIFFNESS_KEY.get(model.spec.family)
    if key and experiment.stiffness is not None:
        references[key] = experiment.stiffness
    positions = reference_jets(model)
    jets = {}
    for block in dict.fromkeys(owner for owner, _ in positions.values()):
        values = references[block].jet(t / scale, max(order for owner, order in positions.values() if owner == block))
        jets |= {name: values[order] / scale ** order for name, (owner, order) in positions.items() if owner == block}
    return Sampled(t, jets)


def read_jets(model: BuiltModel, path: Path) -> Sampled:
    """A CSV of jets: a header `t,q_d1,dq_d1,…` (every jet input of the feedforward, per entry)."""
    columns = read_table(path)
    sizes = {b.name: b.size for b in dict(model.layout).get("y", ())}
    jets = {name: stacked(path, columns, [f"{name}{i + 1}" for i in range(sizes.get(block, model.spec.n))],
                          f"the model's reference jets: {', '.join(jet_orders(model))}")
            for name, (block, _) in reference_jets(model).items()}
    return Sampled(columns["t"], jets, tuple(beyond_ranges(columns, dict(model.spec.ranges))))


def write_jets(reference: Sampled, path: Path) -> Path:
    columns = {"t": reference.t}
    for name, values in reference.jets.items():
        columns |= {f"{name}{i + 1}": values[:, i] for i in range(values.shape[1])}
    write_recorded(table_text(columns, "%.17g"), path)
    return path


def violations(model: BuiltModel, limits: tuple[Limit, ...], reference: Sampled, outputs: dict) -> list[Violation]:
    """The worst excess of every limited entry above its bound."""
    found = []
    dt = np.diff(reference.t, append=reference.t[-1])
    for limit in limits:
        values = outputs[limit.feedforward_output]
        for i, (bound, joint) in enumerate(zip(limit.bound, limit.joints)):
            above = np.abs(values[:, i]) > bound
            if np.any(above):
                k = int(np.argmax(np.abs(values[:, i])))
                found.append(Violation(limit.name, i, model.spec.joint_names[joint], float(reference.t[k]),
                                       float(values[k, i]), bound, float(np.sum(dt[above])),
                                       limit_unit(model.spec, limit, (joint,))))
    return found


def peak_ratio(limits: tuple[Limit, ...], outputs: dict) -> tuple[float, str]:
    """max |u_d,i| / ū_i over the limited entries, and which entry it is."""
    best, where = 0.0, ""
    for limit in limits:
        ratios = np.max(np.abs(outputs[limit.feedforward_output]), axis=0) / np.array(limit.bound)
        i = int(np.argmax(ratios))
        if ratios[i] > best:
            best, where = float(ratios[i]), f"{limit.name}[{i}]"
    return best, where


@dataclass(frozen=True)
class Retimed:
    scale: float
    reference: Sampled
    outputs: dict
    ratio: float
    where: str


def retime(model: BuiltModel, reference: Sampled, margin: float = 0.0,
           experiment: Experiment | None = None, outputs: dict | None = None) -> Retimed:
    """The smallest time scale c ≥ 1 (to SCALE_TOLERANCE) whose feedforward keeps r(c) ≤ 1 − margin
    (`outputs`: the feedforward along `reference` when the caller has it already)."""
    limits, orders = model.spec.limits, jet_orders(model)
    target = 1.0 - margin

    def at(c: float):
        ref = experiment_reference(model, experiment, c) if experiment is not None else reference.scaled(c, orders)
        outputs = feedforward_along(model, ref.t, ref.jets, guess(model, experiment))
        return (ref, outputs) + peak_ratio(limits, outputs)
    first = at(1.0) if outputs is None else (reference, outputs) + peak_ratio(limits, outputs)
    if first[2] <= target:
        return Retimed(1.0, *first)
    low, high = 1.0, 1.0
    while True:  # doubling until the scale suffices, then bisection
        high = min(2 * high, MAX_SCALE)
        best = at(high)
        if best[2] <= target:
            break
        if high >= MAX_SCALE:
            raise UserError(f"{model.spec.name}: even {MAX_SCALE:g} times slower the feedforward needs {best[2]:.3g} "
                            f"of the limit of {best[3]} (at most {target:.3g}): its static part (gravity, the springs "
                            "at rest) exceeds it; no time scaling helps",
                            hint="Raise the limit, or move the reference where the static torques are smaller.")
        low = high
    while (high - low) > SCALE_TOLERANCE * high:
        middle = 0.5 * (low + high)
        trial = at(middle)
        if trial[2] <= target:
            high, best = middle, trial
        else:
            low = middle
    return Retimed(high, *best)


def guess(model: BuiltModel, experiment: Experiment | None):
    """The inverse kinematics' first guess of a declared-output feedforward (the experiment's, else 0)."""
    if experiment is not None and experiment.guess is not None:
        return np.array(experiment.guess)
    return np.zeros(model.spec.n)



def describe_limits(model: BuiltModel) -> str:
    return "; ".join(limit_text(model.spec, limit) for limit in model.spec.limits)


def retime_command(model: BuiltModel, jets: Path | None, output: Path, margin: float, check_only: bool,
                   force: bool = False) -> int:
    """Report the reference against the limits; unless `check_only`, retime it and write the jets.
    0: within the limits (or retimed into them), 1: `check_only` and a limit is violated."""
    spec = model.spec
    if not spec.limits:
        raise UserError(f"{spec.name}: the model declares no 'limits' (e.g. limits: {{tau: [20, 10]}})")
    if not 0 <= margin < 1:
        raise UserError(f"--margin must be in [0, 1), found {margin:g}")
    if jets is None and spec.experiment is None:
        raise UserError(f"{spec.name}: no experiment to take the reference from; give one with --jets FILE")
    experiment = spec.experiment if jets is None else None
    reference = experiment_reference(model, experiment) if jets is None else read_jets(model, jets)
    source = f"the experiment's reference ({experiment.duration:g} s at {experiment.rate:g} Hz)" if jets is None \
        else f"{jets} ({len(reference.t)} samples, {reference.t[-1] - reference.t[0]:g} s)"
    print(f"{spec.name}: {source} against the limits {describe_limits(model)}")
    for note in reference.beyond:
        print(f"vsagen: warning: {jets}: {note}; the C was checked inside the ranges only", file=sys.stderr)
    outputs = feedforward_along(model, reference.t, reference.jets, guess(model, experiment))
    found = violations(model, spec.limits, reference, outputs)
    ratio, where = peak_ratio(spec.limits, outputs)
    for violation in found:
        print(f"  violated: {violation.describe()}")
    if not found:
        print(f"  within the limits: peak {100 * ratio:.1f} % of the limit of {where}")
    if check_only or (not found and margin == 0):
        return 1 if found and check_only else 0
    result = retime(model, reference, margin, experiment, outputs)
    duration = reference.t[-1] - reference.t[0]
    print(f"  retimed: time scaled by c = {result.scale:.4g} ({duration:g} s -> {duration * result.scale:.4g} s, "
          f"uniformly); the feedforward along the retimed jets peaks at {100 * result.ratio:.1f} % of the limit of "
          f"{result.where}")
    claim(output, [f"{spec.name}_retimed.csv"], force)
    print(f"  wrote {write_jets(result.reference, output / f'{spec.name}_retimed.csv')}")
    return 0
