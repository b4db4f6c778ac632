"""The momentum observer of every family (`families.observer`, DESIGN 8.4) against the continuous filter.

A constant load from rest, the plant (`dynamics_load`) integrated by CVODES at 1e-12, the observer
fed the true states every dt: its estimate must follow τ_ext (1 − e^{−L t}) at the sample times
within 2e-3 of the load at dt = 1e-3 s and 2e-5 at 1e-4 s (second order in dt or better; measured:
1e-6 to 3e-5 and 1e-8 to 2e-7 with the end-corrected trapezoidal rule). Forward Euler on p̂ with the
same β, the observer of the antagonistic family before, misses by O(β̇ dt / L): 1.1 of the load here.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.dynamics.rigid_dynamics import rigid_dynamics
from vsagen.spec.sampling import Sampler
from vsagen.verify.observer import at_rest

GAIN, DURATION = 20.0, 0.3
MODELS = ["planar2_rigid", "planar2_elastic", "planar2_vsa", "planar2_vsa_second_order",
          "planar2_antagonistic_exponential", "planar2_antagonistic_viscous", "planar3_mixed", "panda_elastic"]


def _run(name: str, dt: float, euler: bool = False) -> float:
    model = built(ROOT / "models" / f"{name}.yaml")
    n, p = model.spec.n, [np.array(model.parameter_defaults)] if model.parameter_defaults else []
    sampler = Sampler(model.spec, seed=5, extra=model.extra_state)
    x = at_rest(model, sampler.state())
    u = np.zeros(model.function("dynamics").size1_in(1))
    load = np.array([0.5, -0.3, 0.2, -0.1, 0.1, -0.05, 0.05][:n])
    state_symbol = ca.SX.sym("x", x.size)
    plant = ca.integrator("plant", "cvodes", {"x": state_symbol,
                                              "ode": model.function("dynamics_load")(state_symbol, u, load, *p)},
                          0, dt, {"abstol": 1e-12, "reltol": 1e-12})
    step, gains = model.function("observer_step"), np.full(n, GAIN)
    held = step.name_in(1) == "u"
    state = np.array(model.function("observer_init")(x, *p)).ravel()
    p_hat = state[n:2 * n].copy()  # forward Euler: p̂ += dt (β + L (p − p̂)), p̂(0) = p(0)
    worst = 0.0
    for k in range(1, int(round(DURATION / dt)) + 1):
        if euler:
            momentum, beta = state[n:2 * n], state[2 * n:3 * n]
            p_hat = p_hat + dt * (beta + gains * (momentum - p_hat))
        x = np.array(plant(x0=x)["xf"]).ravel()
        out = step(x, *([u] if held else []), state, gains, dt, *p)
        state = np.array(out[0]).ravel()
        estimate = gains * (state[n:2 * n] - p_hat) if euler else np.array(out[1]).ravel()
        worst = max(worst, float(np.max(np.abs(estimate - load * (1 - np.exp(-GAIN * k * dt))))))
    return worst / float(np.max(np.abs(load)))


@pytest.mark.parametrize("name", MODELS)
def test_the_observer_follows_the_continuous_filter(name):
    coarse, fine = _run(name, 1e-3), _run(name, 1e-4)
    assert coarse <= 2e-3 and fine <= 2e-5, (coarse, fine)
    assert fine < coarse / 20, (coarse, fine)  # second order or better


def test_forward_euler_misses_where_the_observer_does_not():
    """The same β and samples, p̂ by forward Euler: the states at rest but off equilibrium ring at the
    elastic modes, and Euler's O(β̇ dt) error per step is of the size of the load (1.1 of it)."""
    assert _run("planar2_elastic", 1e-3, euler=True) > 2e-3 > 100 * _run("planar2_elastic", 1e-3)


