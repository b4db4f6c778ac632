"""Seeded random points inside a model's declared ranges, chosen by argument name."""

from __future__ import annotations

import numpy as np

from .experiment import STATE_BLOCKS
from .outputs import PARAMS
from .schema import ModelSpec
from .scope import CHECKED_SCALE

# argument name -> the declared range it is drawn from
_RANGE_OF = {"q": "q", "q_d": "q", "dq": "dq", "dq_d": "dq", "ddq": "ddq", "ddq_d": "ddq", "tau": "tau",
             "q3_d": "q3", "q4_d": "q4",
             "k": "k", "k_d": "k", "dk": "dk", "dk_d": "dk", "ddk_d": "ddk", "u_k": "ddk",
             "sigma_d": "sigma", "dsigma_d": "dsigma", "ddsigma_d": "ddsigma"}


EXTRA_STATE_SCALE = 10.0  # compensator states of an extended model: uniform in ±this

PLANT_STATE = {"elastic": ("q", "dq", "theta", "dtheta"), "vsa": ("q", "dq", "theta", "dtheta"),
               "antagonistic": ("q", "dq", "p", "dp", "s", "ds")}
PLANT_INPUT = {"elastic": ("tau",), "vsa": ("tau", "k"), "antagonistic": ("tau", "tau_k")}


# The special points of the declared ranges (`Sampler(..., at=...)`): where a formula is often singular
# and seldom sampled at random, the home position q = 0 first of all (log(abs(q1)) passed every random
# sample and failed at home).
SPECIAL_POINTS = ("zero", "centre", "low", "high")


