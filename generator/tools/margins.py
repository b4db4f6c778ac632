"""Stability margins of a law (DESIGN 9.5): how far each uncertain quantity of the plant may be off
before the linearized sampled closed loop at the experiment's equilibria loses stability.

The loop is the discrete map z_{k+1} = F(z_k; y_d, p_plant) of `tools.sampled_map` (the law the
firmware runs, zero-order hold, the plant's RK4 over one period T) with the plant of
`spec.perturbation` (every uncertain quantity an entry of p_plant) and the controller at its
nominal parameters. The equilibria: the references without their sines (the rest configurations
they oscillate about) at t = 0 and at the end of their last move (one when these coincide), each
held constant (`tools.rest_states`). Under a perturbed plant the loop's fixed point moves (gravity
is no longer cancelled exactly): it is found by Newton's method on F(z) − z = 0 with the exact
Jacobian J = ∂F/∂z, from the fixed point of the nearest plant already solved, and the loop is
stable there when the spectral radius ρ(J) < 1 (unstable: no fixed point found, one with q outside
the model's `ranges.q`, Newton's iterates wandering off beyond it, or a non-finite map). The fixed
point may move far: on the Panda a 2 % mass error moves the wrist by 0.9 rad at rest (its
closed-loop joint stiffness is small where M and B are).

Margin of a quantity Q: every entry of Q scaled by one factor 1 + δ (mass: each link's mass and
inertia; stiffness, motor_inertia, damping, friction: per joint; com: each link's centre-of-mass
vector c_i → (1 + δ) c_i), and a runtime parameter p alone by p → (1 + δ) p (`params.NAME`, reported
as values of p). δ₊ = the largest δ ∈ [0, UP] with the loop stable at every equilibrium for every
scaling in [0, δ], found by a scan in SCAN steps and bisection of the first failing step to 2 % of
δ (at least 1e-4); δ₋ likewise downwards (δ ≤ DOWN). The margin is the interval of factors
[1 − δ₋, 1 + δ₊] (a bound equal to its cap, 0.1 or 2, means "at least"; a runtime parameter: the
checked range [0.5, 1.5] of its nominal value). An instability window narrower than a scan step
(UP / SCAN) inside the range can be missed. The margin says how much error the law tolerates: it is
computed for every quantity the model has (`uncertainty.applicable`), whatever the widths declared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import Location, UserError
from ..families import build_model
from ..families.model import BuiltModel
from ..laws.sampled import CONTINUOUS
from ..spec.experiment import Experiment
from ..spec.perturbation import PlantSpec, uncertain_plant_spec
from ..spec.robot import Tree
from ..spec.scope import CHECKED_SCALE
from ..spec.uncertainty import Uncertainty, applicable
from .rest_states import model_experiment, rest_states
from .sampled_map import LAWS, SampledMap, law_name, model_laws

UP, DOWN = 1.0, 0.9  # caps of δ₊ and δ₋ for factors: [0.1, 2]
SCAN = 8
TOLERANCE, RELATIVE_TOLERANCE = 1e-4, 0.02  # the bisection stops at max(TOLERANCE, RELATIVE_TOLERANCE δ)
NEWTON_ITERATIONS, NEWTON_TOLERANCE = 20, 1e-11
NEWTON_REACH = 1.0  # an iterate whose q is farther than this many range widths from the range's middle: stop


@dataclass(frozen=True)
class Equilibrium:
    """A rest configuration: when the reference is there, the order-0 jets y_d, the nominal fixed point z."""

    time: float
    y_d: np.ndarray
    z: np.ndarray
    radius: float  # ρ(∂F/∂z) there, the nominal plant


@dataclass(frozen=True)
class Quantity:
    """One uncertain quantity as a direction d in p_plant: the plant p_nominal + δ d is the quantity
    scaled by 1 + δ; its caps (δ₋, δ₊) and `unit` (1: factors; a runtime parameter: its nominal value)."""

    name: str
    direction: np.ndarray
    caps: tuple[float, float]
    unit: float = 1.0


@dataclass(frozen=True)
class Margins:
    """Per quantity the interval [lo, hi] of factors (params: values) keeping the loop stable."""

    model: str
    law: str  # the law's label: feedback_linearization or computed_torque
    period: float
    equilibria: tuple[Equilibrium, ...]
    intervals: tuple[tuple[str, tuple[float, float]], ...]  # empty when the nominal loop is unstable

    @property
    def stable(self) -> bool:
        return all(e.radius < 1 for e in self.equilibria)

    def as_dict(self) -> dict:
        """{law: {quantity: [lo, hi]}}, as `vsagen robustness --json` gives it (rounded to 1e-5: the bisection
        is to 1e-4 at the finest)."""
        return {self.law: {name: [round(lo, 5), round(hi, 5)] for name, (lo, hi) in self.intervals}}

    def lines(self) -> list[str]:
        radii = ", ".join(f"{e.radius:.4f} at t = {e.time:g} s" for e in self.equilibria)
        head = (f"margins of {self.law} (the linearized sampled loop, T = {self.period * 1e3:g} ms, at the "
                f"experiment's rest configurations; nominal spectral radius {radii}):")
        if not self.stable:
            return [head, "  the nominal loop is unstable: no margins"]
        return [head] + [f"  {name}: [{lo:.4g}, {hi:.4g}]" for name, (lo, hi) in self.intervals] + [
            "  (the factor range of each quantity, all its entries scaled together, that keeps every eigenvalue "
            "inside the unit circle; com: the centre-of-mass vectors; params: values; 0.1 and 2 are the caps)"]


def refusal(model: BuiltModel, experiment: Experiment) -> str | None:
    """Why the margins of `model` cannot be computed (None: they can)."""
    spec = model.spec
    if not any(model.has(name) for name in LAWS):
        return "the model has no control law"
    if spec.compensate_load:
        return "the load-compensating law's momentum observer is not part of the linearized loop yet"
    if spec.outputs and not experiment.references:
        return "a model with declared outputs needs an experiment whose references give its equilibria"
    if not applicable(spec) and not spec.runtime_parameters:
        return "the model has no uncertain quantity (no links, springs, motors or runtime parameters)"
    return None


def _com_nominal(spec) -> np.ndarray:
    """(links, 3): each link's centre of mass at the nominal runtime parameters."""
    if not isinstance(spec.robot, Tree):
        return np.zeros((0, 3))
    values = dict(spec.runtime_parameters)
    return np.array([[float(c.subs(values)) if hasattr(c, "subs") else float(c) for c in link.com]
                     for link in spec.robot.links])


