"""The `uncertainty:` section (DESIGN 9.1): how far the real robot may be from its model.

    uncertainty:
      mass: 0.2            # each link's mass and inertia tensor times one factor in [1 - w, 1 + w]
      com: 0.01            # each link's centre of mass shifted by at most this, per axis (m, absolute)
      stiffness: 0.1       # K (or the declared spring torque) of an elastic joint, F(s) g and h of an
                           # antagonistic pair, times a factor in [1 - w, 1 + w], per joint
      motor_inertia: 0.1   # B per joint (with rotors: their spin inertia, whence B = n^2 I_spin)
      damping: 0.3         # every viscous damper of a joint (joint damping D, D_m, D_s, D_v), per joint
      friction: 0.3        # the declared motor friction laws f(dtheta), per joint
      params: {m2: [1.2, 1.8]}   # runtime parameters: an interval

Every entry is optional. Relative half-widths w lie in [0, 1) (the factor 1 - w stays positive);
`com` is any non-negative length. A runtime parameter's interval must lie in the range the checks
sampled it over (its nominal value times [0.5, 1.5], `CHECKED_SCALE`) and have lo <= hi.
Refused: a quantity the model does not have (stiffness of a rigid model, friction without declared
friction, ...), and `mass`/`com` on a model given by formulas (`explicit`): its M(q) and N(q, q̇)
have no links to scale; declare the uncertain masses as runtime parameters and give them `params`
intervals. The stiffness of a vsa joint is the stiffness actuator's input or state k: not
perturbed yet (refused on the vsa family; on a mixed arm only its elastic joints are, and a mixed arm
without any is refused likewise).

The CLI overrides the section with `--uncertainty KEY=VALUE,...` (`parse_uncertainty_option`,
`merge_uncertainty`): `mass=0.2,stiffness=0.1,params.m2=1.2:1.8` (an interval is LO:HI), validated alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from ..errors import UserError
from .expressions import DECIMAL_LITERAL, MAX_MAGNITUDE
from .robot import Tree
from .scope import CHECKED_SCALE
from .yamlnode import Node

if TYPE_CHECKING:
    from .schema import ModelSpec

RELATIVE = ("mass", "stiffness", "motor_inertia", "damping", "friction")  # relative half-widths, in [0, 1)
KEYS = ("mass", "com", "stiffness", "motor_inertia", "damping", "friction", "params")
MAX_COM_OFFSET = 10.0  # m: a centre of mass further off is no uncertainty of a link
OPTION = "--uncertainty"


@dataclass(frozen=True)
class Uncertainty:
    """The declared half-widths (None: not declared) and the runtime parameters' intervals."""

    mass: float | None = None
    com: float | None = None
    stiffness: float | None = None
    motor_inertia: float | None = None
    damping: float | None = None
    friction: float | None = None
    params: tuple[tuple[str, tuple[float, float]], ...] = ()

    def __bool__(self) -> bool:
        return bool(self.params) or any(getattr(self, key) is not None for key in KEYS[:-1])

    def width(self, key: str) -> float:
        """The half-width of `key` (0 when not declared)."""
        return getattr(self, key) or 0.0

    def as_dict(self) -> dict:
        """The declared entries, as the manifest and `info` give them."""
        out: dict = {key: getattr(self, key) for key in KEYS[:-1] if getattr(self, key) is not None}
        if self.params:
            out["params"] = {name: list(interval) for name, interval in self.params}
        return out

    def text(self) -> str:
        """One line: `mass ±0.2, com ±0.01 m, params m2 in [1.2, 1.8]`."""
        parts = [f"{key} ±{getattr(self, key):g}{' m' if key == 'com' else ''}" for key in KEYS[:-1]
                 if getattr(self, key) is not None]
        parts += [f"params {name} in [{lo:g}, {hi:g}]" for name, (lo, hi) in self.params]
        return ", ".join(parts)


def _nonzero(expr) -> bool:
    """A spec expression that is not identically zero (a float, or a sympy expression)."""
    return expr != 0 if isinstance(expr, (int, float)) else not expr.is_zero


SECTIONS = (("transmission", "elastic"), ("variable_stiffness", "vsa"), ("antagonistic", "antagonistic"))


