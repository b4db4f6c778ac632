"""Independent consistency checks on compiled code, per family (DESIGN.md section 5 item 4).

Time derivatives are central differences with one Richardson step,
    D(h) = (f(t + h) − f(t − h)) / 2h,   f'(t) ≈ (4 D(h/2) − D(h)) / 3,   error O(h⁴).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel, tracking_gains
from ..laws.sampled import CONTINUOUS
from ..families.samples import GUESS_OFFSET
from ..spec.outputs import PARAMS, jet_names
from ..spec.sampling import Sampler
from .ccompile import Library
from .results import measured, relative_error, worst

FD_STEP = 1e-3
FD_TOLERANCE = 1e-7
IDENTITY_TOLERANCE = 1e-10


def richardson(f: Callable[[float], np.ndarray], h: float = FD_STEP) -> np.ndarray:
    """d/dt f(t) at t = 0."""
    def central(step: float) -> np.ndarray:
        return (f(step) - f(-step)) / (2 * step)
    return (4 * central(h / 2) - central(h)) / 3


def caller(lib: Library, model: BuiltModel) -> Callable:
    """call(name, *inputs, p=…): a compiled function, with p appended when the model declares it."""
    has_p = bool(model.spec.runtime_parameters)

    def call(name, *args, p):
        return lib.call(name, *args, *([p] if has_p else []))
    return call


def _worst(samples: int, error: Callable[[], float]) -> float:
    return worst(error() for _ in range(samples))


def kinematics(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """jacobian against d/dt of forward_kinematics along q̇: v = ṗ, [ω]× = Ṙ Rᵀ, for every frame."""
    call = caller(lib, model)
    frames = len(model.frames)

    def error() -> float:
        q, dq, p = sampler.range("q"), sampler.range("dq"), sampler.parameters()
        position_rate = derivative(lambda t: call("forward_kinematics", q + t * dq, p=p)[0].reshape(3, frames))
        rotation_rate = derivative(lambda t: call("forward_kinematics", q + t * dq, p=p)[1].reshape(3, 3 * frames))
        rotation = call("forward_kinematics", q, p=p)[1].reshape(3, 3 * frames)
        twist = (call("jacobian", q, p=p)[0].reshape(6 * frames, -1) @ dq).reshape(frames, 6)
        errors = []
        for f in range(frames):
            omega = rotation_rate[:, 3 * f:3 * f + 3] @ rotation[:, 3 * f:3 * f + 3].T
            errors += [relative_error(twist[f, :3], position_rate[:, f]),
                       relative_error(twist[f, 3:], np.array([omega[2, 1], omega[0, 2], omega[1, 0]]))]
        return max(errors)
    return [measured("jacobian = d/dt forward_kinematics along dq (FD)", _worst(samples, error), FD_TOLERANCE)]


def rigid(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    n = model.spec.n
    call = caller(lib, model)
    kp, kv = np.array(model.spec.gains.kp), np.array(model.spec.gains.kv)
    load_input = LOAD_INPUT in [name for name, _, _ in lib.functions["computed_torque"].inputs]

    def draw():
        return sampler.range("q"), sampler.range("dq"), sampler.parameters()

    def spd() -> float:
        q, _, p = draw()
        m = call("mass_matrix", q, p=p)[0].reshape(n, n)  # n = 1: a 1 x 1 matrix comes back as a vector
        asym = np.max(np.abs(m - m.T)) / max(1.0, np.max(np.abs(m)))
        return max(asym, 0.0 if np.linalg.eigvalsh(0.5 * (m + m.T))[0] > 0 else np.inf)

    def skew() -> float:
        q, dq, p = draw()
        m_dot = derivative(lambda t: call("mass_matrix", q + t * dq, p=p)[0]).reshape(n, n)
        s = m_dot - 2 * call("coriolis", q, dq, p=p)[0].reshape(n, n)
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
            return call("bias", q, v, p=p)[0] - call("gravity", q, p=p)[0] - call("coriolis", q, v, p=p)[0].reshape(n, n) @ v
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
        load = [sampler.value(LOAD_INPUT, n)] if load_input else []  # the loaded links: M ddq + N = tau + load
        tau = call("computed_torque", q, dq, q_d, dq_d, ddq_d, *load, p=p)[0]
        ddq = call("forward_dynamics", q, dq, tau + (load[0] if load else 0.0), p=p)[0]
        return relative_error(ddq, ddq_d + kv * (dq_d - dq) + kp * (q_d - q))

    results = [
        measured("M(q) symmetric positive definite", _worst(samples, spd), IDENTITY_TOLERANCE),
        measured("dM/dt - 2C skew (FD)", _worst(samples, skew), FD_TOLERANCE),
        measured("inverse(forward(tau)) = tau", _worst(samples, inverse_forward), IDENTITY_TOLERANCE),
        measured("N - g - C dq linear in dq (friction only)", _worst(samples, bias_split), IDENTITY_TOLERANCE),
        measured("dynamics = [dq; forward_dynamics]", _worst(samples, dynamics), IDENTITY_TOLERANCE),
        measured("computed torque: ddq = ddq_d + Kv de + Kp e" + (" (under tau_ext_hat)" if load_input else ""),
                 _worst(samples, computed_torque), IDENTITY_TOLERANCE),
    ]
    if model.has("psi"):  # declared outputs: the operational-space linearization
        results += feedback_linearization(lib, model, sampler, samples)
    return results


STEPS = tuple(10.0 ** (-k / 2) for k in range(2, 15))  # 1e-1 … 1e-7


def derivative(f: Callable[[float], np.ndarray]) -> np.ndarray:
    """d/dt f at 0 with the step chosen from the data: of the Richardson estimates R(h_k) on a
    geometric ladder of steps, the one that agrees best with its neighbour (truncation error
    falls and rounding error grows as h shrinks; their balance is where R stops moving)."""
    estimates = [richardson(f, h) for h in STEPS]
    gaps = [np.max(np.abs(a - b)) for a, b in zip(estimates, estimates[1:])]
    return estimates[int(np.argmin(gaps)) + 1]


def feedforward_state(model: BuiltModel, jets: dict[str, list[np.ndarray]], outputs: dict[str, np.ndarray]):
    """The plant state and input the feedforward stands for, block by block of the layouts of x and
    u: a block named like an output (q, and k) or its rate (dq, dk) comes from that output's
    reference jet, every other block b from the feedforward's output `b_d` (θ_d, θ̇_d, …, τ_d)."""
    layout = dict(model.layout)
    from_jets = {}
    for name, jet in jets.items():
        from_jets |= {name: jet[0], f"d{name}": jet[1]}
    x_d = np.concatenate([outputs[f"{b.name}_d"] if f"{b.name}_d" in outputs else from_jets[b.name]
                          for b in layout["x"]])
    u_d = np.concatenate([outputs[f"{b.name}_d"] for b in layout["u"]])
    return x_d, u_d


