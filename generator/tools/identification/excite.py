"""`vsagen excite MODEL`: a periodic excitation for identification, written as an experiment.

A finite Fourier series per joint (Swevers, Ganseman, Tükel, De Schutter and Van Brussel, "Optimal
robot excitation and identification", 1997):

    q_i(t) = q0_i + Σ_{l=1..L} a_il sin(l ω_f t) + b_il cos(l ω_f t),   ω_f = 2π / T,

q0 the middle of the q range. On N samples of one period the base columns of the link regressor Y(q,
q̇, q̈) (`regressor`, at the model's parameter values) are stacked into W(a, b). The coefficients
minimize J = tr(A⁻¹), A = D WᵀW D the information matrix with its columns scaled to unit norm
(D = diag(WᵀW)^(−1/2)): tr(A) = p, so cond(A) = λ_max/λ_min ≤ tr(A) tr(A⁻¹) = p J and J is a smooth
bound on the squared condition number that `identify` reports. q, q̇ and q̈ are linear in (a, b): the
declared ranges, shrunk by RANGE_MARGIN, are linear constraints at every sample. Ipopt (limited-memory
Hessian) from a seeded feasible start. The series is written as `sine` terms (A sin(l ω_f t + φ) with
A = √(a² + b²), φ = atan2(b, a)), faded in over one period from rest at q0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import yaml

from ...errors import UserError
from ...families.model import BuiltModel
from ...spec.sampling import Sampler
from .base import base_parameters
from .regressor import STRUCTURAL_SAMPLES

RANGE_MARGIN = 0.9  # of each declared half-range
SAMPLES_PER_PERIOD = 80
MAX_ITERATIONS = 300
# a local optimum is what a design needs, not its last digits: a feasible point where Ipopt stopped counts
STOPPED = ("Maximum_Iterations_Exceeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class Excitation:
    q0: np.ndarray  # (n,)
    a: np.ndarray  # (n, L) sine coefficients
    b: np.ndarray  # (n, L) cosine coefficients
    period: float
    condition_start: float
    condition: float
    not_excited: tuple[str, ...] = ()  # runtime parameters outside the link regressor (`link_columns`)

    def jets(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ at the times t, each (len(t), n)."""
        harmonics = np.arange(1, self.a.shape[1] + 1)
        w = 2 * math.pi / self.period * harmonics
        s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
        q = self.q0 + s @ self.a.T + c @ self.b.T
        dq = (c * w) @ self.a.T - (s * w) @ self.b.T
        ddq = -(s * w ** 2) @ self.a.T - (c * w ** 2) @ self.b.T
        return q, dq, ddq


