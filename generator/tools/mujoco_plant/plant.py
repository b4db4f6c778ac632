"""The plant with MuJoCo's link dynamics and the model's transmission, integrated together.

The state is the model's plant state x = [q; q̇; x_t] (x_t: motors, stiffness actuators, whatever the
family has). The transmission acts on the links through the joint torque τ_J(x, u): the model's own
link equation M q̈ + N = τ_J gives it as τ_J = M(q) q̈_model(x, u) + N(q, q̇), exact for every family
whatever M and N are (it is the torque its springs, dampers or drives exert). MuJoCo then computes
the links' motion under it,

    q̈ = MuJoCo forward dynamics (q, q̇, qfrc_applied = τ_J(x, u) + τ_ext)   (mj_forward: CRBA, RNE, LDLᵀ),
    ẋ_t = the model's dynamics rows of x_t (x, u),

and the whole state advances by classical Runge–Kutta (RK4) with `substeps` fixed steps per control
sample (u and τ_ext held: the controller's ZOH). The complete model's rotor coupling (θ̈ depends on
q̈ through S(q)) does not split this way and is refused.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np

from ...dynamics.rigid_dynamics import rigid_dynamics
from ...errors import UserError
from ...families.model import BuiltModel
from .compiled import CompiledFunction
from .consistency import Consistency, compare
from .scene import Scene, build_scene

MIN_SUBSTEPS = 4
STEP_PHASE = 0.5  # ω_max h: RK4's local error on the fastest mode ~ (ω h)^5 / 120 = 3e-4 of its amplitude


def default_substeps(model: BuiltModel, dt: float) -> int:
    """RK4 steps per sample: ω_max h ≤ STEP_PHASE for the fastest elastic mode or pole of the damped
    linearization (the modal analysis of `vsagen info`: a real pole −D/M beyond RK4's stability
    interval, |λ h| < 2.78, would diverge), at least MIN_SUBSTEPS."""
    modes = model.modes
    if modes is None:
        return MIN_SUBSTEPS
    frequencies = [f for fs in modes["frequencies_hz"] + modes["locked_motor_hz"] for f in fs]
    frequencies += [pole["hz"] for poles in modes["poles"] for pole in poles]
    omega = 2 * np.pi * max(frequencies, default=0.0)
    return max(MIN_SUBSTEPS, int(np.ceil(omega * dt / STEP_PHASE)))


def transmission_function(plant_model: BuiltModel) -> ca.Function:
    """(x, u, p) -> (τ_J, ẋ_t): the joint torque on the links and the transmission's rates."""
    spec = plant_model.spec
    if spec.drive.coupling == "complete":
        raise UserError(f"{spec.name}: --plant mujoco integrates the links apart from the transmission; the complete "
                        "model's rotors couple to the links' accelerations (S(q) theta''), which that split cannot "
                        "carry", hint="Simulate the complete model on the internal plant (without --plant).")
    dynamics = plant_model.plant or plant_model.function("dynamics")
    n = spec.n
    rd = rigid_dynamics(spec)
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    args = [x, u] + ([rd.p] if rd.p.numel() else [])
    dx = dynamics(*args)
    q, dq = x[:n], x[n:2 * n]
    tau_link = rd.mass_times(q, dx[n:2 * n]) + rd.bias(q, dq)
    return ca.Function("transmission", [x, u, rd.p], [ca.densify(tau_link), ca.densify(dx[2 * n:])], {"cse": True})


@dataclass
class MujocoPlant:
    """`advance` has the internal plant's signature: x after one sample interval from x under u, τ_ext."""

    scene: Scene
    transmission: CompiledFunction  # `transmission_function`, compiled
    n: int
    nx: int
    nu: int
    dt: float
    substeps: int
    data: mujoco.MjData
    evaluations: int = 0

    def __post_init__(self) -> None:
        self.dof = np.array(self.scene.dof, dtype=int)  # the model's joints' entries of qpos, qvel, qacc

    @property
    def step(self) -> float:
        return self.dt / self.substeps

    @property
    def description(self) -> str:
        return (f"plant: MuJoCo {mujoco.__version__} link dynamics ({self.scene.source}) with the model's "
                f"transmission, RK4 at h = {self.step:.3g} s ({self.substeps} per sample)")

    def link_acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        self.data.qpos[self.dof], self.data.qvel[self.dof], self.data.qfrc_applied[self.dof] = q, dq, tau
        mujoco.mj_forward(self.scene.model, self.data)
        self.evaluations += 1
        return self.data.qacc[self.dof]  # (fancy indexing: a copy)

    def rate(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        n = self.n
        tau_link, rest = self.transmission(x, u, p)
        return np.concatenate([x[n:2 * n], self.link_acceleration(x[:n], x[n:2 * n], tau_link + tau_ext), rest])

    def advance(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        return rk4(lambda state: self.rate(state, u, p, tau_ext), x, self.step, self.substeps)


def rk4(rate: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float, steps: int) -> np.ndarray:
    """`steps` classical Runge–Kutta steps of ẋ = rate(x): x + h (k1 + 2 k2 + 2 k3 + k4) / 6."""
    for _ in range(steps):
        k1 = rate(x)
        k2 = rate(x + 0.5 * h * k1)
        k3 = rate(x + 0.5 * h * k2)
        k4 = rate(x + h * k3)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def build_mujoco_plant(plant_model: BuiltModel, scene: Scene, dt: float, substeps: int) -> MujocoPlant:
    transmission = CompiledFunction(transmission_function(plant_model))
    dynamics = plant_model.plant or plant_model.function("dynamics")
    return MujocoPlant(scene, transmission, plant_model.spec.n, dynamics.size1_in(0), dynamics.size1_in(1), dt,
                       substeps, mujoco.MjData(scene.model))


class MujocoPlantBuilder:
    """For `simulate.run`'s plant_builder: the scene of the plant model at the run's parameters, its
    consistency report (kept here, `consistency`), and the plant."""

    def __init__(self, urdf: Path | None = None, substeps: int | None = None, mass_scale: float = 1.0):
        self.urdf, self.substeps, self.mass_scale = urdf, substeps, mass_scale
        self.scene: Scene | None = None
        self.consistency: Consistency | None = None
        self.plant: MujocoPlant | None = None  # the last one built

    def __call__(self, plant_model: BuiltModel, dt: float, p_plant: np.ndarray) -> MujocoPlant:
        spec = plant_model.spec
        values = {symbol: float(v) for (symbol, _), v in zip(spec.runtime_parameters, p_plant)}
        self.scene = build_scene(spec, values, self.urdf, self.mass_scale if self.urdf else 1.0)
        self.consistency = compare(spec, self.scene, p_plant, values)
        self.plant = build_mujoco_plant(plant_model, self.scene, dt, self.substeps or default_substeps(plant_model, dt))
        return self.plant
