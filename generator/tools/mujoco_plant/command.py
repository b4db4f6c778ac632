"""`vsagen simulate --plant mujoco`: the plant builder from the command line, and what the run writes
beside the other outputs (the MJCF, the consistency report, the animation)."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

from ...emit.writer import write_recorded
from ...errors import UserError
from ...families.model import BuiltModel
from ...spec.files import read_input
from ...spec.urdf import MAX_URDF_BYTES
from .animation import write_animation
from .plant import MIN_SUBSTEPS, MujocoPlantBuilder

MAX_SUBSTEPS = 1000


def builder(args, model: BuiltModel, mass_scale: float) -> MujocoPlantBuilder:
    """The MuJoCo plant of `args` (--urdf, --plant-substeps), its URDF checked against the model's record."""
    urdf = None
    if args.urdf:
        urdf = Path(args.urdf)
        if not urdf.is_file():
            raise UserError(f"option --urdf: no file {urdf}")
        recorded = model.spec.urdf_sha256
        actual = hashlib.sha256(read_input(urdf, MAX_URDF_BYTES, "URDF file")).hexdigest()  # bounded, no link out
        if recorded and not actual.startswith(recorded) and not recorded.startswith(actual):
            print(f"note: {urdf.name} (sha256 {actual[:16]}) is not the file {model.spec.name} was imported from "
                  f"(sha256 {recorded[:16]})", file=sys.stderr)
    substeps = args.plant_substeps
    if substeps is not None and not MIN_SUBSTEPS <= substeps <= MAX_SUBSTEPS:
        raise UserError(f"option --plant-substeps: must be in [{MIN_SUBSTEPS}, {MAX_SUBSTEPS}], found {substeps}")
    return MujocoPlantBuilder(urdf, substeps, mass_scale)


def outputs(plant: MujocoPlantBuilder, result, directory: Path, renderer: str | None) -> tuple[list[Path], list[str]]:
    """The MJCF and, unless `renderer` is None, the animation; the lines the summary adds."""
    name = result.model
    mjcf = directory / f"{name}_mujoco.xml"
    write_recorded(plant.scene.mjcf, mjcf)
    files, lines = [mjcf], list(plant.consistency.lines())
    if plant.scene.locked:
        lines.append(f"  the URDF's joints not in the model, fixed at zero: {', '.join(plant.scene.locked)}")
    if renderer is not None and len(result.t) > 1:
        n = result.n if not result.output_names else len(plant.scene.dof)
        gif, used = write_animation(plant.scene.model, plant.scene.dof, result.t, result.x[:, :n],
                                    _joint_reference(result, n), directory / f"{name}_animation.gif", renderer)
        files.insert(0, gif)
        lines.append(f"  animation drawn by {used}: {gif}")
    return files, lines


def _joint_reference(result, n: int) -> np.ndarray:
    """q_d at the samples: the joint reference (the feedforward's q_d for declared outputs, else the
    actual q, since y_d alone gives no joint configuration)."""
    if not result.output_names:
        return result.q_d
    recorded = result.feedforward.get("q_d")
    if recorded is not None and len(recorded):
        return np.vstack([recorded, recorded[-1:]])[:len(result.t)]
    return result.x[:, :n]


def report(plant: MujocoPlantBuilder) -> dict:
    """The --json fields of the MuJoCo plant."""
    c = plant.consistency
    return {"plant": "mujoco", "plant_source": plant.scene.source, "plant_substeps": plant.plant.substeps,
            "consistency": {"samples": c.samples, "mass_matrix_error": c.mass_matrix_error, "bias_error": c.bias_error,
                            "agrees": c.agrees, "links": [name for name, _ in c.links]}}
