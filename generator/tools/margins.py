"""Stability margins of a law (DESIGN 9.5): how far each uncertain quantity of the plant may be off
before the linearized sampled closed loop at the experiment's equilibria loses stability.

The loop is the discrete map z_{k+1} = F(z_k; y_d, p_plant) of `tools.sampled_map` (the law the
firmware runs, zero-order hold, the plant's RK4 over one period T) with the plant of
`spec.perturbation` (every uncertain quantity an entry of p_plant) and the controller at its
nominal parameters. The equilibria: the references without their sines (the rest configurations
they oscillate about) at t = 0 and at the end of their last move (one when these coincide), each
held constant. Under a perturbed plant the loop's fixed point moves (gravity is no longer cancelled
exactly): it is found by Newton's method on F(z) − z = 0 with the exact Jacobian J = ∂F/∂z, from the
fixed point of the nearest plant already solved, and the loop is stable there when the spectral
radius ρ(J) < 1 (no fixed point found, or a non-finite map: unstable).

Margin of a quantity Q: every entry of Q scaled by one factor 1 + δ (mass: each link's mass and
inertia; stiffness, motor_inertia, damping, friction: per joint; com: each link's centre-of-mass
vector c_i → (1 + δ) c_i), and a runtime parameter p alone by p → (1 + δ) p (`params.NAME`, reported
as values of p). δ₊ = the largest δ ∈ [0, UP] with the loop stable at every equilibrium for every
scaling in [0, δ], found by a scan in SCAN steps and bisection of the first failing step to
TOLERANCE; δ₋ likewise downwards (δ ≤ DOWN). The margin is the interval of factors [1 − δ₋, 1 + δ₊]
(a bound equal to its cap, 0.1 or 2, means "at least"; a runtime parameter: the checked range
[0.5, 1.5] of its nominal value). The margin says how much error the law tolerates: it is computed
for every quantity the model has (`uncertainty.applicable`), whatever the widths declared.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import Location, UserError
from ..families import build_model
from ..families.model import BuiltModel
from ..families.sampled import CONTINUOUS
from ..spec import experiment as experiments
from ..spec.experiment import STIFFNESS_KEY, Experiment, Reference
from ..spec.perturbation import PlantSpec, uncertain_plant_spec
from ..spec.robot import Tree
from ..spec.uncertainty import CHECKED_SCALE, Uncertainty, applicable
from .sampled_map import SampledMap, law_name
from .simulate.plant import initial_state

UP, DOWN = 1.0, 0.9  # caps of δ₊ and δ₋ for factors: [0.1, 2]
SCAN, TOLERANCE = 8, 1e-3
NEWTON_ITERATIONS, NEWTON_TOLERANCE = 20, 1e-11
LAW_LABELS = {"controller": "feedback_linearization", "computed_torque": "computed_torque"}


@dataclass(frozen=True)
class Equilibrium:
    """A rest configuration: when the reference is there, the order-0 jets y_d, the nominal fixed point z."""

    time: float
    y_d: np.ndarray
    z: np.ndarray
    radius: float  # ρ(∂F/∂z) there, the nominal plant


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
        """{law: {quantity: [lo, hi]}}, as `vsagen robustness --json` gives it."""
        return {self.law: {name: [lo, hi] for name, (lo, hi) in self.intervals}}

    def lines(self) -> list[str]:
        radii = ", ".join(f"{e.radius:.4f} at t = {e.time:g} s" for e in self.equilibria)
        head = (f"margins of {self.law} (linearized sampled loop at T = {self.period * 1e3:g} ms, at the "
                f"experiment's rest configurations; nominal spectral radius {radii}):")
        if not self.stable:
            return [head, "  the nominal loop is unstable: no margins"]
        return [head] + [f"  {name}: [{lo:.3g}, {hi:.3g}]" for name, (lo, hi) in self.intervals] + [
            "  factors of each quantity kept stable (mass, stiffness, ... scaled together; com: the centre-of-mass "
            "vectors; params: values); 0.1 and 2 are the search's caps"]


def refusal(model: BuiltModel, experiment: Experiment | None) -> str | None:
    """Why the margins of `model` cannot be computed (None: they can)."""
    spec = model.spec
    if not any(model.has(name) for name in LAW_LABELS):
        return "the model has no control law"
    if spec.compensate_load:
        return "the load-compensating law's momentum observer is not part of the linearized loop yet"
    if spec.outputs and experiment is None:
        return "a model with declared outputs needs an experiment whose references give its equilibria"
    if not applicable(spec) and not spec.runtime_parameters:
        return "the model has no uncertain quantity (no links, springs, motors or runtime parameters)"
    return None


def model_experiment(model: BuiltModel) -> Experiment | None:
    """The experiment `vsagen simulate` runs by default: the model's, else the family's default."""
    spec = model.spec
    if spec.experiment is not None or spec.outputs:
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


def _plant(spec) -> PlantSpec:
    """p_plant with an entry for every uncertain quantity the model has (the widths only set bounds)."""
    widths = {key: 0.5 for key in applicable(spec)}
    return uncertain_plant_spec(spec, Uncertainty(**widths))


def _com_nominal(spec) -> np.ndarray:
    """(links, 3): each link's centre of mass at the nominal runtime parameters."""
    if not isinstance(spec.robot, Tree):
        return np.zeros((0, 3))
    values = dict(spec.runtime_parameters)
    return np.array([[float(c.subs(values)) if hasattr(c, "subs") else float(c) for c in link.com]
                     for link in spec.robot.links])


