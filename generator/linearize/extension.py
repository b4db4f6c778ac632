"""The dynamic extension algorithm: integrators on input channels until the decoupling matrix is regular.

This is the algorithm of Descusse and Moog ("Decoupling with dynamic compensation for strong
invertible affine non-linear systems", Int. J. Control 42, 1985), in the form of Isidori,
"Nonlinear Control Systems", 3rd ed., Springer 1995, section 5.4, which De Luca and Lucibello
("A general algorithm for dynamic feedback linearization of robots with elastic joints",
ICRA 1998) apply to elastic joints with full rotor coupling. One step, on ẋ = f + G u with
outputs of relative degrees r_i, α and Q (y^(r) = α + Q u) and rank Q = ρ < m:

1. R: ρ rows of Q that are independent, chosen by increasing relative degree, then by order
   (the outputs that see an input earliest); C: ρ input columns with Q_RC regular, by order.
2. The static feedback  u_C = Q_RC⁻¹ (ξ − α_R − Q_RC̄ u_C̄)  makes y_R^(r_R) = ξ, new states;
   ξ̇ = w are the delayed inputs' new channels, and u_C̄ stay inputs. When the rows R see no
   input outside C (Q_RC̄ = 0 at every sample point) the step takes β = I instead, u_C = ξ: the
   inputs themselves are delayed, as De Luca and Lucibello do, and ξ are physical commands (the
   unicycle's speed, the VSA stiffness command). The extended system
   [ẋ; ξ̇] = [f + G_C Q_RC⁻¹ (ξ − α_R); 0] + [[0, G_C̄ − G_C Q_RC⁻¹ Q_RC̄], [I, 0]] [w; u_C̄]
   is again control affine, with the same outputs (h with feedthrough is substituted too).
3. Repeat. The algorithm ends when the extended Q is regular (rank m), and fails when an
   output has no relative degree or after dim x steps without reaching rank m (the system is
   then not invertible: a dynamic feedback that decouples it does not exist).

Each step delays the inputs C by one integrator; the ranks are generic ranks, the largest over
the sample points, and the compensator states are sampled at y_R^(r_R) = α_R + Q_R u for a
sampled u. The compensator is u(x, ξ, w) (affine in w) and ξ̇(x, ξ, w), composed over the steps.
The report names each step's delayed inputs (a primed name is the channel a previous step
created) and the rank of the decoupling matrix after it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import UserError
from .engine import (ControlAffineSystem, Linearization, OutputBlock, evaluate, linearize, numeric_rank, rank_of,
                     relative_degrees,)


@dataclass(frozen=True)
class ExtensionStep:
    """One step of the algorithm: the inputs delayed (by one integrator each) and Q's rank before and after."""

    delayed: tuple[str, ...]
    rows: tuple[str, ...]  # the outputs whose top derivatives became compensator states
    rank_before: int
    rank_after: int
    degrees: tuple[int, ...]  # the outputs' relative degrees before the step
    integrators: int = 1

    @property
    def manifest(self) -> dict:
        return {"delayed": list(self.delayed), "integrators": self.integrators, "rank_after": self.rank_after}


@dataclass(frozen=True)
class Extension:
    """The extended system (x_e = [x; ξ], inputs w), its compensator and its linearization."""

    original: ControlAffineSystem
    system: ControlAffineSystem
    xi: ca.SX  # compensator states, in the order the steps added them
    xi_names: tuple[str, ...]  # per state: "d^j/dt^j input" it stands for
    plant_input: ca.SX  # u(x, ξ, w)
    xi_rate: ca.SX  # ξ̇(x, ξ, w)
    steps: tuple[ExtensionStep, ...]
    linearization: Linearization
    points: tuple  # the sample points (x_e, p) of the extended system
    # what each compensator state and each new input stands for along a trajectory: ("input", j, m)
    # = d^m/dt^m u_j, ("output", i, r) = y_i^(r) (i flat over the output components)
    xi_meanings: tuple[tuple[str, int, int], ...] = ()
    input_meanings: tuple[tuple[str, int, int], ...] = ()

    @property
    def report(self) -> tuple[str, ...]:
        lines = [f"dynamic extension step {k + 1}: relative degrees ({', '.join(map(str, s.degrees))}), decoupling "
                 f"matrix of rank {s.rank_before} of {len(s.degrees)}; delayed "
                 f"{', '.join(s.delayed)} by {s.integrators} integrator(s) (rows {', '.join(s.rows)}); "
                 f"rank after: {s.rank_after}" for k, s in enumerate(self.steps)]
        return tuple(lines) + self.linearization.report


