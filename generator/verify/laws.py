"""Checks of the laws stage's laws on compiled code (`laws.pd`), each at the point its math pins down, per
channel c of the motor side (θ; k or s beside it):

    feedforward_pd at x_d + δ:  u_c = sat(u_c,d − K_P,c δx_c − K_D,c δẋ_c),  x_d the feedforward's state
    lqr at x_d + δ:             u = sat(u_d − K δx)
    passivity at x_d + δ:       u = sat(τ_d − K_P δθ − K_D δθ̇ − K_T δτ_J − K_S δτ̇_J),  τ_J the link force
    motor_pd at x̄ + δ:          u_c = sat(ū_c,d − K_P,c δx_c − K_D,c δẋ_c),  x̄ its static solution
    motor_pd's equilibrium:     dynamics(x̄, ū_d) = 0
    composite at x_d + δ:       u = sat(u_s + K_v ((θ̇_d − q̇_d) − (θ̇ − q̇))), u_s the torque that gives the
                                arm with θ̇ = q̇ and the spring holding q̈ = a the motor acceleration a too:
                                θ̈(x*, u_s) = a, x* = (q, q̇, θ*, q̇), q̈(x*) = a (θ* by Newton on the dynamics),
                                a = q̈_d + K_D (q̇_d − q̇) + K_P (q_d − q): the rigid model's computed torque

with the references and nominal inputs from the compiled feedforward (inverse_dynamics on a rigid arm),
K_P, K_D the manifest's gains and sat the limits; δ = 0 and a seeded δ: the law's reference, its gains
and its signs are each checked.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..laws import robust_fl
from ..laws.law import channel_bound, torque_bound
from ..laws.motor_side import MotorSide, motor_side
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import IDENTITY_TOLERANCE, caller
from .results import measured, relative_error, worst


def _point(model: BuiltModel, side: MotorSide, sampler: Sampler, regulation: bool, call) -> tuple:
    """Sampled jets (at rest for a regulator; with the load estimate where the law takes one), p, and the
    reference state x_d with its nominal input u_d."""
    sizes = side.sizes
    values = {name: sampler.value(name, size) for name, size in sizes.items() if name != PARAMS}
    if regulation:
        values |= {name: np.zeros(sizes[name]) for name in side.jets if name not in side.rest_jets}
    p = sampler.parameters()
    out = call(side.reference.name, *[values[name] for name in side.arguments if name != PARAMS], p=p)
    values |= dict(zip(side.results, out))
    dynamics = model.function("dynamics")
    x, u = np.zeros(dynamics.size1_in(0)), np.zeros(dynamics.size1_in(1))
    n = model.spec.n
    x[:n], x[n:2 * n] = values["q_d"], values["dq_d"]
    for c in side.channels:
        x[c.position:c.position + c.size] = values[c.reference]
        x[c.rate:c.rate + c.size] = values[c.reference_rate]
        u[c.output:c.output + c.size] = values[c.nominal]
    return values, p, x, u


def _joint_torque(model: BuiltModel, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """τ_J = F(x) of the model's link force and its rate along (q̇, 0, θ̇, 0), by CasADi here (not the C)."""
    force, n = model.link_force, model.spec.n
    xs = ca.SX.sym("x", x.size)
    pp = [ca.DM(np.concatenate([p, np.zeros(force.size1_in(2) - p.size)]))] if force.n_in() == 3 else []
    tau = force(xs, ca.DM.zeros(force.size1_in(1)), *pp)
    rate = ca.jtimes(tau, xs, ca.vertcat(xs[n:2 * n], ca.DM.zeros(n), xs[3 * n:4 * n], ca.DM.zeros(n)))
    out = ca.Function("joint_torque", [xs], [tau, rate])(x)
    return np.array(out[0]).ravel(), np.array(out[1]).ravel()


