"""`vsagen robustness MODEL`: the model's law on the plants of its uncertainty (DESIGN 9.5).

    vsagen robustness models/panda_elastic.yaml --samples 200 --uncertainty mass=0.2,stiffness=0.1 --json

Exit 0 when every plant stayed stable, 1 when one did not (the figures are reported either way), 2
on bad input.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

from ...emit.codegen import render
from ...emit.writer import claim, write_recorded
from ...errors import UserError
from ...families import build_model
from ...laws import build_model as build_law_model
from ...progress import bar
from ...spec import experiment as experiments
from ...spec.perturbation import corner_count, uncertain_plant_spec, uncertainty_samples
from ...spec.schema import load_spec
from ...spec.uncertainty import merge_uncertainty, parse_uncertainty_option
from ..closed_loop.steps import MAX_SUBSTEPS, within_budget
from ..margins import loop_margins, refusal
from ..sampled_map import model_laws
from ..simulate.command import law_model
from .arguments import MAX_SAMPLES
from .engine import client, execute
from .job import prepare_job, runs_of
from .report import law_figures, margin_text, table, worst, write_box_plot, write_runs_csv, write_worst_plot
from .runs import execute as execute_run
from .runs import loop_of, tracked

MAX_SAMPLE_STEPS = 2e8  # plants x samples of the experiment: hours of the Panda's loop on two cores
# worker processes of a local cluster per core (each one a Python process of ~150 MB); a --scheduler's
# cluster is other machines: MAX_CLUSTER_WORKERS, the number to wait for
LOCAL_WORKERS_PER_CORE, MAX_CLUSTER_WORKERS = 4, 1024
OUTPUTS = ("_robustness.json", "_robustness.txt", "_robustness_runs.csv", "_robustness_errors.png",
           "_robustness_worst.png")


def max_workers(scheduler: str | None) -> tuple[int, str]:
    """The most --workers allowed and why: LOCAL_WORKERS_PER_CORE per core of this machine for a local
    cluster, MAX_CLUSTER_WORKERS for a --scheduler's."""
    if scheduler is not None:
        return MAX_CLUSTER_WORKERS, ""
    cores = os.cpu_count() or 1
    return LOCAL_WORKERS_PER_CORE * cores, f" ({LOCAL_WORKERS_PER_CORE} x the {cores} cores here, for a local cluster)"


def _counts(args, steps: int) -> None:
    workers, why = max_workers(args.scheduler)
    for option, value, low, high, note in (
            ("--samples", args.samples, 1, MAX_SAMPLES, ""), ("--batch", args.batch, 1, 10_000, ""),
            ("--workers", args.workers, 1, workers, why), ("--substeps", args.substeps, 1, MAX_SUBSTEPS, "")):
        if value is not None and not low <= value <= high:
            raise UserError(f"option {option}: must be in [{low}, {high}]{note}, found {value}")
    if args.samples * steps > MAX_SAMPLE_STEPS:
        raise UserError(f"option --samples: {args.samples} plants of {steps} samples each exceed the budget of "
                        f"{MAX_SAMPLE_STEPS:g} samples in all", hint="Fewer plants, or a shorter experiment.")


def _laws(args, model) -> list[tuple[str, str]]:
    """(name, generated function) of the laws studied, in the model's order (`controller`: feedback_linearization)."""
    laws = model_laws(model)
    chosen = set(args.law or ["all"])
    unknown = chosen - {"all"} - {name for name, _ in laws}
    if unknown:
        raise UserError(f"option --law: {model.spec.name} has no law {sorted(unknown)[0]!r}; it has "
                        f"{', '.join(name for name, _ in laws)} (or all)")
    return [(name, function) for name, function in laws if "all" in chosen or name in chosen]


def _study(args):
    """The model file's spec, its experiment and the plant spec of the uncertainty (no derivation yet)."""
    spec = load_spec(Path(args.model))
    uncertainty = merge_uncertainty(spec, parse_uncertainty_option(args.uncertainty)) if args.uncertainty else \
        spec.uncertainty
    if not uncertainty:
        raise UserError(f"{spec.name}: no uncertainty to study", hint="Declare an 'uncertainty' section in the model, "
                        "or give --uncertainty mass=0.2,stiffness=0.1 (relative half-widths).")
    if spec.outputs and spec.experiment is None:
        raise UserError(f"{spec.name} declares its outputs: robustness needs the model's experiment (a reference for "
                        "each output)")
    experiment = spec.experiment or experiments.default(spec.family, spec.n, dict(spec.ranges),
                                                        spec.joints("vsa") if spec.transmissions else None)
    _counts(args, int(round(experiment.duration * experiment.rate)))
    return spec, experiment, uncertain_plant_spec(spec, uncertainty)


