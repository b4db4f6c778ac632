"""Before the loop: does MuJoCo's model of the links have vsagen's dynamics?

At sample states (q, q̇ uniform in the declared ranges, seeded) MuJoCo's joint-space inertia
(mj_fullM) and bias (qfrc_bias − qfrc_passive: Coriolis, centrifugal, gravity and the joints'
viscous damping, so that M q̈ + bias = τ) are compared with vsagen's M(q) (CRBA) and N(q, q̇) (RNEA
with friction) of the same spec, as relative errors max|ΔM| / max|M| and max|ΔN| / max(1, max|N|).
Above WARN_ABOVE the report names what disagrees: each link whose mass, first moment m c or
rotational inertia about its frame origin (body frame, from MuJoCo's principal axes) differs from
the spec's link by more than LINK_TOLERANCE relative, or, where every link agrees, the kinematics
(joint origins and axes) or the joint damping.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from ...dynamics.rigid_dynamics import rigid_dynamics
from ...spec.schema import ModelSpec
from .scene import Scene, numeric

WARN_ABOVE = 1e-6
LINK_TOLERANCE = 1e-6
SAMPLES = 50


@dataclass(frozen=True)
class Consistency:
    """The largest relative errors of M and bias over `samples` states, and what disagrees."""

    samples: int
    mass_matrix_error: float
    bias_error: float
    links: tuple[tuple[str, str], ...]  # (link, what differs) for each disagreeing link
    damping: tuple[str, ...]  # joints whose MuJoCo damping is not the spec's

    @property
    def agrees(self) -> bool:
        return max(self.mass_matrix_error, self.bias_error) <= WARN_ABOVE

    def lines(self) -> tuple[str, ...]:
        head = (f"MuJoCo vs vsagen at {self.samples} states: M(q) {self.mass_matrix_error:.2e}, "
                f"bias {self.bias_error:.2e} (relative)")
        if self.agrees:
            return (head,)
        out = [head, f"warning: MuJoCo's link dynamics differ from the model's by more than {WARN_ABOVE:g}"]
        out += [f"  link '{name}': {what}" for name, what in self.links]
        out += [f"  joint '{name}': damping differs" for name in self.damping]
        if not self.links and not self.damping:
            out.append("  every link's inertia agrees: the kinematics (joint origins or axes) differ")
        return tuple(out)


def body_inertia(model: mujoco.MjModel, body: int) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, m c, I about the body origin) of a MuJoCo body in its frame (from ipos, iquat, principal I)."""
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.body_iquat[body])
    rotation = rotation.reshape(3, 3)
    mass, c = float(model.body_mass[body]), np.array(model.body_ipos[body])
    about_com = rotation @ np.diag(model.body_inertia[body]) @ rotation.T
    return mass, mass * c, about_com + mass * (c @ c * np.eye(3) - np.outer(c, c))


def link_inertia(link, values: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, m c, I about the link frame origin) of a spec link."""
    mass, c = numeric(link.mass, values), np.array([numeric(e, values) for e in link.com])
    ixx, iyy, izz, ixy, ixz, iyz = (numeric(e, values) for e in link.inertia)
    about_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return mass, mass * c, about_com + mass * (c @ c * np.eye(3) - np.outer(c, c))


def _link_differences(spec: ModelSpec, scene: Scene, values: dict) -> tuple[tuple[str, str], ...]:
    out = []
    for link, body in zip(spec.robot.links, scene.body):
        theirs, ours = body_inertia(scene.model, body), link_inertia(link, values)
        scale = max(ours[0], 1e-12)
        what = [f"{label} {np.round(a, 6).tolist()} in MuJoCo, {np.round(b, 6).tolist()} in the model"
                for label, a, b in zip(("mass", "first moment m c", "inertia about the frame origin"), theirs, ours)
                if np.max(np.abs(np.asarray(a) - np.asarray(b))) > LINK_TOLERANCE * scale]
        if what:
            out.append((link.name, "; ".join(what)))
    return tuple(out)


def compare(spec: ModelSpec, scene: Scene, p: np.ndarray, values: dict, samples: int = SAMPLES,
            seed: int = 0) -> Consistency:
    """M and bias of MuJoCo (`scene`) and of vsagen's rigid dynamics of `spec` at runtime parameters p."""
    rd = rigid_dynamics(spec)
    q, dq = ca.SX.sym("q", spec.n), ca.SX.sym("dq", spec.n)
    ours = ca.Function("ours", [q, dq, rd.p], [rd.mass_matrix(q), rd.bias(q, dq)])
    data = mujoco.MjData(scene.model)
    rng = np.random.default_rng(seed)
    (q_lo, q_hi), (dq_lo, dq_hi) = (np.array(spec.range(name)).T for name in ("q", "dq"))
    dof = np.array(scene.dof)
    m_error = n_error = 0.0
    dense = np.zeros((scene.model.nv, scene.model.nv))
    for _ in range(samples):
        qs, dqs = rng.uniform(q_lo, q_hi), rng.uniform(dq_lo, dq_hi)
        data.qpos[dof] = qs  # hinge and slide joints: qpos address = dof address
        data.qvel[dof] = dqs
        mujoco.mj_forward(scene.model, data)
        mujoco.mj_fullM(scene.model, data, dense)
        m_mj = dense[np.ix_(dof, dof)]
        bias_mj = (data.qfrc_bias - data.qfrc_passive)[dof]
        m_ours, bias_ours = (np.array(v) for v in ours(qs, dqs, p))
        m_error = max(m_error, float(np.max(np.abs(m_mj - m_ours)) / np.max(np.abs(m_ours))))
        n_error = max(n_error, float(np.max(np.abs(bias_mj - bias_ours.ravel())) / max(1.0, np.max(np.abs(bias_ours)))))
    damping = tuple(link.joint.name for link, d in zip(spec.robot.links, dof)
                    if abs(scene.model.dof_damping[d] - numeric(link.joint.damping, values)) > 1e-12)
    return Consistency(samples, m_error, n_error, _link_differences(spec, scene, values), damping)
