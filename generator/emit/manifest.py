"""The manifest: the machine-readable description of one build (DESIGN.md section 4), as data.

Every tool (CI checks, a user's own harness, `vsagen check`) works from it; keys are added, never
renamed.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from ..families.model import GUARD_STATUSES, BuiltModel, GeneratedFunction
from ..spec.expressions import value_at
from ..spec.laws import OWN_LAW
from ..spec.outputs import PARAMS
from ..version import __version__
from .rate_check import RATE_MISMATCH

MANIFEST_SCHEMA = "vsagen-manifest/1"


def _laws(model: BuiltModel) -> list[dict]:
    """The manifest's `laws` (DESIGN 9.2), in the order of control.laws (the first is `controller`): each
    declared one (`laws.law.Law.as_dict`) and the family's own (its function `model.own_law`; last when not
    declared, as it is generated all the same)."""
    spec = model.spec
    rigid = model.own_law == "computed_torque"  # (a rigid arm with declared outputs: feedback linearization)
    own = {"name": OWN_LAW["rigid" if rigid else "elastic"], "function": model.own_law, "kind": "tracking",
           "uses": ["inverse_dynamics"] if rigid else ["psi", "alpha", "decoupling"],
           "gains": {"coefficients": [list(c) for c in spec.gains.coefficients]}}
    entries = {law.name: law.as_dict() for law in model.laws} | {own["name"]: own}
    order = spec.law_names + (() if own["name"] in spec.law_names else (own["name"],))
    return [entries[name] for name in order]


def _rotors(spec) -> list[dict]:
    """Per joint the rotor data at the default runtime parameters (DESIGN 8.3), empty without rotors."""
    rotors = spec.drive.rotors
    if rotors is None:
        return []
    defaults = {s: v for s, v in spec.runtime_parameters}
    keys = ("mass", "spin_inertia", "transverse_inertia", "gear_ratio")
    return [{key: value_at(getattr(rotors, key)[i], defaults) for key in keys} for i in range(spec.n)]


def manifest(model: BuiltModel, precision: str, generated: tuple[GeneratedFunction, ...], functions: list[dict],
             checked: dict | None, accuracy: dict[str, dict], generated_by: str) -> dict:
    """The machine-readable description; `functions` are the `_function_data` the C of `generated` was
    printed from, `checked` the sampled law's `rate_check`, `accuracy` the float figures
    (`families.float_accuracy`), `generated_by` the banner."""
    spec = model.spec
    layout = {key: [{"name": b.name, "offset": b.offset, "size": b.size} for b in blocks]
              for key, blocks in model.layout}
    offset = 0
    layout[PARAMS] = []
    for symbol, _ in spec.runtime_parameters:
        layout[PARAMS].append({"name": symbol.name, "offset": offset, "size": 1})
        offset += 1
    return {
        "schema": MANIFEST_SCHEMA,
        "generated_by": generated_by,
        "model": spec.name, "family": spec.family, "precision": precision,
        "versions": {"vsagen": __version__, "casadi": ca.__version__},
        "source": spec.source, "source_sha256": spec.source_sha256,
        "n": spec.n, "joints": list(spec.joint_names),
        "layout": layout,
        "parameters": dict(spec.parameters),
        "runtime_parameters": {s.name: v for s, v in spec.runtime_parameters},
        "gains": dataclasses.asdict(spec.gains),
        "ranges": {name: [list(pair) for pair in pairs] for name, pairs in spec.ranges},
        "status_codes": {"ok": 0, "nonfinite_input": 1, "nonfinite_output": 2, "null_argument": 3, **GUARD_STATUSES,
                         RATE_MISMATCH[0]: RATE_MISMATCH[1]},
        "functions": [
            {"name": g.name, "symbol": f"{spec.name}_{g.name}", "flat_symbol": f"{spec.name}_{g.name}_flat",
             "equation": g.equation, "n_instructions": g.function.n_instructions(),
             "sz_w": data["sz_w"], "sz_work": data["sz_work"], "stack_bound": data["stack_bound"],
             **({"calls": data["composition"]["calls"]} if data["composition"] else {}),
             "inputs": [{"name": n, "rows": r, "cols": c} for n, r, c in g.inputs],
             "outputs": [{"name": n, "rows": r, "cols": c} for n, r, c in g.outputs]}
            for g, data in zip(generated, functions)
        ],
        "frames": list(model.frames),
        "z_map": list(model.z_map),
        "top_map": list(model.top_map),
        "extension": list(model.extension),
        "coupling": spec.drive.coupling,
        "design_model": spec.drive.design_model,
        **({"transmissions": list(spec.transmissions)} if spec.transmissions else {}),
        **({"modes": model.modes} if model.modes is not None else {}),
        **({"disturbance": model.disturbance} if model.disturbance is not None else {}),
        **({"control_rate_hz": spec.control_rate} if model.has("controller_continuous") else {}),
        # what `controller` is: feedback linearization "sampled" or "continuous", or the first declared law's name
        **({"controller": spec.controller_law or ("sampled" if model.has("controller_continuous") else "continuous")}
           if model.has("controller") else {}),
        **({"rate_check": checked["manifest"]} if checked else {}),
        "compensate_load": spec.compensate_load,  # controller and feedforward take tau_ext_hat
        **({"limits": {limit.name: {"bound": list(limit.bound), "joints": list(limit.joints),
                                    "feedforward_output": limit.feedforward_output} for limit in spec.limits}}
           if spec.limits else {}),
        "rotors": _rotors(spec),
        **({"uncertainty": spec.uncertainty.as_dict()} if spec.uncertainty else {}),  # DESIGN 9.1, only when declared
        **({"laws": _laws(model)} if model.laws else {}),  # DESIGN 9.2, only when control.laws is declared
        **({"parameter_estimator": {"params": list(spec.estimation.params), "rows": list(spec.estimation.rows),
                                    "forgetting_time": spec.estimation.forgetting_time}}
           if spec.estimation else {}),  # control.estimate: laws.estimation
        **({"sensors": {"measured": [{"name": name, "resolution": step, "noise": std}
                                     for name, step, std in spec.sensors.blocks],
                        "delay": spec.sensors.delay, "estimator": model.estimator}}
           if spec.sensors else {}),  # DESIGN 9.3: what is measured, and the estimator's design
        "float_accuracy": accuracy,
        "notes": list(model.notes),
        "linearization": list(model.linearization),
    }
