"""`control.estimate`: runtime parameters the controller estimates on line (the laws stage's
`parameter_estimator`, `laws.estimation`).

    runtime_parameters: {kappa1: 1.0, kappa2: 1.0}
    antagonistic: {..., stiffness_scale: [kappa1, kappa2]}
    control:
      estimate:
        params: [kappa1, kappa2]   # runtime parameters estimated (the others stay at the controller's values)
        rows: [dp, ds]             # optional: the state blocks whose rates it reads (default: the motors')
        forgetting_time: 5.0       # optional, s: older samples weigh exp(-age / time) (default: never forgotten)

The estimate comes from the motor-side rows of ẋ = f(x, u, p) by recursive least squares: the
link's rows hold the mass and inertia errors a real arm has, the motors' do not (DESIGN 9.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import Location
from .yamlnode import Node

# the rate blocks each family may read (the rows of ẋ that are their accelerations), and the default ones
ROWS = {"rigid": ("dq",), "elastic": ("dq", "dtheta"), "vsa": ("dq", "dtheta"), "antagonistic": ("dq", "dp", "ds"),
        "mixed": ("dq", "dtheta")}
DEFAULT_ROWS = {"rigid": ("dq",), "elastic": ("dtheta",), "vsa": ("dtheta",), "antagonistic": ("dp", "ds"),
                "mixed": ("dtheta",)}
MAX_FORGETTING_TIME = 1e6  # s: beyond, the same as never forgetting


@dataclass(frozen=True)
class Estimation:
    """What `control.estimate` declares: the runtime parameters estimated (names, in the params order), the
    rate blocks read, and the forgetting time constant (None: recursive least squares without forgetting)."""

    params: tuple[str, ...]
    rows: tuple[str, ...]
    forgetting_time: float | None = None
    location: Location | None = None  # where it is declared, for the laws stage's messages


def parse(node: Node | None, family: str, runtime: tuple[str, ...]) -> Estimation | None:
    """`control.estimate` of the control section `node`, or None where it is not given."""
    item = dict(node.entries()).get("estimate") if node is not None and node.is_mapping() else None
    if item is None:
        return None
    fields = item.mapping(("params", "rows", "forgetting_time"), ("params",))
    entries = fields["params"].sequence()
    names = [entry.string() for entry in entries]
    for entry, name in zip(entries, names):
        if name not in runtime:
            raise entry.error(f"'{name}' is not a runtime parameter of the model",
                              f"The runtime parameters: {', '.join(runtime) or 'none'}.")
        if names.count(name) > 1:
            raise entry.error(f"'{name}' is estimated twice")
    if not names:
        raise fields["params"].error("control.estimate.params is empty: name the runtime parameters to estimate")
    rows = DEFAULT_ROWS[family]
    if "rows" in fields:
        items = fields["rows"].sequence()
        rows = tuple(entry.string() for entry in items)
        for entry, row in zip(items, rows):
            if row not in ROWS[family]:
                raise entry.error(f"'{row}' is not a rate block of the {family} family's state",
                                  f"The blocks: {', '.join(ROWS[family])}.")
        if not rows or len(set(rows)) != len(rows):
            raise fields["rows"].error("control.estimate.rows must name each block once, at least one")
    forgetting = None
    if "forgetting_time" in fields:
        forgetting = fields["forgetting_time"].number()
        if not (math.isfinite(forgetting) and 0 < forgetting <= MAX_FORGETTING_TIME):
            raise fields["forgetting_time"].error(
                f"forgetting_time must be positive and at most {MAX_FORGETTING_TIME:g} s, found {forgetting:g}")
    return Estimation(tuple(sorted(names, key=runtime.index)), rows, forgetting, item.location)
