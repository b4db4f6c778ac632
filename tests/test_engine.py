"""The linearize engine on systems written here: per-component relative degrees, outputs with
feedthrough, and the dynamic extension algorithm on textbook systems with known extensions."""

import casadi as ca
import numpy as np
import pytest
from vsagen.errors import UserError
from vsagen.families.common import LinearizedApart
from vsagen.linearize.engine import ControlAffineSystem, OutputBlock, linearize, verdict
from vsagen.linearize.extension import extend

NO_P = ca.SX.sym("p", 0)


def _points(n_x, count=5, seed=1):
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=n_x), np.zeros(0)) for _ in range(count)]


def _affine(x, u, rate, outputs, names):
    """ẋ = rate(x, u) (affine in u) as f + G u."""
    f = ca.substitute(rate, u, ca.DM.zeros(u.shape))
    return ControlAffineSystem(x, u, NO_P, f, ca.jacobian(rate, u), outputs, names)


def test_components_of_one_block_have_their_own_relative_degrees():
    """A rigid joint (degree 2) and an elastic joint (degree 4) in one q block: z holds q, dq for
    both, then ddq and q3 of the elastic joint only (DESIGN 8.1)."""
    x = ca.SX.sym("x", 6)  # q1, dq1, q2, dq2, theta2, dtheta2
    u = ca.SX.sym("u", 2)
    q1, dq1, q2, dq2, th2, dth2 = ca.vertsplit(x)
    rate = ca.vertcat(dq1, u[0] - ca.sin(q1), dq2, 10 * (th2 - q2) - ca.sin(q2), dth2, u[1] - 10 * (th2 - q2))
    system = _affine(x, u, rate, (OutputBlock("q", ca.vertcat(q1, q2)),), ("tau1", "tau2"))
    lin = linearize(system, _points(6))
    assert lin.degrees == (2, 4) and lin.full_state and lin.defect is None
    psi = ca.Function("psi", [x], [lin.psi])
    value = np.array(psi(np.arange(1.0, 7.0))).ravel()
    # z = [q1, q2, dq1, dq2, ddq2, q3_2]
    q1v, dq1v, q2v, dq2v, th2v, dth2v = np.arange(1.0, 7.0)
    ddq2 = 10 * (th2v - q2v) - np.sin(q2v)
    q3_2 = 10 * (dth2v - dq2v) - np.cos(q2v) * dq2v
    np.testing.assert_allclose(value, [q1v, q2v, dq1v, dq2v, ddq2, q3_2], rtol=1e-14)
    assert "relative degrees 2, 4" in "\n".join(lin.report)


def test_an_output_with_feedthrough_has_relative_degree_zero():
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 2)
    system = _affine(x, u, ca.vertcat(u[0]), (OutputBlock("a", x), OutputBlock("b", 2 * u[1])), ("u0", "u1"))
    lin = linearize(system, _points(1))
    assert lin.degrees == (1, 0)
    q = np.array(ca.Function("q", [x], [lin.decoupling])(0.3))
    np.testing.assert_array_equal(q, [[1, 0], [0, 2]])


def test_unicycle_extension_delays_the_forward_speed():
    """De Luca, Oriolo, Vendittelli (2001): with y = (x, y) only v appears in ẏ; one integrator
    on v (ξ = v) makes the decoupling matrix [[cos θ, −ξ sin θ], [sin θ, ξ cos θ]] regular."""
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    rate = ca.vertcat(ca.cos(x[2]) * u[0], ca.sin(x[2]) * u[0], u[1])
    ext = extend(_affine(x, u, rate, (OutputBlock("p", x[:2]),), ("v", "omega")), _points(3))
    assert [s.delayed for s in ext.steps] == [("v",)]
    assert [s.manifest for s in ext.steps] == [{"delayed": ["v"], "integrators": 1, "rank_after": 2}]
    assert ext.xi_names == ("v",) and ext.linearization.degrees == (2, 2) and ext.linearization.full_state
    state = np.array([0.1, 0.2, 0.7, 1.5])  # x, y, theta, xi = v
    q = np.array(ca.Function("q", [ext.system.x], [ext.linearization.decoupling])(state))
    np.testing.assert_allclose(q, [[np.cos(0.7), -1.5 * np.sin(0.7)], [np.sin(0.7), 1.5 * np.cos(0.7)]], rtol=1e-14)
    u_of = ca.Function("u", [ext.system.x, ext.system.u], [ext.plant_input, ext.xi_rate])
    plant_u, xi_rate = (np.array(v).ravel() for v in u_of(state, [2.0, 3.0]))
    np.testing.assert_array_equal(plant_u, [1.5, 3.0])  # v = ξ, ω = w_ω
    np.testing.assert_array_equal(xi_rate, [2.0])  # ξ̇ = w_v


def _complete_planar_elastic(coupling=0.05):
    """The complete model of a planar 2R elastic arm (seed 000 / De Luca 1998): the rotor of joint 2
    rides on link 1, S = [[0, s], [0, 0]]: [[M, S], [Sᵀ, B]] [q̈; θ̈] = [−c − g − K(q − θ); τ − K(θ − q)]."""
    q, dq, th, dth, tau = (ca.SX.sym(name, 2) for name in ("q", "dq", "th", "dth", "tau"))
    a1, a2, a3, k, b = 3.0, 0.5, 0.4, ca.DM([100.0, 80.0]), ca.DM([0.1, 0.08])
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    mass = ca.blockcat([[a1 + 2 * a3 * c2, a2 + a3 * c2], [a2 + a3 * c2, a2]])
    bias = ca.vertcat(-a3 * s2 * (2 * dq[0] * dq[1] + dq[1] ** 2), a3 * s2 * dq[0] ** 2) \
        + 9.81 * ca.vertcat(2 * ca.cos(q[0]) + 0.5 * ca.cos(q[0] + q[1]), 0.5 * ca.cos(q[0] + q[1]))
    s = ca.SX.zeros(2, 2)
    s[0, 1] = coupling
    acc = ca.solve(ca.blockcat([[mass, s], [s.T, ca.diag(b)]]), ca.vertcat(-bias - k * (q - th), tau - k * (th - q)))
    x = ca.vertcat(q, dq, th, dth)
    return _affine(x, tau, ca.vertcat(dq, acc[:2], dth, acc[2:]), (OutputBlock("q", q),), ("tau[0]", "tau[1]"))


