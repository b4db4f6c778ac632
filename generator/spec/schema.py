"""spec stage: read a model YAML, validate every field, return a frozen `ModelSpec`.

Numeric parameters may be numbers or formulas of earlier parameters; they are folded to
floats here. Runtime parameters stay symbols (they become the input ``p`` of every generated
function) and carry a default value used by the checks. Link inertial data and explicit
M(q), N(q, q̇) entries are sympy expressions over the runtime parameters (and, for explicit
models, the joint symbols ``q1..qn``, ``dq1..dqn``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from . import actuators
from . import experiment as experiments
from . import limits as actuator_limits
from . import outputs as declared_outputs
from .actuators import Antagonistic, Drive, Transmission, VariableStiffness
from .control import AdaptiveGains, Gains, TrackingGains
from .control import adaptive as adaptive_gains
from .control import compensate_load
from .control import gains as control_gains
from .control import rate as control_rate
from .laws import LawDeclaration
from .estimation import Estimation
from .estimation import parse as parse_estimation
from .laws import OWN_LAW
from .sensors import Sensors
from .sensors import parse as parse_sensors
from .laws import parse as declared_laws
from .expressions import CONSTANTS, FUNCTIONS
from .files import read_input
from ..errors import UserError
from .freetext import check_description
from .robot import Explicit, Tree, check_mass_matrix, explicit
from .tree import tree
from .uncertainty import Uncertainty
from .uncertainty import parse as parse_uncertainty
from .scope import MAX_IDENTIFIER, Scope, Symbol, check_identifier, is_identifier_name
from .yamlnode import MAX_FILE_BYTES, Node, load_bytes

FAMILIES = ("rigid", "elastic", "vsa", "antagonistic", "mixed")
# time derivatives of each output the tracking law feeds back (its relative degree)
TRACKING_ORDER = {"elastic": 4, "vsa": 4, "antagonistic": 4, "mixed": 4}  # antagonistic visco-elastic: 3
PRECISIONS = ("double", "float")


@dataclass(frozen=True)
class ModelSpec:
    name: str
    family: str
    source: str  # the model file's name, as generated files quote it (no directories)
    source_sha256: str
    description: str
    precision: str
    parameters: tuple[tuple[str, float], ...]
    runtime_parameters: tuple[tuple[Symbol, float], ...]
    robot: Tree | Explicit
    joint_names: tuple[str, ...]
    ranges: tuple[tuple[str, tuple[tuple[float, float], ...]], ...]
    gains: Gains | TrackingGains
    transmission: Transmission | None = None
    variable_stiffness: VariableStiffness | None = None
    path: str = ""  # the model file as the user named it, for messages
    antagonistic: Antagonistic | None = None
    stiffness_gains: TrackingGains | None = None  # vsa: the k chain, order 2
    experiment: experiments.Experiment | None = None  # what `vsagen simulate` runs (generator/experiment.py)
    outputs: tuple[declared_outputs.Output, ...] = ()  # declared outputs y = h(q); empty: the family's own
    transmissions: tuple[str, ...] = ()  # mixed arms: rigid, elastic or vsa per joint (DESIGN 8.7)
    control_rate: float | None = None  # Hz (control.rate, else experiment.rate): `controller` is the sampled law for it
    compensate_load: bool = False  # control.compensate_load: controller and feedforward take tau_ext_hat
    limits: tuple[actuator_limits.Limit, ...] = ()  # actuator limits on the feedforward's inputs (`vsagen retime`)
    urdf_sha256: str | None = None  # imported.sha256: the URDF import-urdf read (simulate --urdf compares)
    adaptive: AdaptiveGains | None = None  # control.adaptive: the Slotine–Li law's gains (rigid)
    uncertainty: Uncertainty = Uncertainty()  # how far the real robot may be from the model (DESIGN 9.1)
    laws: tuple[LawDeclaration, ...] = ()  # control.laws beyond the family's own, with their given gains (DESIGN 9.2)
    law_names: tuple[str, ...] = ()  # every law of control.laws in order, the family's own included where declared
    estimation: Estimation | None = None  # control.estimate: runtime parameters estimated on line (laws.estimation)
    sensors: Sensors | None = None  # what the controller measures (DESIGN 9.3); None: the laws take the state

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def controller_law(self) -> str:
        """The first of control.laws when it is not the family's own law, else "": `controller` is that law
        (DESIGN 9.2), and the family's own is emitted under its name (`controller_feedback_linearization`)."""
        first = self.law_names[0] if self.law_names else ""
        return "" if first in ("", OWN_LAW[self.family]) else first

    @property
    def joint_kinds(self) -> tuple[str, ...]:
        """Per joint its transmission: rigid, elastic, vsa or antagonistic."""
        return self.transmissions or (self.family,) * self.n

    @property
    def runtime_names(self) -> tuple[str, ...]:
        """The runtime parameters' names, in the order of the `params` input."""
        return tuple(symbol.name for symbol, _ in self.runtime_parameters)

    @property
    def prismatic(self) -> tuple[int, ...]:
        """The prismatic joints (q in m, their force in N, their stiffness in N/m)."""
        if not isinstance(self.robot, Tree):
            return ()
        return tuple(i for i, link in enumerate(self.robot.links) if link.joint.type == "prismatic")

    def unit(self, revolute: str, prismatic: str, joints: tuple[int, ...] | None = None) -> str:
        """The unit of a per-joint quantity over `joints` (default all): `revolute`, `prismatic`, or
        both with the prismatic joints named ("rad; m for joint 2")."""
        joints = tuple(range(self.n)) if joints is None else joints
        linear = [i for i in joints if i in self.prismatic]
        if not linear:
            return revolute
        if len(linear) == len(joints):
            return prismatic
        named = ", ".join(str(i + 1) for i in linear)
        return f"{revolute}; {prismatic} for joint{'s' if len(linear) > 1 else ''} {named}"

    def joints(self, *kinds: str) -> tuple[int, ...]:
        """The joints whose transmission is one of `kinds`, in joint order."""
        return tuple(i for i, kind in enumerate(self.joint_kinds) if kind in kinds)

    @property
    def drive(self) -> Drive:
        """The rotors and their coupling, from the family's actuator section (none for rigid)."""
        for section in (self.transmission, self.variable_stiffness, self.antagonistic):
            if section is not None:
                return section.drive
        return Drive()

    def range(self, name: str) -> tuple[tuple[float, float], ...]:
        return dict(self.ranges)[name]


