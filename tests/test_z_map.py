"""The manifest's `z_map` and `top_map` (DESIGN 8.1) let any tool check any model: driven by the
manifest and the compiled library alone, d/dt of every z entry along ẋ = f + G u is the entry one
order up, and d/dt of each top-order entry is its row of α + Q u."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import MODELS, ROOT, built
from oracles import committed_library
from vsagen.spec.sampling import Sampler
from vsagen.verify.consistency import FD_TOLERANCE, derivative
from vsagen.verify.results import relative_error

NAMES = [p.stem for p in MODELS]


def _manifest(name: str) -> dict:
    return json.loads((ROOT / "generated" / name / "manifest.json").read_text())


@pytest.mark.parametrize("name", NAMES)
def test_maps_describe_z_and_the_top_derivatives(name):
    manifest = _manifest(name)
    z_map, top_map = manifest["z_map"], manifest["top_map"]
    outputs = {b["name"]: b["size"] for b in manifest["layout"]["y"]}
    z_size = sum(b["size"] for b in manifest["layout"].get("z", manifest["layout"]["x"][:2]))
    assert len(z_map) == z_size
    degrees = {}
    for entry in top_map:
        assert entry["output"] in outputs and 0 <= entry["component"] < outputs[entry["output"]]
        degrees[entry["output"], entry["component"]] = entry["order"]
    assert set(degrees) == {(o, i) for o, size in outputs.items() for i in range(size)}
    seen = sorted((e["output"], e["component"], e["order"]) for e in z_map)
    assert seen == sorted((o, i, j) for (o, i), r in degrees.items() for j in range(r))
    if "alpha" in {f["name"] for f in manifest["functions"]}:
        alpha = next(f for f in manifest["functions"] if f["name"] == "alpha")
        assert alpha["outputs"][0]["rows"] == len(top_map)


@pytest.mark.parametrize("name", [n for n in NAMES if "psi" in {f["name"] for f in _manifest(n)["functions"]}])
def test_every_z_entry_by_the_maps(name):
    manifest = _manifest(name)
    library = committed_library(name)
    model = built(ROOT / "models" / f"{name}.yaml")
    spec = model.spec
    sampler = Sampler(spec, 17, model.extra_state)
    p = [sampler.parameters()] if spec.runtime_parameters else []
    z_index = {(e["output"], e["component"], e["order"]): k for k, e in enumerate(manifest["z_map"])}
    m = len(manifest["top_map"])
    for _ in range(5):
        x, u = sampler.state(), sampler.value("u", 0)
        dx = library.call("dynamics", x, u, *p)[0]
        rate = derivative(lambda t: library.call("psi", x + t * dx, *p)[0])
        z = library.call("psi", x, *p)[0]
        top = library.call("alpha", x, *p)[0] + library.call("decoupling", x, *p)[0].reshape(m, -1) @ u
        expected = np.array([z[z_index[(e["output"], e["component"], e["order"] + 1)]]
                             if (e["output"], e["component"], e["order"] + 1) in z_index else
                             top[manifest["top_map"].index({**e, "order": e["order"] + 1})]
                             for e in manifest["z_map"]])
        assert relative_error(rate, expected) <= FD_TOLERANCE * max(1.0, float(np.max(np.abs(top))))