def _quantities(plant: PlantSpec) -> list[tuple[str, np.ndarray, tuple[float, float], float]]:
    """Per quantity: the direction d in p_plant (p = p_nominal + δ d), the caps (δ₋, δ₊) and the unit of the
    reported interval (1: factors; a runtime parameter: its nominal value)."""
    com = _com_nominal(plant.spec)
    out = []
    for key in dict.fromkeys(p.quantity for p in plant.parameters if p.quantity != "runtime"):
        d = np.array([(com[p.joint, "xyz".index(p.axis)] if key == "com" else 1.0) if p.quantity == key else 0.0
                      for p in plant.parameters])
        if np.any(d):
            out.append((key, d, (DOWN, UP), 1.0))
    caps = (1 - CHECKED_SCALE[0], CHECKED_SCALE[1] - 1)
    for k, p in enumerate(plant.parameters):
        if p.quantity == "runtime" and p.nominal != 0:
            out.append((f"params.{p.name}", np.eye(len(plant.parameters))[k] * p.nominal, caps, p.nominal))
    return out


class _Loop:
    """The loop's fixed points and their stability along one direction of p_plant."""

    def __init__(self, sampled: SampledMap, equilibria: tuple[Equilibrium, ...], nominal: np.ndarray):
        self.sampled, self.equilibria, self.nominal = sampled, equilibria, nominal

    def fixed_point(self, z: np.ndarray, y_d: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float] | None:
        """(z*, ρ(J(z*))) by Newton's method from z, or None (no convergence, not finite)."""
        try:
            for _ in range(NEWTON_ITERATIONS):
                z_next, jacobian = self.sampled.evaluate(z, y_d, p)
                residual = z_next - z
                if np.max(np.abs(residual)) <= NEWTON_TOLERANCE * (1 + np.max(np.abs(z))):
                    return z, float(np.max(np.abs(np.linalg.eigvals(jacobian))))
                z = z - np.linalg.solve(jacobian - np.eye(len(z)), residual)
        except (FloatingPointError, np.linalg.LinAlgError):
            return None
        return None

    def edge(self, direction: np.ndarray, cap: float) -> float:
        """The largest δ ≤ cap (to TOLERANCE) with the loop stable at p_nominal + s d for all s in [0, δ]."""
        starts = [e.z for e in self.equilibria]

        def stable(delta: float) -> bool:
            found = [self.fixed_point(z, e.y_d, self.nominal + delta * direction)
                     for z, e in zip(starts, self.equilibria)]
            if any(f is None or f[1] >= 1 for f in found):
                return False
            starts[:] = [f[0] for f in found]  # continuation: the next plant starts from these
            return True

        good = 0.0
        for k in range(1, SCAN + 1):
            if not stable(cap * k / SCAN):
                bad = cap * k / SCAN
                break
            good = cap * k / SCAN
        else:
            return cap
        while bad - good > TOLERANCE:
            middle = 0.5 * (good + bad)
            good, bad = (middle, bad) if stable(middle) else (good, middle)
        return good


