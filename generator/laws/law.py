"""The record of one generated law (the manifest's `laws` entry, DESIGN 9.2) and the input bound every law keeps."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..spec.schema import ModelSpec


@dataclass(frozen=True)
class Law:
    """A law of the model: `function` is its generated function (`controller_<name>`), `kind` regulation or
    tracking, `uses` the model quantities it is built from, `gains` its per-joint gains and `rules` how
    each was chosen (given in the model file, or the derived default's rule with its numbers)."""

    name: str
    function: str
    kind: str
    uses: tuple[str, ...]
    gains: tuple[tuple[str, tuple[float, ...]], ...]
    rules: tuple[tuple[str, str], ...]

    def as_dict(self) -> dict:
        return {"name": self.name, "function": self.function, "kind": self.kind, "uses": list(self.uses),
                "gains": {key: list(values) for key, values in self.gains}, "rules": dict(self.rules)}


def torque_bound(spec: ModelSpec, name: str = "tau") -> tuple[float, ...] | None:
    """ū per joint of the input `name` from `limits` (inf where a joint has none), or None without any."""
    bound = [float("inf")] * spec.n
    found = False
    for limit in spec.limits:
        if limit.name == name:
            found = True
            for joint, value in zip(limit.joints, limit.bound):
                bound[joint] = value
    return tuple(bound) if found else None


def channel_bound(spec: ModelSpec, channel) -> tuple[float, ...] | None:
    """ū of a channel's input block over its joints (`motor_side.Channel`), or None without a limit on it."""
    bound = torque_bound(spec, channel.block)
    return None if bound is None else tuple(bound[j] for j in channel.joints)


def saturated(u: ca.SX, bound: tuple[float, ...] | None) -> ca.SX:
    """min(max(u, −ū), ū) per entry: the law's command kept within the actuator's limits (a feedback part
    beyond them would only be clipped by the amplifier; the law says so itself, and its C never asks
    for more). Entries without a limit pass unchanged."""
    if bound is None:
        return u
    rows = [u[i] if bound[i] == float("inf") else ca.fmin(ca.fmax(u[i], -bound[i]), bound[i]) for i in range(u.numel())]
    return ca.vertcat(*rows)
