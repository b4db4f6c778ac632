"""The plant of a robustness run: the model with every uncertain quantity of its `Uncertainty` as an
extra runtime parameter, and seeded samples of that parameter vector (DESIGN 9.1, 9.5).

`uncertain_plant_spec(spec, uncertainty)` returns a `PlantSpec`: a `ModelSpec` whose runtime
parameters are p_plant = [the model's own runtime parameters, then the uncertain factors], so
`build_model(plant.spec).function("dynamics")` is ẋ = f(x, u, p_plant). The factors enter as

    link i:    m_i → s_i m_i,  I_i → s_i I_i               (mass_scale_i, nominal 1, in [1 − w, 1 + w])
               c_i → c_i + (δx_i, δy_i, δz_i)              (com_x_i, com_y_i, com_z_i, nominal 0, in [−w, w])
    joint j:   K_j → κ_j K_j (elastic; a declared spring τ_s → κ_j τ_s), the antagonistic stiffness scale
               κ_j (the springs' torque F(s) g and their sum h; its closed forms hold)  (stiffness_scale_j)
               B_j → β_j B_j (with rotors: I_spin,j → β_j I_spin,j)             (motor_inertia_scale_j)
               D_j, D_m,j, D_s,j, D_v,j → δ_j (·)                                      (damping_scale_j)
               f_j(θ̇) → φ_j f_j(θ̇)                                                    (friction_scale_j)

in this order (all links' mass factors, then all com offsets link by link x, y, z, then stiffness,
motor inertia, damping, friction per joint), for the quantities the uncertainty declares with a
width > 0 and the links or joints that carry them (`uncertainty.quantity_joints`); joints are
numbered from 1 in the names. A name already taken by a runtime parameter gets '_' appended.
The plant spec has no sampled controller, adaptive law or load compensation (it is a plant only).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .expressions import sympy_module
from .robot import Tree
from .schema import ModelSpec
from .uncertainty import Uncertainty, quantity_joints, section_joints

SCALED = ("stiffness", "motor_inertia", "damping", "friction")  # per-joint factors, after mass and com
AXES = "xyz"


@dataclass(frozen=True)
class PlantParameter:
    """One entry of p_plant: its name, nominal value and bounds [lo, hi] (lo = hi: not uncertain)."""

    name: str
    nominal: float
    bounds: tuple[float, float]
    quantity: str  # "runtime" (a model parameter), or a key of the uncertainty section
    joint: int  # the link or joint (0-based), -1 for a runtime parameter
    axis: str = ""  # com: x, y or z


@dataclass(frozen=True)
class PlantSpec:
    """The plant model and the description of its parameter vector p_plant, in order."""

    spec: ModelSpec
    parameters: tuple[PlantParameter, ...]
    uncertainty: Uncertainty

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def nominal(self) -> np.ndarray:
        return np.array([p.nominal for p in self.parameters], dtype=float)

    @property
    def bounds(self) -> np.ndarray:
        """(len(p_plant), 2): lo and hi of every entry."""
        return np.array([p.bounds for p in self.parameters], dtype=float).reshape(-1, 2)

    @property
    def uncertain(self) -> tuple[int, ...]:
        """The entries whose bounds are an interval (lo < hi): the dimensions of the uncertainty box."""
        return tuple(k for k, p in enumerate(self.parameters) if p.bounds[0] < p.bounds[1])


def _symbols(spec: ModelSpec, uncertainty: Uncertainty) -> list[PlantParameter]:
    """The extra entries of p_plant, named, in the module's order."""
    taken = set(spec.runtime_names)
    out = []

    def add(base: str, nominal: float, width: float, quantity: str, joint: int, axis: str = "") -> None:
        name = base
        while name in taken:
            name += "_"
        taken.add(name)
        out.append(PlantParameter(name, nominal, (nominal - width, nominal + width), quantity, joint, axis))

    w = uncertainty.width
    if w("mass") > 0:
        for i in quantity_joints(spec, "mass"):
            add(f"mass_scale_{i + 1}", 1.0, w("mass"), "mass", i)
    if w("com") > 0:
        for i in quantity_joints(spec, "com"):
            for axis in AXES:
                add(f"com_{axis}_{i + 1}", 0.0, w("com"), "com", i, axis)
    for key in SCALED:
        if w(key) > 0:
            for j in quantity_joints(spec, key):
                add(f"{key}_scale_{j + 1}", 1.0, w(key), key, j)
    return out


def _factor(symbols: dict, key: str, joint: int):
    """The factor (or offset) of `key` at `joint`; 1 where it is not uncertain."""
    return symbols.get((key, joint, ""), 1)


def _scaled(values: tuple, joints: tuple[int, ...], symbols: dict, key: str) -> tuple:
    """A section's per-joint list (over `joints`) times each joint's factor."""
    return tuple(v * _factor(symbols, key, j) for v, j in zip(values, joints))


def _links(tree: Tree, symbols: dict) -> Tree:
    links = []
    for i, link in enumerate(tree.links):
        s = _factor(symbols, "mass", i)
        offsets = [symbols.get(("com", i, axis), 0) for axis in AXES]
        links.append(dataclasses.replace(
            link, mass=s * link.mass, inertia=tuple(s * e for e in link.inertia),
            com=tuple(c + d for c, d in zip(link.com, offsets)),
            joint=dataclasses.replace(link.joint, damping=link.joint.damping * _factor(symbols, "damping", i))))
    return dataclasses.replace(tree, links=tuple(links))


