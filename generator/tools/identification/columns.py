"""The log columns of a model's state and input entries, as `vsagen simulate` writes them.

Every entry is `<block><i>` (`q1`, `dtheta2`, `tau1`, …), except on a mixed arm, whose plant receives
every joint's torque as `tau<joint>`: its compensator states tau_r (the rigid joints' torques, held
over each sample interval like any input) and its input block tau (the elastic and vsa joints' motor
torques) are logged under those names.
"""

from __future__ import annotations

from ...families.model import BuiltModel


def _renamed(model: BuiltModel) -> dict[tuple[str, str], tuple[int, ...]]:
    spec = model.spec
    return ({("x", "tau_r"): spec.joints("rigid"), ("u", "tau"): spec.joints("elastic", "vsa")}
            if spec.transmissions else {})


def column_names(model: BuiltModel, key: str) -> list[str]:
    """The column of each entry of the layout's `key` ("x" or "u")."""
    renamed = _renamed(model)
    return [f"tau{renamed[key, b.name][j] + 1}" if (key, b.name) in renamed else f"{b.name}{j + 1}"
            for b in dict(model.layout)[key] for j in range(b.size)]


def held_states(model: BuiltModel) -> tuple[int, ...]:
    """The state entries logged from the plant's held input (a mixed arm's tau_r)."""
    held = {name for key, name in _renamed(model) if key == "x"}
    return tuple(b.offset + j for b in dict(model.layout)["x"] if b.name in held for j in range(b.size))
