"""The control laws of a model: computed-torque gains (rigid) and tracking poles or gains.

Computed torque: ë + K_v ė + K_p e = 0 (K_p = ω_n², K_v = 2 ζ ω_n when given so). Tracking of an
output of relative degree r: e^(r) + P_{r-1} e^(r-1) + … + P_0 e = 0, from poles or gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .yamlnode import Node


@dataclass(frozen=True)
class Gains:
    """Computed-torque gains: ë + K_v ė + K_p e = 0, K_p = ω_n², K_v = 2 ζ ω_n when given so."""

    kp: tuple[float, ...]
    kv: tuple[float, ...]

    @property
    def coefficients(self) -> tuple[tuple[float, ...], ...]:
        """As tracking gains of relative degree 2: P_0 = K_p, P_1 = K_v."""
        return (self.kp, self.kv)


@dataclass(frozen=True)
class TrackingGains:
    """Tracking law v = y_d^(r) + Σ_j P_j (y_d^(j) − y^(j)); coefficients[j] is diag(P_j) per joint.

    With error e = y_d − y the closed loop is e^(r) + P_{r-1} e^(r-1) + … + P_0 e = 0; given poles
    λ_1..λ_r its characteristic polynomial is Π (s − λ_i) = s^r + Σ_j P_j s^j.
    """

    coefficients: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class AdaptiveGains:
    """The Slotine–Li adaptive law (rigid arms): s = ė + Λ e, τ = Y(q, q̇, q̇_r, q̈_r) π̂ − K_D s,
    dπ̂/dt = −Γ Yᵀ s, with Λ, K_D per joint and Γ per runtime parameter (all diagonal, positive)."""

    lam: tuple[float, ...]
    kd: tuple[float, ...]
    gamma: tuple[float, ...]


# ω_max T at the recommended minimum control rate (families.modes; import-urdf places its modes below it)
RATE_PHASE = 0.3  # rad
# |pole| and ω_n at most this (rad/s): far beyond any sampled loop (1e6 rad/s is 160 kHz), and the
# fourth power stays a float (1e24 < 3.4e38), so no gain of the tracking law overflows.
MAX_POLE = 1e6


def _bounded(node: Node, value: float, what: str) -> float:
    if abs(value) > MAX_POLE:
        raise node.error(f"{what} {value:g} is beyond the supported {MAX_POLE:g} rad/s",
                         "A closed-loop pole faster than the control rate cannot be realized; check the units.")
    return value


def _per_joint(node: Node, n: int, what: str, positive: bool = False) -> tuple[float, ...]:
    """A scalar broadcast to all joints, or a list of n numbers."""
    values = [item.number() for item in node.sequence(n)] if node.is_sequence() else [node.number()] * n
    if positive and any(v <= 0 for v in values):
        raise node.error(f"{what} must be positive, found {values}")
    return tuple(values)


def _computed_torque(law: Node, n: int) -> Gains:
    gains = law.mapping(("kp", "kv", "omega_n", "zeta"))
    if set(gains) == {"kp", "kv"}:
        return Gains(_per_joint(gains["kp"], n, "kp", True), _per_joint(gains["kv"], n, "kv", True))
    if set(gains) == {"omega_n", "zeta"}:
        omega = tuple(_bounded(gains["omega_n"], w, "omega_n")
                      for w in _per_joint(gains["omega_n"], n, "omega_n", True))
        zeta = _per_joint(gains["zeta"], n, "zeta", True)
        return Gains(tuple(w * w for w in omega), tuple(2 * z * w for z, w in zip(zeta, omega)))
    raise law.error("give either 'kp' and 'kv', or 'omega_n' and 'zeta'")


def _poles(node: Node, order: int | None) -> np.ndarray:
    """Poles of one joint: numbers (real poles) or [re, im] pairs (the pair re ± i im); any number
    of them when `order` is None (known only after the linearize stage, e.g. after an extension)."""
    roots: list[complex] = []
    for item in node.sequence():
        if item.is_sequence():
            re, im = (_bounded(v, v.number(), "pole part") for v in item.sequence(2))
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(_bounded(item, item.number(), "pole")))
    if len(roots) != (order or len(roots)) or not roots:
        raise node.error(f"expected {order} poles (a [re, im] pair counts as two), found {len(roots)}")
    if any(r.real >= 0 for r in roots):
        raise node.error(f"poles must have negative real parts for a stable tracking error, found {roots}")
    return np.real(np.poly(roots))[::-1][:len(roots)]  # P_0 .. P_{r-1}


def _tracking(law: Node, n: int, order: int | None) -> TrackingGains:
    """`poles` / `gains` apply to every joint; `*_per_joint` give one list per joint."""
    keys = ("poles", "gains", "poles_per_joint", "gains_per_joint")
    fields = law.mapping(keys)
    if len(fields) != 1:
        raise law.error(f"give exactly one of {', '.join(keys)}")
    key, node = next(iter(fields.items()))
    items = node.sequence(n) if key.endswith("_per_joint") else [node] * n
    if key.startswith("poles"):
        rows = [_poles(item, order) for item in items]
    else:
        rows = [np.array([v.number() for v in item.sequence(order)]) for item in items]
        if any(np.any(r <= 0) for r in rows):
            raise node.error("tracking gains must be positive (necessary for a stable error dynamics)")
    if len({len(r) for r in rows}) != 1:
        raise node.error(f"every joint needs the same number of poles or gains, found {[len(r) for r in rows]}")
    order = len(rows[0])
    return TrackingGains(tuple(tuple(float(rows[i][j]) for i in range(n)) for j in range(order)))


def adaptive(node: Node | None, family: str, n: int, n_runtime: int) -> AdaptiveGains | None:
    """`control.adaptive: {lambda, kd, gamma}` (rigid arms with runtime parameters), else None."""
    item = dict(node.entries()).get("adaptive") if node is not None and node.is_mapping() else None
    if item is None:
        return None
    if family != "rigid":
        raise item.error("the adaptive law is for rigid arms",
                         "Elastic joints: identify the parameters (vsagen identify) and call the controller with "
                         "them (certainty equivalence; vsagen simulate --controller-param).")
    if n_runtime == 0:
        raise item.error("the adaptive law estimates the runtime parameters; the model declares none")
    fields = item.mapping(("lambda", "kd", "gamma"), ("lambda", "kd", "gamma"))
    lam = tuple(_bounded(fields["lambda"], v, "lambda") for v in _per_joint(fields["lambda"], n, "lambda", True))
    return AdaptiveGains(lam, _per_joint(fields["kd"], n, "kd", True),
                         _per_joint(fields["gamma"], n_runtime, "gamma", True))


def rate(node: Node | None, experiment: Node | None = None) -> float | None:
    """The firmware's control rate in Hz, the sampled-data `controller` is built for it:
    `control.rate`, else the experiment's `rate` where one is declared, else None (continuous law only)."""
    for section in (node, experiment):
        if section is not None and not section.is_sequence() and "rate" in dict(section.entries()):
            item = dict(section.entries())["rate"]
            value = item.number()
            if not 0 < value <= 1e6:
                raise item.error(f"rate must be in (0, 1e6] Hz, found {value:g}")
            return value
    return None


