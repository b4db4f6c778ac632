"""Checks of the complete model's `plant_dynamics` and `energy` (DESIGN 8.3) on compiled code.

- Energy balance: along ẋ = plant_dynamics(x, τ), dE/dt = power = τᵀθ̇ − q̇ᵀ D q̇ − θ̇ᵀ D_m θ̇
  (central differences of `energy` along the flow, Richardson). E holds the links' and rotors'
  kinetic energy ½ vᵀ [[M, S], [Sᵀ, B]] v, gravity and the springs, so a coupling term S(q) or a
  velocity term N(q, q̇, θ̇) with a wrong sign or factor breaks the balance.
- With a dynamic extension: the plant rows of `dynamics(x_e, w)` are `plant_dynamics(x, u)` at
  the plant input u of `compensator(x_e, w)`.
"""

from __future__ import annotations

from ..families.model import BuiltModel
from ..spec.sampling import PLANT_STATE, Sampler
from .ccompile import Library
from .consistency import FD_TOLERANCE, IDENTITY_TOLERANCE, caller, derivative
from .results import measured, relative_error, worst


def plant(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    call = caller(lib, model)

    def balance() -> float:
        x, u, p = sampler.value("x_plant", 0), sampler.value("u_plant", 0), sampler.parameters()
        dx = call("plant_dynamics", x, u, p=p)[0]
        rate = derivative(lambda t: call("energy", x + t * dx, u, p=p)[0])
        power = call("energy", x, u, p=p)[1]
        return relative_error(rate, power)

    def extended() -> float:
        x, w, p = sampler.state(), sampler.value("u", 0), sampler.parameters()
        u = call("compensator", x, w, p=p)[0]
        size = len(PLANT_STATE[model.spec.family]) * model.spec.n
        return relative_error(call("dynamics", x, w, p=p)[0][:size], call("plant_dynamics", x[:size], u, p=p)[0])

    results = [measured("energy: dE/dt along plant_dynamics = power (FD)", worst(balance() for _ in range(samples)),
                        FD_TOLERANCE)]
    if model.has("compensator"):
        results.append(measured("dynamics = plant_dynamics at the compensator's u (plant rows)",
                                worst(extended() for _ in range(samples)), IDENTITY_TOLERANCE))
    return results