def test_every_family_but_the_complete_design_has_the_observer():
    for name in ("planar2_rigid", "planar2_elastic", "planar2_vsa", "planar2_antagonistic_cubic", "planar3_mixed",
                 "panda_elastic_complete"):
        model = built(ROOT / "models" / f"{name}.yaml")
        assert all(model.has(f) for f in ("observer_init", "observer_step", "dynamics_load")), name
        held = ["dbeta_u"] if name == "planar2_rigid" else []  # u reaches the rate of beta
        assert [b.name for b in dict(model.layout)["observer"]] == ["e", "p", "beta", "dbeta"] + held
    assert not built(ROOT / "models" / "planar2_elastic_complete.yaml").has("observer_step")


@pytest.mark.parametrize("name", ["planar2_rigid", "planar2_closed_form", "panda_rigid", "planar2_elastic_damped",
                                  "planar2_antagonistic_viscous"])
def test_the_rates_input_slope_is_the_derivative_through_the_flow(name):
    """observer_init's B = ∂β̇/∂u (the block dbeta_u, where u reaches β̇) against AD through the flow:
    β = Ṁ q̇ − N + F(x, u), Ṁ q̇ by jtimes of M(q) q̇, β̇ = ∂β/∂x · dynamics(x, u), B = ∂β̇/∂u; 1e-10
    relative at five seeded states. The load test above holds u = 0, where B does not enter."""
    model = built(ROOT / "models" / f"{name}.yaml")
    rd = rigid_dynamics(model.spec)
    n, dynamics, p = model.spec.n, model.function("dynamics"), [rd.p] if rd.p.numel() else []
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    q, dq = x[:n], x[n:2 * n]
    beta = ca.jtimes(rd.mass_matrix(q) @ dq, q, dq) - rd.bias(q, dq) + model.link_force(x, u, *p)
    slope = ca.jacobian(ca.jtimes(beta, x, dynamics(x, u, *p)), u)
    layout = {b.name: b for b in dict(model.layout)["observer"]}
    block = layout["dbeta_u"]
    init = model.function("observer_init")
    both = ca.Function("both", [x] + p, [ca.vec(slope), init(x, *p)[block.offset:block.offset + block.size]])
    sampler = Sampler(model.spec, seed=3, extra=model.extra_state)
    for _ in range(5):
        reference, got = (np.array(v).ravel() for v in both(sampler.state(), *([sampler.parameters()] if p else [])))
        assert np.max(np.abs(got - reference)) <= 1e-10 * max(1.0, np.max(np.abs(reference))), name


@pytest.mark.parametrize("name, expected", [
    ("planar2_rigid", {"q": (2, 2, "cancelled with the estimate")}),
    ("planar2_elastic", {"q": (2, 4, "steady state only")}),
    ("planar2_vsa", {"q": (2, 4, "steady state only"), "k": (None, 2, "decoupled")}),
    ("planar2_antagonistic_exponential",
     {"q": (2, 4, "steady state only"), "sigma": (2, 2, "cancelled with the estimate")}),
    ("planar3_mixed", {"q": (2, 4, "steady state only"), "k": (None, 2, "decoupled")}),
])
def test_disturbance_analysis(name, expected, capsys):
    """Seed 000: L_E q = 0, L_E L_f q = M^-1 (the load reaches q'' while the input reaches q^(4) of
    an elastic joint); an antagonistic joint's sigma sees it with u; a vsa k = tau_k, never."""
    from vsagen.cli import main
    model = built(ROOT / "models" / f"{name}.yaml")
    got = {}
    for row in model.disturbance["outputs"]:
        got.setdefault(row["output"], set()).add((row["load_degree"], row["relative_degree"], row["verdict"]))
    assert got == {k: {v} for k, v in expected.items()}
    assert main(["info", str(ROOT / "models" / f"{name}.yaml")]) == 0
    assert "external joint torque (load) on the outputs" in capsys.readouterr().out


def test_observer_gains_for_a_model_without_the_observer_are_refused(tmp_path, capsys):
    from vsagen.cli import main
    assert main(["simulate", str(ROOT / "models" / "planar2_elastic_complete.yaml"), "--observer-gain", "10",
                 "-o", str(tmp_path / "out")]) == 2
    assert "has no momentum observer" in capsys.readouterr().err and not (tmp_path / "out").exists()