def _equilibria(model: BuiltModel, experiment: Experiment, sampled: SampledMap, p_plant: np.ndarray,
                p_model: np.ndarray) -> tuple[Equilibrium, ...]:
    references = _references(model, experiment)
    loop = _Loop(sampled, (), p_plant)
    out = []
    for t in _rest_times(references):
        held = _held(model, experiment, references, t)
        r_q = dict(model.chains)["q"][0] if "q" in dict(model.chains) else 2
        key = STIFFNESS_KEY.get(model.spec.family) if held.stiffness is not None else None
        s_jet = ([v[0] for v in held.stiffness.jet(np.zeros(1), dict(model.chains).get(key, (2,))[0])]
                 if key else None)
        z0 = initial_state(model, model, held, [v[0] for v in held.q.jet(np.zeros(1), r_q)], s_jet, p_model)
        y_d = _jets(model, sampled.jets, held)
        if any(np.array_equal(y_d, e.y_d) for e in out):
            continue
        found = loop.fixed_point(z0, y_d, p_plant)
        if found is None:
            raise UserError(f"{model.spec.name}: the sampled closed loop has no fixed point near the rest state at "
                            f"t = {t:g} s of the experiment (Newton's method did not converge)",
                            Location(model.spec.path or model.spec.source))
        out.append(Equilibrium(t, y_d, *found))
    return tuple(out)


def loop_margins(model: BuiltModel, experiment: Experiment | None = None,
                 quantities: tuple[str, ...] | None = None) -> Margins:
    """The margins of `model`'s law (see the module) at `experiment`'s equilibria (default the model's
    experiment), for `quantities` (default all it has: mass, com, ..., params.NAME). UserError where
    `refusal` says why not."""
    spec = model.spec
    experiment = experiment if experiment is not None else model_experiment(model)
    reason = refusal(model, experiment)
    if reason:
        raise UserError(f"{spec.name}: margins not computed: {reason}", Location(spec.path or spec.source))
    plant = _plant(spec)
    plant_model = build_model(plant.spec)
    dynamics = plant_model.plant or plant_model.function("dynamics")
    law = law_name(model)
    period = 1.0 / (spec.control_rate if model.has(CONTINUOUS) else experiment.rate)
    jets = tuple((name, size) for name, size, _ in model.generated(law).inputs
                 if model.jet_positions.get(name, ("", 1))[1] == 0)
    p_model = np.array([v for _, v in spec.runtime_parameters], dtype=float)
    sampled = SampledMap(model, dynamics, period, jets, p_model)
    equilibria = _equilibria(model, experiment, sampled, plant.nominal, p_model)
    chosen = [q for q in _quantities(plant) if quantities is None or q[0] in quantities]
    intervals = []
    if all(e.radius < 1 for e in equilibria):
        loop = _Loop(sampled, equilibria, plant.nominal)
        for name, direction, (down, up), scale in chosen:
            lo, hi = 1 - loop.edge(-direction, down), 1 + loop.edge(direction, up)
            intervals.append((name, (lo * scale, hi * scale)))
    return Margins(spec.name, LAW_LABELS[law], period, equilibria, tuple(intervals))
