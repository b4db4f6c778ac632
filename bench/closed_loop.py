"""The closed loop in C against the CVODES plant: wall time per run (median of several, one process),
the controller's and the plant's time per call, the substeps chosen. Not a test (timings are not
asserted): `python bench/closed_loop.py [MODEL] [RUNS]`, default models/panda_elastic.yaml, 5 runs."""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from vsagen.emit.codegen import render
from vsagen.families import build_model
from vsagen.spec.schema import load_spec
from vsagen.tools.simulate.c_loop import c_loop, law_rows, run_c
from vsagen.tools.simulate.controller import compile_library
from vsagen.tools.simulate.loop import prepare, run


def main(path: str = "models/panda_elastic.yaml", runs: int = 5) -> None:
    model = build_model(load_spec(Path(path)))
    experiment = model.spec.experiment
    rendered = render(model)
    with tempfile.TemporaryDirectory() as work:
        library = compile_library(rendered, Path(work))
        started = time.perf_counter()
        setup = prepare(model, experiment, library)
        loop, _ = c_loop(model, library, rendered, setup)  # compiled (or found in the cache) once
        print(f"C loop built in {time.perf_counter() - started:.1f} s")
        c_runs = [run_c(model, experiment, library, rendered) for _ in range(runs)]
        cvodes, walls = [], []
        for _ in range(runs):
            started = time.perf_counter()
            cvodes.append(run(model, experiment, library))
            walls.append(time.perf_counter() - started)
        # the loop alone, without the Python setup and records around it
        rows = law_rows(setup.controller, loop.layout, setup.steps)
        substeps = int(c_runs[0].plant.split(", ")[2].split()[0])
        bare = []
        for _ in range(runs):
            started = time.perf_counter()
            out = loop.run(setup.x0, setup.controller.p, setup.p_plant, rows, setup.tau_ext, 1.0 / experiment.rate,
                           substeps, gains=setup.controller.gains)
            bare.append((time.perf_counter() - started, out.controller_seconds, out.plant_seconds))
    steps = setup.steps
    wall, ctrl, plant = (statistics.median(b[k] for b in bare) for k in range(3))
    print(f"{model.spec.name}: {experiment.duration:g} s at {experiment.rate:g} Hz, {steps} samples, {c_runs[0].plant}")
    print(f"  C loop alone: {wall * 1e3:.1f} ms per run (median of {runs}); controller {ctrl / steps * 1e6:.2f} us per "
          f"sample, plant {plant / (steps * substeps * 4) * 1e6:.3f} us per dynamics call "
          f"({substeps} RK4 substeps, 4 calls each)")
    print(f"  run_c (setup, loop, records): {statistics.median(r.wall_time for r in c_runs) * 1e3:.1f} ms loop wall; "
          f"CVODES run: {statistics.median(walls):.2f} s per run (median of {runs})")
    difference = np.max(np.abs(c_runs[0].q - cvodes[0].q))
    print(f"  max |q_C - q_CVODES| = {difference:.2e} rad")


if __name__ == "__main__":
    main(*sys.argv[1:2], *(int(a) for a in sys.argv[2:3]))
