"""Peer 4, the "cpin" route: Pinocchio's own algorithms on casadi::SX, emitted by CasADi's code generator.

bench/cpin_export.cpp instantiates Pinocchio (the pin wheel's headers) on casadi::SX (the casadi
wheel's library) and saves aba, crba (both of Pinocchio's conventions), rnea and nle of a model as
CasADi Functions. It is compiled once (about 4 minutes) and cached under bench/build/ by the
hash of its source and flags. This module builds the compared quantities on top of them, at
their best: the cheaper convention per algorithm, the model with Pinocchio's specialised joints
and vsagen's exact-zero rule on its placements (`pinocchio_peer.model_from_spec`), `cse` on.

    forward dynamics   q̈ = ABA(q, q̇, τ − D q̇)           mass matrix  M = CRBA(q)
    inverse dynamics   τ = RNEA(q, q̇, q̈) + D q̇          bias         N = nle(q, q̇) + D q̇
    elastic dynamics   ẋ = [q̇; ABA(q, q̇, K(θ − q) − D q̇); θ̇; B⁻¹(τ − K(θ − q) − D_m θ̇)]
    α, Q               y_0 = q, y_(k+1) = L_f y_k by forward mode (jtimes) along the drift f,
                       α = y_4, Q = (∂y_3/∂x) g with g = ∂ẋ/∂τ (jtimes with the columns of g)

(Pinocchio's aba and rnea leave the joint damping out; adding D q̇ makes every peer compute the
same quantity as vsagen.)
"""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

import casadi as ca
import pinocchio_peer

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "cpin_export.cpp"
FLAGS = ["-O1", "-w", *pinocchio_peer.DEFINES]  # runs once per model: compile time matters, not speed


def exporter(build: Path) -> Path:
    """The compiled bench/cpin_export.cpp, cached by source and flags."""
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:12]
    exe = build / f"cpin_export-{digest}"
    if exe.exists():
        return exe
    p, casadi_dir = pinocchio_peer.prefix(), Path(ca.__file__).parent
    command = ["g++", *FLAGS, f"-I{p / 'include'}", f"-I{casadi_dir / 'include'}", "-I/usr/include/eigen3",
               str(SOURCE), "-o", str(exe) + ".tmp", f"-L{p / 'lib'}", f"-Wl,-rpath,{p / 'lib'}",
               f"-L{casadi_dir}", f"-Wl,-rpath,{casadi_dir}", "-lpinocchio_default", "-lboost_serialization",
               "-lcasadi"]
    print("compiling the cpin exporter once (about 4 minutes) ...", flush=True)
    build.mkdir(parents=True, exist_ok=True)
    subprocess.run(command, check=True)
    Path(str(exe) + ".tmp").rename(exe)
    return exe


def exported(model_file: Path, build: Path) -> dict:
    """{algorithm: casadi.Function} of Pinocchio on SX for the model saved in `model_file` (the
    cheaper convention of aba, crba)."""
    directory = build / "cpin" / model_file.stem
    directory.mkdir(parents=True, exist_ok=True)
    subprocess.run([str(exporter(build)), str(model_file), str(directory)], check=True)
    out = {name: ca.Function.load(str(directory / f"{name}.casadi")) for name in ("rnea", "nle")}
    for name in ("aba", "crba"):
        variants = {c: ca.Function.load(str(directory / f"{name}_{c}.casadi")) for c in ("local", "world")}
        best = min(variants, key=lambda c: _cse(variants[c]).n_instructions())
        out[name], out[f"{name}_convention"] = variants[best], best
    return out


def _cse(f: ca.Function, name: str | None = None) -> ca.Function:
    return ca.Function(name or f.name(), f.sx_in(), f.call(f.sx_in()), {"cse": True})


def rigid_functions(spec, pin: dict) -> dict:
    """{quantity: casadi.Function} with vsagen's signatures (q, dq, tau), (q), (q, dq, ddq), (q, dq)."""
    from vsagen.dynamics.rigid_dynamics import rigid_dynamics
    damping = rigid_dynamics(spec).friction
    n = spec.n
    q, dq, w = (ca.SX.sym(s, n) for s in ("q", "dq", "w"))
    return {"forward_dynamics": ca.Function("cpin_forward_dynamics", [q, dq, w], [pin["aba"](q, dq, w - damping * dq)],
                                            {"cse": True}),
            "mass_matrix": ca.Function("cpin_mass_matrix", [q], [pin["crba"](q)], {"cse": True}),
            "inverse_dynamics": ca.Function("cpin_inverse_dynamics", [q, dq, w],
                                            [pin["rnea"](q, dq, w) + damping * dq], {"cse": True}),
            "bias": ca.Function("cpin_bias", [q, dq], [pin["nle"](q, dq) + damping * dq], {"cse": True})}


def elastic_functions(spec, pin: dict) -> dict:
    """{quantity: casadi.Function}: dynamics (x, u), alpha (x), decoupling (x) -> vec Q, and α with Q
    stacked in one Function, [α; vec Q] (x)."""
    from vsagen.dynamics.rigid_dynamics import rigid_dynamics, sx_vector
    rd = rigid_dynamics(spec)
    n = spec.n
    k, b, dm = (sx_vector(getattr(spec.transmission, f), rd) for f in ("stiffness", "motor_inertia",
                                                                        "motor_damping"))
    q, dq, th, dth, tau = (ca.SX.sym(s, n) for s in ("q", "dq", "th", "dth", "tau"))
    x = ca.vertcat(q, dq, th, dth)
    spring = k * (th - q)
    rate = ca.vertcat(dq, pin["aba"](q, dq, spring - rd.friction * dq), dth, (tau - spring - dm * dth) / b)
    drift = ca.substitute(rate, tau, ca.DM.zeros(n, 1))
    g = ca.jacobian(rate, tau)
    lie = [q]
    for _ in range(4):
        lie.append(ca.jtimes(lie[-1], x, drift))
    decoupling = ca.jtimes(lie[3], x, g)
    return {"dynamics": ca.Function("cpin_dynamics", [x, tau], [rate], {"cse": True}),
            "alpha": ca.Function("cpin_alpha", [x], [lie[4]], {"cse": True}),
            "decoupling": ca.Function("cpin_decoupling", [x], [ca.vec(decoupling)], {"cse": True}),
            "alpha_decoupling": ca.Function("cpin_alpha_decoupling", [x], [ca.vertcat(lie[4], ca.vec(decoupling))],
                                            {"cse": True})}


def emit(functions: dict, path: Path) -> Path:
    """C of `functions` by CasADi's CodeGenerator (the casadi_int of the harness: int)."""
    gen = ca.CodeGenerator(path.name, {"with_header": False, "casadi_int": "int"})
    for f in functions.values():
        gen.add(f)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(gen.dump())
    return path
