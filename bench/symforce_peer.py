"""Peer 5: SymForce's M(q) (its C++ code generator), where symforce imports (`pip install '.[bench]'`).

The way a SymForce user writes it: link frames composed along the tree from the URDF origins
(vsagen's exact-zero rule on their rotations, as for every peer) and Rodrigues joint rotations,
then the Jacobian form of the kinetic energy,

    M(q) = Σ_b m_b J_c,bᵀ J_c,b + J_ω,bᵀ R_b I_c,b R_bᵀ J_ω,b,

J_c,b = ∂p_c,b/∂q (SymForce's jacobian of the centre of mass), J_ω,b the world axes of the joints
that move body b. SymForce simplifies and eliminates common subexpressions while generating the
C++ (Eigen) function, which `symforce_kernel.cpp` wraps in the harness's calling convention.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pinocchio_peer

HERE = Path(__file__).resolve().parent
WRAPPER = """#include <Eigen/Core>
#include "{header}"
extern "C" int symforce_mass_matrix(const double** arg, double** res, void*, double*, int) {{
  const Eigen::Map<const Eigen::Matrix<double, {n}, 1>> q(arg[0]);
  Eigen::Matrix<double, {n}, {n}> m;
  sym::SymforceMassMatrix<double>(q, &m);
  Eigen::Map<Eigen::Matrix<double, {n}, {n}>>{{res[0]}} = m;
  return 0;
}}
"""


def _symbolic_mass_matrix(spec, sf, q):
    from vsagen.spec.urdf import numeric_rotation
    n = spec.n
    poses, world_axes, mass = [], [], sf.Matrix.zeros(n, n)
    for i, link in enumerate(spec.robot.links):
        origin = sf.Matrix(pinocchio_peer.snapped(numeric_rotation([float(e) for e in link.joint.rpy])).tolist())
        xyz = sf.Matrix([float(e) for e in link.joint.xyz])
        axis = sf.Matrix([float(e) for e in link.joint.axis])
        if link.joint.type == "revolute":
            c, s = sf.cos(q[i]), sf.sin(q[i])
            skew = sf.Matrix([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            joint, offset = axis * axis.T + c * (sf.Matrix.eye(3) - axis * axis.T) + s * skew, xyz
        else:
            joint, offset = sf.Matrix.eye(3), xyz + origin * axis * q[i]
        if link.parent < 0:
            rotation, position = origin * joint, offset
        else:
            parent_rotation, parent_position = poses[link.parent]
            rotation, position = parent_rotation * origin * joint, parent_position + parent_rotation * offset
        poses.append((rotation, position))
        world_axes.append(rotation * axis)
        chain = []
        j = i
        while j >= 0:
            chain.append(j)
            j = spec.robot.links[j].parent
        com = position + rotation * sf.Matrix([float(e) for e in link.com])
        linear = com.jacobian(q)
        angular = sf.Matrix.zeros(3, n)
        for j in chain:
            if spec.robot.links[j].joint.type == "revolute":
                angular[:, j] = world_axes[j]
        ixx, iyy, izz, ixy, ixz, iyz = (float(e) for e in link.inertia)
        inertia = sf.Matrix([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        mass += float(link.mass) * linear.T * linear + angular.T * (rotation * inertia * rotation.T) * angular
    return mass


def mass_matrix(spec, directory: Path) -> dict:
    """{"source", "symbol", "function" (numeric, for the agreement check), "note"}: SymForce's M(q),
    or {"note": why not} when symforce does not import."""
    if importlib.util.find_spec("symforce") is None:
        return {"note": "symforce is not installed (pip install '.[bench]')"}
    import symforce
    symforce.set_symbolic_api("symengine")
    symforce.set_epsilon_to_number()  # M(q) divides by nothing: no epsilon anywhere
    import symforce.symbolic as sf
    from symforce import codegen
    from symforce.values import Values
    q = sf.Matrix(spec.n, 1).symbolic("q")
    inputs, outputs = Values(q=q), Values(M=_symbolic_mass_matrix(spec, sf, q))
    directory.mkdir(parents=True, exist_ok=True)
    for config in (codegen.CppConfig(), codegen.PythonConfig()):
        codegen.Codegen(inputs, outputs, config, name="symforce_mass_matrix").generate_function(
            output_dir=str(directory), skip_directory_nesting=True)
    header = next(directory.rglob("symforce_mass_matrix.h"))
    source = directory / "symforce_kernel.cpp"
    source.write_text(WRAPPER.format(n=spec.n, header=header))
    module_file = next(directory.rglob("symforce_mass_matrix.py"))
    module_spec = importlib.util.spec_from_file_location("symforce_mass_matrix", module_file)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules["symforce_mass_matrix"] = module
    module_spec.loader.exec_module(module)
    return {"source": source, "header": header, "symbol": "symforce_mass_matrix",
            "function": lambda q_value: np.asarray(module.symforce_mass_matrix(np.asarray(q_value).reshape(-1, 1))),
            "note": f"symforce {symforce.__version__}"}