def _expected(model: BuiltModel, side: MotorSide, gains: dict, u_d: np.ndarray, delta: np.ndarray,
              x_d: np.ndarray, p: np.ndarray) -> np.ndarray:
    """sat(u_d − K δx) (lqr, its matrix K), sat(u_d − K_P δx − K_D δẋ) per channel (the PD laws), and for
    passivity − K_T δτ_J − K_S δτ̇_J beside the PD terms (δτ_J = F(x_d + δ) − F(x_d), F the link force)."""
    u = u_d - gains["K"] @ delta if "K" in gains else u_d.copy()
    if "kt" in gains:
        (tau, rate), (tau_d, rate_d) = _joint_torque(model, x_d + delta, p), _joint_torque(model, x_d, p)
        u -= gains["kt"] * (tau - tau_d) + gains["ks"] * (rate - rate_d)
    for k, c in enumerate(side.channels):
        rows = slice(c.output, c.output + c.size)
        if "K" not in gains:
            suffix = f"_{c.name}" if k else ""
            u[rows] -= gains[f"kp{suffix}"] * delta[c.position:c.position + c.size]
            u[rows] += -gains[f"kd{suffix}"] * delta[c.rate:c.rate + c.size]
            if c.link_pd:  # the link PD inside the τ_r reference: −K_P,τ (K_P,q δq + K_D,q δq̇) over its joints
                joints, n = list(c.joints), model.spec.n
                u[rows] -= gains[f"kp{suffix}"] * (gains["kp_q"] * delta[joints] + gains["kd_q"] * delta[[n + j for j in joints]])
        bound = channel_bound(model.spec, c)
        if bound is not None:
            u[rows] = np.clip(u[rows], -np.array(bound), np.array(bound))
    return u