TOP_KEYS = ("name", "family", "description", "precision", "parameters", "runtime_parameters",
            "gravity", "links", "explicit", "elastic", "vsa", "antagonistic", "mixed", "ranges", "control",
            "experiment", "imported", "outputs", "limits", "frames", "uncertainty", "sensors")
IMPORTED_KEYS = ("from", "sha256", "vsagen", "robot", "merged_fixed_joints", "locked_joints", "renamed",
                 "range_sources", "placeholders")
# q3, q4: jerk and snap of reference jets; deflection: θ − q of elastic joints
# k, dk, ddk: variable joint stiffness and its rates (vsa)
MAX_RANGE = 1e6  # every range end, in any unit (the shipped models reach 2e4: a vsa k'' range)
RANGE_DEFAULTS = {"q": (-math.pi, math.pi), "dq": (-2.0, 2.0), "ddq": (-5.0, 5.0), "q3": (-20.0, 20.0),
                  "q4": (-100.0, 100.0), "tau": (-10.0, 10.0), "deflection": (-0.05, 0.05),
                  "k": (50.0, 500.0), "dk": (-50.0, 50.0), "ddk": (-200.0, 200.0),
                  "s": (0.0, 1.0), "ds": (-1.0, 1.0), "tau_k": (-10.0, 10.0),
                  "sigma": (5.0, 50.0), "dsigma": (-10.0, 10.0), "ddsigma": (-100.0, 100.0),
                  "dtau": (-50.0, 50.0), "ddtau": (-500.0, 500.0)}


