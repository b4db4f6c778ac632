"""Checks of the momentum observer (`families.observer`) on compiled code.

- `dynamics_load` adds M(q)⁻¹ τ_ext to q̈ and nothing else: Δ = dynamics_load(x, u, τ_ext) −
  dynamics(x, u) is zero outside its q̈ rows, and M(q) Δ_q̈, read off `observer_init`'s momentum
  M(q) q̇ at q̇ = Δ_q̈, is τ_ext.
- The discrete observer against the continuous filter: from a state at rest with the input held
  and a constant load, `dynamics_load` integrated by RK4 (RK4_SUBSTEPS per sample) and the
  observer fed every sample, τ̂_ext(t_k) = τ_ext (1 − e^{−L t_k}) at the sample times. The sample
  period is PERIOD, or 1/rate for the rate the modal analysis recommends where that is faster (ω_max T ≤
  0.3: a small stiff arm's elastic modes are not resolved at 1 kHz, and no discrete observer is then
  meant to run that slowly).
"""

from __future__ import annotations

import numpy as np

from ..families.model import BuiltModel
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import IDENTITY_TOLERANCE, caller
from .results import measured, relative_error, worst

PERIOD, SAMPLES_PER_RUN, RK4_SUBSTEPS, GAIN = 1e-3, 30, 20, 20.0
# measured on the shipped models at seeded states and inputs: 2e-6 to 7e-5 of the load, 4.1e-4 on
# panda_rigid under random torques up to its limits; forward Euler on p̂ misses by O(1) from such states
RESPONSE_TOLERANCE = 1e-3


def at_rest(model: BuiltModel, x: np.ndarray) -> np.ndarray:
    """x with every rate block (dq, dtheta, dk, …) set to zero."""
    out = x.copy()
    for block in dict(model.layout)["x"]:
        if block.name.startswith("d"):
            out[block.offset:block.offset + block.size] = 0.0
    return out


def period(model: BuiltModel) -> float:
    """The check's sample period: PERIOD, shortened to the recommended control rate's (families.modes)."""
    return PERIOD if model.modes is None else min(PERIOD, 1.0 / model.modes["recommended_rate_hz"])


def observer(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    n = model.spec.n
    call = caller(lib, model)
    dt = period(model)
    held = lib.functions["observer_step"].inputs[1][0] == "u"

    def load_enters_the_links() -> float:
        x, u, tau, p = sampler.state(), sampler.value("u", 0), sampler.value("tau_ext", 0), sampler.parameters()
        delta = call("dynamics_load", x, u, tau, p=p)[0] - call("dynamics", x, u, p=p)[0]
        velocity = x.copy()
        velocity[n:2 * n] = delta[n:2 * n]
        outside = np.concatenate([delta[:n], delta[2 * n:]])
        return max(relative_error(call("observer_init", velocity, p=p)[0][n:2 * n], tau),
                   float(np.max(np.abs(outside), initial=0.0)))

    def response() -> float:
        x, u, p = at_rest(model, sampler.state()), sampler.value("u", 0), sampler.parameters()
        tau = sampler.value("tau_ext", 0)
        gains, state = np.full(n, GAIN), call("observer_init", x, p=p)[0]
        h = dt / RK4_SUBSTEPS
        rate = lambda y: call("dynamics_load", y, u, tau, p=p)[0]  # noqa: E731
        error = 0.0
        for k in range(1, SAMPLES_PER_RUN + 1):
            for _ in range(RK4_SUBSTEPS):
                a = rate(x)
                b = rate(x + h / 2 * a)
                c = rate(x + h / 2 * b)
                x = x + h / 6 * (a + 2 * b + 2 * c + rate(x + h * c))
            state, estimate = call("observer_step", x, *([u] if held else []), state, gains, [dt], p=p)
            error = max(error, float(np.max(np.abs(estimate - tau * (1 - np.exp(-GAIN * k * dt))))))
        return error / max(float(np.max(np.abs(tau))), 1e-300)

    return [measured("dynamics_load = dynamics + M^-1 tau_ext in the ddq rows", worst(
                load_enters_the_links() for _ in range(samples)), IDENTITY_TOLERANCE),
            measured(f"observer: tau_ext_hat = tau_ext (1 - exp(-L t)), constant load, dt = {dt:.3g} s (vs load)",
                     worst(response() for _ in range(max(2, samples // 10))), RESPONSE_TOLERANCE)]
