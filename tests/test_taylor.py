"""Taylor-mode Newton-Euler (`dynamics.taylor.rnea_jet`) equals nested forward-mode derivatives of RNEA.

Reference: τ(t) = RNEA(q(t), q̇(t), q̈(t)) differentiated along the jet by CasADi's `jtimes`, K times
over `multibody.rnea` (the plain recursion, a = X a_λ + S q̈ + v × ω with gravity as a base
acceleration), against the jets' a = v̇ + γ form. Random trees with a branch, a prismatic joint,
a joint axis off the coordinate axes and general origins; seeded; agreement to 1e-11 relative.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from vsagen.dynamics import multibody as mb
from vsagen.dynamics.rigid_dynamics import RigidDynamics
from vsagen.dynamics.taylor import momentum_jet, rnea_jet

RNG = np.random.default_rng(20261218)
PARENTS = (-1, 0, 1, 1, 3)  # a branch at body 1
KINDS = ("revolute", "revolute", "prismatic", "revolute", "revolute")
AXES = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.6, 0.8), (0.0, 0.0, 1.0))


def _tree(seed: int) -> mb.TreeModel:
    rng = np.random.default_rng(seed)
    bodies = []
    for parent, kind, axis in zip(PARENTS, KINDS, AXES):
        a = rng.normal(size=(3, 3))
        inertia = mb.spatial_inertia(rng.uniform(0.5, 3.0), ca.DM(rng.normal(scale=0.1, size=3)),
                                     ca.DM(0.01 * (a @ a.T) + 0.01 * np.eye(3)))
        bodies.append(mb.Body(parent, kind, axis, mb.rotation_rpy(*rng.uniform(-np.pi, np.pi, size=3)),
                              ca.SX(ca.DM(rng.normal(scale=0.3, size=3))), inertia))
    return mb.TreeModel(tuple(bodies), (0.0, 0.0, -9.81))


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
@pytest.mark.parametrize("order", [0, 1, 2])
def test_rnea_jet_equals_nested_forward_mode(seed, order):
    tree = _tree(seed)
    n = tree.n
    jet = [ca.SX.sym(f"j{k}", n) for k in range(order + 3)]
    _assert_agree(jet, rnea_jet(tree, jet), _nested(mb.rnea(tree, *jet[:3]), jet, 3))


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