def _parameters(scope: Scope, node: Node | None, runtime: bool,
                values: Mapping[str, float] | None = None) -> tuple[tuple[str, float], ...]:
    """The parameters of `node`, defined in `scope`; a runtime parameter named in `values` takes that value."""
    if node is None:
        return ()
    out = []
    for name, value_node in node.entries():
        if name in ("q", "dq") or re.fullmatch(r"d?q\d+", name):
            raise value_node.error(f"parameter name '{name}' is reserved for joint variables")
        if not is_identifier_name(name) or len(name) > MAX_IDENTIFIER:
            raise value_node.error(f"parameter name '{name[:MAX_IDENTIFIER]}' is not a valid identifier (letters, "
                                   f"digits, '_', at most {MAX_IDENTIFIER} characters)")
        if name in CONSTANTS or name in FUNCTIONS:
            raise value_node.error(f"parameter name '{name}' is the name of a constant or function of expressions",
                                   "Rename the parameter.")
        value = scope.number(value_node) if not runtime else value_node.number()
        value = (values or {}).get(name, value)
        scope.define(value_node, name, value, runtime)
        out.append((name, value))
    return tuple(out)


RANGE_KEYS = {"rigid": ("q", "dq", "ddq", "tau"), "elastic": ("q", "dq", "ddq", "q3", "q4", "tau", "deflection")}
RANGE_KEYS["vsa"] = RANGE_KEYS["elastic"] + ("k", "dk", "ddk")
RANGE_KEYS["antagonistic"] = RANGE_KEYS["elastic"] + ("s", "ds", "tau_k", "sigma", "dsigma", "ddsigma")
RANGE_KEYS["mixed"] = RANGE_KEYS["vsa"] + ("dtau", "ddtau")  # the rigid joints' torque rates (compensator)
POSITIVE_RANGES = ("k", "sigma")  # joint stiffness: Q(x) is regular only where it is positive


def _ranges(node: Node | None, family: str, n: int) -> tuple[tuple[str, tuple[tuple[float, float], ...]], ...]:
    """Per-joint [lo, hi] of each quantity the checks sample (the family's keys only)."""
    keys = RANGE_KEYS[family]
    fields = node.mapping(keys) if node is not None else {}
    out = []
    for name, default in ((k, RANGE_DEFAULTS[k]) for k in keys):
        if name not in fields:
            out.append((name, (default,) * n))
            continue
        items = fields[name].sequence()
        if items and items[0].is_sequence():
            pairs = [tuple(p.number() for p in item.sequence(2)) for item in fields[name].sequence(n)]
        else:
            pairs = [tuple(p.number() for p in fields[name].sequence(2))] * n
        for lo, hi in pairs:
            if max(abs(lo), abs(hi)) > MAX_RANGE:
                raise fields[name].error(f"range [{lo:g}, {hi:g}] reaches beyond {MAX_RANGE:g}: the checks sample the "
                                         "declared ranges, and at such magnitudes a double keeps too few digits for "
                                         "their tolerances", "Check the units.")
            if not lo < hi:
                raise fields[name].error(f"range [{lo:g}, {hi:g}] is empty: the lower bound must be below the upper")
            if name in POSITIVE_RANGES and not lo > 0:
                raise fields[name].error(f"range [{lo:g}, {hi:g}] of the joint stiffness {name} must be positive: the "
                                         "decoupling matrix is singular at zero stiffness", "Give a lower bound > 0.")
        out.append((name, tuple(pairs)))
    return tuple(out)


