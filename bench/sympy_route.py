"""Peer 1: the computer-algebra route a user writes by hand (run as a subprocess with a time limit).

sympy: forward kinematics, M(q) = Σ m J_vᵀ J_v + J_ωᵀ R I Rᵀ J_ω (the Lagrangian's kinetic
energy), Christoffel symbols for C, g = ∂V/∂q, then q̈ = M.LUsolve(τ − N); for the elastic
family Lie derivatives L_f h = (∂h/∂x) f up to α = L_f⁴ h and Q = (∂L_f³h/∂x) G; `cse`, `ccode`.

usage: python sympy_route.py MODEL.yaml OUT.c   prints one JSON line {ops, seconds, c_bytes, fn}
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import sympy as sp
from vsagen.spec.schema import load_spec


def rot(axis_rpy):
    r, p, y = axis_rpy
    rx = sp.Matrix([[1, 0, 0], [0, sp.cos(r), -sp.sin(r)], [0, sp.sin(r), sp.cos(r)]])
    ry = sp.Matrix([[sp.cos(p), 0, sp.sin(p)], [0, 1, 0], [-sp.sin(p), 0, sp.cos(p)]])
    rz = sp.Matrix([[sp.cos(y), -sp.sin(y), 0], [sp.sin(y), sp.cos(y), 0], [0, 0, 1]])
    return sp.nsimplify(rz * ry * rx, tolerance=1e-12, rational=False)


def main() -> int:
    spec = load_spec(Path(sys.argv[1]))
    out = Path(sys.argv[2])
    start = time.perf_counter()
    n = spec.n
    q = sp.Matrix(sp.symbols(f"q0:{n}"))
    dq = sp.Matrix(sp.symbols(f"dq0:{n}"))
    rotations, positions = [], []
    for i, link in enumerate(spec.robot.links):
        r_o = rot([float(e) for e in link.joint.rpy])
        p_o = sp.Matrix([float(e) for e in link.joint.xyz])
        rz = sp.Matrix([[sp.cos(q[i]), -sp.sin(q[i]), 0], [sp.sin(q[i]), sp.cos(q[i]), 0], [0, 0, 1]])
        r_p = rotations[-1] if i else sp.eye(3)
        p_p = positions[-1] if i else sp.zeros(3, 1)
        rotations.append(r_p * r_o * rz)
        positions.append(p_p + r_p * p_o)
    mass = sp.zeros(n, n)
    potential = 0
    grav = sp.Matrix([float(e) for e in spec.robot.gravity])
    for i, link in enumerate(spec.robot.links):
        m = float(link.mass)
        c = positions[i] + rotations[i] * sp.Matrix([float(e) for e in link.com])
        ixx, iyy, izz, ixy, ixz, iyz = (float(e) for e in link.inertia)
        inertia = sp.Matrix([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        jv = c.jacobian(q)
        jw = sp.zeros(3, n)
        for j in range(i + 1):
            jw[:, j] = rotations[j][:, 2]
        mass += m * jv.T * jv + jw.T * rotations[i] * inertia * rotations[i].T * jw
        potential += -m * (grav.T * c)[0]
    coriolis_dq = sp.zeros(n, 1)
    for i in range(n):
        coriolis_dq[i] = sum(sp.Rational(1, 2) * (sp.diff(mass[i, j], q[k]) + sp.diff(mass[i, k], q[j])
                                                  - sp.diff(mass[j, k], q[i])) * dq[j] * dq[k]
                             for j in range(n) for k in range(n))
    friction = sp.Matrix([float(l.joint.damping) for l in spec.robot.links])
    bias = coriolis_dq + sp.Matrix([sp.diff(potential, qi) for qi in q]) + sp.matrix_multiply_elementwise(friction, dq)
    if spec.family == "rigid":
        tau = sp.Matrix(sp.symbols(f"tau0:{n}"))
        outputs = list(mass.LUsolve(tau - bias))
        inputs = [list(q), list(dq), list(tau)]
        fn = "forward_dynamics"
    else:
        th = sp.Matrix(sp.symbols(f"th0:{n}"))
        dth = sp.Matrix(sp.symbols(f"dth0:{n}"))
        k = sp.Matrix([float(e) for e in spec.transmission.stiffness])
        b = sp.Matrix([float(e) for e in spec.transmission.motor_inertia])
        dm = sp.Matrix([float(e) for e in spec.transmission.motor_damping])
        x = sp.Matrix([*q, *dq, *th, *dth])
        spring = sp.matrix_multiply_elementwise(k, th - q)
        ddq = mass.LUsolve(spring - bias)
        f = sp.Matrix([*dq, *ddq, *dth, *[(-spring[i] - dm[i] * dth[i]) / b[i] for i in range(n)]])
        g = sp.zeros(4 * n, n)
        for i in range(n):
            g[3 * n + i, i] = 1 / b[i]
        lie = [q]
        for _ in range(4):
            lie.append(lie[-1].jacobian(x) * f)
        decoupling = lie[3].jacobian(x) * g
        outputs = list(lie[4]) + list(decoupling)
        inputs = [list(x)]
        fn = "alpha_decoupling"
    replacements, reduced = sp.cse(outputs)
    ops = sum(sp.count_ops(e, visual=False) for _, e in replacements) + sum(sp.count_ops(e) for e in reduced)
    body = [f"int sym_{fn}(const double** arg, double** res, void* iw, double* w, int mem) {{",
            "  (void)iw; (void)w; (void)mem;"]
    for a, symbols in enumerate(inputs):
        for j, s in enumerate(symbols):
            body.append(f"  const double {s} = arg[{a}][{j}];")
    for s, e in replacements:
        body.append(f"  const double {s} = {sp.ccode(e)};")
    for j, e in enumerate(reduced):
        body.append(f"  res[0][{j}] = {sp.ccode(e)};")
    body.append("  return 0;\n}")
    text = "#include <math.h>\n" + "\n".join(body) + "\n"
    out.write_text(text)
    seconds = time.perf_counter() - start
    print(json.dumps({"ops": int(ops), "seconds": seconds, "c_bytes": len(text), "fn": f"sym_{fn}",
                      "inputs": [len(s) for s in inputs], "outputs": len(reduced)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
