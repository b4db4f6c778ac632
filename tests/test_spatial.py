"""The structured spatial algebra equals the textbook 6×6 products; the exact-zero rule of URDF rotations.

Reference formulas (Featherstone, RBDA ch. 2): X = [[Rᵀ, 0], [−Rᵀ [r]×, Rᵀ]] from the parent to
the body, forces go up with Xᵀ, inertias with Xᵀ I X. Random poses, inertias and vectors from a
seeded generator; agreement to 1e-13 relative.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from vsagen.dynamics import multibody as mb
from vsagen.dynamics import spatial
from vsagen.dynamics.spatial import RigidInertia, Transform, congruence, skew, symmetric

RNG = np.random.default_rng(20261218)


def _num(x) -> np.ndarray:
    return np.array(ca.evalf(ca.SX(x)))


def _plucker(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    rt = rotation.T
    rx = np.array([[0, -translation[2], translation[1]], [translation[2], 0, -translation[0]],
                   [-translation[1], translation[0], 0]])
    return np.block([[rt, np.zeros((3, 3))], [-rt @ rx, rt]])


def _pose():
    q, _ = np.linalg.qr(RNG.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q)), RNG.normal(size=3)


def _rigid() -> np.ndarray:
    mass, com = RNG.uniform(0.5, 3.0), RNG.normal(size=3)
    a = RNG.normal(size=(3, 3))
    inertia_com = a @ a.T + np.eye(3)
    return _num(mb.spatial_inertia(mass, ca.DM(com), ca.DM(inertia_com)))


@pytest.mark.parametrize("trial", range(5))
def test_transform_of_vectors_and_inertias_equals_the_plucker_products(trial):
    rotation, translation = _pose()
    x = Transform(ca.SX(ca.DM(rotation)), ca.SX(ca.DM(translation)))
    reference = _plucker(rotation, translation)
    v, f = RNG.normal(size=6), RNG.normal(size=6)
    np.testing.assert_allclose(_num(x.motion(ca.SX(ca.DM(v)))).ravel(), reference @ v, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(_num(x.force_back(ca.SX(ca.DM(f)))).ravel(), reference.T @ f, rtol=1e-13,
                               atol=1e-13)
    rigid = _rigid()
    moved = x.rigid_back(RigidInertia.of(ca.SX(ca.DM(rigid))))
    np.testing.assert_allclose(_num(moved.matrix()), reference.T @ rigid @ reference, rtol=1e-12, atol=1e-12)
    b = RNG.normal(size=(6, 6))
    articulated = b @ b.T
    np.testing.assert_allclose(_num(x.articulated_back(ca.SX(ca.DM(articulated)))),
                               reference.T @ articulated @ reference, rtol=1e-12, atol=1e-12)


def test_rigid_inertia_times_and_sum():
    a, b = _rigid(), _rigid()
    v = RNG.normal(size=6)
    ia, ib = RigidInertia.of(ca.SX(ca.DM(a))), RigidInertia.of(ca.SX(ca.DM(b)))
    np.testing.assert_allclose(_num(ia.times(ca.SX(ca.DM(v)))).ravel(), a @ v, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(_num((ia + ib).matrix()), a + b, rtol=1e-13, atol=1e-13)


def test_symmetric_results_share_their_mirrored_entries():
    """A symmetric result is formed from its upper triangle: entry (j, i) is the same SX node as (i, j)."""
    s = ca.SX.sym("s", 3, 3)
    r = ca.SX.sym("r", 3, 3)
    out = congruence(r, symmetric(3, lambda i, j: s[i, j]))
    for i in range(3):
        for j in range(i):
            assert ca.is_equal(out[i, j], out[j, i], 0)
    assert ca.is_equal(skew(ca.DM([1, 2, 3])) @ ca.DM([4, 5, 6]), ca.cross(ca.DM([1, 2, 3]), ca.DM([4, 5, 6])))


def test_coordinate_axis_joints_need_no_instructions_for_their_subspace():
    """S of a joint about z is constant: S·f picks f_z, S q̇ costs nothing (exact folding in SX)."""
    body = mb.Body(-1, "revolute", (0.0, 0.0, 1.0), ca.SX.eye(3), ca.SX.zeros(3, 1), ca.SX.eye(6))
    f = ca.SX.sym("f", 6)
    assert ca.is_equal(ca.dot(body.subspace, f), f[2])
    dq = ca.SX.sym("dq")
    motion = body.subspace * dq
    assert ca.is_equal(motion[2], dq) and all(motion[k].is_zero() for k in (0, 1, 3, 4, 5))


def _raw_rpy(roll, pitch, yaw) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) in floating point, nothing snapped."""
    return _num(mb.rotation_axis((0, 0, 1), yaw) @ mb.rotation_axis((0, 1, 0), pitch)
                @ mb.rotation_axis((1, 0, 0), roll))


RPYS = [(np.pi / 2, 0, 0), (-np.pi / 2, 0, np.pi / 2), (np.pi, -np.pi / 2, 0), (0.3, np.pi / 2, -1.1),
        (1.5707963, 0, 0)]


