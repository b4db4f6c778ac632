"""The state estimator of a model with `sensors` (DESIGN 9.3): a constant-gain extended Kalman filter at the
control rate, with the prediction through the model and the delay compensated by the model too.

Measurements meas = h(x) + v: the motor positions (θ; an antagonistic pair's p and s; a rigid arm's q),
optionally the link positions q and the joint torques τ_J = F(x) the transmission puts on the links
(`BuiltModel.link_force`), v of covariance R = diag(r²/12 + σ²) (r an encoder's resolution, σ its noise).
With Φ(x, u) classical RK4 of `dynamics` over T = 1 / rate (S substeps, ω_max T / S ≤ 0.3 for the fastest
mode of the linearization at rest) and the inputs held (the loop's ZOH),

    x̂⁻ = Φ(x̂, u_(k−d−1)),   x̂ ← x̂⁻ + L (meas_k − h(x̂⁻)),   x_hat = Φ(…Φ(x̂, u_(k−d))…, u_(k−1))   (d = delay),

so the law is fed the state d samples ahead (the input it computes acts d samples later; a measurement d
samples old is the same algebra). L = P Cᵀ (C P Cᵀ + R)⁻¹ with P the prior covariance of the stationary
filter of the ZOH linearization at rest at the design configuration (A_d, B_d, C = ∂h/∂x there): P solves
P = A_d P A_dᵀ − A_d P Cᵀ (C P Cᵀ + R)⁻¹ C P A_dᵀ + Q, Q = B_d diag(σ_u²) B_dᵀ + εI (σ_u the unmodelled torque
per input, `sensors.process_noise`, by default 10 % of the static input there, at least 0.01).

Why a constant gain: the time-varying EKF's covariance update is O(n³) per sample (28 states on an elastic
Panda: ~10⁵ operations, unrolled into the C), the constant gain one matrix-vector product; the prediction
keeps the model's nonlinearity, and the check verifies the noise-free convergence at sampled states.
Motor encoders alone suffice where the linearization is detectable through them (the dare's condition; an
elastic arm's link side is seen through the springs). The estimator's state s = [x̂; u_(k−d−1), …, u_(k−2)]
(the inputs the delay still needs):

    estimator_init(meas, [params]) -> s,   x̂₀: the measured positions, q = θ − K⁻¹τ_J by Newton where τ_J is
    estimator_step(s, meas, u_prev, [params]) -> (s_next, x_hat)
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..errors import UserError
from ..families.model import BuiltModel, GeneratedFunction, make_function, stack
from ..spec.outputs import PARAMS
from .gains import linearization, rest_point, tracking_magnitude
from .motor_side import motor_side
from .riccati import dare, zoh

INIT, STEP = "estimator_init", "estimator_step"
OBSERVER_SPEED = 5.0  # the estimator's modes decay at this multiple of the tracking poles' magnitude
INIT_ITERATIONS = 3  # estimator_init's Newton steps of q on the measured joint torques
MAX_STEP_OMEGA = 0.3  # ω_max h of the prediction's RK4 substeps: an O((ω h)⁵ / 120) = 2e-5 error per substep
REGULARIZATION = 1e-12  # Q on the position rows, relative to the rate rows': a detectable pair for the doubling


def measurement(model: BuiltModel, x: ca.SX, p: list) -> ca.SX:
    """h(x): the measured blocks of `sensors` stacked (motor positions, q, τ_J)."""
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    rows = []
    for name in model.spec.sensors.names:
        if name == "tau_j":
            rows.append(model.link_force(x, ca.SX.zeros(model.function("dynamics").size1_in(1)), *p))
        else:
            b = blocks[name]
            rows.append(x[b.offset:b.offset + b.size])
    return ca.vertcat(*rows)


def rate_rows(model: BuiltModel) -> np.ndarray:
    """1 on the rows of x that are rates (the blocks dq, dθ, dp, ds, dk, …), 0 on the positions."""
    rates = np.zeros(model.function("dynamics").size1_in(0))
    for block in dict(model.layout)["x"]:
        if block.name.startswith("d"):
            rates[block.offset:block.offset + block.size] = 1.0
    return rates


def rk4_steps(dynamics: ca.Function, x, u, p: list, period: float, substeps: int):
    """Φ(x, u): `substeps` classical RK4 steps of the dynamics over `period`, u held."""
    h = period / substeps
    for _ in range(substeps):
        k1 = dynamics(x, u, *p)
        k2 = dynamics(x + h / 2 * k1, u, *p)
        k3 = dynamics(x + h / 2 * k2, u, *p)
        k4 = dynamics(x + h * k3, u, *p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _noise(model: BuiltModel) -> np.ndarray:
    """R's diagonal: per measured entry r²/12 + σ² (a floor of 1e-30 keeps it invertible)."""
    sizes = {name: model.spec.n for name in model.spec.sensors.names}
    return np.concatenate([np.full(sizes[name], step ** 2 / 12 + std ** 2 + 1e-30)
                           for name, step, std in model.spec.sensors.blocks])


