"""The parameter estimator's noise-free convergence (`laws.estimation`): on the model's own dynamics at
parameters p* whose estimated entries differ from the controller's (nominal; the others sampled), the
compiled estimator must reach p*.

From a sampled state, under a sampled constant input held sample by sample (the loop's zero-order
hold), the plant is the model's dynamics at p* (classical RK4, SUBSTEPS per sample of PERIOD); the
estimator starts at the controller's values p_c and is stepped at each sample. After SAMPLES samples its
estimate must be p* to within the tolerance, relative: with exact measurements only the O(T²) of the
midpoint difference quotient and the prior's weight remain (at the control rate the first is that of
the plant's fastest excited mode, (ω T)² / 24: a sampled state with a deflection far from rest
excites the motors' spring modes, which a closed loop keeps quiet).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..families.model import BuiltModel
from ..laws.estimation import INIT, STEP
from ..laws.state_estimator import rk4_steps
from ..spec.sampling import Sampler
from .ccompile import Library
from .results import measured, worst

SAMPLES, SUBSTEPS = 40, 10
PERIOD = 1e-4  # s: the midpoint quotient's O((ω T)²) bias (5e-4 at 1 kHz on a 112 rad/s motor mode) below 1e-5
CONVERGENCE_TOLERANCE = 1e-4
OFFSET = (1.12, 0.9)  # p*: the estimated entries' nominal values times these, alternately (inside the checked range)


def sample_map(dynamics: ca.Function, period: float) -> ca.Function:
    """x_next(x, u, p): SUBSTEPS classical RK4 steps of `dynamics` over `period`, u held."""
    x, u, p = (ca.SX.sym(name, dynamics.size1_in(k)) for k, name in enumerate(("x", "u", "p")))
    return ca.Function("sample", [x, u, p], [rk4_steps(dynamics, x, u, [p], period, SUBSTEPS)])


def estimation(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """|p̂ − p*| / |p*| after SAMPLES steps, worst over `samples` starts (at most 4: each a short simulation)."""
    spec = model.spec
    dynamics = model.function("dynamics")
    index = [spec.runtime_names.index(name) for name in spec.estimation.params]
    dt, advance = PERIOD, sample_map(dynamics, PERIOD)
    errors = []
    for _ in range(min(samples, 4)):
        p_c, nominal = sampler.parameters(), np.array(model.parameter_defaults)
        p_c[index] = nominal[index]  # the estimate starts at the nominal values, the plant's are off them
        p_star = p_c.copy()
        for k, i in enumerate(index):
            p_star[i] *= OFFSET[k % 2]
        x = sampler.state()[:dynamics.size1_in(0)]
        u = 0.1 * sampler.value("u", dynamics.size1_in(1))
        e = lib.call(INIT, x, p_c)[0]
        estimate = p_c
        for _ in range(SAMPLES):
            x = np.array(advance(x, u, p_star)).ravel()
            if not np.all(np.isfinite(x)):
                break
            e, estimate = lib.call(STEP, e, x, u, [dt], p_c)
        errors.append(float(np.max(np.abs(estimate[index] - p_star[index]) / np.abs(p_star[index]))))
    return [measured(f"{STEP} reaches the plant's {', '.join(spec.estimation.params)} (noise-free, {SAMPLES} samples)",
                     worst(errors), CONVERGENCE_TOLERANCE)]