def _composite_expected(call, model: BuiltModel, side: MotorSide, gains: dict, values: dict, x: np.ndarray,
                        p: np.ndarray) -> np.ndarray:
    """The composite law's u at x from the compiled dynamics alone (the module docstring's identity)."""
    n = model.spec.n
    q, dq, dtheta = x[:n], x[n:2 * n], x[3 * n:]
    a = values["ddq_d"] + gains["kd"] * (values["dq_d"] - dq) + gains["kp"] * (values["q_d"] - q)

    def accelerations(theta: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = np.concatenate([q, dq, theta, dq])
        dx = call("dynamics_load", state, u, values[LOAD_INPUT], p=p)[0] if side.load else \
            call("dynamics", state, u, p=p)[0]
        return dx[n:2 * n], dx[3 * n:]

    theta, zero, step = values["theta_d"].copy(), np.zeros(side.nu), 1e-6
    for _ in range(8):  # Newton on q̈(q, q̇, θ, q̇) = a, its jacobian in θ by central differences
        residual = accelerations(theta, zero)[0] - a
        jacobian = np.column_stack([(accelerations(theta + step * e, zero)[0] - accelerations(theta - step * e, zero)[0])
                                    / (2 * step) for e in np.eye(n)])
        theta = theta - np.linalg.solve(jacobian, residual)
    free = accelerations(theta, zero)[1]
    slope = np.column_stack([accelerations(theta, e)[1] - free for e in np.eye(n)])  # ∂θ̈/∂u = B⁻¹
    u = np.linalg.solve(slope, a - free) + gains["kv"] * ((values["dtheta_d"] - values["dq_d"]) - (dtheta - dq))
    bound = channel_bound(model.spec, side.channels[0])
    return u if bound is None else np.clip(u, -np.array(bound), np.array(bound))


def _robust_fl(call, model: BuiltModel, law, sampler: Sampler, samples: int) -> list:
    """robust_fl at seeded x and jets: u = sat(c(x, J) + Q⁻¹ δa) with e from the compiled ψ, P_t from the
    tracking gains (`robust_fl.components`) and ρ, ε of the manifest; on the reference (J below the top from
    ψ(x): e = 0) u = c(x, J), the feedback-linearization law."""
    gains = {key: np.array(values) for key, values in law.gains}
    own = robust_fl.own_law(model)
    inputs = [(name, rows) for name, rows, _ in model.generated(own).inputs if name not in ("x", PARAMS)]
    index = {(e["output"], e["component"], e["order"]): k for k, e in enumerate(model.z_map)}
    blocks = [name for name, _ in model.chains]
    identity, reference = [], []
    for k in range(samples):
        x, p = sampler.state(), sampler.parameters()
        values = {name: sampler.value(name, rows) for name, rows in inputs}
        z = call("psi", x, p=p)[0]
        on_reference = dict(values)
        for name, (block, order) in model.jet_positions.items():
            if name in on_reference:  # (a mixed arm's rigid joints have no z entry above their degree)
                on_reference[name] = np.array([z[index[(block, i, order)]] if (block, i, order) in index else v
                                               for i, v in enumerate(on_reference[name])])
        for chosen, errors in ((values, identity), (on_reference, reference)):
            u0 = call(own, x, *[chosen[name] for name, _ in inputs], p=p)[0]
            u = call(law.function, x, *[chosen[name] for name, _ in inputs], p=p)[0]
            w = [sum(last[j] * (z[index[(o, c, j)]] - chosen[_jet(model, o, j)][c]) for j in range(r))
                 for o, c, r, last in robust_fl.components(model)]
            delta = []
            for b, name in enumerate(blocks):
                block = np.array([w[i] for i, t in enumerate(model.top_map) if t["output"] == name])
                delta.append(-gains["rho"][b] * block / max(np.linalg.norm(block), gains["epsilon"][b]))
            q = call("decoupling", x, p=p)[0].reshape(len(model.top_map), -1)
            expected = u0 + np.linalg.solve(q, np.concatenate(delta)) if errors is identity else u0
            errors.append(relative_error(u, _clipped(model, expected), u0))
    return [measured(f"{law.function} = sat(controller + Q^-1 da), da = -rho w / max(|w|, eps), w = B^T P e",
                     worst(identity), IDENTITY_TOLERANCE),
            measured(f"{law.function} on the reference (e = 0) = {own}", worst(reference), IDENTITY_TOLERANCE)]


def _jet(model: BuiltModel, block: str, order: int) -> str:
    return next(name for name, position in model.jet_positions.items() if position == (block, order))


def _clipped(model: BuiltModel, u: np.ndarray) -> np.ndarray:
    """u within the limits of each input block of the layout."""
    out = u.copy()
    for b in dict(model.layout)["u"]:
        bound = torque_bound(model.spec, b.name)
        if bound is not None:
            out[b.offset:b.offset + b.size] = np.clip(out[b.offset:b.offset + b.size], -np.array(bound), np.array(bound))
    return out


def _first_law(call, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    """`controller` = controller_<L> of the first declared law L, at seeded inputs (in C: the firmware's
    function is that law), where control.laws names another law than the family's own first."""
    first = model.spec.controller_law
    if not first:
        return []
    law = next(law.function for law in model.laws if law.name == first)
    inputs = [(name, rows) for name, rows, _ in model.generated(law).inputs if name not in ("x", PARAMS)]
    errors = []
    for _ in range(samples):
        x, p = sampler.state(), sampler.parameters()
        values = [sampler.value(name, rows) for name, rows in inputs]
        errors.append(relative_error(call("controller", x, *values, p=p)[0], call(law, x, *values, p=p)[0]))
    return [measured(f"controller = {law} (the first of control.laws)", worst(errors), IDENTITY_TOLERANCE)]


def laws(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    call = caller(lib, model)
    results = _first_law(call, model, sampler, samples)
    for law in model.laws:
        if law.name == "robust_fl":
            results += _robust_fl(call, model, law, sampler, samples)
            continue
        side = motor_side(model)
        regulation = law.name == "motor_pd"
        gains = {key: np.array(values) for key, values in law.gains}
        inputs = [name for name, _, _ in model.generated(law.function).inputs if name not in ("x", PARAMS)]
        identity, equilibrium = [], []
        for k in range(samples):
            values, p, x_d, u_d = _point(model, side, sampler, regulation, call)
            delta = np.zeros_like(x_d)
            if k % 2:
                delta[:2 * model.spec.n] = 0.01 * sampler.rng.standard_normal(2 * model.spec.n)
                for c in side.channels:  # (a rigid arm's channel is q, q̇ itself)
                    delta[c.position:c.position + c.size] = 0.01 * sampler.rng.standard_normal(c.size)
                    delta[c.rate:c.rate + c.size] = 0.1 * sampler.rng.standard_normal(c.size)
            u = call(law.function, x_d + delta, *[values.get(name, np.zeros(0)) for name in inputs], p=p)[0]
            expected = (_composite_expected(call, model, side, gains, values, x_d + delta, p) if law.name == "composite"
                        else _expected(model, side, gains, u_d, delta, x_d, p))
            identity.append(relative_error(u, expected))
            if regulation and k % 2 == 0 and np.array_equal(expected, u_d):
                dx = call("dynamics_load", x_d, u_d, values[LOAD_INPUT], p=p)[0] if side.load else \
                    call("dynamics", x_d, u_d, p=p)[0]
                equilibrium.append(relative_error(dx, np.zeros_like(dx), u_d))
        point = "the static solution x_bar" if regulation else "the feedforward's x_d"
        rule = {"lqr": "sat(u_d - K delta)", "composite": "sat(u_s + K_v ((dtheta_d - dq_d) - (dtheta - dq))), "
                "theta''(x*, u_s) = q''(x*) = a", "passivity": "sat(u_d - K_P delta - K_D d(delta)/dt - K_T dtau_J - K_S "
                "d(dtau_J)/dt)"}.get(law.name, "sat(u_d - K_P delta - K_D d(delta)/dt) per channel")
        results.append(measured(f"{law.function} at {point} + delta = {rule}", worst(identity), IDENTITY_TOLERANCE))
        if regulation:
            results.append(measured(f"{law.function}'s equilibrium: dynamics(x_bar, u_bar) = 0", worst(equilibrium),
                                    IDENTITY_TOLERANCE))
    return results
