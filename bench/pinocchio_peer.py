"""Peer 3: Pinocchio's numeric C++ from the `pin` wheel (aba, computeABADerivatives).

The wheel lacks urdfdom headers, so the models are built in Python and saved with
`saveToBinary`; bench/pinocchio_harness.cpp loads and times them. Its binary is compiled once
(g++ -O3 -march=native, about 3 minutes) and cached under bench/build/ keyed by the source hash.
"""

from __future__ import annotations

import hashlib
import subprocess
import sysconfig
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "pinocchio_harness.cpp"


def prefix() -> Path:
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"


def harness(build: Path) -> Path:
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:12]
    exe = build / f"pinocchio_harness-{digest}"
    if exe.exists():
        return exe
    p = prefix()
    if not Path("/usr/include/eigen3").is_dir():
        raise SystemExit("bench: Eigen headers missing; install them with: apt-get install -y libeigen3-dev")
    command = ["g++", "-O3", "-march=native", "-std=c++17", "-w", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
               "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", f"-I{p / 'include'}",
               "-I/usr/include/eigen3", str(SOURCE), "-o", str(exe) + ".tmp", f"-L{p / 'lib'}",
               f"-Wl,-rpath,{p / 'lib'}", "-lpinocchio_default", "-lboost_serialization"]
    print("compiling the Pinocchio harness once (about 3 minutes) ...", flush=True)
    subprocess.run(command, check=True)
    Path(str(exe) + ".tmp").rename(exe)
    return exe


def model_from_spec(spec):
    """A Pinocchio model of a vsagen tree spec (numeric parameters; revolute joints)."""
    import pinocchio as pin
    from vsagen.spec.urdf import numeric_rotation
    model = pin.Model()
    model.gravity.linear = np.array([float(e) for e in spec.robot.gravity])
    ids = []
    for link in spec.robot.links:
        parent = 0 if link.parent < 0 else ids[link.parent]
        placement = pin.SE3(numeric_rotation([float(e) for e in link.joint.rpy]),
                            np.array([float(e) for e in link.joint.xyz]))
        axis = np.array(link.joint.axis, dtype=float)
        joint = pin.JointModelRevoluteUnaligned(axis) if link.joint.type == "revolute" else \
            pin.JointModelPrismaticUnaligned(axis)
        jid = model.addJoint(parent, joint, placement, link.joint.name)
        ixx, iyy, izz, ixy, ixz, iyz = (float(e) for e in link.inertia)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        model.appendBodyToJoint(jid, pin.Inertia(float(link.mass), np.array([float(e) for e in link.com]), inertia),
                                pin.SE3.Identity())
        ids.append(jid)
    return model


def panda_model():
    import pinocchio as pin
    robots = prefix() / "share" / "example-robot-data" / "robots"
    full = pin.buildModelFromUrdf(str(robots / "panda_description/urdf/panda.urdf"))
    locked = [full.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def run(models: dict, build: Path, calls: int, repeats: int) -> dict:
    """{key: (aba µs, computeABADerivatives µs)} for models = {key: pinocchio.Model}."""
    exe = harness(build)
    files = []
    for key, model in models.items():
        path = build / f"pin_{key}.bin"
        model.saveToBinary(str(path))
        files.append((key, path))
    out = subprocess.run([str(exe), str(calls), str(repeats), *[str(p) for _, p in files]],
                         check=True, capture_output=True, text=True).stdout.split("\n")
    times = {}
    for (key, _), line in zip(files, out):
        parts = line.split()
        times[key] = (float(parts[1]), float(parts[2]))
    return times