def _independent(matrix: np.ndarray, order: list[int], axis: int) -> list[int]:
    """Greedy: the indices (rows for axis 0, columns for 1) in `order` that raise the rank."""
    chosen: list[int] = []
    for i in order:
        trial = chosen + [i]
        if rank_of(matrix[trial, :] if axis == 0 else matrix[:, trial]) == len(trial):
            chosen = trial
    return chosen


def _step(system: ControlAffineSystem, rows: list[int], cols: list[int], alpha: ca.SX, decoupling: ca.SX,
          tag: str, pure: bool):
    """One extension: u_C = Q_RC⁻¹ (ξ − α_R − Q_RC̄ u_C̄) (or u_C = ξ, `pure`), ξ̇ = w; returns the new
    system, u(old) as a function of the new state and inputs, and ξ."""
    m_u = system.u.numel()
    rest = [j for j in range(m_u) if j not in cols]
    xi = ca.SX.sym(f"xi{tag}", len(rows))
    w = ca.SX.sym(f"w{tag}", m_u)  # w[j] replaces input j: a new channel (j in C) or the input itself
    q_rc = decoupling[rows, cols]
    u_rest = ca.vertcat(*[w[j] for j in rest]) if rest else ca.SX(0, 1)
    q_rrest = decoupling[rows, rest] if rest else ca.SX(len(rows), 0)
    u_c = xi if pure else ca.solve(q_rc, xi - alpha[rows] - (q_rrest @ u_rest if rest else 0))
    u_old = ca.SX.zeros(m_u, 1)
    for k, j in enumerate(cols):
        u_old[j] = u_c[k]
    for k, j in enumerate(rest):
        u_old[j] = u_rest[k]
    x_e = ca.vertcat(system.x, xi)
    rate = ca.vertcat(ca.substitute(system.dynamics, system.u, u_old), ca.vertcat(*[w[j] for j in cols]))
    f_e = ca.substitute(rate, w, ca.DM.zeros(m_u, 1))
    g_e = ca.jacobian(rate, w)
    outputs = tuple(OutputBlock(b.name, ca.substitute(b.expression, system.u, u_old)) for b in system.outputs)
    names = tuple(f"{name}'" if j in cols else name for j, name in enumerate(system.input_names))
    extended = ControlAffineSystem(x_e, w, system.p, f_e, g_e, outputs, names, rate)
    return extended, u_old, xi


def _extend_points(points, system: ControlAffineSystem, rows: list[int], cols: list[int], alpha: ca.SX,
                   decoupling: ca.SX, rng: np.random.Generator, pure: bool):
    """Sample compensator states for a sampled u: ξ = u_C (pure delay) or ξ = α_R + Q_R u."""
    alphas, qs = evaluate(alpha, system, points), evaluate(decoupling, system, points)
    extended = []
    for (x, p), a, q in zip(points, alphas, qs):
        u = rng.normal(size=q.shape[1])
        extended.append((np.concatenate([x, u[cols] if pure else a.ravel()[rows] + q[rows, :] @ u]), p))
    return extended


def _pure_delay(at: list[np.ndarray], rows: list[int], cols: list[int]) -> bool:
    """The rows R see only the inputs C at every sample point (Q_RC̄ = 0): delaying u_C itself
    (u_C = ξ, β = I) is a step of the algorithm, and keeps the compensator states physical inputs."""
    rest = [j for j in range(at[0].shape[1]) if j not in cols]
    return all(np.max(np.abs(a[np.ix_(rows, rest)]), initial=0.0) <= 1e-10 * max(1.0, np.max(np.abs(a))) for a in at)