def _imported(node: Node | None) -> str | None:
    """`imported`: where import-urdf took the model from. Data for people (URDF names as they were);
    validated for shape, never emitted. Returns the URDF's recorded sha256 (None without one)."""
    if node is None:
        return None
    fields = node.mapping(IMPORTED_KEYS)
    for key in ("from", "sha256", "vsagen", "robot"):
        if key in fields:
            fields[key].string()
    for key in ("merged_fixed_joints", "locked_joints"):
        for item in fields[key].sequence() if key in fields else []:
            item.string()
    for item in fields["renamed"].sequence() if "renamed" in fields else []:
        for value in item.mapping(("urdf", "name"), ("urdf", "name")).values():
            value.string()
    for _, sources in fields["range_sources"].entries() if "range_sources" in fields else []:
        for item in sources.sequence():
            item.string()
    for _, rule in fields["placeholders"].entries() if "placeholders" in fields else []:
        rule.string()
    return fields["sha256"].string() if "sha256" in fields else None


def _damped(*sections) -> bool:
    """A damper in parallel with the springs (visco-elastic joints): q has relative degree 3."""
    return any(section is not None and (getattr(section, "viscous", False) or bool(getattr(section, "spring_damping", ())))
               for section in sections)


def _robot(scope: Scope, fields: dict[str, Node], root: Node) -> tuple[Tree | Explicit, tuple[str, ...]]:
    """The kinematic tree (`links`, `gravity`, `frames`) or the formulas (`explicit`), and the joint names."""
    if ("links" in fields) == ("explicit" in fields):
        raise root.error("declare the robot either as a kinematic tree ('links') or by formulas ('explicit'), "
                         "exactly one of them")
    if "links" in fields:
        robot = tree(scope, fields["links"], fields.get("gravity"), fields.get("frames"))
        return robot, tuple(link.joint.name for link in robot.links)
    for key, why in (("gravity", "explicit models put g(q) in 'bias'"), ("frames", "this model gives formulas")):
        if key in fields:
            raise fields[key].error(f"'{key}' belongs to a kinematic tree ('links'); {why}")
    robot = explicit(scope, fields["explicit"])
    return robot, tuple(s.name for s in robot.q)


