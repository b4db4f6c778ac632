"""Peer 2: the straightforward CasADi script a user writes without exploiting structure.

M(q) and N(q, q̇) from vsagen's own CRBA/RNEA on SX (so only the derivation differs), then
q̈ = inv(M) (τ − N) with CasADi's symbolic inverse, and Lie derivatives by jacobians,
L_f φ = jacobian(φ, x) f, up to α = L_f⁴ q and Q = jacobian(L_f³ q, x) G; `cse` on; C by
CasADi's own CodeGenerator.
"""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
from vsagen.dynamics.rigid_dynamics import rigid_dynamics, sx_vector


def build(spec, directory: Path) -> dict:
    start = time.perf_counter()
    rd = rigid_dynamics(spec)
    n = spec.n
    q, dq, tau = (ca.SX.sym(s, n) for s in ("q", "dq", "tau"))
    inverse_mass = ca.inv(rd.mass_matrix(q))
    functions = {}
    if spec.family == "rigid":
        functions["forward_dynamics"] = ca.Function(
            "cas_forward_dynamics", [q, dq, tau], [inverse_mass @ (tau - rd.bias(q, dq))], {"cse": True})
    else:
        k = sx_vector(spec.transmission.stiffness, rd)
        b = sx_vector(spec.transmission.motor_inertia, rd)
        dm = sx_vector(spec.transmission.motor_damping, rd)
        th, dth = ca.SX.sym("th", n), ca.SX.sym("dth", n)
        x = ca.vertcat(q, dq, th, dth)
        spring = k * (th - q)
        f = ca.vertcat(dq, inverse_mass @ (spring - rd.bias(q, dq)), dth, (-spring - dm * dth) / b)
        g = ca.vertcat(ca.SX.zeros(3 * n, n), ca.diag(1 / b))
        lie = [q]
        for _ in range(4):
            lie.append(ca.jacobian(lie[-1], x) @ f)
        functions["psi"] = ca.Function("cas_psi", [x], [ca.vertcat(*lie[:4])], {"cse": True})
        functions["alpha_decoupling"] = ca.Function(
            "cas_alpha_decoupling", [x], [ca.vertcat(lie[4], ca.vec(ca.jacobian(lie[3], x) @ g))], {"cse": True})
    symbolic = time.perf_counter() - start
    gen = ca.CodeGenerator(f"cas_{spec.name}.c", {"with_header": False, "casadi_int": "int"})
    for fn in functions.values():
        gen.add(fn)
    directory.mkdir(parents=True, exist_ok=True)
    source = directory / f"cas_{spec.name}.c"
    source.write_text(gen.dump())
    return {"symbolic": symbolic, "build": time.perf_counter() - start, "source": source,
            "ops": {name: fn.n_instructions() for name, fn in functions.items()},
            "functions": {name: (fn.name(), [fn.nnz_in(i) for i in range(fn.n_in())],
                                 [fn.nnz_out(i) for i in range(fn.n_out())]) for name, fn in functions.items()}}