def quantities(plant: PlantSpec) -> tuple[Quantity, ...]:
    """The quantities of p_plant: those of the uncertainty section, then each runtime parameter (not zero)."""
    com = _com_nominal(plant.spec)
    out = []
    for key in dict.fromkeys(p.quantity for p in plant.parameters if p.quantity != "runtime"):
        d = np.array([(com[p.joint, "xyz".index(p.axis)] if key == "com" else 1.0) if p.quantity == key else 0.0
                      for p in plant.parameters])
        if np.any(d):  # (com: not when every centre of mass is at its joint)
            out.append(Quantity(key, d, (DOWN, UP)))
    caps = (1 - CHECKED_SCALE[0], CHECKED_SCALE[1] - 1)
    for k, p in enumerate(plant.parameters):
        if p.quantity == "runtime" and p.nominal != 0:
            out.append(Quantity(f"params.{p.name}", np.eye(len(plant.parameters))[k] * p.nominal, caps, p.nominal))
    return tuple(out)


class LoopAnalysis:
    """The sampled loop of a model's law against its uncertain plant: fixed points, their stability, margins."""

    def __init__(self, model: BuiltModel, experiment: Experiment, uncertain: bool = True, law: str | None = None):
        """`uncertain`: the plant with every uncertain quantity an entry of p_plant (its own build), else
        the model's own plant (p_plant = the runtime parameters: the nominal loop only); `law`: the generated
        law (default the family's own, `law_name`)."""
        spec = model.spec
        widths = {key: 0.5 for key in applicable(spec)} if uncertain else {}  # (the widths only set bounds)
        self.plant = uncertain_plant_spec(spec, Uncertainty(**widths))
        plant_model = build_model(self.plant.spec) if uncertain else model
        self.law = law or law_name(model)
        self.period = 1.0 / (spec.control_rate if model.has(CONTINUOUS) else experiment.rate)
        jets = tuple((name, size) for name, size, _ in model.generated(self.law).inputs
                     if model.jet_positions.get(name, ("", 1))[1] == 0)
        p_model = np.array([v for _, v in spec.runtime_parameters], dtype=float)
        self.sampled = SampledMap(model, plant_model.plant or plant_model.function("dynamics"), self.period, jets,
                                  p_model, law=self.law)
        self.nominal = self.plant.nominal
        self.q_range = np.array(spec.range("q"), dtype=float).reshape(-1, 2)
        self.equilibria = []
        for rest in rest_states(model, experiment, jets, p_model):
            found = self.fixed_point(rest.x0, rest.y_d, self.nominal)
            if found is None:
                raise UserError(f"{spec.name}: the sampled closed loop has no fixed point near the rest state at "
                                f"t = {rest.time:g} s of the experiment (Newton's method did not converge)",
                                Location(spec.path or spec.source))
            self.equilibria.append(Equilibrium(rest.time, rest.y_d, *found))

    def fixed_point(self, z: np.ndarray, y_d: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float] | None:
        """(z*, ρ(∂F/∂z at z*)) by Newton's method from z for the plant p, or None (no convergence, not
        finite, q outside the model's range)."""
        n, (lo, hi) = len(self.q_range), self.q_range.T
        try:
            w = np.array(self.sampled.control(z, y_d)[0]).ravel()
            substeps = self.sampled.substeps(z, w, p)  # the plant's, at the start: fixed for the iterations
            for _ in range(NEWTON_ITERATIONS):
                z_next, jacobian = self.sampled.evaluate(z, y_d, p, substeps)
                residual = z_next - z
                if np.max(np.abs(residual)) <= NEWTON_TOLERANCE * (1 + np.max(np.abs(z))):
                    inside = np.all((z[:n] >= lo) & (z[:n] <= hi))
                    return (z, float(np.max(np.abs(np.linalg.eigvals(jacobian))))) if inside else None
                z = z - np.linalg.solve(jacobian - np.eye(len(z)), residual)
                if np.any(np.abs(z[:n] - 0.5 * (lo + hi)) > NEWTON_REACH * (hi - lo)):
                    return None  # (the iterates wander off: a fixed point, if any, far outside the range)
        except (FloatingPointError, np.linalg.LinAlgError):
            return None
        return None

    def stable(self, p: np.ndarray, starts: list[np.ndarray] | None = None) -> list[np.ndarray] | None:
        """The loop's fixed points for the plant p at every equilibrium (Newton from `starts`, default the
        nominal ones) when all are stable (ρ < 1), else None."""
        found = [self.fixed_point(z, e.y_d, p)
                 for z, e in zip(starts or [e.z for e in self.equilibria], self.equilibria)]
        return None if any(f is None or f[1] >= 1 for f in found) else [f[0] for f in found]

    def edge(self, direction: np.ndarray, cap: float) -> float:
        """The largest δ ≤ cap (to max(TOLERANCE, RELATIVE_TOLERANCE δ)) with the loop stable at p_nominal + s d for all s in [0, δ]:
        a scan in SCAN steps, then bisection of the first that fails, each plant from the fixed points of
        the last stable one (continuation)."""
        starts = [e.z for e in self.equilibria]

        def stable(delta: float) -> bool:
            found = self.stable(self.nominal + delta * direction, starts)
            if found is not None:
                starts[:] = found
            return found is not None

        good = 0.0
        for k in range(1, SCAN + 1):
            if not stable(cap * k / SCAN):
                bad = cap * k / SCAN
                break
            good = cap * k / SCAN
        else:
            return cap
        while bad - good > max(TOLERANCE, RELATIVE_TOLERANCE * bad):
            middle = 0.5 * (good + bad)
            good, bad = (middle, bad) if stable(middle) else (good, middle)
        return good

    def margin(self, quantity: Quantity) -> tuple[float, float]:
        """[lo, hi]: the factors 1 − δ₋ and 1 + δ₊ (times the quantity's unit)."""
        down, up = quantity.caps
        return ((1 - self.edge(-quantity.direction, down)) * quantity.unit,
                (1 + self.edge(quantity.direction, up)) * quantity.unit)