def section_joints(spec: ModelSpec) -> list[tuple[str, object, tuple[int, ...]]]:
    """The actuator sections (the ModelSpec field, the section) with the joints their per-joint lists
    hold, in list order (a mixed arm's `elastic` section lists its elastic joints only)."""
    return [(field, getattr(spec, field), spec.joints(kind)) for field, kind in SECTIONS
            if getattr(spec, field) is not None]


def quantity_joints(spec: ModelSpec, key: str) -> tuple[int, ...]:
    """The joints (0-based; for mass and com the links, one per moving joint) carrying `key`."""
    if key in ("mass", "com"):
        return tuple(range(spec.n)) if isinstance(spec.robot, Tree) else ()
    if key == "stiffness":
        return tuple(sorted(spec.joints("elastic") + spec.joints("antagonistic")))
    if key == "motor_inertia":
        return spec.joints("elastic", "vsa", "antagonistic")
    joints: set[int] = set()
    for _, section, indices in section_joints(spec):
        lists = ("motor_friction",) if key == "friction" else (
            "motor_damping", "spring_damping", "viscous_damping")
        for name in lists:
            joints |= {j for j, e in zip(indices, getattr(section, name, ())) if _nonzero(e)}
    if key == "damping" and isinstance(spec.robot, Tree):
        joints |= {j for j, link in enumerate(spec.robot.links) if _nonzero(link.joint.damping)}
    return tuple(sorted(joints))


MISSING = {"mass": "links to scale", "com": "links whose centre of mass could move",
           "stiffness": "elastic or antagonistic joint", "motor_inertia": "motor (every joint is rigid)",
           "damping": "damper (joint damping, motor_damping, spring_damping or viscous_damping)",
           "friction": "declared friction law (motor_friction)"}


def _refusal(spec: ModelSpec, key: str) -> tuple[str, str] | None:
    """Why `key` cannot be uncertain for `spec` (message, hint), or None."""
    if key in ("mass", "com") and not isinstance(spec.robot, Tree):
        return (f"uncertainty.{key} needs a kinematic tree ('links'); this model gives M(q) and N by formulas",
                "Declare the uncertain masses as runtime_parameters and give their intervals under 'params'.")
    if key == "stiffness" and spec.joints("vsa") and not quantity_joints(spec, key):
        return ("uncertainty.stiffness of a vsa joint is not supported yet: its stiffness k is the stiffness "
                "actuator's input or state", "Remove 'stiffness' (motor_inertia, damping and mass apply).")
    if not quantity_joints(spec, key):
        return f"the model has no {MISSING[key]}: uncertainty.{key} does not apply", f"Remove '{key}'."
    return None


def applicable(spec: ModelSpec) -> tuple[str, ...]:
    """The keys (params aside) that `spec` admits: those naming a quantity it has."""
    return tuple(key for key in KEYS[:-1] if _refusal(spec, key) is None)


def _interval_error(spec: ModelSpec, name: str, lo: float, hi: float) -> str | None:
    """Why [lo, hi] is not a valid interval of the runtime parameter `name`, or None."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or max(abs(lo), abs(hi)) > MAX_MAGNITUDE:
        return f"the interval [{lo:g}, {hi:g}] of '{name}' must be finite"
    if lo > hi:
        return f"the interval [{lo:g}, {hi:g}] of '{name}' is empty: lo must not exceed hi"
    nominal = dict((s.name, v) for s, v in spec.runtime_parameters)[name]
    low, high = sorted(nominal * s for s in CHECKED_SCALE)
    if lo < low or hi > high:
        return (f"the interval [{lo:g}, {hi:g}] of '{name}' leaves the range the checks sampled it over, "
                f"[{low:g}, {high:g}] (its nominal value {nominal:g} times "
                f"[{CHECKED_SCALE[0]:g}, {CHECKED_SCALE[1]:g}])")
    return None


def _unknown_parameter(spec: ModelSpec, name: str) -> str:
    names = spec.runtime_names
    return f"'{name[:40]}' is not a runtime parameter of the model" + (
        f" (runtime parameters: {', '.join(names)})" if names else " (it declares none)")


def _width(spec: ModelSpec, key: str, value: float) -> str | None:
    """Why `value` is not a valid half-width of `key`, or None."""
    if not math.isfinite(value) or value < 0:
        return f"uncertainty.{key} must be a finite non-negative half-width, found {value:g}"
    if key in RELATIVE and value >= 1:
        return (f"uncertainty.{key} is a relative half-width and must be below 1 (the factor 1 - w must stay "
                f"positive), found {value:g}")
    if key == "com" and value > MAX_COM_OFFSET:
        return f"uncertainty.com is an offset in m and at most {MAX_COM_OFFSET:g} m, found {value:g}"
    return None


def parse(node: Node | None, spec: ModelSpec) -> Uncertainty:
    """The model file's `uncertainty` section, validated against `spec` (errors at the field)."""
    if node is None:
        return Uncertainty()
    fields = node.mapping(KEYS)
    values: dict = {}
    for key, item in fields.items():
        if key == "params":
            continue
        refusal = _refusal(spec, key)
        if refusal:
            raise item.error(*refusal)
        value = item.number()
        problem = _width(spec, key, value)
        if problem:
            raise item.error(problem)
        values[key] = value
    params = []
    for name, item in fields["params"].entries() if "params" in fields else []:
        if name not in spec.runtime_names:
            raise item.error(_unknown_parameter(spec, name))
        lo, hi = (v.number() for v in item.sequence(2))
        problem = _interval_error(spec, name, lo, hi)
        if problem:
            raise item.error(problem)
        params.append((name, (lo, hi)))
    return Uncertainty(**values, params=_in_model_order(spec, dict(params)))


