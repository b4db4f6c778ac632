"""Independent consistency checks on compiled code, per family (DESIGN.md section 5 item 4).

Time derivatives are central differences with one Richardson step,
    D(h) = (f(t + h) − f(t − h)) / 2h,   f'(t) ≈ (4 D(h/2) − D(h)) / 3,   error O(h⁴).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .ccompile import Library
from .model import BuiltModel
from .results import measured, relative_error
from .sampling import Sampler

FD_STEP = 1e-3
FD_TOLERANCE = 1e-7
IDENTITY_TOLERANCE = 1e-10


def richardson(f: Callable[[float], np.ndarray], h: float = FD_STEP) -> np.ndarray:
    """d/dt f(t) at t = 0."""
    def central(step: float) -> np.ndarray:
        return (f(step) - f(-step)) / (2 * step)
    return (4 * central(h / 2) - central(h)) / 3


def _worst(samples: int, error: Callable[[], float]) -> float:
    return max(error() for _ in range(samples))


def rigid(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    n = model.spec.n
    has_p = bool(model.spec.runtime_parameters)
    kp, kv = np.array(model.spec.gains.kp), np.array(model.spec.gains.kv)

    def call(name, *args, p):
        return lib.call(name, *args, *([p] if has_p else []))

    def draw():
        return sampler.range("q"), sampler.range("dq"), sampler.parameters()

    def spd() -> float:
        q, _, p = draw()
        m = call("mass_matrix", q, p=p)[0]
        asym = np.max(np.abs(m - m.T)) / max(1.0, np.max(np.abs(m)))
        return max(asym, 0.0 if np.linalg.eigvalsh(0.5 * (m + m.T))[0] > 0 else np.inf)

    def skew() -> float:
        q, dq, p = draw()
        m_dot = derivative(lambda t: call("mass_matrix", q + t * dq, p=p)[0])
        s = m_dot - 2 * call("coriolis", q, dq, p=p)[0]
        return np.max(np.abs(s + s.T)) / max(1.0, np.max(np.abs(m_dot)))

    def inverse_forward() -> float:
        q, dq, p = draw()
        tau = sampler.range("tau")
        ddq = call("forward_dynamics", q, dq, tau, p=p)[0]
        return relative_error(call("inverse_dynamics", q, dq, ddq, p=p)[0], tau)

    def bias_split() -> float:
        """N − g − C q̇ must be the friction D q̇: odd and linear in q̇ (catches a wrong Coriolis part)."""
        q, dq, p = draw()
        def rest(v):
            return call("bias", q, v, p=p)[0] - call("gravity", q, p=p)[0] - call("coriolis", q, v, p=p)[0] @ v
        return max(relative_error(rest(2 * dq), 2 * rest(dq)), relative_error(rest(-dq), -rest(dq)))

    def dynamics() -> float:
        q, dq, p = draw()
        tau = sampler.range("tau")
        dx = call("dynamics", np.concatenate([q, dq]), tau, p=p)[0]
        return max(relative_error(dx[:n], dq), relative_error(dx[n:], call("forward_dynamics", q, dq, tau, p=p)[0]))

    def computed_torque() -> float:
        """Closed loop: ë + K_v ė + K_p e = 0, e = q_d − q."""
        q, dq, p = draw()
        q_d, dq_d, ddq_d = sampler.range("q"), sampler.range("dq"), sampler.range("ddq")
        tau = call("computed_torque", q, dq, q_d, dq_d, ddq_d, p=p)[0]
        ddq = call("forward_dynamics", q, dq, tau, p=p)[0]
        return relative_error(ddq, ddq_d + kv * (dq_d - dq) + kp * (q_d - q))

    results = [
        measured("M(q) symmetric positive definite", _worst(samples, spd), IDENTITY_TOLERANCE),
        measured("dM/dt - 2C skew (FD)", _worst(samples, skew), FD_TOLERANCE),
        measured("inverse(forward(tau)) = tau", _worst(samples, inverse_forward), IDENTITY_TOLERANCE),
        measured("N - g - C dq linear in dq (friction only)", _worst(samples, bias_split), IDENTITY_TOLERANCE),
        measured("dynamics = [dq; forward_dynamics]", _worst(samples, dynamics), IDENTITY_TOLERANCE),
        measured("computed torque: ddq = ddq_d + Kv de + Kp e", _worst(samples, computed_torque), IDENTITY_TOLERANCE),
    ]
    if model.has("regressor"):
        def regressor() -> float:
            q, dq, p = draw()
            ddq = sampler.range("ddq")
            y, tau0 = call("regressor", q, dq, ddq, p=p)
            y = y.reshape(n, -1)
            return relative_error(y @ p + tau0, call("inverse_dynamics", q, dq, ddq, p=p)[0])
        results.append(measured("regressor: Y p + tau0 = tau", _worst(samples, regressor), IDENTITY_TOLERANCE))
    return results


STEPS = tuple(10.0 ** (-k / 2) for k in range(2, 15))  # 1e-1 … 1e-7


def derivative(f: Callable[[float], np.ndarray]) -> np.ndarray:
    """d/dt f at 0 with the step chosen from the data: of the Richardson estimates R(h_k) on a
    geometric ladder of steps, the one that agrees best with its neighbour (truncation error
    falls and rounding error grows as h shrinks; their balance is where R stops moving)."""
    estimates = [richardson(f, h) for h in STEPS]
    gaps = [np.max(np.abs(a - b)) for a, b in zip(estimates, estimates[1:])]
    return estimates[int(np.argmin(gaps)) + 1]


def scaled_error(a, b, scale) -> float:
    """max|a − b| / max(1, max|b|, max|scale|): FD of a sum is only as exact as its largest term."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b))), float(np.max(np.abs(scale)))))


