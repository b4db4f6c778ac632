"""Checks of the linear parametrizations (`families.regressors`) on compiled code.

- `regressor`: at a sampled state x and input u, q̈ from the compiled `dynamics`, and
  Y(q, q̇, q̈) p + τ₀ equals the family's link force F(x, u) (the spring, pair or motor torque on the
  links; the CasADi graph the observer uses): the link equation M q̈ + N = F holds with the
  regressor's M q̈ + N, against dynamics derived through the articulated-body recursion.
- `feedforward_regressor`: Y p + τ_d0 equals the compiled feedforward's τ_d at the same inputs.
- `adaptive_step` (Slotine–Li): at an estimate π̂ (its params) its τ is M(q) q̈_r + N(q, q̇) − (C(q, q̇) +
  K_D) s from the compiled mass_matrix, bias and coriolis; and π̂⁺ = π̂ − dt Γ Yᵀ s with Y = ∂τ/∂π̂ by central
  differences (exact to rounding: τ is affine in π̂).
"""

from __future__ import annotations

import numpy as np

from ..families.model import BuiltModel
from ..families.regressors import FEEDFORWARD_TORQUE
from ..families.samples import arguments, evaluate
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import FD_TOLERANCE, IDENTITY_TOLERANCE, caller
from .results import measured, relative_error, worst


def regressors(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    n, call = model.spec.n, caller(lib, model)
    results = []
    if model.has("regressor"):
        dynamics = model.generated("dynamics")

        def link_equation() -> float:
            args = dict(zip((name for name, _, _ in dynamics.inputs), arguments(model, dynamics, sampler)))
            x, u, p = args["x"], args["u"], args.get(PARAMS)
            ddq = call("dynamics", x, u, p=p)[0][n:2 * n]
            y, tau0 = call("regressor", x[:n], x[n:2 * n], ddq, p=p)
            force = evaluate(model.link_force, [x, u] + ([p] if p is not None else []))[0]
            return relative_error(y.reshape(n, -1) @ p + tau0, force)
        results.append(measured("regressor: Y p + tau0 = F(x, u), the link force, at ddq = dynamics(x, u)",
                                worst(link_equation() for _ in range(samples)), IDENTITY_TOLERANCE))
    if model.has("feedforward_regressor"):
        generated = model.generated("feedforward_regressor")
        names = [name for name, _, _ in generated.inputs]
        torque = [name for name, _, _ in model.generated("feedforward").outputs].index(FEEDFORWARD_TORQUE)

        def feedforward() -> float:
            args = arguments(model, generated, sampler)
            y, tau0 = lib.call("feedforward_regressor", *args)
            tau_d = lib.call("feedforward", *args)[torque]
            return relative_error(y.reshape(n, -1) @ args[names.index(PARAMS)] + tau0, tau_d)
        results.append(measured("feedforward_regressor: Y p + tau_d0 = feedforward's tau_d",
                                worst(feedforward() for _ in range(samples)), IDENTITY_TOLERANCE))
    if model.has("adaptive_step"):
        results += adaptive(lib, model, sampler, samples)
    return results


def adaptive(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    gains, call = model.spec.adaptive, caller(lib, model)
    lam, kd, gamma = (np.array(v) for v in (gains.lam, gains.kd, gains.gamma))

    def draw():
        q, dq, q_d, dq_d, ddq_d = (sampler.range(name) for name in ("q", "dq", "q", "dq", "ddq"))
        s = dq - dq_d + lam * (q - q_d)
        return (q, dq, q_d, dq_d, ddq_d), s, ddq_d - lam * (dq - dq_d), sampler.parameters()

    def law() -> float:
        (q, dq, *rest), s, acceleration, p = draw()
        tau = lib.call("adaptive_step", q, dq, *rest, [1e-3], p)[0]
        mass, bias = call("mass_matrix", q, p=p)[0], call("bias", q, dq, p=p)[0]
        expected = mass @ acceleration + bias - (call("coriolis", q, dq, p=p)[0] + np.diag(kd)) @ s
        return relative_error(tau, expected)

    def update() -> float:
        args, s, _, p = draw()
        dt = 1e-3
        tau, following = lib.call("adaptive_step", *args, [dt], p)
        step = 1e-3 * max(1.0, float(np.max(np.abs(p))))
        y = np.column_stack([(lib.call("adaptive_step", *args, [dt], p + step * e)[0]
                              - lib.call("adaptive_step", *args, [dt], p - step * e)[0]) / (2 * step)
                             for e in np.eye(len(p))])
        return relative_error(following - p, -dt * gamma * (y.T @ s))
    return [measured("adaptive_step: tau = M ddq_r + N - (C + Kd) s (params: the estimate)",
                     worst(law() for _ in range(samples)), IDENTITY_TOLERANCE),
            measured("adaptive_step: params_next = params - dt Gamma (dtau/dparams)^T s (FD)",
                     worst(update() for _ in range(samples)), FD_TOLERANCE)]