class Chains:
    """The output chains of a linearized model, evaluated through its compiled functions.

    z[k] = d^j/dt^j y_o[i] for z_map[k] = (o, i, j), and the top derivatives satisfy
    y^(r) = α(x) + Q(x) u row by row of top_map. Each method is one check at one seeded sample
    (its relative error). Reference jets are drawn as the z and top derivatives of a sampled
    state and input, so they are consistent for any output, joint or task space.
    """

    def __init__(self, lib: Library, model: BuiltModel, sampler: Sampler):
        self.lib, self.model, self.sampler = lib, model, sampler
        self.call = caller(lib, model)
        self.index = {(e["output"], e["component"], e["order"]): k for k, e in enumerate(model.z_map)}
        self.next = [self.index.get((e["output"], e["component"], e["order"] + 1)) for e in model.z_map]
        self.top_rows = [self.index[(t["output"], t["component"], t["order"] - 1)] for t in model.top_map]
        self.gains = tracking_gains(model)

    def tops(self, z):
        """The entries of z whose derivatives are the top derivatives, in top_map order."""
        return z[self.top_rows]

    def along(self, x, u, p, pick):
        """d/dt pick(psi(x)) along ẋ = f(x) + G(x) u."""
        dx = self.call("dynamics", x, u, p=p)[0]
        return derivative(lambda t: pick(self.call("psi", x + t * dx, p=p)[0]))

    def q_matrix(self, x, p):
        return self.call("decoupling", x, p=p)[0].reshape(len(self.model.top_map), -1)

    def draw(self):
        return self.sampler.state(), self.sampler.value("u", 0), self.sampler.parameters()

    def jets(self, p):
        """{output: [y_d, ẏ_d, …, y_d^(r)]} at a sampled state and input: z and α + Q u there."""
        x, u = self.sampler.state(), self.sampler.value("u", 0)
        z = self.call("psi", x, p=p)[0]
        top = self.call("alpha", x, p=p)[0] + self.q_matrix(x, p) @ u
        jets = {}
        for name, degrees in self.model.chains:
            orders = [np.array([z[self.index[(name, i, j)]] for i in range(len(degrees))]) for j in range(degrees[0])]
            rows = [r for r, t in enumerate(self.model.top_map) if t["output"] == name]
            jets[name] = orders + [top[rows]]
        return jets, x

    def reference(self, function: str, jets, x_d, p, load=None) -> list:
        """The inputs of `function` after x by name: the jets (jet_names), a guess q near x_d's q, the
        load estimate of a compensated law (`load`, else none), and a deflection state φ_d from x_d."""
        values = {jet_name: jet[j] for name, jet in jets.items() for j, jet_name in enumerate(jet_names(name, len(jet) - 1))}
        values["q_guess"] = x_d[:self.model.spec.n] + GUESS_OFFSET
        values[LOAD_INPUT] = np.zeros(self.model.spec.n) if load is None else load
        names = [name for name, _, _ in self.lib.functions[function].inputs if name not in ("x", PARAMS)]
        if "phi_d" in names:  # a visco-elastic feedforward's deflection state: x_d's θ − q
            blocks = {b.name: b for b in dict(self.model.layout)["x"]}
            theta, q = blocks["theta"], blocks["q"]
            values["phi_d"] = x_d[theta.offset:theta.offset + theta.size] - x_d[q.offset:q.offset + q.size]
        return [values[name] for name in names]

    def inner(self) -> float:
        """Each z entry's derivative along the flow is the next entry of the same output component."""
        x, u, p = self.draw()
        z = self.call("psi", x, p=p)[0]
        rows = [k for k, nxt in enumerate(self.next) if nxt is not None]
        if not rows:
            return 0.0
        return relative_error(self.along(x, u, p, lambda zz: zz[rows]), z[[self.next[k] for k in rows]])

    def top(self) -> float:
        x, u, p = self.draw()
        return relative_error(self.along(x, u, p, self.tops), self.call("alpha", x, p=p)[0] + self.q_matrix(x, p) @ u)

    def decoupling(self) -> float:
        """Q's columns as differences of the top derivatives at u ± e_j, each by finite differences:
        as exact as those top derivatives are, so measured against their size (as `linearizing`)."""
        x, u, p = self.draw()
        tops = [(self.along(x, u + e, p, self.tops), self.along(x, u - e, p, self.tops)) for e in np.eye(len(u))]
        columns = [(plus - minus) / 2 for plus, minus in tops]
        return relative_error(np.column_stack(columns), self.q_matrix(x, p), scale=np.concatenate(
            [np.concatenate(pair) for pair in tops]) if tops else None)

    def round_trip(self) -> float:
        """|Ψ⁻¹(Ψ(x)) − x| / max(1, |x|), divided by max(1, κ · 1e-6) where κ = ‖∂Ψ⁻¹/∂z‖ ‖z‖ / max(1, ‖x‖)
        is the condition number of Ψ⁻¹ (from the CasADi graph): rounding of z alone moves x by about
        κ ε, which reaches 1e-10 only for κ > 1e6 (the high-order chains of an extended model)."""
        x, _, p = self.draw()
        guessed = "q_guess" in [n for n, _, _ in self.lib.functions["psi_inv"].inputs]
        extra = [x[:self.model.spec.n] + GUESS_OFFSET] if guessed else []
        z = self.call("psi", x, p=p)[0]
        error = relative_error(self.call("psi_inv", z, *extra, p=p)[0], x)
        graph = self.model.function("psi_inv")
        jacobian = graph.factory("psi_inv_jacobian", graph.name_in(), ["jac:x:z"])
        args = [z] + extra + ([p] if self.model.spec.runtime_parameters else [])
        kappa = np.linalg.norm(np.array(jacobian(*args)), 2) * np.linalg.norm(z) / max(1.0, np.linalg.norm(x))
        return error / max(1.0, kappa * 1e-6)

    def linearizing(self) -> float:
        x, _, p = self.draw()
        jets, _ = self.jets(p)  # a reachable v: the top derivatives at another state and input
        v = np.array([jets[t["output"]][t["order"]][t["component"]] for t in self.model.top_map])
        u = self.call("linearizing_control", x, v, p=p)[0]
        return relative_error(self.along(x, u, p, self.tops), v, self.call("alpha", x, p=p)[0])

    def feedforward(self) -> float:
        """The plant in the feedforward state, driven by the feedforward input, has z = the jets below
        the top and top derivatives = the jets' top entries."""
        p = self.sampler.parameters()
        jets, x_sample = self.jets(p)
        names = [name for name, _, _ in self.lib.functions["feedforward"].outputs]
        outputs = self.call("feedforward", *self.reference("feedforward", jets, x_sample, p), p=p)
        x_d, u_d = feedforward_state(self.model, jets, dict(zip(names, outputs)))
        z_d = np.array([jets[e["output"]][e["order"]][e["component"]] for e in self.model.z_map])
        top_d = np.array([jets[t["output"]][t["order"]][t["component"]] for t in self.model.top_map])
        return max(relative_error(self.call("psi", x_d, p=p)[0], z_d),
                   relative_error(self.along(x_d, u_d, p, self.tops), top_d, self.call("alpha", x_d, p=p)[0]))

    def tracking(self, z, jets) -> np.ndarray:
        """v = y_d^(r) + Σ_j P_j (y_d^(j) − z_j), row by row of top_map."""
        def row(t):
            o, i = t["output"], t["component"]
            return jets[o][t["order"]][i] + sum(self.gains[o][j][i] * (jets[o][j][i] - z[self.index[(o, i, j)]])
                                                for j in range(t["order"]))
        return np.array([row(t) for t in self.model.top_map])

    def controller(self) -> float:
        x, _, p = self.draw()
        jets, x_sample = self.jets(p)
        v = self.tracking(self.call("psi", x, p=p)[0], jets)
        law = CONTINUOUS if self.model.has(CONTINUOUS) else self.model.linearizing_law
        return relative_error(self.call(law, x, *self.reference(law, jets, x_sample, p), p=p)[0],
                              self.call("linearizing_control", x, v, p=p)[0])


