"""`control.laws` and `control.gains` (DESIGN 9.2): the laws a model's C holds beside its own, and their gains.

    control:
      tracking: {poles: [-20, -20, -20, -20]}
      laws: [feedforward_pd, feedback_linearization, motor_pd]   # the first is `controller`
      gains:
        feedforward_pd: {kp: [900, 900, 700, 700, 250, 250, 250], kd: 30}
        motor_pd: {omega: 60, zeta: 1.0}

Each law L beyond the family's own (feedback linearization; computed torque on a rigid arm) is the
generated function `controller_<L>`; the first declared one is also `controller`, the function firmware
calls (the family's own law first, or not declared: `controller` is its law, as without the section). Its gains are a per-joint `kp`, `kd` (a number for every joint, or
one per joint), or the motor loop's natural frequency `omega` (rad/s) and damping `zeta`, from which
the laws stage derives kp and kd with each joint's motor inertia; `kp_k`, `kd_k` (a vsa's stiffness
k) and `kp_s`, `kd_s` (an antagonistic pair's s) those of the stiffness channel. What is not given is
derived by the laws stage (`laws.gains`) and `vsagen info` prints the rule it used.

Where a law applies is the laws stage's to say (`laws.applicability`): this section checks names,
order and numbers only.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import Location
from .yamlnode import Node

OWN_LAW = {"rigid": "computed_torque", "elastic": "feedback_linearization", "vsa": "feedback_linearization",
           "antagonistic": "feedback_linearization", "mixed": "feedback_linearization"}
# the laws a model may declare beyond its own, each with the gain keys it takes
# _k, _s: a vsa's k, an antagonistic s; _tau_r, _q: a mixed arm's rigid joints (their torque servo, their link PD)
PD_GAINS = ("kp", "kd", "omega", "zeta", "kp_k", "kd_k", "kp_s", "kd_s", "kp_tau_r", "kd_tau_r", "kp_q", "kd_q")
LQR_SCALES = ("q_scale", "dq_scale", "motor_scale", "dmotor_scale", "u_scale")  # Bryson's x̄, ū
EXTRA_LAWS = {"feedforward_pd": PD_GAINS, "motor_pd": PD_GAINS, "lqr": LQR_SCALES, "passivity": ("kp", "kd", "kt", "ks"),
              "composite": ("kp", "kd", "kv"), "robust_fl": ("rho", "epsilon")}
MAX_GAIN = 1e9  # a gain beyond this is a unit error (N m/rad): the Panda's springs are 6e3
MAX_OMEGA = 1e5  # rad/s: a motor loop faster than 16 kHz cannot be sampled by any firmware rate vsagen takes


@dataclass(frozen=True)
class LawDeclaration:
    """A declared law with the gains given in the model file (key, per-joint values); `location` is
    where it is named, for the laws stage's messages."""

    name: str
    gains: tuple[tuple[str, tuple[float, ...]], ...]
    location: Location

    def gain(self, key: str) -> tuple[float, ...] | None:
        return dict(self.gains).get(key)


def _numbers(node: Node, n: int, key: str, bound: float) -> tuple[float, ...]:
    """A positive number for every joint, or a list of n of them, each at most `bound`."""
    values = tuple(item.number() for item in node.sequence(n)) if node.is_sequence() else (node.number(),) * n
    if any(not 0 < v <= bound for v in values):
        raise node.error(f"{key} must be positive and at most {bound:g} for every joint, found {list(values)}")
    return values


def _signed(node: Node, n: int, key: str) -> tuple[float, ...]:
    """passivity's K_T: B_θ = B / (1 + K_T) must stay positive, so K_T > −1 (and at most MAX_GAIN)."""
    values = tuple(item.number() for item in node.sequence(n)) if node.is_sequence() else (node.number(),) * n
    if any(not -1 < v <= MAX_GAIN for v in values):
        raise node.error(f"{key} must be in (-1, {MAX_GAIN:g}] for every joint (the motor inertia the loop sees, "
                         f"B / (1 + {key}), positive), found {list(values)}")
    return values


def _per_block(node: Node, key: str) -> tuple[float, ...]:
    """robust_fl's rho (≥ 0; 0 is the feedback-linearization law) and epsilon (> 0): one number, or one per
    output block (q; k or sigma), whose count the laws stage checks."""
    values = tuple(item.number() for item in node.sequence()) if node.is_sequence() else (node.number(),)
    low_ok = (lambda v: v >= 0) if key == "rho" else (lambda v: v > 0)
    if not values or any(not (low_ok(v) and v <= MAX_GAIN) for v in values):
        sign = "at least 0" if key == "rho" else "positive"
        raise node.error(f"{key} must be {sign} and at most {MAX_GAIN:g} for every output block, found {list(values)}")
    return values


def _gains(law: str, node: Node, n: int) -> tuple[tuple[str, tuple[float, ...]], ...]:
    fields = node.mapping(EXTRA_LAWS[law])
    if law == "robust_fl":
        return tuple((key, _per_block(item, key)) for key, item in fields.items())
    if ("kp" in fields or "kd" in fields) and ("omega" in fields or "zeta" in fields):  # (PD laws)
        raise node.error(f"give {law}'s kp and kd, or its omega and zeta, not both")
    bounds = {"omega": MAX_OMEGA, "zeta": 10.0}
    return tuple((key, _signed(item, n, key) if (law, key) == ("passivity", "kt") else
                  _numbers(item, n, key, bounds.get(key, MAX_GAIN))) for key, item in fields.items())


def parse(node: Node | None, family: str, n: int) -> tuple[tuple[LawDeclaration, ...], tuple[str, ...]]:
    """The declared laws beyond the family's own (empty when `control.laws` is not given), and the names of
    every declared law in order (the first is `controller`; the family's own among them where declared)."""
    fields = dict(node.entries()) if node is not None and node.is_mapping() else {}
    if "laws" not in fields:
        if "gains" in fields:
            raise fields["gains"].error("control.gains are the gains of the laws of control.laws, which is not given")
        return (), ()
    own, items = OWN_LAW[family], fields["laws"].sequence()
    names = [item.string() for item in items]
    known = (own, *EXTRA_LAWS)
    for item, name in zip(items, names):
        if name not in known:
            raise item.error(f"unknown law '{name}' for the {family} family", f"The laws: {', '.join(known)}.")
        if names.count(name) > 1:
            raise item.error(f"the law '{name}' is declared twice")
    if not names:
        raise fields["laws"].error("control.laws is empty: name at least one law (the first is `controller`)")
    extra = [(item, name) for item, name in zip(items, names) if name != own]
    given = fields["gains"].mapping(tuple(name for _, name in extra)) if "gains" in fields else {}
    declared = tuple(LawDeclaration(name, _gains(name, given[name], n) if name in given else (), item.location)
                     for item, name in extra)
    return declared, tuple(names)