def loop_analysis(model: BuiltModel, experiment: Experiment | None = None, uncertain: bool = True,
                  law: str | None = None) -> LoopAnalysis:
    """The loop of `model`'s law at `experiment`'s rest configurations (default the model's experiment, as
    `vsagen simulate` runs it; `uncertain`: see LoopAnalysis); UserError where `refusal` says why not."""
    experiment = experiment if experiment is not None else model_experiment(model)
    reason = refusal(model, experiment)
    if reason:
        raise UserError(f"{model.spec.name}: margins not computed: {reason}",
                        Location(model.spec.path or model.spec.source))
    return LoopAnalysis(model, experiment, uncertain, law)


def loop_margins(model: BuiltModel, experiment: Experiment | None = None,
                 names: tuple[str, ...] | None = None, law: str | None = None) -> Margins:
    """The margins of `model`'s law `law` (default its own; see the module) at `experiment`'s rest
    configurations, for the quantities `names` (default all it has: mass, com, …, params.NAME)."""
    analysis = loop_analysis(model, experiment, law=law)
    chosen = [q for q in quantities(analysis.plant) if names is None or q.name in names]
    stable = all(e.radius < 1 for e in analysis.equilibria)
    intervals = tuple((q.name, analysis.margin(q)) for q in chosen) if stable else ()
    label = {function: name for name, function in model_laws(model)}[analysis.law]
    return Margins(model.spec.name, label, analysis.period, tuple(analysis.equilibria), intervals)


def margin_lines(model: BuiltModel) -> list[str]:
    """`vsagen info --margins`: the margins of every law of the model, or why it has none."""
    if refusal(model, model_experiment(model)) is not None:
        return _not_computed(model, lambda: loop_margins(model))
    return [line for _, law in model_laws(model) for line in _not_computed(model, lambda law=law: loop_margins(
        model, law=law))]


def _not_computed(model: BuiltModel, margins) -> list[str]:
    """The lines of `margins()`, or why they were not computed."""
    try:
        return margins().lines()
    except UserError as exc:
        reason = exc.message.removeprefix(f"{model.spec.name}: ").removeprefix("margins not computed: ")
        return [f"margins: not computed: {reason}"]