def feedback_linearization(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """Lie-derivative chains, Q, Ψ⁻¹, linearizing control, feedforward and controller, along the flow
    (y^(r) = α(x) + Q(x) u checked against d/dt of z's last block of each chain; see `Chains`)."""
    checks = Chains(lib, model, sampler)
    law = CONTINUOUS if model.has(CONTINUOUS) else model.linearizing_law
    results = [
        measured("z_(j+1) = d/dt z_j along f + G u (FD)", _worst(samples, checks.inner), FD_TOLERANCE),
        measured("top derivatives: alpha + Q u = d/dt z (FD)", _worst(samples, checks.top), FD_TOLERANCE),
        measured("Q = d(top derivatives)/du (FD, vs max|top|)", _worst(samples, checks.decoupling), FD_TOLERANCE),
        measured("linearizing_control, dynamics: tops = v (FD, vs max|alpha|)", _worst(samples, checks.linearizing),
                 FD_TOLERANCE),
        measured(f"{law} = linearizing_control(v = top_d + P (z_d - z))", _worst(samples, checks.controller),
                 IDENTITY_TOLERANCE),
    ]
    if model.has("psi_inv"):  # absent when Ψ is no diffeomorphism (input-output linearization only)
        results.append(measured("psi_inv(psi(x)) = x", _worst(samples, checks.round_trip), IDENTITY_TOLERANCE))
    if model.has("feedforward"):
        results.append(measured("feedforward reproduces the jets (FD, vs max|alpha|)",
                                _worst(samples, checks.feedforward), FD_TOLERANCE))
    return results + (compensator(lib, model, sampler, samples) if model.has("compensator") else [])


def compensator(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """The compensator of an extended model whose states ξ are kept inside x (layout xi ⊂ layout x):
    `compensator`'s ξ̇ is the ξ rows of `dynamics`, and `compensator_step` is one RK4 step of those
    rows with w held — exact for integrator chains, whose solution is a polynomial in t of degree
    at most dim ξ ≤ 4 (RK4 is exact for polynomials of degree 4) — with the held u the
    compensator's u at the state of the half step."""
    layout = dict(model.layout)
    x_blocks = {b.name: b for b in layout["x"]}
    rows = np.concatenate([np.arange(x_blocks[b.name].offset, x_blocks[b.name].offset + b.size) for b in layout["xi"]])
    call = caller(lib, model)

    def draw():
        return sampler.state(), sampler.value("u", 0), sampler.parameters()

    def rate() -> float:
        x, w, p = draw()
        u, dxi = call("compensator", x, w, p=p)
        return relative_error(dxi, call("dynamics", x, w, p=p)[0][rows])

    def step() -> float:
        x, w, p = draw()
        dt = float(sampler.value("dt", 1)[0])

        def f(state):
            return call("dynamics", state, w, p=p)[0]
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        rk4 = (x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))[rows]
        u, xi_next = call("compensator_step", x, w, [dt], p=p)
        half = x.copy()
        half[rows] = call("compensator_step", x, w, [dt / 2], p=p)[1]
        return max(relative_error(xi_next, rk4), relative_error(u, call("compensator", half, w, p=p)[0]))

    results = [measured("compensator dxi = the xi rows of dynamics", _worst(samples, rate), IDENTITY_TOLERANCE)]
    if model.has("compensator_step"):
        results.append(measured("compensator_step = exact integration of the xi chains (RK4 of dynamics)",
                                _worst(samples, step), IDENTITY_TOLERANCE))
    return results


def antagonistic(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """Feedback linearization, σ and the zero-dynamics dimension (the observer: `verify.observer`)."""
    spec = model.spec
    n = spec.n
    call = caller(lib, model)

    def stiffness() -> float:
        x, p = sampler.state(), sampler.parameters()
        z = call("psi", x, p=p)[0]
        rows = [k for k, e in enumerate(model.z_map) if e["output"] == "sigma" and e["order"] == 0]
        return relative_error(call("stiffness", x, p=p)[0], z[rows])

    zero_dynamics = 6 * n - len(model.z_map)
    expected = n if spec.antagonistic.viscous else 0
    return feedback_linearization(lib, model, sampler, samples) + [
        measured("stiffness(x) = sigma block of psi", _worst(samples, stiffness), IDENTITY_TOLERANCE),
        measured(f"zero dynamics dimension {zero_dynamics} = expected {expected}", abs(zero_dynamics - expected), 0),
    ]


CONSISTENCY = {"rigid": rigid, "elastic": feedback_linearization, "vsa": feedback_linearization,
               "antagonistic": antagonistic, "mixed": feedback_linearization}
