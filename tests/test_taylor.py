"""Taylor-mode Newton-Euler (`dynamics.taylor.rnea_jet`) equals nested forward-mode derivatives of RNEA.

Reference: τ(t) = RNEA(q(t), q̇(t), q̈(t)) differentiated along the jet by CasADi's `jtimes`, K times
over `multibody.rnea` (the plain recursion, a = X a_λ + S q̈ + v × ω with gravity as a base
acceleration), against both forms of the jets (`taylor.FORMS`). Random trees with a branch, a prismatic joint
with a revolute child, a joint axis off the coordinate axes, general origins and gravity off the coordinate axes
(masses also as parameters); seeded; agreement to 1e-11 relative.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT
from vsagen.dynamics import multibody as mb
from vsagen.dynamics.rigid_dynamics import RigidDynamics, rigid_dynamics
from vsagen.dynamics.taylor import FORMS, momentum_jet, rnea_jet
from vsagen.spec.schema import load_spec

RNG = np.random.default_rng(20261218)
PARENTS = (-1, 0, 1, 2, 1)  # a branch at body 1, the prismatic body 2 carries body 3
KINDS = ("revolute", "revolute", "prismatic", "revolute", "revolute")
AXES = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.6, 0.8), (0.0, 0.0, 1.0))


def _tree(seed: int, masses=None) -> mb.TreeModel:
    """A random tree of PARENTS, KINDS and AXES; `masses` (symbols) replace the drawn masses."""
    rng = np.random.default_rng(seed)
    bodies = []
    for i, (parent, kind, axis) in enumerate(zip(PARENTS, KINDS, AXES)):
        a = rng.normal(size=(3, 3))
        mass = rng.uniform(0.5, 3.0) if masses is None else masses[i]
        inertia = mb.spatial_inertia(mass, ca.DM(rng.normal(scale=0.1, size=3)),
                                     ca.DM(0.01 * (a @ a.T) + 0.01 * np.eye(3)))
        bodies.append(mb.Body(parent, kind, axis, mb.rotation_rpy(*rng.uniform(-np.pi, np.pi, size=3)),
                              ca.SX(ca.DM(rng.normal(scale=0.3, size=3))), inertia))
    return mb.TreeModel(tuple(bodies), (0.7, -1.3, -9.81))


def _nested(base: ca.SX, jet: list, first: int) -> list:
    """base(j_0, …, j_(first−1)) and its time derivatives by nested jtimes (d/dt φ = Σ_i ∂φ/∂j_i j_{i+1})."""
    out = [base]
    for k in range(1, len(jet) - first + 1):
        out.append(ca.jtimes(out[-1], ca.vertcat(*jet[:k + first - 1]), ca.vertcat(*jet[1:k + first])))
    return out


def _assert_agree(jet: list, fast: list, reference: list) -> None:
    """fast and reference equal to 1e-11 relative at five seeded jets."""
    both = ca.Function("both", jet, [ca.vertcat(*fast), ca.vertcat(*reference)])
    for _ in range(5):
        a, b = (np.array(v).ravel() for v in both(*(RNG.normal(size=j.numel()) for j in jet)))
        assert np.max(np.abs(a - b)) <= 1e-11 * max(1.0, np.max(np.abs(b)))


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("order", [0, 1, 2, 3])
@pytest.mark.parametrize("form", FORMS)
def test_rnea_jet_equals_nested_forward_mode(seed, order, form):
    tree = _tree(seed)
    n = tree.n
    jet = [ca.SX.sym(f"j{k}", n) for k in range(order + 3)]
    _assert_agree(jet, rnea_jet(tree, jet, form=form), _nested(mb.rnea(tree, *jet[:3]), jet, 3))


@pytest.mark.parametrize("form", FORMS)
def test_rnea_jet_with_masses_as_parameters_equals_nested_forward_mode(form):
    """The momentum form's subtree masses and first moments, and the body forces, with symbolic masses
    (runtime parameters), at seeded positive values."""
    masses = ca.SX.sym("m", len(PARENTS))
    tree = _tree(11, ca.vertsplit(masses))
    n = tree.n
    jet = [ca.SX.sym(f"j{k}", n) for k in range(5)]
    both = ca.Function("both", jet + [masses], [ca.vertcat(*rnea_jet(tree, jet, form=form)),
                                                ca.vertcat(*_nested(mb.rnea(tree, *jet[:3]), jet, 3))])
    for _ in range(5):
        a, b = (np.array(v).ravel() for v in both(*(RNG.normal(size=n) for _ in jet), RNG.uniform(0.5, 3.0, n)))
        assert np.max(np.abs(a - b)) <= 1e-11 * max(1.0, np.max(np.abs(b)))


@pytest.mark.parametrize("name, form", [("panda_elastic", "momentum"), ("ur5_elastic", "momentum"),
                                        ("planar2_elastic", "forces"), ("planar3_mixed", "forces")])
def test_the_torque_jets_of_a_tree_are_the_form_of_fewer_operations(name, form):
    """`RigidDynamics.inverse_jet` inlines the cheaper of the two exact forms: the momentum form, which
    projects each cross term on the joint axis, for a spatial arm; the body forces, sparse themselves,
    for a planar one. Its kernel has that form's operations and fewer than the other's."""
    rd = rigid_dynamics(load_spec(ROOT / "models" / f"{name}.yaml"))
    jet = [ca.SX.sym(f"j{k}", rd.n) for k in range(5)]
    counts = {f: ca.Function("k", jet + [rd.p], rnea_jet(rd.tree, jet, rd.friction, f)).n_instructions()
              for f in FORMS}
    rd.inverse_jet(jet)
    kernel = rd.kernels["rnea_jet2_xxxxx"]
    assert kernel.n_instructions() == counts[form] < min(c for f, c in counts.items() if f != form)


def test_a_zero_top_entry_leaves_the_mass_matrix_times_it_out():
    """τ^(k) is affine in q^(k+2) with slope M(q): the elastic family's solves rely on it."""
    tree = _tree(7)
    n = tree.n
    jet = [ca.SX.sym(f"j{k}", n) for k in range(5)]
    zero = ca.SX.zeros(n, 1)
    affine = ca.Function("affine", jet, [rnea_jet(tree, jet)[2] - rnea_jet(tree, jet[:4] + [zero])[2]
                                         - mb.crba(tree, jet[0]) @ jet[4]])
    for _ in range(5):
        assert np.max(np.abs(np.array(affine(*(RNG.normal(size=n) for _ in jet))))) <= 1e-11


