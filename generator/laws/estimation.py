"""On-line estimation of declared runtime parameters (`control.estimate`): recursive least squares on
the motor-side rows of the model's dynamics, for the laws to run at the estimate (certainty equivalence).

With the input u held over [t_{k−1}, t_k] (the zero-order hold of the loop) and θ the estimated entries
of p, the rows r of ẋ = f(x, u, p) that are accelerations (`control.estimate.rows`, the motors' by
default) give, at the midpoint x_m = (x_{k−1} + x_k)/2,

    a_r = (v_r(t_k) − v_r(t_{k−1})) / T ≈ f_r(x_m, u, p),   linearized at the estimate θ̂:
    y = a_r − f_r(x_m, u, p̂) + J θ̂ ≈ J θ,   J = ∂f_r/∂θ (x_m, u, p̂),

the regression of θ one row φ = J_i at a time:

    g = P φᵀ / (1 + φ P φᵀ),   θ̂ ← θ̂ + g (y_i − φ θ̂),   P ← P − g φ P,

with P divided by λ = exp(−T / forgetting_time) once per sample when a forgetting time is declared. The
difference quotient at the midpoint is exact to O(T²) on the noise-free model. θ̂ starts at the
controller's values with P = diag((w θ₀)²), w = 0.5 (the half-width of the range the checks sample a
runtime parameter over), and stays within [0.5, 1.5] θ₀ (`CHECKED_SCALE`), where every generated
function was checked. Why the motor rows: the link's hold the arm's mass and inertia errors, the
motors' only their own inertia's (a bias ∝ the motor's acceleration, small where the reference is).

    parameter_estimator_init(x, params) -> e,   e = [x; θ̂; vec P]
    parameter_estimator_step(e, x, u, dt, params) -> (e_next, params_hat)

params_hat is params with the estimated entries at θ̂: the laws' and the observer's params input.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..errors import UserError
from ..families.model import BuiltModel, GeneratedFunction, make_function
from ..spec.outputs import PARAMS
from ..spec.scope import CHECKED_SCALE

INIT, STEP = "parameter_estimator_init", "parameter_estimator_step"
PRIOR_WIDTH = 0.5  # the prior standard deviation of θ, relative to its nominal value


def _rows(model: BuiltModel) -> list[int]:
    """The rows of ẋ the estimate reads: every entry of the declared rate blocks."""
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    return [b.offset + i for name in model.spec.estimation.rows for b in [blocks[name]] for i in range(b.size)]


def _regression(model: BuiltModel, x_prev, x, u, dt, p, theta, index: list[int]):
    """(y, J) of the rows at the midpoint: y = a_r − f_r(x_m, u, p̂) + J θ̂, J = ∂f_r/∂θ, p̂ = p at θ̂."""
    rows = _rows(model)
    dynamics = model.function("dynamics")
    xs, us, ps, ts = (ca.SX.sym(name, size) for name, size in (("x", dynamics.size1_in(0)), ("u", dynamics.size1_in(1)),
                                                               ("p", p.numel()), ("theta", theta.numel())))
    flow = dynamics(xs, us, substituted(ps, ts, index))
    f_rows = ca.vertcat(*[flow[r] for r in rows])
    f_r, j = ca.Function("rows", [xs, us, ps, ts], [f_rows, ca.jacobian(f_rows, ts)])((x_prev + x) / 2, u, p, theta)
    accelerations = ca.vertcat(*[(x[r] - x_prev[r]) / dt for r in rows])
    return accelerations - f_r + j @ theta, j


def substituted(p, theta, index: list[int]):
    """p with its entries `index` replaced by θ."""
    return ca.vertcat(*[theta[index.index(i)] if i in index else p[i] for i in range(p.numel())])


def _rls(theta, covariance, y, j, decay):
    """The row-by-row recursive least-squares update of (θ̂, P); P divided by `decay` first."""
    covariance = covariance / decay
    for i in range(y.numel()):
        phi = j[i, :]
        gain = covariance @ phi.T / (1 + phi @ covariance @ phi.T)
        theta = theta + gain * (y[i] - phi @ theta)
        covariance = covariance - gain @ (phi @ covariance)
    return theta, (covariance + covariance.T) / 2


def estimator_functions(model: BuiltModel) -> tuple[GeneratedFunction, GeneratedFunction]:
    """parameter_estimator_init and parameter_estimator_step of the model's `control.estimate`."""
    spec = model.spec
    declared = spec.estimation
    names = spec.runtime_names
    index = [names.index(name) for name in declared.params]
    nominal = ca.DM([dict((s.name, v) for s, v in spec.runtime_parameters)[name] for name in declared.params])
    m, dynamics = len(index), model.function("dynamics")
    nx, nu = dynamics.size1_in(0), dynamics.size1_in(1)
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym(PARAMS, len(names))
    e, dt = ca.SX.sym("e", nx + m + m * m), ca.SX.sym("dt")
    theta0 = ca.vertcat(*[p[i] for i in index])
    prior = ca.diag((PRIOR_WIDTH * theta0) ** 2)
    init = make_function(INIT, [("x", x), (PARAMS, p)], [("e", ca.vertcat(x, theta0, ca.vec(prior)))],
                         f"e = [x; theta0; vec diag(({PRIOR_WIDTH:g} theta0)^2)], theta0 the params' "
                         f"{', '.join(declared.params)}")
    x_prev, theta, covariance = e[:nx], e[nx:nx + m], ca.reshape(e[nx + m:], m, m)
    y, j = _regression(model, x_prev, x, u, dt, p, theta, index)
    decay = 1.0 if declared.forgetting_time is None else ca.exp(-dt / declared.forgetting_time)
    theta, covariance = _rls(theta, covariance, y, j, decay)
    low, high = CHECKED_SCALE
    theta = ca.fmin(ca.fmax(theta, low * nominal), high * nominal)
    estimate = substituted(p, theta, index)
    rows = ", ".join(declared.rows)
    step = make_function(STEP, [("e", e), ("x", x), ("u", u), ("dt", dt), (PARAMS, p)],
                         [("e_next", ca.vertcat(x, theta, ca.vec(covariance))), ("params_hat", estimate)],
                         f"recursive least squares of {', '.join(declared.params)} on the rows {rows} of dynamics: "
                         "y = (v - v_prev)/dt - f_r(x_mid, u, p_hat) + J theta, J = d f_r/d theta, per row "
                         "g = P J_i^T / (1 + J_i P J_i^T), theta += g (y_i - J_i theta), P -= g J_i P; theta within "
                         f"[{low:g}, {high:g}] x nominal")
    return init, step