def load_spec(path: Path, runtime_values: Mapping[str, float] | None = None) -> ModelSpec:
    """Read and validate the model file at `path`; with `runtime_values`, those runtime parameters at
    those values (every physical check of the model then holds at them: `physical_runtime_values`)."""
    data = read_input(path, MAX_FILE_BYTES)
    root = load_bytes(data, str(path))
    fields = root.mapping(TOP_KEYS, ("name", "family"))
    name = check_identifier(fields["name"], "model name")
    urdf_sha256 = _imported(fields.get("imported"))
    family = fields["family"].string()
    if family not in FAMILIES:
        raise fields["family"].error(f"unknown family '{family}'; supported: {', '.join(FAMILIES)}")
    precision = fields["precision"].string() if "precision" in fields else "double"
    if precision not in PRECISIONS:
        raise fields["precision"].error(f"precision must be one of {', '.join(PRECISIONS)}")
    scope = Scope()
    parameters = _parameters(scope, fields.get("parameters"), runtime=False)
    _parameters(scope, fields.get("runtime_parameters"), runtime=True, values=runtime_values)
    robot, joint_names = _robot(scope, fields, root)
    n = len(joint_names)
    ranges = _ranges(fields.get("ranges"), family, n)
    if isinstance(robot, Explicit):
        check_mass_matrix(robot, scope, fields["explicit"], dict(ranges)["q"], dict(ranges)["dq"])
    antagonistic = actuators.antagonistic(scope, fields.get("antagonistic"), root, family, n)
    if antagonistic is not None:
        actuators.validate_antagonistic(antagonistic, fields["antagonistic"], dict(ranges)["deflection"],
                                        dict(ranges)["s"], dict(scope.runtime))
    kinds = actuators.joint_kinds(fields.get("mixed"), root, family, n)
    transmission = actuators.transmission(
        scope, fields.get("elastic"), root, actuators.actuator_section(fields.get("elastic"), root, "elastic", family,
                                                                       kinds), kinds.count("elastic") or n,
        dict(ranges).get("deflection", ()), dict(ranges).get("dq", ()), mixed=family == "mixed")
    variable_stiffness = actuators.variable_stiffness(
        scope, fields.get("vsa"), root, actuators.actuator_section(fields.get("vsa"), root, "vsa", family, kinds),
        kinds.count("vsa") or n, direct_only=family == "mixed", velocity=dict(ranges).get("dq", ()))
    drive = next((a.drive for a in (transmission, variable_stiffness, antagonistic) if a is not None), None)
    if family == "mixed" and drive is not None and (drive.rotors is not None or drive.coupling != "reduced"):
        section = "elastic" if transmission is not None and transmission.drive == drive else "vsa"
        raise dict(fields[section].entries()).get("rotors", fields[section]).error(
            "rotors and the complete model are not supported on mixed arms yet", "Give motor_inertia instead.")
    if drive is not None and drive.rotors is not None and isinstance(robot, Explicit):
        raise dict(fields[family].entries())["rotors"].error(
            "rotors ride on the links of a kinematic tree ('links'); this model gives M(q) and N by formulas",
            "Give motor_inertia instead, or describe the robot as a tree.")
    damped = _damped(transmission, variable_stiffness, antagonistic)
    order = 3 if damped else TRACKING_ORDER.get(family, 0)  # a damper in parallel with the spring: degree 3
    complete = drive is not None and drive.design_model == "complete"
    if complete:
        order = None  # the complete model: the relative degrees come out of the dynamic extension
    gains, stiffness_gains = control_gains(fields.get("control"), root, family, n, order, None if complete else 2,
                                           kinds.count("vsa") if family == "mixed" else n)
    declared = declared_outputs.parse(scope, fields.get("outputs"), robot, joint_names, family, damped)
    experiment = experiments.parse(fields.get("experiment"), family, n, tuple(s.name for s, _ in scope.runtime),
                                   dict(ranges), tuple((o.name, o.size) for o in declared),
                                   kinds.count("vsa") if family == "mixed" else None)
    laws, law_names = declared_laws(fields.get("control"), family, n)
    spec = ModelSpec(
        name=name, family=family, source=path.name, path=str(path),
        source_sha256=hashlib.sha256(data).hexdigest(),
        description=check_description(fields["description"]) if "description" in fields else "",
        precision=precision, parameters=parameters, runtime_parameters=tuple(scope.runtime),
        robot=robot, joint_names=joint_names, ranges=ranges,
        gains=gains, stiffness_gains=stiffness_gains,
        control_rate=control_rate(fields.get("control"), fields.get("experiment")),
        compensate_load=compensate_load(fields.get("control"), complete),
        transmission=transmission, variable_stiffness=variable_stiffness, antagonistic=antagonistic, outputs=declared,
        limits=actuator_limits.parse(fields.get("limits"), family, kinds,
                                     variable_stiffness.stiffness_model if variable_stiffness else None, complete),
        experiment=experiment,
        transmissions=kinds if family == "mixed" else (),
        urdf_sha256=urdf_sha256,
        adaptive=adaptive_gains(fields.get("control"), family, n, len(scope.runtime)),
        laws=laws, law_names=law_names, sensors=parse_sensors(fields.get("sensors"), family),
        estimation=parse_estimation(fields.get("control"), family, tuple(s.name for s, _ in scope.runtime)),
    )
    if runtime_values:  # the door for other values (its uncertainty intervals are relative to the declared ones)
        return spec
    return dataclasses.replace(spec, uncertainty=parse_uncertainty(fields.get("uncertainty"), spec))


def physical_runtime_values(path: Path, values: Mapping[str, float], what: str) -> None:
    """The model at `path` with its runtime parameters at `values` (a plant's or a controller's) must pass
    every check the model file passes at its declared values: a mass of −1 is refused as in the file."""
    if not values:
        return
    try:
        load_spec(path, values)
    except UserError as exc:
        shown = ", ".join(f"{name}={value:g}" for name, value in list(values.items())[:6])
        raise UserError(f"{what} ({shown}): the model is not physical there: {exc}") from None