def _section(section, joints: tuple[int, ...], symbols: dict):
    """An actuator section with its per-joint constants scaled."""
    changes = {"motor_inertia": _scaled(section.motor_inertia, joints, symbols, "motor_inertia")}
    for name in ("motor_damping", "spring_damping", "viscous_damping"):
        if hasattr(section, name):
            changes[name] = _scaled(getattr(section, name), joints, symbols, "damping")
    if hasattr(section, "motor_friction"):
        changes["motor_friction"] = _scaled(section.motor_friction, joints, symbols, "friction")
    for name in ("stiffness", "spring"):
        if hasattr(section, name):
            changes[name] = _scaled(getattr(section, name), joints, symbols, "stiffness")
    if hasattr(section, "stiffness_scale") and any(("stiffness", j, "") in symbols for j in joints):
        changes["stiffness_scale"] = _scaled(section.stiffness_scale or (1.0,) * len(joints), joints, symbols,
                                             "stiffness")
    rotors = section.drive.rotors
    if rotors is not None:
        spin = tuple(v * _factor(symbols, "motor_inertia", j) for j, v in enumerate(rotors.spin_inertia))
        changes["drive"] = dataclasses.replace(section.drive, rotors=dataclasses.replace(rotors, spin_inertia=spin))
    return dataclasses.replace(section, **changes)


def uncertain_plant_spec(spec: ModelSpec, uncertainty: Uncertainty | None = None) -> PlantSpec:
    """The plant model of `spec` under `uncertainty` (default: the model's own section); see the module."""
    uncertainty = spec.uncertainty if uncertainty is None else uncertainty
    intervals = dict(uncertainty.params)
    own = [PlantParameter(s.name, v, tuple(intervals.get(s.name, (v, v))), "runtime", -1)
           for s, v in spec.runtime_parameters]
    extra = _symbols(spec, uncertainty)
    sympy = sympy_module()
    symbols: dict = {}
    runtime = list(spec.runtime_parameters)
    for parameter in extra:
        symbol = sympy.Symbol(parameter.name, real=True)
        runtime.append((symbol, parameter.nominal))
        symbols[(parameter.quantity, parameter.joint, parameter.axis)] = symbol
    robot = _links(spec.robot, symbols) if isinstance(spec.robot, Tree) else spec.robot
    sections = {field: _section(section, joints, symbols) for field, section, joints in section_joints(spec)}
    plant = dataclasses.replace(spec, robot=robot, runtime_parameters=tuple(runtime), control_rate=None,
                                adaptive=None, compensate_load=False, **sections)
    return PlantSpec(plant, tuple(own + extra), uncertainty)


def plant_vector(plant: PlantSpec, sample: dict[str, float]) -> np.ndarray:
    """p_plant with the named entries of `sample` set, the others nominal (ValueError for a name p_plant lacks)."""
    unknown = set(sample) - set(plant.names)
    if unknown:
        raise ValueError(f"not entries of p_plant: {', '.join(sorted(unknown))}")
    return np.array([sample.get(p.name, p.nominal) for p in plant.parameters], dtype=float)


@dataclass(frozen=True, eq=False)
class Sample:
    """One plant of a robustness run: p_plant, the seed of its measurement noise, whether a corner."""

    index: int
    values: np.ndarray
    noise_seed: int
    corner: bool


def corner_count(plant: PlantSpec) -> int:
    """The corners of the uncertainty box, 2^d for its d uncertain entries."""
    return 2 ** len(plant.uncertain)


def _corners(d: int, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """0/1 rows choosing lo/hi per dimension: all 2^d in binary order (row k: bit i of k for dimension i)
    when 2^d ≤ count, else ⌈count/2⌉ distinct rows drawn by `rng`, in the order drawn."""
    if 2 ** d <= count:
        return [np.array([(k >> i) & 1 for i in range(d)]) for k in range(2 ** d)]
    chosen: dict[tuple, None] = {}
    while len(chosen) < (count + 1) // 2:
        chosen.setdefault(tuple(rng.integers(0, 2, d)), None)
    return [np.array(row) for row in chosen]


def uncertainty_samples(plant: PlantSpec, count: int, seed: int) -> list[Sample]:
    """`count` plant parameter vectors: the corners of the uncertainty box first, then uniform draws in it.

    With d uncertain entries (`PlantSpec.uncertain`): when 2^d ≤ count, all 2^d corners (corner k takes
    entry i's hi where bit i of k is set, else its lo: corner 0 is all lo), then count − 2^d uniform
    draws; when 2^d > count (the Panda with mass, stiffness and motor_inertia: d = 21), a seeded subset
    of ⌈count/2⌉ distinct corners, then uniform draws for the rest, so that the interior is sampled too
    (`corner_count` gives 2^d, for saying how many were taken). Entries that are not uncertain keep
    their value. Deterministic in (plant, count, seed): the corners and draws come from the stream
    default_rng([seed, 0]), each sample's integer noise seed from default_rng([seed, 1]), so the
    parameter values do not depend on whether a run uses noise."""
    if count < 1:
        raise ValueError(f"count must be at least 1, found {count}")
    bounds, dims = plant.bounds, list(plant.uncertain)
    lo, hi = bounds[dims, 0], bounds[dims, 1]
    rng = np.random.default_rng([seed, 0])
    noise = np.random.default_rng([seed, 1]).integers(0, 2 ** 31 - 1, count)
    corners = _corners(len(dims), count, rng)[:count]
    rows = [lo + bits * (hi - lo) for bits in corners] + [rng.uniform(lo, hi) for _ in range(count - len(corners))]
    out = []
    for k, row in enumerate(rows):
        values = plant.nominal
        values[dims] = row
        out.append(Sample(k, values, int(noise[k]), k < len(corners)))
    return out