def _option_error(message: str, hint: str | None = None) -> UserError:
    return UserError(f"option {OPTION}: {message}", hint=hint)


def _option_number(text: str, what: str) -> float:
    """A plain decimal of the door's magnitudes, as the model file's numbers (no 1_0, no other digits, no
    1e-400 rounded to 0)."""
    body = text.strip().removeprefix("-").removeprefix("+")
    if not DECIMAL_LITERAL.fullmatch(body):
        raise _option_error(f"{what}: expected a decimal number, found '{text[:16]}'")
    value = float(text)
    if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE or (value == 0 and any(c in "123456789" for c in body)):
        raise _option_error(f"{what}: expected a finite number of magnitude at most {MAX_MAGNITUDE:g} (and not "
                            f"rounded to 0), found '{text[:16]}'")
    return value


def parse_uncertainty_option(text: str) -> dict[str, float | tuple[float, float]]:
    """`--uncertainty mass=0.2,stiffness=0.1,params.m2=1.2:1.8` as {key: half-width, "params.NAME":
    (lo, hi)}, checked for form only (`merge_uncertainty` checks it against the model)."""
    out: dict = {}
    for item in text.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not key or not value:
            raise _option_error(f"expected KEY=VALUE entries separated by commas, found '{item[:32]}'",
                                "e.g. --uncertainty mass=0.2,stiffness=0.1,params.m2=1.2:1.8")
        if key in out:
            raise _option_error(f"'{key}' is given twice")
        if key.startswith("params."):
            lo, sep, hi = value.partition(":")
            if not sep:
                raise _option_error(f"{key}: expected an interval LO:HI, found '{value[:32]}'")
            out[key] = (_option_number(lo, key), _option_number(hi, key))
        elif key in KEYS[:-1]:
            out[key] = _option_number(value, key)
        else:
            raise _option_error(f"unknown key '{key[:32]}'", f"Keys: {', '.join(KEYS[:-1])}, params.NAME=LO:HI.")
    return out


def merge_uncertainty(spec: ModelSpec, overrides: dict[str, float | tuple[float, float]]) -> Uncertainty:
    """`spec.uncertainty` with the `parse_uncertainty_option` entries put over it (a key replaces the model's;
    a parameter's interval replaces its own), validated as the model file's section."""
    values: dict = {}
    params = dict(spec.uncertainty.params)
    for key, value in overrides.items():
        if key.startswith("params."):
            name = key[len("params."):]
            if name not in spec.runtime_names:
                raise _option_error(_unknown_parameter(spec, name))
            problem = _interval_error(spec, name, *value)
            if problem:
                raise _option_error(problem)
            params[name] = tuple(value)
            continue
        refusal = _refusal(spec, key)
        if refusal:
            raise _option_error(*refusal)
        problem = _width(spec, key, value)
        if problem:
            raise _option_error(problem)
        values[key] = value
    return replace(spec.uncertainty, **values, params=_in_model_order(spec, params))


def _in_model_order(spec: ModelSpec, params: dict) -> tuple[tuple[str, tuple[float, float]], ...]:
    """The intervals in the order of the model's runtime parameters (the `params` input)."""
    return tuple((name, tuple(params[name])) for name in spec.runtime_names if name in params)
