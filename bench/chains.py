"""Serial-chain benchmark models (planar and spatial, n = 1..7) as vsagen YAML, plus the Panda.

Planar: every axis z, links along x, gravity in −y. Spatial: every joint axis z in its own
frame, consecutive frames turned by ±π/2 about x (an anthropomorphic arm in the Panda's style),
full inertia tensors with products of inertia so that no sparsity is given away for free.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PANDA = {"rigid": ROOT / "models" / "panda_rigid.yaml", "elastic": ROOT / "models" / "panda_elastic.yaml"}


def link_data(i: int, geometry: str) -> dict:
    mass = 2.0 - 0.2 * i
    if geometry == "planar":
        return {"xyz": [0.4, 0.0, 0.0] if i else [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0], "mass": mass,
                "com": [0.2, 0.0, 0.0], "inertia": [1e-3, 0.02, 0.02, 0.0, 0.0, 0.0]}
    sign = 1 if i % 2 else -1
    return {"xyz": [0.0, 0.0, 0.3] if i == 0 else [0.05 * sign, -0.3 if i % 2 else 0.0, 0.0],
            "rpy": [0.0, 0.0, 0.0] if i == 0 else [sign * 1.5707963267948966, 0.0, 0.0], "mass": mass,
            "com": [0.01, 0.03 * sign, -0.05], "inertia": [0.02, 0.018, 0.01, -0.001, 0.002, 0.0015]}


def chain_yaml(n: int, geometry: str, family: str) -> str:
    name = f"{geometry}{n}_{family}"
    g = "[0, -9.81, 0]" if geometry == "planar" else "[0, 0, -9.81]"
    lines = [f"name: {name}", f"family: {family}", f"description: benchmark {geometry} serial chain, {n} joints",
             f"gravity: {g}", "links:"]
    for i in range(n):
        d = link_data(i, geometry)
        ixx, iyy, izz, ixy, ixz, iyz = d["inertia"]
        lines += [f"  - name: link{i + 1}", f"    parent: {'base' if i == 0 else f'link{i}'}",
                  f"    joint: {{name: j{i + 1}, type: revolute, axis: [0, 0, 1], "
                  f"origin: {{xyz: {d['xyz']}, rpy: {d['rpy']}}}, damping: 0.01}}",
                  f"    mass: {d['mass']}", f"    com: {d['com']}",
                  f"    inertia: {{ixx: {ixx}, iyy: {iyy}, izz: {izz}, ixy: {ixy}, ixz: {ixz}, iyz: {iyz}}}"]
    if family == "elastic":
        lines += ["elastic:", f"  stiffness: {[1000.0] * n}", f"  motor_inertia: {[0.1] * n}",
                  "  motor_damping: 0.05", "control:", "  tracking: {poles: [-20, -20, -20, -20]}"]
    else:
        lines += ["control:", "  computed_torque: {omega_n: 20, zeta: 1}"]
    return "\n".join(lines) + "\n"


def write_models(directory: Path, sizes, geometries=("planar", "spatial"), families=("rigid", "elastic")) -> list:
    """[(family, geometry, n, path)] for every chain, then the Panda (geometry "panda", n 7)."""
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for family in families:
        for geometry in geometries:
            for n in sizes:
                path = directory / f"{geometry}{n}_{family}.yaml"
                path.write_text(chain_yaml(n, geometry, family))
                out.append((family, geometry, n, path))
        out.append((family, "panda", 7, PANDA[family]))
    return out