def _bounds(model: BuiltModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """q0 and the half-widths the excitation may use for q − q0, q̇, q̈."""
    spec = model.spec
    lo, hi = np.array(spec.range("q")).T
    half = [RANGE_MARGIN * np.min(np.abs(np.array(spec.range(name))), axis=1) for name in ("dq", "ddq")]
    return 0.5 * (lo + hi), RANGE_MARGIN * 0.5 * (hi - lo), half[0], half[1]


def _stacked_regressor(model: BuiltModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """W: the link regressor Y(q_k, q̇_k, q̈_k) at the model's parameter values, sample under sample
    (q, q̇, q̈ of shape (n, samples))."""
    samples = q.shape[1]
    y = np.array(model.function("regressor").map(samples)(q, dq, ddq, np.array(model.parameter_defaults))[0])
    p = len(model.spec.runtime_parameters)
    return np.vstack([y[:, k * p:(k + 1) * p] for k in range(samples)])


def _condition(model: BuiltModel, q, dq, ddq, columns: list[int]) -> float:
    w = _stacked_regressor(model, q.T, dq.T, ddq.T)[:, columns]
    return float(np.linalg.cond(w / np.linalg.norm(w, axis=0)))


def link_columns(model: BuiltModel, samples: int = STRUCTURAL_SAMPLES) -> tuple[list[int], tuple[str, ...]]:
    """The base columns of the link regressor Y(q, q̇, q̈) itself, stacked at seeded q, q̇, q̈ in the
    declared ranges, and the runtime parameters it does not contain. A spring stiffness or a motor
    inertia is in the motor and spring equations `identify` uses, not in Y (its column is zero): the
    design cannot excite it through Y, and leaves it out (a zero column made J = tr(A⁻¹) a NaN)."""
    sampler = Sampler(model.spec, 0, model.extra_state)
    q, dq, ddq = (np.column_stack([sampler.range(name) for _ in range(samples)]) for name in ("q", "dq", "ddq"))
    base = base_parameters(_stacked_regressor(model, q, dq, ddq), model.spec.runtime_names)
    return list(base.independent), tuple(model.spec.runtime_names[j] for j in base.absent)


def design(model: BuiltModel, harmonics: int, period: float, seed: int) -> Excitation:
    """The Fourier coefficients that minimize J within the ranges."""
    if not model.has("regressor"):
        raise UserError(f"{model.spec.name}: no link regressor to excite (it needs runtime parameters that enter "
                        "M ddq + N linearly)")
    n, (columns, absent) = model.spec.n, link_columns(model)
    if not columns:
        raise UserError(f"{model.spec.name}: none of the runtime parameters ({', '.join(absent)}) is in the link "
                        "regressor M ddq + N = Y p + tau0, which the excitation design shapes",
                        hint="identify estimates them from the motor equations of any run that moves the motors.")
    q0, q_half, dq_half, ddq_half = _bounds(model)
    t = np.arange(SAMPLES_PER_PERIOD) * period / SAMPLES_PER_PERIOD
    w = 2 * math.pi / period * np.arange(1, harmonics + 1)
    s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
    a, b = ca.MX.sym("a", n, harmonics), ca.MX.sym("b", n, harmonics)
    basis = {name: ca.DM(value) for name, value in (("s", s.T), ("c", c.T), ("ds", (s * w).T), ("dc", (c * w).T),
                                                    ("dds", (s * w ** 2).T), ("ddc", (c * w ** 2).T))}
    q = ca.repmat(ca.DM(q0), 1, len(t)) + a @ basis["s"] + b @ basis["c"]  # (n, N)
    dq = a @ basis["dc"] - b @ basis["ds"]
    ddq = -a @ basis["dds"] - b @ basis["ddc"]
    y = model.function("regressor").map(len(t))(q, dq, ddq, ca.DM(model.parameter_defaults))[0]
    p = len(model.spec.runtime_parameters)
    stacked = ca.vertcat(*[y[:, k * p:(k + 1) * p] for k in range(len(t))])[:, columns]
    info = stacked.T @ stacked
    scale = ca.diag(1 / ca.sqrt(ca.diag(info)))
    objective = ca.trace(ca.inv(scale @ info @ scale))
    limits = ca.vertcat(*[ca.vec(ca.diag(ca.DM(1 / half)) @ (value - offset)) for value, offset, half in
                          ((q, ca.repmat(ca.DM(q0), 1, len(t)), q_half), (dq, 0, dq_half), (ddq, 0, ddq_half))])
    solver = ca.nlpsol("excite", "ipopt", {"x": ca.vertcat(ca.vec(a), ca.vec(b)), "f": objective, "g": limits},
                       {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.max_iter": MAX_ITERATIONS,
                        "ipopt.hessian_approximation": "limited-memory"})
    start = np.random.default_rng(seed).uniform(-1, 1, 2 * n * harmonics)
    peak = float(np.max(np.abs(np.array(ca.Function("g", [ca.vertcat(ca.vec(a), ca.vec(b))], [limits])(start)))))
    start /= 1.25 * peak  # feasible, with room
    result = solver(x0=start, lbg=-1, ubg=1)
    feasible = float(np.max(np.abs(np.array(result["g"])))) <= 1 + 1e-6
    if not feasible or not (solver.stats()["success"] or solver.stats()["return_status"] in STOPPED):
        raise UserError(f"{model.spec.name}: the excitation design failed ({solver.stats()['return_status']})",
                        hint="Try another --seed, fewer --harmonics or a longer --period.")
    x = np.array(result["x"]).ravel()
    coefficients = x[:n * harmonics].reshape(harmonics, n).T, x[n * harmonics:].reshape(harmonics, n).T
    first = Excitation(q0, start[:n * harmonics].reshape(harmonics, n).T, start[n * harmonics:].reshape(harmonics, n).T,
                       period, 0.0, 0.0)
    best = Excitation(q0, *coefficients, period, 0.0, 0.0)
    return Excitation(q0, *coefficients, period, _condition(model, *first.jets(t), columns),
                      _condition(model, *best.jets(t), columns), absent)


def experiment_text(model: BuiltModel, excitation: Excitation, periods: int, rate: float) -> str:
    """The `experiment` mapping `vsagen simulate --experiment FILE` runs: faded in over one period."""
    period = excitation.period
    sines = [{"amplitude": [round(float(v), 9) for v in np.hypot(excitation.a[:, l], excitation.b[:, l])],
              "frequency": round((l + 1) / period, 12),
              "phase": [round(float(v), 9) for v in np.arctan2(excitation.b[:, l], excitation.a[:, l])],
              "start": 0.0, "ramp": period} for l in range(excitation.a.shape[1])]
    document = {"experiment": {"duration": round(period * (periods + 1), 9), "rate": rate, "transient": period,
                               "reference": {"q": {"initial": [round(float(v), 9) for v in excitation.q0],
                                                   "sine": sines}}}}
    head = (f"# excitation for vsagen identify, by vsagen excite: {excitation.a.shape[1]} harmonics of "
            f"{1 / period:g} Hz, condition number {excitation.condition:.3g} (from {excitation.condition_start:.3g})\n")
    return head + yaml.safe_dump(document, sort_keys=False, default_flow_style=None)
