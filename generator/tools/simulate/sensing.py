"""What the controller sees of a run with `sensors` (DESIGN 9.3): the plant's measurements, quantized and
noisy, the generated estimator's state, and the input delay.

Per sample i: meas_i = quantize(h(x_i)) + v_i (h the plant model's measurement: its own springs' torque,
each block rounded to its resolution, v seeded Gaussian of the declared std); x̂ from estimator_init at
i = 0, then estimator_step(s, meas_i, u_(i−1)); the law runs at x̂, and its u_i reaches the plant d samples
later (zeros before the first: the estimator assumes so too). Without sensors every call passes through.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...families.model import BuiltModel
from ...laws.state_estimator import INIT, STEP, measurement
from ...verify.ccompile import Library


class Sensing:
    """The sensor model and the estimator of one run."""

    def __init__(self, model: BuiltModel, plant_model: BuiltModel, library: Library, p_plant: np.ndarray,
                 p_ctrl: np.ndarray, steps: int, seed: int):
        sensors = model.spec.sensors
        self.active = sensors is not None and STEP in library.functions
        if not self.active:
            return
        self.library, self.p = library, [p_ctrl] if len(p_ctrl) else []
        nx = model.function("dynamics").size1_in(0)
        x, p = ca.SX.sym("x", nx), ca.SX.sym("p", len(p_plant))  # (an empty p where the plant has none)
        self.h = ca.Function("measure", [x, p], [measurement(plant_model, x, [p] if len(p_plant) else [])])
        self.p_plant = p_plant
        n = model.spec.n
        self.step = np.concatenate([np.full(n, step) for _, step, _ in sensors.blocks])
        self.std = np.concatenate([np.full(n, std) for _, _, std in sensors.blocks])
        self.rng = np.random.default_rng(seed + 7919)
        self.delay, self.state, self.last_u = sensors.delay, None, None
        self.queue: list[np.ndarray] = []
        self.x_hat = np.full((steps, nx), np.nan)

    def for_c(self) -> tuple | None:
        """(h(x, p_plant), per entry its quantization step and noise std) for the C loop; None without sensors."""
        return (self.h, self.step, self.std) if self.active else None

    def measure(self, x: np.ndarray) -> np.ndarray:
        """meas of the plant state x: quantized to each block's resolution, with its noise."""
        y = np.array(self.h(x, self.p_plant)).ravel()
        y = np.where(self.step > 0, np.round(y / np.where(self.step > 0, self.step, 1.0)) * self.step, y)
        return y + self.std * self.rng.standard_normal(y.size) if np.any(self.std > 0) else y

    def observe(self, i: int, x: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """What the law runs at sample i: x̂ (the estimator's, d samples ahead), or `measured` without sensors."""
        if not self.active:
            return measured
        meas = self.measure(x)
        if i == 0:
            self.state = self.library.call(INIT, meas, *self.p)[0]
            x_hat = self.state[:self.x_hat.shape[1]]
        else:
            self.state, x_hat = self.library.call(STEP, self.state, meas, self.last_u, *self.p)
        self.x_hat[i] = x_hat
        return x_hat

    def hold(self, u: np.ndarray) -> np.ndarray:
        """The input the plant gets now: u of d samples ago (zeros before the first), u itself without delay."""
        if not self.active:
            return u
        self.last_u = u
        if not self.delay:
            return u
        self.queue.append(u)
        return self.queue.pop(0) if len(self.queue) > self.delay else np.zeros_like(u)

    def estimation_error(self, x: np.ndarray, blocks, mask: np.ndarray) -> dict[str, float]:
        """Per state block the max |x̂ − x| over the samples of `mask` (x̂_i is of x_(i+d))."""
        done = min(len(self.x_hat), len(x) - self.delay)
        error = np.abs(self.x_hat[:done] - x[self.delay:self.delay + done])
        keep = mask[:done] & np.all(np.isfinite(error), axis=1)
        return {b.name: float(np.max(error[keep][:, b.offset:b.offset + b.size])) if keep.any() else float("nan")
                for b in blocks if b.offset + b.size <= error.shape[1]}
