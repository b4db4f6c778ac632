"""The `sensors` section (DESIGN 9.3): what the controller measures of the arm, and how well.

    sensors:
      theta: {resolution: 1.2e-7}   # motor encoders (required): rad (m) per count on the link side of the gear
      q:     {resolution: 1.0e-5}   # optional link encoders
      tau_j: {noise: 0.05}          # optional joint torque sensors: N m (N), standard deviation
      noise: {theta: 1.0e-6}        # optional extra Gaussian noise per measured block (its standard deviation)
      delay: 1                      # samples between the measurement and the input it acts on (0 to 5)
      process_noise: 0.5            # optional: the estimator's unmodelled torque per input, N m (N)

The motor encoders measure the motor positions of the family's state: θ (elastic, vsa), the pair's p
and s (antagonistic: both motors), q itself (rigid, whose motors drive the links); joint torque
sensors the torque the transmission puts on each link (`families.observer.link_force`), so an
elastic or vsa arm, not a rigid one. A resolution r quantizes to the nearest multiple of r (noise of
variance r²/12 to the estimator); `process_noise` defaults to 10 % of the static input at the design
configuration (at least 0.01 in the input's unit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import Location
from .yamlnode import Node

MOTOR_BLOCKS = {"rigid": ("q",), "elastic": ("theta",), "vsa": ("theta",), "antagonistic": ("p", "s")}
MAX_DELAY = 5  # samples: beyond, the prediction through the model is the law's problem, not a delay
MAX_RESOLUTION = 1.0  # rad or m per count: coarser is not an encoder


@dataclass(frozen=True)
class Sensors:
    """What is measured: per block (the family's motor blocks, q, tau_j) its quantization step (0: none) and its
    Gaussian noise std; the delay in samples; the estimator's process noise (None: its default)."""

    blocks: tuple[tuple[str, float, float], ...]  # (block, resolution, noise std), in the order of `meas`
    delay: int = 0
    process_noise: float | None = None
    location: Location | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _, _ in self.blocks)


def _positive(node: Node, key: str, bound: float) -> float:
    value = node.number()
    if not (math.isfinite(value) and 0 < value <= bound):
        raise node.error(f"{key} must be positive and at most {bound:g}, found {value:g}")
    return value


def parse(node: Node | None, family: str) -> Sensors | None:
    """The `sensors` section, or None where it is not given (the laws then take the state itself)."""
    if node is None:
        return None
    if family not in MOTOR_BLOCKS:
        raise node.error(f"sensors are not supported for the {family} family yet",
                         f"The families with sensors: {', '.join(MOTOR_BLOCKS)}.")
    fields = node.mapping(("theta", "q", "tau_j", "noise", "delay", "process_noise"), ("theta",))
    if family == "rigid" and "q" in fields:
        raise fields["q"].error("a rigid arm's motor encoders measure q already: give 'theta' only")
    if family == "rigid" and "tau_j" in fields:
        raise fields["tau_j"].error("a rigid arm has no transmission whose torque a joint torque sensor measures")
    resolution = {"theta": 0.0, "q": 0.0}
    for key in ("theta", "q"):
        if key in fields:
            given = fields[key].mapping(("resolution",), ("resolution",))
            resolution[key] = _positive(given["resolution"], f"sensors.{key}.resolution", MAX_RESOLUTION)
    torque_noise = 0.0
    if "tau_j" in fields:
        torque_noise = _positive(fields["tau_j"].mapping(("noise",), ("noise",))["noise"], "sensors.tau_j.noise", 1e6)
    measured = [(block, resolution["theta"]) for block in MOTOR_BLOCKS[family] if block != "q" or family == "rigid"]
    measured += [("q", resolution["q"])] if "q" in fields else []
    measured += [("tau_j", 0.0)] if "tau_j" in fields else []
    extra = {}
    if "noise" in fields:
        names = tuple(name for name, _ in measured) + ("theta",) * (family != "rigid")
        for key, item in fields["noise"].mapping(tuple(dict.fromkeys(names))).items():
            extra[key] = _positive(item, f"sensors.noise.{key}", 1e6)
    blocks = tuple((name, step, math.hypot(extra.get("theta" if name in MOTOR_BLOCKS[family] else name, 0.0),
                                           torque_noise if name == "tau_j" else 0.0)) for name, step in measured)
    delay = 0
    if "delay" in fields:
        delay = fields["delay"].integer()
        if not 0 <= delay <= MAX_DELAY:
            raise fields["delay"].error(f"sensors.delay must be 0 to {MAX_DELAY} samples, found {delay}")
    process = _positive(fields["process_noise"], "sensors.process_noise", 1e6) if "process_noise" in fields else None
    return Sensors(blocks, delay, process, node.location)