def _law_model(args, spec, experiment):
    """The model whose law runs, at the experiment's rate, and the names of the laws studied."""
    model = build_law_model(spec)
    if not (model.has("controller") or model.has("computed_torque")):
        raise UserError(f"{spec.name}: no controller to study")
    return law_model(model, experiment.rate, False, False), _laws(args, model)


def _margins(model, experiment, uncertainty, laws) -> tuple[dict, str | None]:
    """The margins of the laws for the uncertain quantities (`tools.margins`), or why there are none."""
    names = tuple(key for key, width in uncertainty.as_dict().items() if key != "params" and width) + tuple(
        f"params.{name}" for name, (lo, hi) in uncertainty.params if lo < hi)  # (a zero width: not uncertain)
    why = refusal(model, experiment)
    if why is None:
        try:
            return {k: v for _, law in laws for k, v in loop_margins(model, experiment, names, law).as_dict().items()}, None
        except UserError as exc:
            why = exc.message
    return {}, why


def robustness_command(args) -> int:
    spec, experiment, plant = _study(args)
    output = Path(args.output) if args.output else Path("robustness") / spec.name
    claim(output, [spec.name + suffix for suffix in OUTPUTS], args.force)
    with client(args.scheduler, args.workers) as (dask_client, engine):  # (its workers start meanwhile)
        model, laws = _law_model(args, spec, experiment)
        plant_model, rendered = build_model(plant.spec), render(model, spec.precision)
        samples = uncertainty_samples(plant, args.samples, args.seed)
        outcomes, jobs, wall = {}, {}, 0.0
        for name, function in laws:
            job, setup = prepare_job(model, dataclasses.replace(experiment, law=function), rendered, plant_model,
                                     args.substeps)
            within_budget(len(job.tau_ext), job.substeps, args.samples * len(laws))
            runs = runs_of(model, experiment, setup, samples)
            loop_of(job)  # compiled here once: a local cluster's workers find it in the cache
            with bar(len(runs), f"robustness of {spec.name}, {name}", "run") as shown:
                outcomes[name], engine = execute(dask_client, engine, job, runs, args.batch, shown.advance_to)
            jobs[name], wall = job, wall + engine.wall_s
        engine = dataclasses.replace(engine, wall_s=wall, runs_per_s=len(runs) * len(laws) / wall if wall else 0.0)
    figures = {name: law_figures(outcomes[name], runs, plant.names) for name, _ in laws}
    margins, why = _margins(model, experiment, plant.uncertainty, laws) if not args.no_margins else ({}, "--no-margins")
    summary = {"model": spec.name, "samples": len(runs), "seed": args.seed,
               "uncertainty": plant.uncertainty.as_dict(), "corners": sum(sample.corner for sample in samples),
               "box_corners": corner_count(plant),
               "engine": engine.as_dict(), "substeps": job.substeps, "laws": figures, "margins": margins}
    if why:
        summary["margins_not_computed"] = why
    text = "\n".join([table(spec.name, figures, len(runs), summary["engine"])] + margin_text(margins, why))
    files = _write(output, spec.name, summary, text, outcomes, jobs, runs, setup.t, args.no_plots)
    write_runs_csv(output / f"{spec.name}_robustness_runs.csv", outcomes, samples, plant.names)
    summary["files"] = [str(f) for f in files] + [str(output / f"{spec.name}_robustness_runs.csv")]
    print(text + "\n  wrote " + ", ".join(summary["files"]), file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(summary))
    return 0 if all(f["stable_fraction"] == 1.0 for f in figures.values()) else 1


def _write(output: Path, name: str, summary: dict, text: str, outcomes: dict, jobs: dict, runs, t: np.ndarray,
           no_plots: bool) -> list[Path]:
    """The plots (unless `no_plots`: the box plot of every law, the first law's worst run run again here for
    its trajectories), the table and the JSON."""
    files = []
    if not no_plots:
        files.append(write_box_plot(output / f"{name}_robustness_errors.png", name, outcomes))
        law, outcomes_of_law = next(iter(outcomes.items()))
        job = jobs[law]
        bad = worst(outcomes_of_law)
        out = execute_run(job, runs[bad.index])
        label = f"{law}, sample {bad.index}" + (f", {bad.failure}" if bad.failure else "")
        files.append(write_worst_plot(output / f"{name}_robustness_worst.png", name, t, tracked(job, out), job.y_d,
                                      out.plant_u, label))
    files += [output / f"{name}_robustness.txt", output / f"{name}_robustness.json"]
    write_recorded(text + "\n", files[-2])
    write_recorded(json.dumps(summary | {"files": [str(f) for f in files]}, indent=2) + "\n", files[-1])
    return files
