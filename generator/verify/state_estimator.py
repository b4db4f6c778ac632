"""The state estimator's noise-free convergence (`laws.state_estimator`): the compiled estimator, fed the exact
measurements h(x) of the model's own motion, must reach the state.

From a sampled state at rest (rates zero), under the static input of the design configuration plus small
sampled inputs (a stiffness actuator's input holds its k), held sample by sample and acting
`delay` samples after they were computed (as the estimator assumes), the plant is the model's dynamics
(RK4, SUBSTEPS per sample of 1 / rate). After SAMPLES samples the largest |x_hat − x| over the last
TAIL samples, x the state the input then acts on (d samples ahead), relative to max(1, max |x|), must be
within the tolerance: what remains is the estimator's one RK4 step per sample, O((ω T)⁵) of the fastest
excited mode, which its gain corrects every sample.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..families.model import BuiltModel
from ..laws.gains import rest_point
from ..laws.motor_side import motor_side
from ..laws.state_estimator import INIT, STEP, measurement, rate_rows, rk4_steps
from ..spec.sampling import Sampler
from .ccompile import Library
from .results import measured, worst

SAMPLES, TAIL, SUBSTEPS = 400, 50, 10
CONVERGENCE_TOLERANCE = 1e-4
INPUT_SCALE = 0.05  # of the inputs' ranges


def _sample_map(model: BuiltModel, period: float) -> ca.Function:
    """x_next(x, u, p): SUBSTEPS classical RK4 steps of the model's dynamics over `period`."""
    dynamics = model.function("dynamics")
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    p = [ca.SX.sym("p", len(model.parameter_defaults))] if model.parameter_defaults else []
    y = rk4_steps(dynamics, x, u, p, period, SUBSTEPS)
    return ca.Function("sample", [x, u] + p, [y, measurement(model, y, p)])


def state_estimator(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """The worst relative error over the tail, over two sampled starts."""
    spec = model.spec
    period, delay = 1.0 / spec.control_rate, spec.sensors.delay
    advance = _sample_map(model, period)
    x_sym = ca.SX.sym("x", advance.size1_in(0))
    p_sym = [ca.SX.sym("p", len(model.parameter_defaults))] if model.parameter_defaults else []
    h = ca.Function("h", [x_sym] + p_sym, [measurement(model, x_sym, p_sym)])
    u_rest = rest_point(model, motor_side(model))[1]  # what holds the arm at the design configuration
    errors = []
    for _ in range(min(samples, 2)):
        p = [sampler.parameters()] if model.parameter_defaults else []
        x = sampler.state()[:advance.size1_in(0)] * (1 - rate_rows(model))  # at rest
        inputs = [u_rest + INPUT_SCALE * sampler.value("u", advance.size1_in(1)) for _ in range(SAMPLES)]  # computed at k
        held = [np.zeros(advance.size1_in(1))] * delay + inputs  # held[j]: what acts over [t_j, t_j+1], u_(j−d)
        s = lib.call(INIT, np.array(h(x, *p)).ravel(), *p)[0]
        states, estimates = [x], []
        for k in range(SAMPLES):
            x, meas = (np.array(v).ravel() for v in advance(x, held[k], *p))
            states.append(x)
            s, x_hat = lib.call(STEP, s, meas, inputs[k], *p)  # x_hat: the state u_(k+1) will act on
            estimates.append(x_hat)
        scale = max(1.0, float(np.max(np.abs(states))))
        tail = range(SAMPLES - TAIL - delay, SAMPLES - delay)  # estimates[k] is of states[k + 1 + d]
        errors.append(max(float(np.max(np.abs(estimates[k] - states[k + 1 + delay]))) for k in tail) / scale)
    return [measured(f"{STEP}: x_hat reaches the state (noise-free, {SAMPLES} samples, delay {delay})",
                     worst(errors), CONVERGENCE_TOLERANCE)]