def compensate_load(node: Node | None, complete: bool) -> bool:
    """`control.compensate_load`: `controller` and `feedforward` take the observer's estimate
    τ̂_ext of a constant external joint torque (the links' M q̈ + N = F + τ̂_ext); default false."""
    item = dict(node.entries()).get("compensate_load") if node is not None and node.is_mapping() else None
    if item is None or not item.boolean():
        return False
    if complete:
        raise item.error("load compensation needs the momentum observer, which the complete design model does not "
                         "have", "Use design_model: reduced (the default) for a compensated controller.")
    return True


def gains(node: Node | None, root: Node, family: str, n: int, order: int | None, stiffness_order: int | None = 2,
          stiffness_n: int | None = None) -> tuple[Gains | TrackingGains, TrackingGains | None]:
    """The control section: computed-torque gains (rigid) or tracking gains of order `order` (None:
    any, checked by the family builder), plus the stiffness chain's (`stiffness_order`, 2 unless a
    dynamic extension decides) for vsa and antagonistic."""
    laws = {"rigid": ("computed_torque",), "elastic": ("tracking",), "vsa": ("tracking", "stiffness_tracking"),
            "antagonistic": ("tracking", "stiffness_tracking"), "mixed": ("tracking", "stiffness_tracking")}[family]
    if node is None:
        raise root.error(f"missing required field 'control' ({', '.join('control.' + law for law in laws)})")
    required = laws if family != "mixed" or stiffness_n else ("tracking",)  # a mixed arm without vsa joints
    fields = node.mapping((laws if required == laws else required) + ("rate", "compensate_load", "adaptive", "laws",
                                                                        "gains", "estimate"), required)
    if family == "rigid":
        return _computed_torque(fields["computed_torque"], n), None
    stiffness = (_tracking(fields["stiffness_tracking"], n if stiffness_n is None else stiffness_n, stiffness_order)
                 if "stiffness_tracking" in fields else None)
    return _tracking(fields["tracking"], n, order), stiffness
