"""Seeded random points inside a model's declared ranges, chosen by argument name."""

from __future__ import annotations

import numpy as np

from .spec import ModelSpec

# argument name -> the declared range it is drawn from
_RANGE_OF = {"q": "q", "q_d": "q", "dq": "dq", "dq_d": "dq", "ddq": "ddq", "ddq_d": "ddq", "tau": "tau", "u": "tau",
             "q3_d": "q3", "q4_d": "q4", "v": "q4"}
STATE_BLOCKS = {"rigid": ("q", "dq"), "elastic": ("q", "dq", "theta", "dtheta")}


class Sampler:
    def __init__(self, spec: ModelSpec, seed: int):
        self.spec = spec
        self.rng = np.random.default_rng(seed)

    def range(self, name: str) -> np.ndarray:
        """Uniform in the declared per-joint range of `name`."""
        pairs = np.array(self.spec.range(name))
        return self.rng.uniform(pairs[:, 0], pairs[:, 1])

    def parameters(self) -> np.ndarray:
        """Runtime parameters: the nominal values scaled by a factor in [0.5, 1.5]."""
        nominal = np.array([v for _, v in self.spec.runtime_parameters], dtype=float)
        return nominal * self.rng.uniform(0.5, 1.5, nominal.shape)

    def state(self, blocks: tuple[str, ...] | None = None) -> np.ndarray:
        """A state x: motor positions are link positions plus a deflection in its declared range."""
        blocks = blocks or STATE_BLOCKS[self.spec.family]
        q = self.range("q")
        draw = {"q": lambda: q, "dq": lambda: self.range("dq"), "dtheta": lambda: self.range("dq"),
                "theta": lambda: q + self.range("deflection")}
        return np.concatenate([draw[b]() for b in blocks])

    def value(self, name: str, size: int) -> np.ndarray:
        if name == "p":
            return self.parameters()
        if name == "x":
            return self.state()
        if name in _RANGE_OF:
            return self.range(_RANGE_OF[name])
        return self.rng.uniform(-1.0, 1.0, size)
