"""The sampled closed loop as a discrete map over one period T, with its exact Jacobian (DESIGN 9.5).

The firmware's loop at rest: at t_k the law reads the plant state x_k (and, with a dynamic
compensator, its own states ξ_k), the reference held constant at an equilibrium (the order-0 jets
y_d, every higher derivative zero) and the controller's nominal parameters p_c; its output is held
over [t_k, t_k + T) (zero-order hold) while the plant, the model's dynamics at the plant's parameter
vector p_plant (`spec.perturbation`: every uncertain quantity an entry), moves:

    u_k       = c(x_k ⊕ ξ_k, y_d, p_c)                     (`controller`, or `computed_torque`)
    (w_k, ξ_{k+1}) = compensator_step(x_k ⊕ ξ_k, u_k, T, p_c)   (with a dynamic compensator; else w_k = u_k)
    x_{k+1}   = Φ_T(x_k, w_k, p_plant)                     (RK4, N substeps of h = T / N)

so z_{k+1} = F(z_k; y_d, p_plant) with z = x ⊕ ξ. Its Jacobian ∂F/∂z is exact: CasADi differentiates
the law (with the compensator) and one RK4 substep algorithmically, and the N substeps' Jacobians
chain. N is chosen from the plant's fastest mode, N = ⌈ω_max T / h_ω⌉ with ω_max = max |λ(∂f/∂x)| at
the point and h_ω = `STEP_OMEGA` (ω_max h ≤ 0.25: RK4's relative error per substep about
(ω h)^5/120 < 1e-5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import UserError
from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..laws.sampled import CONTINUOUS
from ..spec.laws import OWN_LAW
from ..spec.outputs import PARAMS

STEP_OMEGA = 0.25  # ω_max h of an RK4 substep
MAX_SUBSTEPS = 1000  # beyond: the plant is too stiff to be the robot (the loop counts as unstable)
LAWS = ("controller", "computed_torque")


def law_name(model: BuiltModel) -> str:
    """The generated law the firmware runs: `controller` (the sampled law where the model has a control
    rate), else `computed_torque` (a rigid model)."""
    law = next((name for name in LAWS if model.has(name)), None)
    if law is None:
        raise UserError(f"{model.spec.name}: no control law (controller or computed_torque) to analyse")
    return law


def model_laws(model: BuiltModel) -> tuple[tuple[str, str], ...]:
    """(name, generated function) of every law of `model`, in the order of control.laws (the first is the one
    `law_name` runs): those of the laws stage (`controller_<name>`) and the family's own (`model.own_law`: the
    only one without control.laws, last where not declared). The first law's function is `controller` itself,
    which the firmware runs."""
    law_name(model)
    spec = model.spec
    own = "computed_torque" if model.own_law == "computed_torque" else OWN_LAW["elastic"]  # feedback linearization
    functions = {law.name: law.function for law in model.laws} | {own: model.own_law}
    order = spec.law_names + (() if own in spec.law_names else (own,))
    return tuple((name, "controller" if k == 0 and spec.controller_law else functions[name])
                 for k, name in enumerate(order))


def law_label(model: BuiltModel, law: str) -> str:
    """What ran, for the report: feedback linearization as "sampled" or "continuous", a declared law by its
    function (`controller` that is another declared law: `controller_<law>`), computed_torque by its name."""
    if law == "controller" and model.spec.controller_law:
        return f"controller_{model.spec.controller_law}"
    if law == model.linearizing_law:
        return "sampled" if model.has(CONTINUOUS) else "continuous"
    return law


def _call(function: ca.Function, args: list, p) -> list:
    """`function` at `args`, with the parameter vector p as its last input where it takes one."""
    return function.call(args + [p] if function.n_in() > len(args) else args)


@dataclass
class SampledMap:
    """F(z; y_d, p_plant) and ∂F/∂z for a model's law against a plant (see the module)."""

    model: BuiltModel
    dynamics: ca.Function  # ẋ = f(x, w, p_plant): the plant
    period: float
    jets: tuple[tuple[str, int], ...]  # the law's order-0 jet inputs (name, size), stacked in y_d
    p_control: np.ndarray
    jacobians: ca.Function | None = None  # the law's and compensator's Jacobians, built on first use
    law: str | None = None  # the generated law (default `law_name`: the family's own)

    def __post_init__(self) -> None:
        x, w = (ca.SX.sym(name, self.dynamics.size1_in(k)) for k, name in enumerate("xw"))
        p = ca.SX.sym("p", self.n_plant)
        dx = _call(self.dynamics, [x, w], p)[0]
        self.plant_jacobian = ca.Function("plant_jacobian", [x, w, p], [ca.jacobian(dx, x)])
        self.control = self._control()
        self.step = self._step()

    @property
    def nx(self) -> int:
        """Plant states."""
        return self.dynamics.size1_in(0)

    @property
    def n_plant(self) -> int:
        """Entries of p_plant."""
        return self.dynamics.size1_in(2) if self.dynamics.n_in() > 2 else 0

    @property
    def nz(self) -> int:
        """Loop states z = x ⊕ ξ."""
        return sum(b.size for b in dict(self.model.layout)["x"]) if self.has_compensator else self.nx

    @property
    def has_compensator(self) -> bool:
        return self.model.has("compensator_step")

    def _control(self) -> ca.Function:
        """(z, y_d) → (w, ξ_next): the law and, with a compensator, its step (ξ_next empty without one)."""
        model, n = self.model, self.model.spec.n
        z = ca.MX.sym("z", self.nz)
        y_d = ca.MX.sym("y_d", sum(size for _, size in self.jets))
        p_c = ca.DM(self.p_control)
        law = self.law or law_name(model)
        offsets = np.cumsum([0] + [size for _, size in self.jets])
        given = {"x": z, "q": z[:n], "dq": z[n:2 * n], LOAD_INPUT: ca.DM.zeros(n, 1)}
        given |= {name: y_d[offsets[k]:offsets[k + 1]] for k, (name, _) in enumerate(self.jets)}
        args = []
        for name, size, _ in model.generated(law).inputs:
            if name not in given and name not in model.jet_positions and name != PARAMS:
                raise UserError(f"{model.spec.name}: the margins cannot feed the input '{name}' of {law}")
            if name != PARAMS:  # a higher derivative of the constant reference: zero
                args.append(given.get(name, ca.DM.zeros(size, 1)))
        u = _call(model.function(law), args, p_c)[0]
        if not self.has_compensator:
            return ca.Function("control", [z, y_d], [u, ca.MX(0, 1)])
        w, xi_next = _call(model.function("compensator_step"), [z, u, ca.DM(self.period)], p_c)
        return ca.Function("control", [z, y_d], [w, xi_next])

    def substeps(self, z: np.ndarray, w: np.ndarray, p_plant: np.ndarray) -> int:
        """N = ⌈ω_max T / STEP_OMEGA⌉ at the plant state of z with input w."""
        a = np.array(self.plant_jacobian(z[:self.nx], w, p_plant))
        omega = float(np.max(np.abs(np.linalg.eigvals(a)))) if a.size else 0.0
        if not math.isfinite(omega):
            raise FloatingPointError("the plant's Jacobian is not finite")
        substeps = max(1, math.ceil(omega * self.period / STEP_OMEGA))
        if substeps > MAX_SUBSTEPS:
            raise FloatingPointError(f"the plant's fastest mode {omega:.3g} rad/s needs more than {MAX_SUBSTEPS} substeps")
        return substeps

    def _step(self) -> ca.Function:
        """(x, w, p_plant, h) → (x⁺, ∂x⁺/∂x, ∂x⁺/∂w): one RK4 substep and its exact Jacobians."""
        x, w = ca.MX.sym("x", self.nx), ca.MX.sym("w", self.dynamics.size1_in(1))
        p, h = ca.MX.sym("p", self.n_plant), ca.MX.sym("h")
        x_next = _rk4(self.dynamics, x, w, p, h)
        return ca.Function("substep", [x, w, p, h], [x_next, ca.jacobian(x_next, x), ca.jacobian(x_next, w)])

    def evaluate(self, z: np.ndarray, y_d: np.ndarray, p_plant: np.ndarray,
                 substeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(F(z), ∂F/∂z) with N = `substeps` (default what the plant needs at z; FloatingPointError where not
        finite). The substeps' Jacobians chain: ∂x_N/∂z = A_N ⋯ A_1 [I 0] + Σ_j A_N ⋯ A_(j+1) B_j ∂w/∂z."""
        if self.jacobians is None:
            self.jacobians = self._jacobians()
        w, xi_next, dw, dxi = (np.array(v) for v in self.jacobians(z, y_d))
        w = w.ravel()
        if not np.all(np.isfinite(w)):
            raise FloatingPointError("the law's output is not finite")
        substeps = substeps or self.substeps(z, w, p_plant)
        x, h = z[:self.nx], self.period / substeps
        j_x, j_w = np.eye(self.nx), np.zeros((self.nx, len(w)))
        with np.errstate(over="ignore", invalid="ignore"):  # (a state far off: not finite, refused below)
            for _ in range(substeps):
                x, a, b = (np.array(v) for v in self.step(x, w, p_plant, h))
                x = x.ravel()
                j_x, j_w = a @ j_x, a @ j_w + b
            lift = np.eye(self.nx, self.nz)  # ∂x/∂z
            z_next = np.concatenate([x, xi_next.ravel()])
            jacobian = np.vstack([j_x @ lift + j_w @ dw, dxi]) if self.has_compensator else j_x + j_w @ dw
        if not (np.all(np.isfinite(z_next)) and np.all(np.isfinite(jacobian))):
            raise FloatingPointError("the closed loop's map is not finite")
        return z_next, jacobian

    def _jacobians(self) -> ca.Function:
        """(z, y_d) → (w, ξ_next, ∂w/∂z, ∂ξ_next/∂z)."""
        z, y_d = ca.MX.sym("z", self.nz), ca.MX.sym("y_d", self.control.size1_in(1))
        w, xi_next = self.control(z, y_d)
        return ca.Function("control_jacobians", [z, y_d], [w, xi_next, ca.jacobian(w, z), ca.jacobian(xi_next, z)])


def _rk4(f: ca.Function, x, w, p, h: float):
    """One classical Runge-Kutta step of ẋ = f(x, w, p) with w held."""
    k1 = _call(f, [x, w], p)[0]
    k2 = _call(f, [x + (h / 2) * k1, w], p)[0]
    k3 = _call(f, [x + (h / 2) * k2, w], p)[0]
    k4 = _call(f, [x + h * k3, w], p)[0]
    return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