class Sampler:
    """`extra`: state blocks beyond the family's (name, size), e.g. the compensator states ξ of a
    model linearized by dynamic feedback, drawn uniformly in ±EXTRA_STATE_SCALE. With `at` one of
    SPECIAL_POINTS every declared range gives that point instead of a draw (zero: 0 clipped to the
    range; centre; the low or high end) and the runtime parameters their nominal values."""

    def __init__(self, spec: ModelSpec, seed: int, extra: tuple[tuple, ...] = (), at: str | None = None):
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.extra = tuple(e[:2] for e in extra)
        self.inputs_of = {e[0]: e[2] for e in extra if len(e) > 2}  # ξ entries that are plant inputs
        self.at = at

    def range(self, name: str) -> np.ndarray:
        """Uniform in the declared per-joint range of `name` (or its special point `at`)."""
        pairs = np.array(self.spec.range(name))
        lo, hi = pairs[:, 0], pairs[:, 1]
        if self.at is not None:
            return {"zero": np.clip(0.0, lo, hi), "centre": 0.5 * (lo + hi), "low": lo, "high": hi}[self.at]
        return self.rng.uniform(lo, hi)

    def parameters(self) -> np.ndarray:
        """Runtime parameters: the nominal values scaled by a factor in CHECKED_SCALE, [0.5, 1.5] (nominal at a
        special point)."""
        nominal = np.array([v for _, v in self.spec.runtime_parameters], dtype=float)
        return nominal if self.at is not None else nominal * self.rng.uniform(*CHECKED_SCALE, nominal.shape)

    def state(self, blocks: tuple[str, ...] | None = None) -> np.ndarray:
        """A state x: motor positions are link positions plus a deflection in its declared range."""
        extra = dict(self.extra) if blocks is None else {}
        physical = PLANT_STATE if self.spec.drive.design_model == "complete" else STATE_BLOCKS  # no k states
        blocks = blocks or physical[self.spec.family] + tuple(extra)
        q = self.range("q")
        draw = {"q": lambda: q, "dq": lambda: self.range("dq"), "dtheta": lambda: self.range("dq"),
                "theta": lambda: q + self.range("deflection"), "k": lambda: self.range("k"),
                "dk": lambda: self.range("dk"), "p": lambda: q - self.range("deflection"),
                "dp": lambda: self.range("dq"), "s": lambda: self.range("s"), "ds": lambda: self.range("ds")}
        draw |= {name: (lambda size=size, name=name: self._extra(name, size)) for name, size in extra.items()}
        if self.spec.transmissions:  # a mixed arm: each block over its joints only
            draw |= {"tau_r": lambda: self.range("tau"), "dtau_r": lambda: self.range("dtau")}
            return np.concatenate([draw[b]()[list(self.joints_of(b))] for b in blocks])
        return np.concatenate([draw[b]() for b in blocks])

    def _extra(self, name: str, size: int) -> np.ndarray:
        """Compensator states: uniform in ±EXTRA_STATE_SCALE, except those that are a plant input
        (ξ = u_j, e.g. the complete vsa model's k = τ_k), drawn from that input's range."""
        values = self.rng.uniform(-EXTRA_STATE_SCALE, EXTRA_STATE_SCALE, size)
        inputs = self.inputs_of.get(name, ())
        if any(j >= 0 for j in inputs):
            plant = self.value("u_plant", 0)
            values = np.array([plant[j] if j >= 0 else v for j, v in zip(inputs, values)])
        return values

    def joints_of(self, block: str) -> tuple[int, ...]:
        """The joints a block of a mixed arm's x or u holds (every joint for q, dq, v's q4)."""
        kinds = {"theta": ("elastic", "vsa"), "dtheta": ("elastic", "vsa"), "tau": ("elastic", "vsa"),
                 "k": ("vsa",), "dk": ("vsa",), "ddk": ("vsa",), "tau_r": ("rigid",), "dtau_r": ("rigid",),
                 "ddtau": ("rigid",)}.get(block, ("rigid", "elastic", "vsa"))
        return self.spec.joints(*kinds)

    def stacked(self, name: str) -> tuple[str, ...]:
        """The ranges an input u or a virtual input v stacks, by family."""
        vsa, antagonistic = self.spec.variable_stiffness, self.spec.antagonistic
        if self.spec.transmissions:
            return {"u": ("tau", "ddtau", "ddk"), "v": ("q4", "ddk")}[name]
        if antagonistic:
            top = "q3" if antagonistic.viscous else "q4"
            return {"u": ("tau", "tau_k"), "v": (top, "ddsigma")}[name]
        stiffness_input = ("ddk" if vsa.stiffness_model == "direct" else "tau",) if vsa else ()
        damped = any(a is not None and a.spring_damping for a in (self.spec.transmission, vsa))
        top = "ddq" if self.spec.family == "rigid" else "q3" if damped else "q4"
        return {"u": ("tau",) + stiffness_input, "v": (top,) + (("ddk",) if vsa else ())}[name]

    def value(self, name: str, size: int) -> np.ndarray:
        if name == PARAMS:
            return self.parameters()
        if name == "x":
            return self.state()
        if name == "x_plant":  # the physical state of the complete plant (no compensator states)
            return self.state(PLANT_STATE[self.spec.family])
        if name == "u_plant":  # the complete plant's input: motor torques (and the stiffness input k = τ_k)
            return np.concatenate([self.range(r) for r in PLANT_INPUT[self.spec.family]])
        if name == "dt":
            return self.rng.uniform(1e-4, 1e-2, size)
        if name == "L":  # observer gains, 1/s
            return self.rng.uniform(1.0, 100.0, size)
        if name in ("tau_ext", "tau_ext_hat"):
            return self.range("tau")
        if name in ("u", "v"):
            if self.spec.transmissions:
                return np.concatenate([self.range(r)[list(self.joints_of(r))] for r in self.stacked(name)])
            return np.concatenate([self.range(r) for r in self.stacked(name)])
        if name in _RANGE_OF:
            values = self.range(_RANGE_OF[name])
            if self.spec.transmissions and size != values.size:  # a mixed arm's k_d, dk_d, ...: its vsa joints
                values = values[list(self.joints_of(_RANGE_OF[name]))]
            return values
        return self.rng.uniform(-1.0, 1.0, size)
