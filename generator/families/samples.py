"""Seeded in-domain arguments of a model's functions, and a validation that every function is finite there
(and that a tree's M(q) is positive definite).

The families stage builds CasADi graphs from formulas anyone may write; a graph that overflows
at ordinary states (an exponent of 100000, a division by a vanishing term) is a model error, so
it is refused here, with the function and the point, before anything is emitted.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics.rigid_dynamics import rigid_dynamics
from ..errors import Location, UserError
from ..spec.outputs import PARAMS, jet_names
from ..spec.robot import Tree
from ..spec.sampling import SPECIAL_POINTS, Sampler
from ..spec.schema import ModelSpec
from .model import BuiltModel, GeneratedFunction

VALIDATION_SAMPLES = 3


def evaluate(function: ca.Function, args) -> list[np.ndarray]:
    """The CasADi graph at numeric arguments: vectors as 1-D arrays, matrices 2-D."""
    return [np.array(v.full()).squeeze(axis=1) if v.shape[1] == 1 else np.array(v.full())
            for v in function.call([ca.DM(a) for a in args])]


def arguments(model: BuiltModel, generated, sampler: Sampler, dtype=np.float64) -> list[np.ndarray]:
    """Seeded inputs of one function inside its domain: z (the input of Ψ⁻¹) is Ψ of a sampled
    state, so it is a point Ψ⁻¹ is defined at; everything else comes from the declared ranges.
    Rounded to `dtype` (the precision of a build, so only its arithmetic is compared)."""
    args = [sampler.value(name, rows * cols) for name, rows, cols in generated.inputs]
    names = [name for name, _, _ in generated.inputs]
    if "z" in names and model.has("psi"):
        psi_args = [sampler.state()] + ([args[names.index(PARAMS)]] if PARAMS in names else [])
        args[names.index("z")] = evaluate(model.function("psi"), psi_args)[0]
        if "q_guess" in names:
            args[names.index("q_guess")] = psi_args[0][:model.spec.n] + GUESS_OFFSET
    if model.spec.outputs and model.has("psi"):
        _reference_jets(model, sampler, names, args)
    return [np.asarray(a).astype(dtype).astype(float) for a in args]


GUESS_OFFSET = 0.01  # rad: the q_guess of Ψ⁻¹ and the feedforward, this far from the true q


def _reference_jets(model: BuiltModel, sampler: Sampler, names: list[str], args: list) -> None:
    """Declared outputs: reference jets y_d, …, y_d^(r) a trajectory can have, the z entries and the top
    derivatives α + Q u of a sampled state x and input u; q_guess near x's q."""
    x, u = sampler.state(), sampler.value("u", 0)
    p = [args[names.index(PARAMS)]] if PARAMS in names else []
    z = evaluate(model.function("psi"), [x] + p)[0]
    top = evaluate(model.function("alpha"), [x] + p)[0] + evaluate(model.function("decoupling"), [x] + p)[0] @ u
    values = {}
    for name, degrees in model.chains:
        index = [k for k, e in enumerate(model.z_map) if e["output"] == name]
        for j, jet_name in enumerate(jet_names(name, degrees[0])):
            if j < degrees[0]:
                values[jet_name] = z[[k for k in index if model.z_map[k]["order"] == j]]
            else:
                values[jet_name] = top[[k for k, t in enumerate(model.top_map) if t["output"] == name]]
    for i, name in enumerate(names):
        if name in values:
            args[i] = values[name]
        elif name == "q_guess" and "z" not in names:
            args[i] = x[:model.spec.n] + GUESS_OFFSET


def _in_domain(generated: GeneratedFunction, args: list) -> bool:
    """Whether the flat API evaluates the function at `args` (its domain guard, if any, passes)."""
    guard = generated.guard_for("double")
    return guard is None or all(np.all(np.asarray(v) > 0) for v in evaluate(guard, args))


def check_finite(model: BuiltModel, samples: int = VALIDATION_SAMPLES) -> None:
    """Every function finite at `samples` seeded in-domain points (the sampler of `vsagen check`) and
    at the special points of the ranges (`SPECIAL_POINTS`: zero, centre, both ends) where its domain
    guard lets the C evaluate it (a kinematic singularity there is a status, not a fault)."""
    special = [Sampler(model.spec, 0, model.extra_state, at) for at in SPECIAL_POINTS]
    sampler = Sampler(model.spec, 0, model.extra_state)
    for generated in model.functions:
        points = [(arguments(model, generated, s), f"the ranges' {s.at} point", True) for s in special]
        points += [(arguments(model, generated, sampler), "an ordinary point", False) for _ in range(samples)]
        for args, where, guarded in points:
            if guarded and not _in_domain(generated, args):
                continue
            values = evaluate(generated.function, args)
            if not all(np.all(np.isfinite(v)) for v in values):
                point = ", ".join(f"{name} = {np.round(np.asarray(a, dtype=float), 4).tolist()}"
                                  for (name, _, _), a in zip(generated.inputs, args))
                raise UserError(f"the model's {generated.name} is not finite at {where} inside the declared "
                                f"ranges ({point}): an expression overflows or divides by zero there",
                                Location(model.spec.path or model.spec.source),
                                "Check the formulas and the ranges.")


MASS_SAMPLES = 8
SINGULAR = 1e-12  # λ_min(M) ≤ SINGULAR · λ_max(M): M is singular to double precision


def check_mass_matrix(spec: ModelSpec, samples: int = MASS_SAMPLES) -> None:
    """A tree's M(q) positive definite at `samples` seeded q in the declared range (runtime parameters
    at their values). Links of positive definite inertia always give M > 0; point masses and rods
    (semidefinite tensors) can leave a direction of q̇ without kinetic energy: a point mass on the
    axis of its own revolute joint gives M a zero row. The link blamed is the one of the last joint
    the null vector v (M v = 0) moves: v carries no energy, so neither does that link's motion."""
    if not isinstance(spec.robot, Tree):
        return
    rd = rigid_dynamics(spec)
    q = ca.SX.sym("q", spec.n)
    mass = ca.Function("M", [q, rd.p], [rd.mass_matrix(q)])
    sampler = Sampler(spec, 0)
    p = np.concatenate([sampler.parameters(), np.zeros(rd.p.numel() - len(spec.runtime_parameters))])
    for _ in range(samples):
        qs = sampler.value("q", spec.n)
        eigenvalues, vectors = np.linalg.eigh(np.array(mass(qs, p)))
        if eigenvalues[0] > SINGULAR * max(eigenvalues[-1], 0.0):
            continue
        null = np.abs(vectors[:, 0])
        link = spec.robot.links[max(np.flatnonzero(null > 1e-6 * null.max()))]
        raise UserError(f"M(q) is singular at q = {np.round(qs, 4).tolist()} (smallest eigenvalue "
                        f"{eigenvalues[0]:.3g}, largest {eigenvalues[-1]:.3g}): moving joint '{link.joint.name}' moves "
                        f"no inertia of link '{link.name}' and the links below it",
                        link.where or Location(spec.path or spec.source),
                        "A point mass on the axis of its own revolute joint has no inertia about it: move its com "
                        "off the axis or give it an inertia tensor.")