def elastic(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """Lie-derivative chain, Ψ⁻¹, linearizing control and feedforward, checked along the flow."""
    n = model.spec.n
    has_p = bool(model.spec.runtime_parameters)
    gains = [np.array(g) for g in model.spec.gains.coefficients]

    def call(name, *args, p):
        return lib.call(name, *args, *([p] if has_p else []))

    def along(x, u, p, pick):
        """d/dt pick(psi(x)) along ẋ = f(x) + G(x) u, by Richardson."""
        dx = call("dynamics", x, u, p=p)[0]
        return derivative(lambda t: pick(call("psi", x + t * dx, p=p)[0]))

    def block(j):
        return lambda z: z[j * n:(j + 1) * n]

    def draw():
        return sampler.state(), sampler.range("tau"), sampler.parameters()

    def jerk() -> float:
        x, u, p = draw()
        return relative_error(along(x, u, p, block(2)), call("psi", x, p=p)[0][3 * n:])

    def snap() -> float:
        x, u, p = draw()
        q4 = call("alpha", x, p=p)[0] + call("decoupling", x, p=p)[0].reshape(n, n) @ u
        return relative_error(along(x, u, p, block(3)), q4)

    def decoupling() -> float:
        x, u, p = draw()
        columns = [(along(x, u + e, p, block(3)) - along(x, u - e, p, block(3))) / 2 for e in np.eye(n)]
        return relative_error(np.column_stack(columns), call("decoupling", x, p=p)[0].reshape(n, n))

    def round_trip() -> float:
        x, _, p = draw()
        return relative_error(call("psi_inv", call("psi", x, p=p)[0], p=p)[0], x)

    def linearizing() -> float:
        x, _, p = draw()
        v = sampler.range("q4")
        u = call("linearizing_control", x, v, p=p)[0]
        return scaled_error(along(x, u, p, block(3)), v, call("alpha", x, p=p)[0])

    def jet():
        return [sampler.range(r) for r in ("q", "dq", "ddq", "q3", "q4")], sampler.parameters()

    def feedforward() -> float:
        """The plant in the feedforward state, driven by τ_d, has z = q_d jet and q^[4] = q4_d."""
        j, p = jet()
        theta_d, dtheta_d, ddtheta_d, tau_d = call("feedforward", *j, p=p)
        x_d = np.concatenate([j[0], j[1], theta_d, dtheta_d])
        dx = call("dynamics", x_d, tau_d, p=p)[0]
        return max(relative_error(call("psi", x_d, p=p)[0], np.concatenate(j[:4])),
                   relative_error(dx[3 * n:], ddtheta_d),
                   scaled_error(along(x_d, tau_d, p, block(3)), j[4], call("alpha", x_d, p=p)[0]))

    def controller() -> float:
        x, _, p = draw()
        j, _ = jet()
        z = call("psi", x, p=p)[0]
        v = j[4] + sum(gains[k] * (j[k] - z[k * n:(k + 1) * n]) for k in range(4))
        return relative_error(call("controller", x, *j, p=p)[0], call("linearizing_control", x, v, p=p)[0])

    return [
        measured("q3 = d/dt ddq along f + G u (FD)", _worst(samples, jerk), FD_TOLERANCE),
        measured("q4: alpha + Q u = d/dt q3 (FD)", _worst(samples, snap), FD_TOLERANCE),
        measured("Q = d q4 / d u (FD)", _worst(samples, decoupling), FD_TOLERANCE),
        measured("psi_inv(psi(x)) = x", _worst(samples, round_trip), IDENTITY_TOLERANCE),
        measured("linearizing_control, dynamics: q4 = v (FD, vs max|alpha|)", _worst(samples, linearizing),
                 FD_TOLERANCE),
        measured("feedforward reproduces the q_d jet and q4_d (FD, vs max|alpha|)", _worst(samples, feedforward),
                 FD_TOLERANCE),
        measured("controller = linearizing_control(v = q4_d + sum P_j e_j)", _worst(samples, controller),
                 IDENTITY_TOLERANCE),
    ]


CONSISTENCY = {"rigid": rigid, "elastic": elastic}
