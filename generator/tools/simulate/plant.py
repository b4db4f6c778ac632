"""The plant: the model's symbolic dynamics (possibly mismatched), integrated by CVODES between
samples, and the state it starts from (Ψ⁻¹ of the reference jets plus the declared initial error)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...dynamics.rigid_dynamics import rigid_dynamics
from ...errors import UserError, reraise_interruption
from ...families import build_model
from ...families.load import LOAD_INPUT
from ...families.model import BuiltModel
from ...spec.experiment import STIFFNESS_KEY, Experiment
from ...spec.outputs import PARAMS
from ...spec.robot import Explicit, Tree
from ...spec.schema import ModelSpec

PLANT_TOLERANCE = 1e-11


def scaled_spec(spec: ModelSpec, factor: float) -> ModelSpec:
    """Every link mass and inertia times `factor` (explicit models: M(q) and N(q, q̇))."""
    if factor == 1.0:
        return spec
    f = float(factor)
    robot = spec.robot
    if isinstance(robot, Tree):
        links = tuple(dataclasses.replace(link, mass=f * link.mass, inertia=tuple(f * e for e in link.inertia))
                      for link in robot.links)
        robot = dataclasses.replace(robot, links=links)
    elif isinstance(robot, Explicit):
        robot = dataclasses.replace(robot, mass_matrix=tuple(tuple(f * e for e in row) for row in robot.mass_matrix),
                                    bias=tuple(f * e for e in robot.bias))
    return dataclasses.replace(spec, robot=robot)


def _with_p(args: list, p) -> list:
    return args + [p] if p is not None and p.numel() else args


@dataclass
class Plant:
    """ẋ = plant(x, u, p, τ_ext), integrated over one sample interval by CVODES."""

    model: BuiltModel
    nx: int
    nu: int
    step: ca.Function
    np: int

    tolerance: float = PLANT_TOLERANCE

    @property
    def description(self) -> str:
        return f"plant by CVODES (tol {self.tolerance:g})"

    def advance(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        """x at the end of the interval (RuntimeError when CVODES fails). SIGTERM or Ctrl-C arriving while
        CVODES integrates is raised inside it, which reports "rhs failed: KeyboardInterrupt": that failure
        is raised again as the interruption (`errors.reraise_interruption`), so that the command unwinds."""
        try:
            out = self.step(x0=x, p=np.concatenate([u, p, tau_ext]))
        except RuntimeError:
            reraise_interruption()
            raise
        return np.array(out["xf"]).ravel()


def plant_ode(plant_model: BuiltModel) -> ca.Function:
    """ẋ = f(x, u, p, τ_ext), the plant of a run: the model's `dynamics` (with a compensator the plant
    before it), the external joint torque through `dynamics_load`, on the rigid torque (u + τ_ext), or
    as M(q)⁻¹ τ_ext on q̈ (articulated-body solve, no symbolic inverse)."""
    spec = plant_model.spec
    n, family = spec.n, spec.family
    dynamics = plant_model.plant or plant_model.function("dynamics")  # with an extension: the plant before it
    n_p = len(spec.runtime_parameters)
    nx, nu = dynamics.size1_in(0), dynamics.size1_in(1)
    x, u, p, tau_ext = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p), ca.SX.sym("tau_ext", n)
    if plant_model.has("dynamics_load") and plant_model.plant is None:  # (it is of the extended state)
        dx = plant_model.function("dynamics_load")(*_with_p([x, u, tau_ext], p))
    elif family == "rigid":
        dx = dynamics(*_with_p([x, u + tau_ext], p))
    else:
        dx = dynamics(*_with_p([x, u], p))
        rd = rigid_dynamics(spec)
        qs, ws = ca.SX.sym("q", n), ca.SX.sym("w", n)
        solve = ca.Function("minv", _with_p([qs, ws], rd.p), [rd.inverse_mass_times(qs, ws)])
        dx = ca.vertcat(dx[:n], dx[n:2 * n] + solve(*_with_p([x[:n], tau_ext], p)), dx[2 * n:])
    return ca.Function("plant_ode", [x, u, p, tau_ext], [dx], ["x", "u", "p", "tau_ext"], ["dx"])


def build_plant(plant_model: BuiltModel, dt: float, tolerance: float = PLANT_TOLERANCE) -> Plant:
    f = plant_ode(plant_model)
    x, u, p, tau_ext = (ca.SX.sym(name, f.size1_in(k)) for k, name in enumerate(("x", "u", "p", "tau_ext")))
    ode = {"x": x, "p": ca.vertcat(u, p, tau_ext), "ode": f(x, u, p, tau_ext)}
    step = ca.integrator("plant", "cvodes", ode, 0.0, dt, {"abstol": tolerance, "reltol": tolerance,
                                                           "max_num_steps": 100000})
    return Plant(plant_model, f.size1_in(0), f.size1_in(1), step, f.size1_in(2), tolerance)


def mismatched_plant(model: BuiltModel, experiment: Experiment) -> BuiltModel:
    if experiment.mass_scale == 1.0:
        return model
    return build_model(scaled_spec(model.spec, experiment.mass_scale))


def rest_state(plant_model: BuiltModel, q, dq, ddq, sigma, p, s_guess) -> np.ndarray:
    """Antagonistic models without Ψ⁻¹ (visco-elastic): (p, s) with q̈ = ddq and σ = sigma at ṗ = q̇, ṡ = 0."""
    n = len(q)
    y = ca.SX.sym("y", 2 * n)
    x = ca.vertcat(ca.DM(q), ca.DM(dq), y[:n], ca.DM(dq), y[n:], ca.DM.zeros(n, 1))
    pp = [ca.DM(p)] if len(p) else []
    residual = ca.vertcat(plant_model.function("dynamics")(x, ca.DM.zeros(2 * n, 1), *pp)[n:2 * n] - ddq,
                          plant_model.function("stiffness")(x, *pp) - sigma)
    newton = ca.Function("newton", [y], [residual, ca.jacobian(residual, y)])
    guess = np.concatenate([q, s_guess])
    for _ in range(50):
        r, j = (np.array(v) for v in newton(guess))
        step = np.linalg.solve(j, r.ravel())
        guess = guess - step
        if np.max(np.abs(step)) < 1e-14:
            break
    return np.concatenate([q, dq, guess[:n], dq, guess[n:], np.zeros(n)])


def _declared_initial_state(model: BuiltModel, plant_model: BuiltModel, experiment: Experiment, p_plant):
    """Declared outputs: x0 = Ψ⁻¹(z0) from the experiment's guess, z0 the references' jets at t = 0
    (block by block, orders 0 … r − 1) with the initial errors added to the positions."""
    errors = dict(experiment.initial_error)
    references = dict(experiment.references) | ({STIFFNESS_KEY[model.spec.family]: experiment.stiffness}
                                                 if experiment.stiffness is not None else {})
    z0 = []
    for name, degrees in model.chains:  # z: block after block, each block's orders 0 … r − 1
        jet = references[name].jet(np.zeros(1), degrees[0] - 1)[:, 0, :]
        jet[0] = jet[0] + np.array(errors.get(name, np.zeros(jet.shape[1])))
        z0 += list(jet)
    args = [np.concatenate(z0), np.array(experiment.guess)] + ([p_plant] if len(p_plant) else [])
    psi_inv = next(g for g in plant_model.functions if g.name == "psi_inv")
    guard = [np.array(v).ravel() for v in psi_inv.guard.call([ca.DM(a) for a in args])]
    x0 = np.array(psi_inv.function.call([ca.DM(a) for a in args])[0]).ravel()
    if not (all(np.all(v > 0) for v in guard) and np.all(np.isfinite(x0))):
        failed = [psi_inv.guard.name_out(k) for k, v in enumerate(guard) if not np.all(v > 0)]
        raise UserError(f"{model.spec.name}: no state realizes the output references at t = 0 from the guess "
                        f"q = {list(experiment.guess)} ({', '.join(failed) or 'not finite'})",
                        hint="Move the references into the workspace, or give the experiment a 'guess' nearer to "
                             "a configuration that reaches them.")
    return x0


def _viscoelastic_initial_state(model: BuiltModel, jet: list[np.ndarray], k_jet: list[np.ndarray], pp: list
                                ) -> np.ndarray:
    """Visco-elastic joints (no Ψ⁻¹): q, q̇ of the jet (vsa: k, k̇ of the stiffness jet) and the motors where
    the feedforward puts them for that jet at its quasi-static deflection, θ = q + τ_s⁻¹(w), θ̇ = q̇ +
    D_s⁻¹ (w − τ_s(θ − q))."""
    feedforward = model.function("feedforward")
    values = dict(zip(("q_d", "dq_d", "ddq_d", "q3_d"), jet)) | dict(zip(("k_d", "dk_d", "ddk_d"), k_jet))
    values |= {"phi_d": np.zeros(model.spec.n), LOAD_INPUT: np.zeros(model.spec.n)}
    outputs = {}
    for _ in range(2):  # first φ_static, then the feedforward at it
        args = [values[name] for name in feedforward.name_in() if name != PARAMS] + pp
        outputs = dict(zip(feedforward.name_out(), (np.array(v).ravel() for v in feedforward(*args))))
        values["phi_d"] = outputs["phi_static"]
    return np.concatenate([jet[0], jet[1], outputs["theta_d"], outputs["dtheta_d"], *k_jet[:2]])


def initial_state(model: BuiltModel, plant_model: BuiltModel, experiment: Experiment, q_jet0, s_jet0,
                  p_plant) -> np.ndarray:
    if model.spec.outputs:
        return _declared_initial_state(model, plant_model, experiment, p_plant)
    errors = dict(experiment.initial_error)
    n = model.spec.n
    zq = [np.array(v, dtype=float) for v in q_jet0[:-1]]
    zq[0] = zq[0] + np.array(errors.get("q", np.zeros(n)))
    if model.spec.family == "rigid":
        return np.concatenate(zq[:2])
    key = STIFFNESS_KEY.get(model.spec.family) if s_jet0 is not None else None  # a mixed arm may have no vsa joint
    zs = []
    if key:  # orders 0 … r − 1 of the stiffness output (r = 2, or what a dynamic extension reached)
        zs = [s_jet0[0] + np.array(errors.get(key, np.zeros(len(s_jet0[0]))))] + [np.asarray(v) for v in s_jet0[1:-1]]
    pp = [ca.DM(p_plant)] if len(p_plant) else []
    if plant_model.chains != model.chains and not model.has("psi_inv"):  # a visco-elastic law (no Ψ⁻¹) on
        # another plant (--compare): start where the plant's own model is at the references
        r_q = dict(plant_model.chains)["q"][0]
        r_s = dict(plant_model.chains).get(key, (2,))[0] if key else 0
        return initial_state(plant_model, plant_model, experiment, [v[0] for v in experiment.q.jet(np.zeros(1), r_q)],
                             [v[0] for v in experiment.stiffness.jet(np.zeros(1), r_s)] if key else None, p_plant)
    if plant_model.chains != model.chains:  # another model as the plant (e.g. the complete one under the
        # reduced controller): start where the controller's model is at the references, on the plant's states
        x0 = np.array(model.function("psi_inv")(np.concatenate(zq + zs), *pp)).ravel()
    elif plant_model.has("psi_inv"):
        x0 = np.array(plant_model.function("psi_inv")(np.concatenate(zq + zs), *pp)).ravel()
    elif plant_model.has("feedforward") and "phi_d" in plant_model.function("feedforward").name_in():
        x0 = _viscoelastic_initial_state(plant_model, zq + [np.asarray(q_jet0[-1])],
                                         zs + [np.asarray(s_jet0[-1])] if zs else [], pp)
    else:
        s_mid = np.array([0.5 * (lo + hi) for lo, hi in model.spec.range("s")])
        x0 = rest_state(plant_model, zq[0], zq[1], zq[2], zs[0], p_plant, s_mid)
    if not np.all(np.isfinite(x0)):
        raise UserError(f"{model.spec.name}: the initial state for the references at t = 0 is not finite "
                        f"(x0 = {np.round(x0, 6).tolist()}); the transmission cannot realize this position/"
                        "stiffness pair: change the experiment's references")
    return x0


def offset_state(model: BuiltModel, x0: np.ndarray, offsets: tuple[tuple[str, tuple[float, ...]], ...]) -> np.ndarray:
    """x0 with the experiment's `initial_state` offsets added block by block (layout.x of `model`, the
    compensator states ξ included, which the controller then holds)."""
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    x0 = np.array(x0, dtype=float)
    for name, values in offsets:
        if name not in blocks or blocks[name].size != len(values):
            raise UserError(f"option --initial-state: {model.spec.name} has no state block '{name}' of "
                            f"{len(values)} entries (layout.x: {', '.join(blocks)})")
        block = blocks[name]
        x0[block.offset:block.offset + block.size] += np.array(values)
    return x0
