"""The closed loop in C (`tools.closed_loop`, `simulate --plant c`) against the CVODES plant.

Every shipped model's nominal experiment (its own, else simulate's default), shortened to DURATION:
the C loop (the same generated law, observer and compensator, called from C; the plant by RK4 at the
default substeps) and `simulate.run` (CVODES at 1e-11) must give the same q and θ
within 1e-6 rad. Measured at 0.2 s, default substeps (ω_max h ≤ 0.125), max |Δq| and |Δθ|:
planar2_elastic_complete 1.6e-7 (CVODES' own error: CVODES at 1e-13 is 1.6e-7 from it too), panda_vsa
3.4e-8, planar3_mixed 1.2e-8, the Panda's elastic models 4e-9 … 9e-9, every other model ≤ 5e-9 (the
rigid ones ~1e-20); panda_elastic over its whole 2 s: 8.3e-7 (`bench/closed_loop.py`).

The harness is compiled at -O0 here (5x faster to compile than -O2; the numbers are the same: no
fast-math, no FMA contraction under -std=c99).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.spec import experiment as experiments
from vsagen.spec.limits import Limit
from vsagen.tools.closed_loop.compiled import ClosedLoop, compile_source
from vsagen.tools.closed_loop.harness import as_plant, harness_source, layout
from vsagen.tools.simulate.c_loop import c_loop, law_rows, run_c
from vsagen.tools.simulate.command import law_model
from vsagen.tools.simulate.loop import prepare, run
from vsagen.tools.simulate.plant import mismatched_plant
from vsagen.verify.ccompile import Library, compile_shared

MODELS = {p.stem: p for p in sorted((ROOT / "models").glob("*.yaml"))}
DURATION = 0.2
TOLERANCE = 1e-6  # rad, DESIGN 9.4

_COMPILED: dict = {}


def nominal(name: str):
    """The model's law for its nominal experiment (shortened), the experiment and the rendering."""
    model = built(MODELS[name])
    spec = model.spec
    base = spec.experiment or experiments.default(spec.family, spec.n, dict(spec.ranges),
                                                  spec.joints("vsa") if spec.transmissions else None)
    experiment = base.with_options(duration=min(DURATION, base.duration))
    if experiment.compensate_load and not spec.compensate_load:  # as simulate derives it for the run
        model = build_model(dataclasses.replace(spec, compensate_load=True))
    return law_model(model, experiment.rate, False, False), experiment


def compiled(name: str, model, tmp_path_factory):
    """The model's rendering and its library at -O0 with the functions the loop calls (once per session)."""
    if name not in _COMPILED:
        rendered = render(model)
        files = rendered.as_dict()
        work = tmp_path_factory.mktemp(f"closed-loop-{name}")
        upper = model.spec.name.upper()
        called = ("CONTROLLER", "COMPUTED_TORQUE", "FEEDFORWARD", "OBSERVER_INIT", "OBSERVER_STEP", "COMPENSATOR_STEP",
                  "PARAMETER_ESTIMATOR_INIT", "PARAMETER_ESTIMATOR_STEP")
        select = "".join(f"#define {upper}_{item}\n" for item in ("SELECT",) + tuple(f"WITH_{c}" for c in called))
        (work / f"{model.spec.name}.h").write_text(files[f"{model.spec.name}.h"], encoding="utf-8")
        (work / f"{model.spec.name}.c").write_text(select + files[f"{model.spec.name}.c"], encoding="utf-8")
        so = compile_shared(work / f"{model.spec.name}.c", rendered.precision, work / "lib.so", "-O0")
        _COMPILED[name] = rendered, Library(so, json.loads(files["manifest.json"]))
    return _COMPILED[name]