def _stationary(a_d: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
    """(L, the spectral radius of (I − L C) A_d) of the stationary filter for the noises Q, R."""
    prior = dare(a_d.T, c.T, q, r)
    gain = prior @ c.T @ np.linalg.inv(c @ prior @ c.T + r)
    return gain, float(np.abs(np.linalg.eigvals((np.eye(len(a_d)) - gain @ c) @ a_d)).max())


def filter_gain(model: BuiltModel, period: float) -> tuple[np.ndarray, dict]:
    """L (nx × n_meas) of the stationary filter at rest at the design configuration, and its figures.

    Q: a random acceleration of std σ_a on every rate row (T² σ_a² on the rows of dq, dθ, …: the model's
    errors are forces, on the links and the motors alike). σ_a is `sensors.process_noise` where given, else
    the least of 10^(k/2) (k = −12, −11, …, 24) whose filter has every mode decaying at ω_o = 5 × the
    tracking poles' magnitude (spectral radius ≤ exp(−ω_o T)): the bandwidth the laws need, no more noise
    (none reaching it: the fastest of them)."""
    side = motor_side(model)
    x0, _, values = rest_point(model, side)
    a, b = linearization(model, side)
    a_d, _ = zoh(a, b, period)
    x = ca.SX.sym("x", x0.size)
    p = [ca.DM(values[PARAMS])] if model.parameter_defaults else []
    c = np.array(ca.Function("c", [x], [ca.jacobian(measurement(model, x, p), x)])(x0))
    rates = rate_rows(model)
    r, target = np.diag(_noise(model)), float(np.exp(-OBSERVER_SPEED * tracking_magnitude(model) * period))
    declared = model.spec.sensors.process_noise
    candidates = [declared] if declared else [10.0 ** (k / 2) for k in range(-12, 25)]
    try:
        designs = []
        for sigma in candidates:
            q = np.diag(np.where(rates > 0, (period * sigma) ** 2, REGULARIZATION * (period * sigma) ** 2))
            designs.append((*_stationary(a_d, c, q, r), sigma))
            if designs[-1][1] <= target:
                break
        gain, radius, sigma = designs[-1] if designs[-1][1] <= target else min(designs, key=lambda d: d[1])
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise UserError(f"sensors: no stationary filter for {model.spec.name} at rest at the design configuration "
                        f"({exc}): the state is not detectable through {', '.join(model.spec.sensors.names)}",
                        model.spec.sensors.location, "Add a sensor (link encoders q, or joint torques tau_j).")
    fastest = float(np.max(np.abs(np.linalg.eigvals(a))))
    return gain, {"sigma_a": sigma, "spectral_radius": radius, "target_radius": target, "x_rest": x0,
                  "substeps": max(1, int(np.ceil(fastest * period / MAX_STEP_OMEGA)))}


def estimator_functions(model: BuiltModel) -> tuple[tuple[GeneratedFunction, ...], dict]:
    """estimator_init and estimator_step of the model's sensors, and the filter's figures."""
    spec = model.spec
    period = 1.0 / spec.control_rate
    dynamics = model.function("dynamics")
    nx, nu, delay = dynamics.size1_in(0), dynamics.size1_in(1), spec.sensors.delay
    gain, figures = filter_gain(model, period)
    p_sym = [ca.SX.sym(PARAMS, len(spec.runtime_parameters))] if spec.runtime_parameters else []
    x = ca.SX.sym("x", nx)
    h = ca.Function("h", [x] + p_sym, [measurement(model, x, p_sym)])
    h_jacobian = ca.Function("dh", [x] + p_sym, [ca.jacobian(measurement(model, x, p_sym), x)])
    meas = ca.SX.sym("meas", h.size1_out(0))
    guess = ca.vertsplit(ca.DM(figures["x_rest"]))
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    for k, name in enumerate(spec.sensors.names):  # the measured positions as measured, the rest at rest
        if name != "tau_j":
            guess[blocks[name].offset:blocks[name].offset + spec.n] = ca.vertsplit(meas[k * spec.n:(k + 1) * spec.n])
    guess = ca.vertcat(*guess)
    names = spec.sensors.names
    if "tau_j" in names and "q" not in names and spec.family != "rigid":  # q = θ − K⁻¹ τ_J, by Newton on τ_J(x)
        rows = slice(names.index("tau_j") * spec.n, (names.index("tau_j") + 1) * spec.n)
        for _ in range(INIT_ITERATIONS):
            jac = h_jacobian(guess, *p_sym)[rows, :spec.n]
            step = ca.solve(jac, (meas - h(guess, *p_sym))[rows])
            guess = ca.vertcat(guess[:spec.n] + step, guess[spec.n:])
    x0 = guess
    init = make_function(INIT, [("meas", meas)] + [(PARAMS, s) for s in p_sym],
                         [("s", ca.vertcat(x0, ca.DM.zeros(delay * nu)))],
                         "s = [x0; 0]: x0 at rest with the measured positions (rates zero); with joint torques and no "
                         f"link encoders, q by {INIT_ITERATIONS} Newton steps on tau_j(x) = meas (q = theta - K^-1 tau_J)")
    s, u_prev = ca.SX.sym("s", nx + delay * nu), ca.SX.sym("u_prev", nu)
    inputs = [s[nx + k * nu:nx + (k + 1) * nu] for k in range(delay)] + [u_prev]  # u_(k−d−1) … u_(k−1)
    substeps = figures["substeps"]
    predicted = rk4_steps(dynamics, s[:nx], inputs[0], p_sym, period, substeps)
    corrected = predicted + ca.DM(gain) @ (meas - h(predicted, *p_sym))
    ahead = corrected
    for u in inputs[1:]:
        ahead = rk4_steps(dynamics, ahead, u, p_sym, period, substeps)
    step = make_function(STEP, [("s", s), ("meas", meas), ("u_prev", u_prev)] + [(PARAMS, v) for v in p_sym],
                         [("s_next", ca.vertcat(corrected, *inputs[1:])), ("x_hat", ahead)],
                         f"x- = RK4^{substeps}(dynamics, x, u_(k-{delay}-1), T), x = x- + L (meas - h(x-)), x_hat = x predicted "
                         f"{delay} sample(s) ahead with the held inputs; T = 1/{spec.control_rate:g} s, L the "
                         "stationary Kalman gain at rest at the design configuration")
    return (init, step), figures


def refusal(model: BuiltModel) -> str | None:
    """Why the model's sensors get no estimator (None: they do)."""
    if model.spec.control_rate is None:
        return "the estimator runs at the control rate, and the model has none (control.rate or experiment.rate)"
    if model.extension:
        return "a dynamic extension's compensator states are the controller's own (not supported with sensors yet)"
    side = motor_side(model)
    return f"no rest point to design the filter at ({side})" if isinstance(side, str) else None


def with_state_estimator(model: BuiltModel) -> BuiltModel:
    """`model` with estimator_init and estimator_step (and `layout.meas`, `layout.estimator`) where it
    declares `sensors`."""
    spec = model.spec
    if spec.sensors is None:
        return model
    why = refusal(model)
    if why:
        raise UserError(f"sensors: no state estimator for {spec.name}: {why}", spec.sensors.location,
                        "Remove the sensors section.")
    functions, figures = estimator_functions(model)
    nu = model.function("dynamics").size1_in(1)
    layout = dict(model.layout) | {
        "meas": stack(*((name, spec.n) for name in spec.sensors.names)),
        "estimator": stack(("x_hat", model.function("dynamics").size1_in(0)),
                           *((f"u_held{k + 1}", nu) for k in range(spec.sensors.delay)))}
    design = {key: figures[key] for key in ("sigma_a", "spectral_radius", "target_radius", "substeps")}
    return dataclasses.replace(model, functions=model.functions + functions, layout=tuple(layout.items()),
                               estimator=design)
