"""Actuator sections of a model file: elastic joints, variable stiffness, antagonistic transmissions."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .expressions import ExpressionError, sympy_module, to_casadi
from .scope import Expr, Scope, Symbol, per_joint_exprs
from .spring import LOSS_KEYS, parse_losses, parse_spring
from .presets import PRESETS, preset_transmission
from .yamlnode import Node

STIFFNESS_MODELS = ("direct", "second_order")


@dataclass(frozen=True)
class Rotors:
    """Per joint i a rotor on the parent link, centred at joint i's origin, spinning about joint i's
    axis at n_i θ̇_i relative to the parent (DESIGN 8.3); motor inertia B_i = n_i² I_spin,i. The
    antagonistic family has two such rotors per joint, one per motor."""

    mass: tuple[Expr, ...]
    spin_inertia: tuple[Expr, ...]
    transverse_inertia: tuple[Expr, ...]
    gear_ratio: tuple[Expr, ...]


@dataclass(frozen=True)
class Drive:
    """The motors' rotors and how they enter the model: `coupling` "complete" keeps the rotors'
    spin-link coupling (DESIGN 8.3); `design_model` is the model the controller is derived from
    (the coupling's, or "reduced": the lumped model, with the complete one as the plant)."""

    rotors: Rotors | None = None
    coupling: str = "reduced"
    design_model: str = "reduced"


@dataclass(frozen=True)
class Transmission:
    """Elastic joints: stiffness K, motor inertia B (reflected through the gear), motor damping D_m.
    `spring`, when given, is the spring torque τ_s(φ) per joint as an expression of the deflection
    φ = θ − q (`phi`), zero at zero and strictly increasing over the deflection range; `stiffness`
    is then its slope at zero, τ_s'(0) (what the modal analysis linearizes with). `motor_friction`,
    when given, is a smooth motor friction torque f(θ̇) per joint (`dtheta`), zero at rest and
    dissipative: B θ̈ + τ_s + D_m θ̇ + f(θ̇) = τ. `spring_damping`, when given, is D_s > 0 per joint
    in parallel with the spring (visco-elastic): the transmission torque is τ_s(φ) + D_s φ̇."""

    stiffness: tuple[Expr, ...]
    motor_inertia: tuple[Expr, ...]
    motor_damping: tuple[Expr, ...]
    drive: Drive = Drive()
    spring: tuple[Expr, ...] = ()
    phi: Symbol | None = None
    motor_friction: tuple[Expr, ...] = ()  # f(θ̇) per joint on the motor, beside D_m θ̇ (`dtheta`)
    dtheta: Symbol | None = None
    spring_damping: tuple[Expr, ...] = ()  # D_s per joint, in parallel with the spring (empty: none)


@dataclass(frozen=True)
class VariableStiffness:
    """Variable joint stiffness k (Palli, Melchiorri, De Luca): B θ̈ + diag(k)(θ − q) + D_m θ̇ = τ and

    - `direct`: k = τ_k (the stiffness actuator is ideal);
    - `second_order`: k̈ = β + γ τ_k, with β, γ per joint over `symbols` = q1..qn, theta1..thetan,
      k1..kn, dk1..dkn (the seed's β(q, θ), γ(q, θ), allowed to depend on k and k̇ too).
    """

    motor_inertia: tuple[Expr, ...]
    motor_damping: tuple[Expr, ...]
    stiffness_model: str
    beta: tuple[Expr, ...] = ()
    gamma: tuple[Expr, ...] = ()
    symbols: tuple[Symbol, ...] = ()
    drive: Drive = Drive()
    motor_friction: tuple[Expr, ...] = ()  # as for elastic joints (`Transmission`)
    dtheta: Symbol | None = None
    spring_damping: tuple[Expr, ...] = ()


def section(node: Node | None, root: Node, key: str, family: str, owner: str, required: str) -> Node | None:
    """The family-specific section `key`: required for `owner`, refused for the others."""
    if family != owner:
        if node is not None:
            raise node.error(f"the '{key}' section belongs to the {owner} family, not '{family}'")
        return None
    if node is None:
        raise root.error(f"missing required field '{key}' ({required})")
    return node


JOINT_KINDS = ("rigid", "elastic", "vsa")  # per-joint transmissions of a mixed arm (DESIGN 8.7)


def joint_kinds(node: Node | None, root: Node, family: str, n: int) -> tuple[str, ...]:
    """Per joint its transmission: the family's for a whole-robot family, `mixed.transmissions` for a
    mixed arm (one of JOINT_KINDS per joint, in joint order)."""
    if family != "mixed":
        if node is not None:
            raise node.error(f"the 'mixed' section belongs to the mixed family, not '{family}'")
        return (family,) * n
    if node is None:
        raise root.error("missing required field 'mixed' (transmissions: one of rigid, elastic, vsa per joint)")
    items = node.mapping(("transmissions",), ("transmissions",))["transmissions"].sequence(n)
    kinds = tuple(item.string() for item in items)
    for item, kind in zip(items, kinds):
        if kind not in JOINT_KINDS:
            raise item.error(f"a joint's transmission must be one of {', '.join(JOINT_KINDS)}, found '{kind}'")
    if all(kind == "rigid" for kind in kinds):
        raise items[0].error("every joint is rigid: use family rigid")
    return kinds


def actuator_section(node: Node | None, root: Node, key: str, family: str, kinds: tuple[str, ...]) -> str:
    """The family a section is parsed for: a mixed arm's `elastic` and `vsa` sections hold the data of
    its elastic and vsa joints (in joint order) and exist exactly when such joints do."""
    if family != "mixed":
        return family
    if key not in kinds:
        if node is not None:
            raise node.error(f"the '{key}' section gives the data of the {key} joints, and no joint is {key}")
        return "rigid"
    return key


def transmission(scope: Scope, node: Node | None, root: Node, family: str, n: int,
                 deflection: tuple = (), velocity: tuple = (), mixed: bool = False) -> Transmission | None:
    node = section(node, root, "elastic", family, "elastic", "stiffness (or spring), motor_inertia (or rotors)")
    if node is None:
        return None
    fields = node.mapping(("stiffness", "spring", "motor_damping") + LOSS_KEYS + INERTIA_KEYS)
    if ("stiffness" in fields) == ("spring" in fields):
        raise node.error("give the spring either as a constant 'stiffness' or as a torque 'spring' of the deflection "
                         "phi, exactly one of them")
    drive, inertia = drive_and_inertia(scope, node, fields, n)
    damping = per_joint_exprs(scope, fields, "motor_damping", n, False)
    losses = parse_losses(scope, fields, n, velocity, mixed, drive)
    stiffness, spring, phi = ((per_joint_exprs(scope, fields, "stiffness", n, True), (), None) if "stiffness" in fields
                              else parse_spring(scope, fields, n, deflection))
    return Transmission(stiffness, inertia, damping, drive, spring, phi, **losses)


COUPLINGS = ("reduced", "complete")
INERTIA_KEYS = ("motor_inertia", "rotors", "coupling", "design_model")  # motor_inertia, or the rotors it follows from


def drive_and_inertia(scope: Scope, node: Node, fields: dict[str, Node], n: int) -> tuple[Drive, tuple[Expr, ...]]:
    """The section's rotors, coupling and design model, and the motor inertia B: given, or
    B = gear_ratio² spin_inertia from the rotors."""
    rotors = _rotors(scope, fields["rotors"], n) if "rotors" in fields else None
    coupling = _choice(fields, "coupling", COUPLINGS, "reduced")
    if coupling == "complete" and rotors is None:
        raise fields["coupling"].error("the complete model needs the rotors ('rotors': mass, spin_inertia, "
                                       "transverse_inertia, gear_ratio per joint)")
    design = _choice(fields, "design_model", COUPLINGS, coupling)
    if design == "complete" and coupling != "complete":
        raise fields["design_model"].error("a controller designed on the complete model needs coupling: complete")
    if rotors is not None and "motor_inertia" in fields:
        raise fields["motor_inertia"].error("motor_inertia follows from the rotors (B = gear_ratio^2 spin_inertia); "
                                            "give one of them")
    if rotors is None and "motor_inertia" not in fields:
        raise node.error("missing required field 'motor_inertia' (or 'rotors')")
    inertia = tuple(g * g * i for g, i in zip(rotors.gear_ratio, rotors.spin_inertia)) if rotors else \
        per_joint_exprs(scope, fields, "motor_inertia", n, True)
    return Drive(rotors, coupling, design), inertia


def _choice(fields: dict[str, Node], key: str, choices: tuple[str, ...], default: str) -> str:
    if key not in fields:
        return default
    value = fields[key].string()
    if value not in choices:
        raise fields[key].error(f"{key} must be one of {', '.join(choices)}")
    return value


def _rotors(scope: Scope, node: Node, n: int) -> Rotors:
    """`rotors: {mass, spin_inertia, transverse_inertia, gear_ratio}`, each a number or one per joint."""
    fields = node.mapping(("mass", "spin_inertia", "transverse_inertia", "gear_ratio"),
                          ("mass", "spin_inertia", "transverse_inertia", "gear_ratio"))
    return Rotors(per_joint_exprs(scope, fields, "mass", n, False),
                  per_joint_exprs(scope, fields, "spin_inertia", n, True),
                  per_joint_exprs(scope, fields, "transverse_inertia", n, False),
                  per_joint_exprs(scope, fields, "gear_ratio", n, True))


def variable_stiffness(scope: Scope, node: Node | None, root: Node, family: str, n: int,
                       direct_only: bool = False, velocity: tuple = ()) -> VariableStiffness | None:
    """The vsa section (`direct_only`: a mixed arm's vsa joints, stiffness_model direct)."""
    node = section(node, root, "vsa", family, "vsa", "stiffness_model, motor_inertia")
    if node is None:
        return None
    fields = node.mapping(("stiffness_model", "motor_damping", "beta", "gamma") + LOSS_KEYS + INERTIA_KEYS,
                          ("stiffness_model",))
    model = fields["stiffness_model"].string()
    if model not in STIFFNESS_MODELS:
        raise fields["stiffness_model"].error(f"stiffness_model must be one of {', '.join(STIFFNESS_MODELS)}")
    if direct_only and model != "direct":
        raise fields["stiffness_model"].error("a mixed arm's vsa joints have stiffness_model direct (k = tau_k)")
    drive, inertia = drive_and_inertia(scope, node, fields, n)
    if drive.coupling == "complete" and model != "direct":
        raise fields["coupling"].error("the complete model is derived for stiffness_model direct (k = tau_k)")
    damping = per_joint_exprs(scope, fields, "motor_damping", n, False)
    losses = parse_losses(scope, fields, n, velocity, direct_only, drive)
    if model == "direct":
        for key in ("beta", "gamma"):
            if key in fields:
                raise fields[key].error(f"'{key}' belongs to stiffness_model second_order (k'' = beta + gamma tau_k)")
        return VariableStiffness(inertia, damping, model, drive=drive, **losses)
    for key in ("beta", "gamma"):
        if key not in fields:
            raise node.error(f"missing required field '{key}' for stiffness_model second_order")
    ordered = tuple(sympy_module().Symbol(f"{name}{i + 1}", real=True)
                    for name in ("q", "theta", "k", "dk") for i in range(n))
    symbols = {s.name: s for s in ordered}
    return VariableStiffness(inertia, damping, model, per_joint_exprs(scope, fields, "beta", n, False, symbols),
                             per_joint_exprs(scope, fields, "gamma", n, False, symbols), ordered, drive, **losses)


# Transmission presets of seed 000: f(s), g(φ), h(φ, s) with φ = q − p, and their parameters.
@dataclass(frozen=True)
class Antagonistic:
    """Antagonistic VSA joints (Palli et al. 2007): per joint

        M q̈ + N + F(s) g(q − p) (+ D_v (q̇ − ṗ)) = 0,   2B p̈ + F(s) g(p − q) = τ,   B s̈ + h(q − p, s) = τ_k,

    p = (θ_α − θ_β)/2, s = θ_α + θ_β, τ = τ_α − τ_β, τ_k = τ_α + τ_β; joint stiffness σ = f(s) g'(q − p).
    f, g, h are per-joint expressions over the symbols `s` and `phi` (φ = q − p).
    """

    motor_inertia: tuple[Expr, ...]
    preset: str  # a key of PRESETS, or "custom"
    f: tuple[Expr, ...]
    g: tuple[Expr, ...]
    h: tuple[Expr, ...]
    s: Symbol
    phi: Symbol
    viscous_damping: tuple[Expr, ...]  # D_v: zero for a purely elastic transmission
    preset_parameters: tuple[tuple[str, tuple[float, ...]], ...]  # per joint values, presets only
    newton_iterations: int
    newton_tolerance: float | None  # relative residual; None: NEWTON_EPSILONS machine epsilons of the build
    drive: Drive = Drive()  # rotors: one per motor, both with the joint's rotor data
    # κ per joint (empty: 1): the springs' torque κ F(s) g and their sum κ h, so σ = κ f(s) g'(φ); an expression
    # of runtime parameters, so a law can run at an estimate κ̂ (`control.estimate`) or a plant be scaled
    stiffness_scale: tuple[Expr, ...] = ()

    @property
    def viscous(self) -> bool:
        return any(d != 0 if isinstance(d, float) else not d.is_zero for d in self.viscous_damping)


NEWTON_EPSILONS = 256  # default Newton tolerance, in machine epsilons of the build's precision
NEWTON_ITERATIONS = 12  # default Newton iterations of a custom transmission's static inverse
ANTAGONISTIC_KEYS = ("transmission", "preset_parameters", "f", "g", "h", "viscous_damping", "newton",
                     "stiffness_scale") + INERTIA_KEYS


def antagonistic(scope: Scope, node: Node | None, root: Node, family: str, n: int) -> Antagonistic | None:
    node = section(node, root, "antagonistic", family, "antagonistic", "motor_inertia, transmission")
    if node is None:
        return None
    fields = node.mapping(ANTAGONISTIC_KEYS, ("transmission",))
    drive, inertia = drive_and_inertia(scope, node, fields, n)
    preset = fields["transmission"].string()
    if preset not in PRESETS and preset != "custom":
        raise fields["transmission"].error(f"transmission must be one of {', '.join(PRESETS)} or custom")
    s, phi = sympy_module().Symbol("s", real=True), sympy_module().Symbol("phi", real=True)
    local = {"s": s, "phi": phi}
    if preset == "custom":
        for key in ("f", "g", "h"):
            if key not in fields:
                raise node.error(f"missing required field '{key}' for transmission custom")
        if "preset_parameters" in fields:
            raise fields["preset_parameters"].error("'preset_parameters' belongs to a preset transmission")
        # f = f(s), g = g(φ), h = h(φ, s): each sees only its own arguments
        f = per_joint_exprs(scope, fields, "f", n, False, {"s": s})
        g = per_joint_exprs(scope, fields, "g", n, False, {"phi": phi})
        h = per_joint_exprs(scope, fields, "h", n, False, local)
        parameters: tuple = ()
        iterations, tolerance = _newton(fields.get("newton"))
    else:
        (f, g, h), parameters = preset_transmission(fields, node, preset, n, local)
        iterations, tolerance = 0, 0.0
    scale = per_joint_exprs(scope, fields, "stiffness_scale", n, True) if "stiffness_scale" in fields else ()
    result = Antagonistic(inertia, preset, f, g, h, s, phi, per_joint_exprs(scope, fields, "viscous_damping", n, False),
                          parameters, iterations, tolerance, drive, scale)
    if drive.design_model == "complete":
        raise (fields.get("design_model") or fields["coupling"]).error(
            "a controller on the antagonistic complete model is not available: the dynamic extension algorithm "
            "does not reach a regular decoupling matrix for it (rank 3 of 4 after 12 steps)",
            "Add 'design_model: reduced': the reduced model's controller, with the complete model as "
            "plant_dynamics.")
    if result.viscous and "newton" in fields:
        raise fields["newton"].error("'newton' configures the Newton solver of psi_inv and feedforward, which a "
                                     "visco-elastic transmission does not have (input-output linearization only)",
                                     "Remove it.")
    return result


def newton_tolerance(antagonistic: Antagonistic, precision: str) -> float:
    """The relative residual below which the Newton solve counts as converged in a `precision` build:
    the declared tolerance, but never below NEWTON_EPSILONS machine epsilons of that precision
    (a float residual cannot get below its resolution: 1e-9 would never be met)."""
    floor = NEWTON_EPSILONS * float(np.finfo(np.float32 if precision == "float" else np.float64).eps)
    return floor if antagonistic.newton_tolerance is None else max(antagonistic.newton_tolerance, floor)


def _newton(node: Node | None) -> tuple[int, float | None]:
    """Fixed-iteration Newton for (φ_d, s_d) of a custom transmission: iterations, residual tolerance."""
    if node is None:
        return NEWTON_ITERATIONS, None
    fields = node.mapping(("iterations", "tolerance"))
    iterations = fields["iterations"].integer() if "iterations" in fields else NEWTON_ITERATIONS
    if not 1 <= iterations <= 50:
        raise fields["iterations"].error(f"newton.iterations must be between 1 and 50, found {iterations}")
    tolerance = fields["tolerance"].number() if "tolerance" in fields else None
    if tolerance is not None and tolerance <= 0:
        raise fields["tolerance"].error("newton.tolerance must be positive")
    return iterations, tolerance


VALIDATION_POINTS = 201


def validate_antagonistic(spec: Antagonistic, node: Node, deflection: tuple, s_range: tuple,
                          runtime: dict) -> None:
    """Over the declared ranges, per joint: g strictly increasing in φ, h(0, 0) = 0, f(s) > 0.

    Evaluated numerically (the expressions may hold any whitelisted function), at
    VALIDATION_POINTS points of each range, runtime parameters at their nominal values.
    """
    try:
        _validate(spec, node, deflection, s_range, {k: float(v) for k, v in runtime.items()})
    except ExpressionError as exc:
        raise node.error(f"transmission: {exc}") from None


def _validate(spec: Antagonistic, node: Node, deflection: tuple, s_range: tuple, runtime: dict) -> None:
    for i in range(len(spec.f)):
        phis = np.linspace(*deflection[i], VALIDATION_POINTS)
        slopes = _values(slope := sympy_module().diff(spec.g[i], spec.phi), spec, runtime, phis, 0.0 * phis)
        if np.any(~np.isfinite(slopes)) or np.any(slopes <= 0):
            worst = phis[int(np.argmin(np.where(np.isfinite(slopes), slopes, -np.inf)))]
            raise node.error(f"joint {i + 1}: g is not strictly increasing over the deflection range "
                             f"[{deflection[i][0]:g}, {deflection[i][1]:g}]: g'({worst:.4g}) = "
                             f"{float(_values(slope, spec, runtime, np.array([worst]), np.zeros(1))[0]):.4g}",
                             "The transmission torque must grow with the deflection q - p.")
        h0 = float(_values(spec.h[i], spec, runtime, np.zeros(1), np.zeros(1))[0])
        if not abs(h0) <= 1e-12:
            raise node.error(f"joint {i + 1}: h(0, 0) = {h0:.6g}, must be 0 (no stiffness-actuator torque at rest)")
        ss = np.linspace(*s_range[i], VALIDATION_POINTS)
        f_values = _values(spec.f[i], spec, runtime, 0.0 * ss, ss)
        if np.any(~np.isfinite(f_values)) or np.any(f_values <= 0):
            worst = ss[int(np.argmin(np.where(np.isfinite(f_values), f_values, -np.inf)))]
            raise node.error(f"joint {i + 1}: f(s) must be positive over the s range [{s_range[i][0]:g}, "
                             f"{s_range[i][1]:g}], f({worst:.4g}) = {float(_values(spec.f[i], spec, runtime, np.zeros(1), np.array([worst]))[0]):.4g}")


def _values(expr: Expr, spec: Antagonistic, runtime: dict, phis: np.ndarray, ss: np.ndarray) -> np.ndarray:
    phi, s = ca.SX.sym("phi"), ca.SX.sym("s")
    value = to_casadi(expr, {**runtime, spec.phi: phi, spec.s: s})
    function = ca.Function("probe", [phi, s], [ca.SX(value)])
    return np.array(function.map(len(phis))(phis, ss)).ravel()