@pytest.mark.parametrize("rpy", RPYS)
def test_the_exact_zero_rule_moves_no_rotation_entry_by_more_than_1e15(rpy):
    """Entries within 1e-15 of 0, 1 or −1 become exactly that; every other entry is untouched."""
    snapped, raw = _num(mb.rotation_rpy(*rpy)), _raw_rpy(*rpy)
    assert np.max(np.abs(snapped - raw)) <= mb.SNAP
    moved = snapped != raw
    assert np.all(np.isin(snapped[moved], (0.0, 1.0, -1.0)))
    near = np.min(np.abs(raw[..., None] - np.array([0.0, 1.0, -1.0])), axis=-1) <= mb.SNAP
    assert np.array_equal(np.isin(snapped, (0.0, 1.0, -1.0)), near | np.isin(raw, (0.0, 1.0, -1.0)))


def test_the_exact_zero_rule_changes_inverse_dynamics_only_at_rounding_level():
    """A chain whose joint origins carry the rotations above: RNEA with and without the rule agree to
    1e-14 relative (the snapped entries were rounding noise of cos(π/2) and 1 − ε)."""
    taus = []
    for rotate in (mb.rotation_rpy, lambda *rpy: ca.SX(ca.DM(_raw_rpy(*rpy)))):
        bodies = tuple(mb.Body(i - 1, "revolute", (0.0, 0.0, 1.0), rotate(*rpy), ca.SX(ca.DM([0.1, 0.0, 0.3])),
                               mb.spatial_inertia(1.0 + i, ca.DM([0.05, 0.02, 0.1]), ca.DM(np.diag([0.1, 0.2, 0.3]))))
                       for i, rpy in enumerate(RPYS))
        tree = mb.TreeModel(bodies, (0.0, 0.0, -9.81))
        n = len(bodies)
        q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
        f = ca.Function("rnea", [q, dq, ddq], [mb.rnea(tree, q, dq, ddq)])
        taus.append([np.array(f(*(RNG_FIXED.normal(size=n) for _ in range(3)))).ravel() for RNG_FIXED in
                     (np.random.default_rng(k) for k in range(20))])
    snapped, raw = np.array(taus[0]), np.array(taus[1])
    assert np.max(np.abs(snapped - raw) / (1 + np.abs(raw))) <= 1e-14


@pytest.mark.parametrize("n", [1, 2, 7])
def test_the_ldl_inverse_and_solve_equal_numpy(n):
    """M⁻¹ from the upper triangle (`LDLFactor.inverse`) and the solves, on a seeded SPD matrix."""
    a = RNG.normal(size=(n, n))
    m = a @ a.T + n * np.eye(n)
    b = RNG.normal(size=(n, 3))
    factor = mb.ldl_factor(ca.SX(ca.DM(m)))
    np.testing.assert_allclose(_num(factor.inverse()), np.linalg.inv(m), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(_num(factor.solve(ca.DM(b))), np.linalg.solve(m, b), rtol=1e-12, atol=1e-14)
    inverse = factor.inverse()
    assert all(ca.is_equal(inverse[i, j], inverse[j, i], 0) for i in range(n) for j in range(i))


def test_a_compiled_operation_is_one_function_inlined_as_its_direct_build():
    """`spatial._compiled`: each operation is built once; evaluated at arguments with exact zeros and
    constants (a joint's S q̇, a snapped rotation) it has the values of its direct build and no more
    operations."""
    rng = np.random.default_rng(7)
    q, w = ca.SX.sym("q"), ca.SX.sym("w", 6)
    rotation = ca.SX(mb.rotation_rpy(ca.SX(np.pi / 2), ca.SX(0.3), ca.SX(0.0))) @ mb.rotation_axis((0, 0, 1), q)
    r = ca.SX(ca.DM([0.1, 0.0, -0.2]))
    along = ca.vertcat(ca.SX.zeros(2, 1), q, ca.SX.zeros(3, 1))  # S q̇ of a joint about z
    inertia = ca.SX(ca.DM(rng.normal(size=(6, 6))))
    cases = [(spatial.cross_motion, (w, along)), (spatial.cross_force, (along, w)),
             (spatial._motion, (rotation, r, w)), (spatial._force_back, (rotation, r, w)),
             (spatial._articulated_back, (rotation, r, inertia + inertia.T)),
             (spatial._rigid_back, (rotation, r, ca.SX(2.0), w[:3], ca.SX(ca.DM(np.eye(3)))))]
    for operation, arguments in cases:
        inlined, direct = (ca.vertcat(*[ca.vec(e) for e in (out if isinstance(out, tuple) else (out,))])
                           for out in (operation(*arguments), operation.__wrapped__(*arguments)))
        fast, slow = (ca.Function("f", [q, w], [e], {"cse": True}) for e in (inlined, direct))
        assert fast.n_instructions() <= slow.n_instructions(), operation.__name__
        point = [rng.normal(), rng.normal(size=6)]
        assert np.allclose(np.array(fast(*point)), np.array(slow(*point)), rtol=1e-14, atol=1e-14)
        assert operation.function() is operation.function()  # built once