def positions(model, x: np.ndarray) -> np.ndarray:
    """q and the motor positions (θ; an antagonistic joint's p, s) of the plant states."""
    blocks = {b.name: b for b in dict(model.layout)["x"]}
    return np.concatenate([x[:, b.offset:b.offset + b.size] for name, b in blocks.items()
                           if name in ("q", "theta", "p", "s")], axis=1)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_c_loop_agrees_with_cvodes_on_the_nominal_experiment(name, tmp_path_factory):
    model, experiment = nominal(name)
    rendered, library = compiled(name, model, tmp_path_factory)
    reference = run(model, experiment, library)
    result = run_c(model, experiment, library, rendered, optimize="-O0")
    assert reference.diverged is None and result.diverged is None, (reference.diverged, result.diverged)
    assert result.x.shape == reference.x.shape
    difference = np.max(np.abs(positions(model, result.x) - positions(model, reference.x)))
    assert difference < TOLERANCE, f"{name}: max |Δq|, |Δθ| = {difference:.3e} rad ({result.plant})"
    assert result.plant.startswith("C loop, RK4, ")
    assert np.allclose(result.plant_input, reference.plant_input, rtol=1e-4, atol=1e-4)
    for key, values in reference.feedforward.items():  # recorded by the same calls
        assert np.allclose(result.feedforward[key], values, rtol=1e-6, atol=1e-6), key


def test_the_plant_parameter_vector_and_a_scaled_plant_change_the_plant(tmp_path_factory):
    """planar2_elastic (runtime parameter m2, 1.5 kg): the C loop given p_plant m2 = 1.7, and given the
    +10 % mass-scaled plant of `mismatched_plant`, follows CVODES on the same plant to 1e-6 rad, and
    differs from the nominal run by > 1e-4 rad (the controller keeps the model's values)."""
    model, experiment = nominal("planar2_elastic")
    rendered, library = compiled("planar2_elastic", model, tmp_path_factory)
    base = run_c(model, experiment, library, rendered, optimize="-O0").q
    heavier = experiment.with_options(plant_parameters=(("m2", 1.7),))
    scaled = dataclasses.replace(experiment, mass_scale=1.1)
    for changed, plant_model in ((heavier, None), (scaled, mismatched_plant(model, scaled))):
        c_run = run_c(model, changed, library, rendered, plant_model=plant_model, optimize="-O0")
        reference = run(model, changed, library, plant_model=plant_model)
        assert np.max(np.abs(c_run.q - reference.q)) < TOLERANCE
        assert np.max(np.abs(c_run.q - base)) > 1e-4


def test_any_plant_function_and_its_parameter_vector_drive_the_loop(tmp_path_factory):
    """The API `robustness` calls: the loop rendered for a plant given as dynamics(x, u, p) (`as_plant`:
    the model's own `dynamics`, no load) runs as `run_c` does (to 1e-12 rad: the same plant, printed from
    another graph), and its p_plant argument (m2 1.5 -> 1.7 kg) moves q by > 1e-4 rad."""
    name = "planar2_elastic"
    model, experiment = nominal(name)
    rendered, library = compiled(name, model, tmp_path_factory)
    setup = prepare(model, experiment, library)
    plant = as_plant(model.function("dynamics"), model.spec.n)
    lay = layout(name, rendered.precision, library.functions, "controller", False, False, plant, model.spec.n, 0)
    files = rendered.as_dict()
    source = harness_source(lay, library.functions, files[f"{name}.c"], files[f"{name}.h"], plant)
    loop = ClosedLoop(compile_source(source, rendered.precision, "-O0"), lay)
    rows = law_rows(setup.controller, lay, setup.steps)
    runs = [loop.run(setup.x0, setup.controller.p, [m2], rows, setup.tau_ext, 1e-3, 2) for m2 in (1.5, 1.7)]
    reference = run_c(model, experiment, library, rendered, substeps=2, optimize="-O0")
    assert runs[0].status == (0, 0, 0) and runs[0].done == setup.steps
    assert np.max(np.abs(runs[0].x - reference.x)) < 1e-12
    assert np.max(np.abs(runs[1].x[:, :2] - runs[0].x[:, :2])) > 1e-4


