"""Checks of the laws stage's laws on compiled code (`laws.pd`), each at the point its math pins down:

    feedforward_pd at x_d = (q_d, q̇_d, θ_d, θ̇_d) + δ:  u = sat(τ_d − K_P δθ − K_D δθ̇)
    motor_pd at x̄ = (q_d, 0, θ̄_d, 0) + δ:              u = sat(τ̄_d − K_P δθ − K_D δθ̇)
    motor_pd's equilibrium:                          dynamics(x̄, τ̄_d) = 0 (the static solution)

with θ_d, θ̇_d, τ_d (θ̄_d, τ̄_d: at rest) from the compiled feedforward (inverse_dynamics on a rigid
arm, θ = q), K_P, K_D the manifest's gains and sat the limits; δ = 0 and a seeded δ in the
deflection and speed ranges: the law's reference, its gains and its signs are each checked.
"""

from __future__ import annotations

import numpy as np

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..laws.law import torque_bound
from ..laws.motor_side import motor_side
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import IDENTITY_TOLERANCE, caller
from .results import measured, relative_error, worst


def _clip(u: np.ndarray, bound) -> np.ndarray:
    return u if bound is None else np.clip(u, -np.array(bound), np.array(bound))


def laws(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    side = motor_side(model)
    call = caller(lib, model)
    n, bound = model.spec.n, torque_bound(model.spec)
    reference_inputs = [name for name, _, _ in side.reference.inputs if name != PARAMS]
    results = []
    for law in model.laws:
        regulation = law.name == "motor_pd"
        kp, kd = (np.array(dict(law.gains)[key]) for key in ("kp", "kd"))
        identity, equilibrium = [], []
        for k in range(samples):
            values = {name: sampler.value(name, n) for name in side.jets + (LOAD_INPUT,)}
            if regulation:
                values |= {name: np.zeros(n) for name in side.jets[1:]}
            p = sampler.parameters()
            out = call(side.reference.name, *[values[name] for name in reference_inputs], p=p)
            named = dict(zip([name for name, _, _ in side.reference.outputs], out))
            theta = named[side.outputs[0]] if side.outputs[0] else values["q_d"]
            dtheta = named[side.outputs[1]] if side.outputs[1] else values["dq_d"]
            u_d = named[side.outputs[2]]
            x = np.concatenate([values["q_d"], values["dq_d"]] + ([theta, dtheta] if side.motor else []))
            delta = (np.zeros(n), np.zeros(n)) if k % 2 == 0 else (sampler.range("deflection") if side.motor else
                                                                   sampler.range("q") * 0.01, sampler.range("dq") * 0.1)
            x[side.motor:side.motor + n] += delta[0]
            x[side.rate:side.rate + n] += delta[1]
            inputs = [name for name, _, _ in model.generated(law.function).inputs if name not in ("x", PARAMS)]
            u = call(law.function, x, *[values[name] for name in inputs], p=p)[0]
            identity.append(relative_error(u, _clip(u_d - kp * delta[0] - kd * delta[1], bound)))
            if regulation and k % 2 == 0 and np.array_equal(_clip(u_d, bound), u_d):
                dx = call("dynamics", x, u_d, p=p)[0]
                equilibrium.append(relative_error(dx, np.zeros_like(dx), u_d))
        point = "x_bar = (q_d, 0, theta_bar, 0)" if regulation else "x_d = (q_d, dq_d, theta_d, dtheta_d)"
        reference = "tau_bar" if regulation else "tau_d"
        results.append(measured(f"{law.function} at {point} + delta = sat({reference} - K_P dtheta - K_D ddtheta)",
                                worst(identity), IDENTITY_TOLERANCE))
        if regulation:
            results.append(measured(f"{law.function}'s equilibrium: dynamics(x_bar, tau_bar) = 0",
                                    worst(equilibrium), IDENTITY_TOLERANCE))
    return results