@pytest.mark.parametrize("seed", range(3))
def test_momentum_jet_equals_nested_forward_mode_of_m_times_dq(seed):
    """p^(k) of p = M(q) q̇, k ≤ 2, against jtimes of CRBA's M(q) q̇ along the jet."""
    tree = _tree(seed)
    n = tree.n
    jet = [ca.SX.sym(f"j{k}", n) for k in range(4)]
    _assert_agree(jet, momentum_jet(tree, jet), _nested(mb.crba(tree, jet[0]) @ jet[1], jet, 2))


@pytest.mark.parametrize("seed", range(3))
def test_balance_slope_of_a_tree_equals_forward_mode_of_the_balance(seed):
    """∂(Ṁ q̇ − N)/∂q̇ = Jᵀ − D (`RigidDynamics.balance_slope`, the observer's B) against AD of
    Ṁ q̇ − N, Ṁ q̇ by jtimes of CRBA's M(q) q̇ and N by RNEA, with joint friction D."""
    tree = _tree(seed)
    n = tree.n
    friction = ca.DM(RNG.uniform(0.1, 1.0, size=n))
    rd = RigidDynamics(n, ca.SX.zeros(0, 1), tree, None, ca.SX(friction), {})
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    balance = ca.jtimes(mb.crba(tree, q) @ dq, q, dq) - rd.bias(q, dq)
    _assert_agree([q, dq], [ca.vec(rd.balance_slope(q, dq))], [ca.vec(ca.jacobian(balance, dq))])


def test_the_algorithms_of_a_rigid_dynamics_are_built_once_and_inlined_as_built():
    """`RigidDynamics._inlined`: a second call of an algorithm (other arguments, the same pattern of zero
    ones) reuses its Function, and jets of orders 0 to 2 share one; the inlined graph has the operations
    of the one built directly, zero arguments folded alike (gravity: q̇ = q̈ = 0; a jet's zero top
    entry), and the same values."""
    panda = rigid_dynamics(load_spec(ROOT / "models" / "panda_rigid.yaml"))  # its gravity: 260 operations unfolded
    tree, n = panda.tree, panda.n
    rd = RigidDynamics(n, ca.SX(0, 1), tree, None, ca.SX(ca.DM(RNG.uniform(0.1, 1.0, size=n))), {})
    q, dq, ddq, q3 = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq", "q3"))
    zero = ca.SX.zeros(n, 1)
    cases = [([q, dq, ddq, q3, zero], lambda jet: rd.inverse_jet(jet), lambda jet: rnea_jet(tree, jet, rd.friction)),
             ([q, dq, ddq, zero], lambda jet: rd.inverse_jet(jet), lambda jet: rnea_jet(tree, jet, rd.friction)),
             ([q, dq, ddq], lambda jet: rd.inverse_jet(jet), lambda jet: rnea_jet(tree, jet, rd.friction)),
             ([q, zero, zero], lambda a: [rd.gravity(a[0])], lambda a: [mb.rnea(tree, *a) + rd.friction * a[1]]),
             ([q], lambda a: [rd.mass_matrix(a[0])], lambda a: [mb.crba(tree, a[0])])]
    for arguments, inlined, direct in cases:
        first = inlined(arguments)
        built = len(rd.kernels)
        others = [ca.SX.sym(f"o{k}", n) if not a.is_zero() else zero for k, a in enumerate(arguments)]
        inlined(others)
        assert len(rd.kernels) == built
        reference = direct(arguments)
        symbols = [a for a in arguments if not a.is_zero()]
        fast, slow = (ca.Function("f", symbols, [ca.vertcat(*[ca.vec(e) for e in out])], {"cse": True})
                      for out in (first, reference))
        assert fast.n_instructions() == slow.n_instructions()
        _assert_agree(symbols, [fast(*symbols)], [slow(*symbols)])
    assert len(rd.kernels) == 3