def test_a_diverging_loop_stops_with_the_status_and_the_sample(tmp_path_factory):
    """The loop run directly with a plant input clipped to a constant 1e7 N m: the state leaves 1e8 and the
    loop stops there, status 4 and the sample, its logs cut at it; the law's own status stops it too."""
    model, experiment = nominal("planar2_elastic")
    rendered, library = compiled("planar2_elastic", model, tmp_path_factory)
    setup = prepare(model, experiment, library)
    loop, _ = c_loop(model, library, rendered, setup, "-O0")
    rows = law_rows(setup.controller, loop.layout, setup.steps)
    args = (setup.x0, setup.controller.p, setup.p_plant, rows, setup.tau_ext, 1e-3, 1)
    push = np.full(loop.layout.nu, 1e7)
    out = loop.run(*args, u_min=push, u_max=push)
    assert out.status[0] == 4 and 0 < out.status[1] == out.done < setup.steps, out.status
    assert out.x.shape == (out.done + 1, loop.layout.nx) and np.all(np.abs(out.x) <= 1e8)
    assert out.failure == f"the plant state diverged at sample {out.done}"
    assert np.all(out.clipped == loop.layout.nu)
    bad = setup.x0.copy()
    bad[0] = np.nan  # a non-finite measurement: the law returns a status ≠ 0 at sample 0
    out = loop.run(bad, *args[1:])
    assert out.status[:2] == (1, 0) and out.status[2] != 0 and out.done == 0
    assert out.failure.startswith("the law returned status")


def test_the_plant_input_is_clipped_at_the_limits(tmp_path_factory):
    """planar2_elastic with limits τ ≤ (12, 3) N m (its nominal run peaks at 17.9 and 4.3 N m): the plant
    receives the clipped torque, the law's own output is logged unclipped, the summary counts the samples."""
    model, experiment = nominal("planar2_elastic")
    rendered, library = compiled("planar2_elastic", model, tmp_path_factory)
    limited = dataclasses.replace(model, spec=dataclasses.replace(model.spec, limits=(Limit("tau", (12.0, 3.0),
                                                                                             (0, 1)),)))
    result = run_c(limited, experiment.with_options(duration=1.0), library, rendered, optimize="-O0")
    assert np.all(np.abs(result.plant_input) <= np.array([12.0, 3.0]))
    assert np.isclose(np.max(np.abs(result.plant_input[:, 0])), 12.0) and np.max(np.abs(result.u[:, 0])) > 12.0
    clipped = int(result.plant.split("input clipped in ")[1].split()[0])
    assert clipped == np.count_nonzero(np.any(np.abs(result.u) > [12.0, 3.0], axis=1))


def test_the_compiler_level_does_not_change_the_numbers(tmp_path_factory):
    model, experiment = nominal("planar2_vsa")  # with the compensator's states
    rendered, library = compiled("planar2_vsa", model, tmp_path_factory)
    runs = [run_c(model, experiment, library, rendered, optimize=level) for level in ("-O0", "-O2")]
    assert np.array_equal(runs[0].x, runs[1].x) and np.array_equal(runs[0].u, runs[1].u)


def test_noise_is_seeded_in_c(tmp_path_factory):
    model, experiment = nominal("planar2_elastic")
    rendered, library = compiled("planar2_elastic", model, tmp_path_factory)
    noisy = experiment.with_options(noise=(("q", (1e-4, 1e-4)),), seed=3)
    runs = [run_c(model, e, library, rendered, optimize="-O0").q for e in (noisy, noisy, noisy.with_options(seed=4))]
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])
    clean = run_c(model, experiment, library, rendered, optimize="-O0").q
    assert 1e-7 < np.max(np.abs(runs[0] - clean)) < 1e-2


def test_cli_plant_c_json(tmp_path, capsys):
    assert main(["simulate", str(MODELS["planar2_elastic"]), "--plant", "c", "--duration", "0.3", "--json",
                 "--no-plots", "--quiet", "-o", str(tmp_path / "out")]) in (0, 1)
    report = json.loads(capsys.readouterr().out)
    assert report["plant"] == "c" and report["plant_integrator"].startswith("C loop, RK4, ")
    assert "C loop, RK4" in (tmp_path / "out" / "planar2_elastic_summary.txt").read_text()


@pytest.mark.parametrize("name, args, message", [
    ("planar2_elastic", ["--plant-substeps", "0"], "must be in [1, 100000]"),
    ("planar2_rigid", ["--adaptive"], "--adaptive is not covered by the C loop"),
    ("planar2_elastic", ["--rate", "500,1000"], "a rate sweep is not covered"),
    ("planar2_elastic", ["--urdf", "x.urdf"], "option --urdf needs --plant mujoco"),
])
def test_plant_c_refusals_exit_2(tmp_path, capsys, name, args, message):
    assert main(["simulate", str(MODELS[name]), "--plant", "c", "-o", str(tmp_path / "out"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