def test_complete_elastic_model_needs_four_integrators():
    """With rotor coupling the decoupling matrix of y = q is singular at every order up to 5 with
    static feedback; the algorithm delays τ2 twice, then τ1 twice, and reaches relative degrees
    (6, 6): 8 states + 4 compensator states, full state linearization (q is a flat output)."""
    ext = extend(_complete_planar_elastic(), _points(8))
    assert [s.delayed for s in ext.steps] == [("tau[1]",), ("tau[1]'",), ("tau[0]",), ("tau[0]'",)]
    assert [s.rank_after for s in ext.steps] == [1, 1, 1, 2]
    assert ext.linearization.degrees == (6, 6) and ext.linearization.full_state
    assert ext.system.x.numel() == 12 and ext.xi.numel() == 4


def test_without_coupling_no_extension_is_needed():
    ext = extend(_complete_planar_elastic(coupling=0.0), _points(8))
    assert ext.steps == () and ext.linearization.degrees == (4, 4) and ext.xi.numel() == 0


def test_extension_fails_for_outputs_no_input_can_decouple():
    """y = (x1, x1 + 0·…) twice the same output: no dynamic feedback makes Q regular."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    system = _affine(x, u, ca.vertcat(u[0] + u[1], u[1]), (OutputBlock("y", ca.vertcat(x[0], 2 * x[0])),), ("a", "b"))
    with pytest.raises(UserError, match="no dynamic feedback decouples|has no relative degree"):
        extend(system, _points(2))


def test_compensator_states_and_new_inputs_say_what_they_stand_for():
    """Pure delays keep input derivatives (τ2, τ̇2); the third step's state is y1^(4) (Isidori's
    feedback), the fourth delays its channel: y1^(5); the new inputs are τ̈2 and y1^(6)."""
    ext = extend(_complete_planar_elastic(), _points(8))
    assert ext.xi_meanings == (("input", 1, 0), ("input", 1, 1), ("output", 0, 4), ("output", 0, 5))
    assert ext.input_meanings == (("output", 0, 6), ("input", 1, 2))


def test_ranks_are_relative_and_taken_where_the_generic_rank_is_reached():
    """A unicycle whose speed gain is 5e-10 x3 and vanishes at the first sample point (x3 = 0):
    Q is zero there and below 1e-9 elsewhere; the algorithm must judge ranks relative to Q's size
    and choose its rows at a point of generic rank, and still delay v once."""
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    gain = 5e-10 * x[3]
    rate = ca.vertcat(gain * ca.cos(x[2]) * u[0], gain * ca.sin(x[2]) * u[0], u[1], 0)
    points = [(np.array([0.1, 0.2, 0.3, 0.0]), np.zeros(0))] + [(np.array([0.1, 0.2, 0.3, 1.5]), np.zeros(0))]
    ext = extend(_affine(x, u, rate, (OutputBlock("p", x[:2]),), ("v", "omega")), points)
    assert [s.delayed for s in ext.steps] == [("v",)] and ext.linearization.degrees == (2, 2)


def test_a_verdict_computed_apart_is_the_stage_and_its_errors_come_first(monkeypatch):
    """`families.common.LinearizedApart`: the verdict from the forked child equals `linearize` reduced
    to plain data; a singular Q's defect is raised after the block, and before a UserError of the
    block (the order of one process), also before another error of the block; an interrupt stops the
    child."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    regular = _affine(x, u, ca.vertcat(x[1] + u[0], u[1] - ca.sin(x[0])), (OutputBlock("q", x),), ("u0", "u1"))
    singular = _affine(x, u, ca.vertcat(u[0] + u[1], 2 * (u[0] + u[1])), (OutputBlock("q", x),), ("u0", "u1"))
    points = _points(2)
    with LinearizedApart(regular, points) as apart:
        pass
    lin = linearize(regular, points)
    here = verdict(regular, points)
    assert apart.verdict.report == here.report == lin.report and apart.verdict.chains == (("q", (1, 1)),)
    for name in ("psi", "alpha", "decoupling"):
        assert all(np.array_equal(a, b) for a, b in zip(apart.verdict.values[name], here.values[name]))
    with pytest.raises(UserError, match="decoupling matrix .* singular"):
        with LinearizedApart(singular, points):
            pass
    with pytest.raises(UserError, match="decoupling matrix .* singular"):
        with LinearizedApart(singular, points):
            raise UserError("the block's own error")
    with pytest.raises(UserError, match="the block's own error"):
        with LinearizedApart(regular, points):
            raise UserError("the block's own error")
    with pytest.raises(ZeroDivisionError):
        with LinearizedApart(regular, points):
            raise ZeroDivisionError
    with pytest.raises(UserError, match="decoupling matrix .* singular"):
        with LinearizedApart(singular, points):
            raise ZeroDivisionError  # the structured forms failing on a model the stage refuses
    with pytest.raises(KeyboardInterrupt):
        with LinearizedApart(regular, points):
            raise KeyboardInterrupt
    monkeypatch.setenv("VSAGEN_JOBS", "1")
    with LinearizedApart(regular, points) as alone:
        pass
    assert alone.verdict.report == here.report