def refusal(model: BuiltModel) -> str | None:
    """Why `control.estimate` cannot be built for the model (None: it can): an extension's law commands w,
    not the plant's input; a parameter the rows do not depend on cannot be estimated from them."""
    if model.extension:
        return "its law commands the dynamic extension's input, not the plant's (the rows' input)"
    dynamics = model.function("dynamics")
    x, u, p = (ca.SX.sym(name, dynamics.size1_in(k)) for k, name in enumerate(("x", "u", "p")))
    flow = dynamics(x, u, p)
    rows = ca.vertcat(*[flow[r] for r in _rows(model)])
    names = model.spec.runtime_names
    silent = [name for name in model.spec.estimation.params if not ca.depends_on(rows, p[names.index(name)])]
    if silent:
        return (f"the rates of {', '.join(model.spec.estimation.rows)} do not depend on {', '.join(silent)}, "
                "so it cannot be estimated from them (control.estimate.rows)")
    return None


def with_parameter_estimator(model: BuiltModel) -> BuiltModel:
    """`model` with parameter_estimator_init and _step after `dynamics` where it declares control.estimate."""
    if model.spec.estimation is None:
        return model
    why = refusal(model)
    if why:
        raise UserError(f"control.estimate does not apply to {model.spec.name}: {why}", model.spec.estimation.location,
                        "Remove control.estimate.")
    functions = estimator_functions(model)
    at = [g.name for g in model.functions].index("dynamics") + 1
    return dataclasses.replace(model, functions=model.functions[:at] + functions + model.functions[at:])