def extend(system: ControlAffineSystem, points, seed: int = 0) -> Extension:
    """Run the dynamic extension algorithm on `system` (sample points (x, p)); UserError when it fails."""
    rng = np.random.default_rng(seed)
    original, steps, states, names = system, [], [], []
    channels = [("input", j, 0) for j in range(system.u.numel())]  # the meaning of each current input
    meanings: list[tuple[str, int, int]] = []
    plant_input = None  # u of the original system as a function of the current (x_e, w)
    m = len(system.output_names)
    if m > system.u.numel():
        raise UserError(f"{m} outputs but only {system.u.numel()} inputs: the decoupling matrix cannot be regular")
    for _ in range(system.x.numel() + 1):
        report: list[str] = []
        chains, alpha, decoupling = relative_degrees(system, points, report)
        rank = numeric_rank(decoupling, system, points)
        if steps:
            steps[-1] = dataclasses.replace(steps[-1], rank_after=rank)
        if rank == m:
            lin = linearize(system, points)
            n_x = original.x.numel()
            return Extension(original, system, ca.vertcat(ca.SX(0, 1), *states), tuple(names),
                             system.u if plant_input is None else plant_input,
                             system.dynamics[n_x:], tuple(steps), lin, tuple(points), tuple(meanings),
                             tuple(channels))
        if len(steps) >= original.x.numel():
            break
        values = evaluate(decoupling, system, points)
        at = max(values, key=rank_of)  # a point where the generic rank is reached (same tolerance)
        degrees = [d for c in chains for d in c.degrees]
        rows = _independent(at, sorted(range(m), key=lambda i: (degrees[i], i)), 0)
        cols = _independent(at[rows, :], list(range(system.u.numel())), 1)
        pure = _pure_delay(values, rows, cols)
        new_points = _extend_points(points, system, rows, cols, alpha, decoupling, rng, pure)
        system_next, u_old, xi = _step(system, rows, cols, alpha, decoupling, str(len(steps)), pure)
        plant_input = u_old if plant_input is None else ca.substitute(plant_input, system.u, u_old)
        delayed = tuple(system.input_names[j] for j in cols)
        out_names = tuple(system.output_names[i] for i in rows)
        names += list(delayed) if pure else [f"{out_names[k]}^({degrees[i]})" for k, i in enumerate(rows)]
        for k, (i, j) in enumerate(zip(rows, cols)):
            meaning = channels[j] if pure else ("output", i, degrees[i])
            meanings.append(meaning)
            channels[j] = (meaning[0], meaning[1], meaning[2] + 1)
        states.append(xi)
        steps.append(ExtensionStep(delayed, out_names, rank, rank, tuple(degrees)))
        system, points = system_next, new_points
    raise UserError(f"the dynamic extension algorithm did not reach a regular decoupling matrix in "
                    f"{original.x.numel()} steps (rank {rank} of {m}): no dynamic feedback decouples these outputs",
                    hint="Choose other outputs (the system is not invertible from the inputs to these outputs).")


def rename(ext: Extension, x_e: ca.SX, w: ca.SX) -> Extension:
    """The same extension with its extended state and new inputs replaced by the symbols x_e and w
    (a family's own names, e.g. the VSA model's k and k̇ for the compensator states)."""
    old = [ext.system.x, ext.system.u]

    def sub(expr: ca.SX) -> ca.SX:
        return ca.substitute([expr], old, [x_e, w])[0]

    system = ext.system
    renamed = ControlAffineSystem(x_e, w, system.p, sub(system.f), sub(system.g),
                                  tuple(OutputBlock(b.name, sub(b.expression)) for b in system.outputs),
                                  system.input_names, None if system.rate is None else sub(system.rate))
    lin = ext.linearization
    chains = tuple(dataclasses.replace(c, derivatives=tuple(sub(d) for d in c.derivatives), alpha=sub(c.alpha),
                                       decoupling=sub(c.decoupling)) for c in lin.chains)
    linearization = dataclasses.replace(lin, chains=chains, psi=sub(lin.psi), alpha=sub(lin.alpha),
                                        decoupling=sub(lin.decoupling))
    n_x = ext.original.x.numel()
    return dataclasses.replace(ext, system=renamed, xi=x_e[n_x:], plant_input=sub(ext.plant_input),
                               xi_rate=sub(ext.xi_rate), linearization=linearization)
