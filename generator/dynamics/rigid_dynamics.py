"""M(q), N(q, q̇) and their algorithms for either robot description (kinematic tree or formulas).

Every family works on these expressions: N(q, q̇) = C(q, q̇) q̇ + D q̇ + g(q), inverse dynamics
τ = M q̈ + N, forward dynamics q̈ = M⁻¹(τ − N) evaluated by ABA (tree) or an LDLᵀ solve
(formulas), never by a symbolic inverse.

With a load (`control.compensate_load`) the links also carry a constant external joint torque
τ̂_ext, M q̈ + N = τ + τ̂_ext: the algorithms below then give τ = M q̈ + N − τ̂_ext and
q̈ = M⁻¹(τ + τ̂_ext − N), and every family derived from them is the loaded one (τ̂_ext constant,
so it enters the link-torque jet at order 0 only). τ̂_ext rides at the end of p, after the
runtime parameters (`families.load` splits it off again).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca

from ..spec.expressions import to_casadi
from ..spec.outputs import PARAMS
from ..spec.schema import Explicit, ModelSpec, Tree
from ..spec.scope import Expr
from . import multibody as mb
from . import rotors, taylor


@dataclass(frozen=True)
class RigidDynamics:
    n: int
    p: ca.SX  # runtime parameters (0 x 1 when there are none), then τ̂_ext with a load
    tree: mb.TreeModel | None
    explicit: Explicit | None
    friction: ca.SX  # diagonal of D for a tree (formulas carry friction inside N)
    substitution: dict  # sympy symbol -> CasADi element (runtime parameters)
    loaded: bool = False  # τ̂_ext = the last n entries of p
    # the tree's algorithms as Functions, each built once on first use (`_inlined`)
    kernels: dict[str, ca.Function] = field(default_factory=dict, compare=False, repr=False)

    @property
    def load(self) -> ca.SX:
        """τ̂_ext, the constant external joint torque on the links (zero without a load)."""
        return self.p[self.p.numel() - self.n:] if self.loaded else ca.SX.zeros(self.n, 1)

    @property
    def runtime(self) -> ca.SX:
        """The runtime parameters alone."""
        return self.p[:self.p.numel() - self.n] if self.loaded else self.p

    def _inlined(self, name: str, algorithm, arguments: list, free: int | None = None) -> list[ca.SX]:
        """The outputs of algorithm(*arguments) -> [SX], for n-vector arguments, evaluated from a Function
        built once per name and pattern of zero arguments: on fresh symbols, with the zero arguments
        built in as zeros (they fold as in a direct build: gravity's q̇ = q̈ = 0), as a Function of the
        symbols and p. The arguments from index `free` on stay symbols even when zero: a jet's entries
        above q̈ (resp. q̇) enter each derivative last (`taylor`) and fold alike when the Function is
        evaluated at a zero, so jets of any top entries share one Function (every shipped model: the
        same operation counts). CasADi inlines a Function called on SX at ~0.1 µs per operation;
        building the graph again through its Python API costs ~20 µs per call of it (the Panda's
        order-2 jet: 80 ms each time). `algorithm` may return a tuple of exact alternatives (the forms of the
        torque jets, `taylor.rnea_jets`): the kernel is then the one of the fewest operations, the first of
        equal ones."""
        arguments = [ca.SX(a) for a in arguments]
        zeros = [a.is_zero() and (free is None or k < free) for k, a in enumerate(arguments)]
        key = f"{name}_{''.join('0' if z else 'x' for z in zeros)}"
        kernel = self.kernels.get(key)
        if kernel is None:
            symbols = [None if z else ca.SX.sym(f"a{k}", self.n) for k, z in enumerate(zeros)]
            used = [s for s in symbols if s is not None]
            out = algorithm(*[ca.SX.zeros(self.n, 1) if s is None else s for s in symbols])
            kernel = min((ca.Function(key, used + [self.p], o) for o in (out if isinstance(out, tuple) else (out,))),
                         key=ca.Function.n_instructions)
            self.kernels[key] = kernel
        return kernel.call([a for a, z in zip(arguments, zeros) if not z] + [self.p])

    def mass_matrix(self, q) -> ca.SX:
        if self.tree is not None:
            return self._inlined("crba", lambda q: [mb.crba(self.tree, q)], [q])[0]
        return self._explicit_matrix(q)

    def inverse(self, q, dq, ddq) -> ca.SX:
        """τ = M(q) q̈ + N(q, q̇) (− τ̂_ext)."""
        if self.tree is not None:
            return self._inlined("rnea", lambda *a: [mb.rnea(self.tree, *a)], [q, dq, ddq])[0] \
                + self.friction * dq - self.load
        return self._explicit_matrix(q) @ ddq + self._explicit_bias(q, dq) - self.load

    def bias(self, q, dq) -> ca.SX:
        return self.inverse(q, dq, ca.SX.zeros(self.n, 1))

    def gravity(self, q) -> ca.SX:
        zero = ca.SX.zeros(self.n, 1)
        return self.inverse(q, zero, zero)

    def forward(self, q, dq, tau) -> ca.SX:
        """q̈ = M(q)⁻¹ (τ (+ τ̂_ext) − N(q, q̇)) by ABA or LDLᵀ."""
        if self.tree is not None:
            return self._inlined("aba", lambda *a: [mb.aba(self.tree, *a)],
                                 [q, dq, tau + self.load - self.friction * dq])[0]
        return mb.ldl_solve(self._explicit_matrix(q), tau + self.load - self._explicit_bias(q, dq))

    def mass_times(self, q, w) -> ca.SX:
        """M(q) w, as inverse dynamics at rest without gravity (tree): M is never formed there."""
        if self.tree is not None:
            zero = ca.SX.zeros(self.n, 1)
            return self._inlined("rnea_inertial", lambda *a: [mb.rnea(self.tree, *a, with_gravity=False)],
                                 [q, zero, w])[0]
        return self._explicit_matrix(q) @ w

    def inverse_mass_times(self, q, w) -> ca.SX:
        """M(q)⁻¹ W for a matrix W, by one LDLᵀ factorization of M (CRBA), no inverse."""
        return mb.ldl_solve(self.mass_matrix(q), w)

    def inverse_jet(self, jet: list) -> list:
        """τ, τ̇, …, τ^(K) of τ(t) = M(q) q̈ + N(q, q̇) along jet = [q, q̇, …, q^(K+2)].

        Tree: Taylor-mode Newton-Euler (`taylor.rnea_jet`), in the form of fewer operations for this
        tree (the momentum form for a spatial arm: the Panda's jets 3,969 -> 3,482; the body forces for a
        planar one, whose forces are sparse themselves: 285 against 298). Formulas: K nested forward-mode
        passes, d/dt φ(j_0, …) = Σ_i ∂φ/∂j_i j_{i+1}. Either way τ^(k) is affine in q^(k+2)
        with slope M(q), so a zero top entry gives τ^(k) − M q^(k+2).
        """
        if self.tree is not None:
            order = len(jet) - 3
            out = self._inlined(f"rnea_jet{max(order, JET_ORDER)}",
                                lambda *j: taylor.rnea_jets(self.tree, list(j), self.friction), _padded(jet, 3), 3)
            return [out[0] - self.load] + out[1:order + 1]
        symbols = [ca.SX.sym(f"j{k}", self.n) for k in range(len(jet))]
        return self._nested_jet("inverse_jet", self.inverse(*symbols[:3]), symbols, 3, jet)

    def momentum_jet(self, jet: list) -> list:
        """p, ṗ, …, p^(K) of the generalized momentum p = M(q) q̇ along jet = [q, q̇, …, q^(K+1)].

        Tree: the composite body momenta carried up like Newton-Euler's forces (`taylor.momentum_jet`),
        sharing `inverse_jet`'s velocity jets. Formulas: K nested forward-mode passes of M(q) q̇.
        """
        if self.tree is not None:
            order = len(jet) - 2
            return self._inlined(f"momentum_jet{max(order, JET_ORDER)}",
                                 lambda *j: taylor.momentum_jet(self.tree, list(j)), _padded(jet, 2), 2)[:order + 1]
        symbols = [ca.SX.sym(f"j{k}", self.n) for k in range(len(jet))]
        return self._nested_jet("momentum_jet", self._explicit_matrix(symbols[0]) @ symbols[1], symbols, 2, jet)

    def balance_slope(self, q, dq) -> ca.SX:
        """∂(Ṁ q̇ − N)/∂q̇, the slope in q̇ of the momentum balance ṗ − τ = Ṁ q̇ − N (the observer's β − F).

        Tree (N = C q̇ + g + D q̇ from Newton-Euler, C q̇ = Ṁ q̇ − ½ ∇_q(q̇ᵀ M q̇)): with J = ∂(M q̇)/∂q at
        fixed q̇, ∇_q(q̇ᵀ M q̇) = Jᵀ q̇, so Ṁ q̇ − N = ½ Jᵀ q̇ − g − D q̇, and ∂(Jᵀ q̇)/∂q̇ = 2 Jᵀ (the mixed
        second derivative of q̇ᵀ M q̇): the slope is Jᵀ − D, the momentum's jacobian in q instead of its
        rate's in q̇ (the rigid Panda's (Jᵀ − D) M⁻¹: 8,322 -> 3,830 operations). Formulas: N as written
        may hold any velocity terms, so AD of Ṁ q̇ − N.
        """
        if self.tree is not None:
            return ca.jacobian(self.momentum_jet([q, dq])[0], q).T - ca.diag(self.friction)
        mass = self._explicit_matrix(q)
        return ca.jacobian(ca.jtimes(mass @ dq, q, dq) - self._explicit_bias(q, dq), dq)

    def _nested_jet(self, name: str, base: ca.SX, symbols: list, first: int, jet: list) -> list:
        """base(j_0, …, j_(first−1)) and its time derivatives up to the jet's top entry by nested
        forward-mode passes, d/dt φ(j_0, …) = Σ_i ∂φ/∂j_i j_{i+1}, evaluated at `jet`."""
        out = [base]
        for k in range(1, len(symbols) - first + 1):
            out.append(ca.jtimes(out[-1], ca.vertcat(*symbols[:k + first - 1]), ca.vertcat(*symbols[1:k + first])))
        return ca.Function(name, symbols + [self.p], out)(*jet, self.p)

    def coriolis(self, q, dq) -> ca.SX:
        return mb.coriolis_matrix(self.mass_matrix(q), q, dq)

    def _explicit_matrix(self, q) -> ca.SX:
        subs = self.substitution | dict(zip(self.explicit.q, ca.vertsplit(q)))
        rows = [[to_casadi(e, subs) for e in row] for row in self.explicit.mass_matrix]
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])

    def _explicit_bias(self, q, dq) -> ca.SX:
        subs = (self.substitution | dict(zip(self.explicit.q, ca.vertsplit(q)))
                | dict(zip(self.explicit.dq, ca.vertsplit(dq))))
        return ca.vertcat(*[to_casadi(e, subs) for e in self.explicit.bias])


# The least order of a tree's jet Functions: τ^(k) (p^(k)) is the same expression in a jet of any order
# above k, so the orders the families ask for (0 to 2: the observer, Ψ⁻¹, q^[3], α, the feedforward)
# are one Function each for the torque and the momentum jets (the Panda elastic: 66 ms instead of 123).
JET_ORDER = 2


def _padded(jet: list, base: int) -> list:
    """`jet` with zero entries above its top, to the entries of a jet of order JET_ORDER (base + JET_ORDER)."""
    zero = ca.SX.zeros(jet[0].shape)
    return list(jet) + [zero] * max(0, base + JET_ORDER - len(jet))


def _sx(expr: Expr, subs: dict) -> ca.SX:
    return ca.SX(to_casadi(expr, subs))


def rotor_data(spec: ModelSpec, subs: dict) -> tuple[list, list, list, list]:
    """Per joint: rotor mass, spin inertia, transverse inertia, gear ratio (CasADi)."""
    r = spec.drive.rotors
    return tuple([_sx(e, subs) for e in values] for values in (r.mass, r.spin_inertia, r.transverse_inertia,
                                                               r.gear_ratio))


def sx_vector(exprs, rd: RigidDynamics) -> ca.SX:
    """Per-joint spec expressions (numbers or runtime-parameter formulas) as an SX column."""
    return ca.vertcat(*[_sx(e, rd.substitution) for e in exprs])


def _tree_model(tree: Tree, subs: dict) -> mb.TreeModel:
    bodies = []
    for link in tree.links:
        xyz = ca.vertcat(*[_sx(e, subs) for e in link.joint.xyz])
        rpy = [_sx(e, subs) for e in link.joint.rpy]
        ixx, iyy, izz, ixy, ixz, iyz = (_sx(e, subs) for e in link.inertia)
        inertia_com = ca.vertcat(ca.horzcat(ixx, ixy, ixz), ca.horzcat(ixy, iyy, iyz), ca.horzcat(ixz, iyz, izz))
        com = ca.vertcat(*[_sx(e, subs) for e in link.com])
        bodies.append(mb.Body(
            parent=link.parent, kind=link.joint.type, axis=link.joint.axis,
            rotation=mb.rotation_rpy(*rpy), translation=xyz,
            inertia=mb.spatial_inertia(_sx(link.mass, subs), com, inertia_com)))
    return mb.TreeModel(tuple(bodies), tree.gravity)


MOTORS_PER_JOINT = {"rigid": 0, "elastic": 1, "vsa": 1, "antagonistic": 2}  # rotors per joint


def link_tree(spec: ModelSpec, rd: RigidDynamics) -> mb.TreeModel:
    """The links of `spec`'s tree alone (no rotor lumped into them), over `rd`'s runtime parameters."""
    return _tree_model(spec.robot, rd.substitution)


def rigid_dynamics(spec: ModelSpec, loaded: bool = False) -> RigidDynamics:
    """The rigid-body part of `spec`, with runtime parameters as the SX vector p (and, `loaded`,
    τ̂_ext after them). Declared rotors are lumped into their parent links for a controller designed
    on the reduced model; the complete model keeps them as bodies of their own (`link_tree`,
    `rotors.augmented`). One per (spec, loaded) in a process: every stage of a build gets the same
    symbols p and shares the algorithms' graphs (`RigidDynamics._inlined`)."""
    return _rigid_dynamics(spec, bool(loaded))


@lru_cache(maxsize=16)
def _rigid_dynamics(spec: ModelSpec, loaded: bool) -> RigidDynamics:
    p = ca.SX.sym(PARAMS, len(spec.runtime_parameters) + (spec.n if loaded else 0))
    subs = {symbol: p[k] for k, (symbol, _) in enumerate(spec.runtime_parameters)}
    if isinstance(spec.robot, Tree):
        friction = ca.vertcat(*[_sx(link.joint.damping, subs) for link in spec.robot.links])
        tree = _tree_model(spec.robot, subs)
        drive = spec.drive
        if drive.rotors is not None and drive.design_model == "reduced":
            for _ in range(MOTORS_PER_JOINT[spec.family]):
                tree = rotors.lumped(tree, *rotor_data(spec, subs)[:3])
        return RigidDynamics(spec.n, p, tree, None, friction, subs, loaded)
    return RigidDynamics(spec.n, p, None, spec.robot, ca.SX.zeros(spec.n, 1), subs, loaded)

