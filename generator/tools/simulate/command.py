"""The `vsagen simulate` command: load the model, compile its controller, run, write and judge."""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ...emit.codegen import render
from ...emit.writer import claim, write_recorded
from ...errors import Location, UserError, deferred_interruptions
from ...laws import build_model
from ...families.modes import rate_warning
from ...laws.sampled import CONTINUOUS, continuous_only, with_sampled_controller
from ...progress import bar
from ...spec import experiment as experiments
from ...spec.schema import load_spec, physical_runtime_values
from ..rest_states import model_experiment
from .arguments import from_arguments, rates
from .budget import PlannedRun, planned_run, within_work_budget
from .controller import committed_note, compile_library
from ..closed_loop.steps import MAX_SUBSTEPS
from .c_loop import run_c
from .loop import run
from .metrics import load_summary, summary, verdict
from ..sampled_map import model_laws
from .plots import OUTPUT_SUFFIXES, write_comparison, write_csv, write_law_comparison, write_load_comparison, write_plots


def temporary_workdir() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="vsagen-simulate-")


def _compare_model(path: str, model, experiment, continuous: bool):
    """Another model whose controller runs on `model`'s plant (same joints, plant states and inputs, and
    outputs), its law chosen as this run's (`law_model`); refused (UserError) before any run otherwise."""
    other = law_model(build_model(load_spec(Path(path))), experiment.rate, continuous, model.has(CONTINUOUS))
    plant = model.plant or model.function("dynamics")
    own = other.plant or other.function("dynamics")
    if other.spec.n != model.spec.n or (own.size1_in(0), own.size1_in(1)) != (plant.size1_in(0), plant.size1_in(1)):
        raise UserError(f"--compare {path}: {other.spec.name} is not a model of the same plant as {model.spec.name} "
                        f"(its plant has {own.size1_in(0)} states and {own.size1_in(1)} inputs, this one "
                        f"{plant.size1_in(0)} and {plant.size1_in(1)})")
    outputs = [tuple(name for name, _ in m.chains) for m in (other, model)]
    if outputs[0] != outputs[1]:
        raise UserError(f"--compare {path}: {other.spec.name}'s controller tracks the outputs {', '.join(outputs[0])}, "
                        f"the experiment of {model.spec.name} gives references for {', '.join(outputs[1])}",
                        hint="Compare models of the same outputs, or give both the references with --experiment.")
    return other


def _compare(other, model, experiment, work: Path, plant_builder=None):
    """The run of `other`'s controller (`_compare_model`) on `model`'s plant."""
    directory = work / "compare"
    directory.mkdir()
    return run(other, experiment, compile_library(render(other), directory), plant_model=model,
               plant_builder=plant_builder)


def _mujoco(args, model, experiment):
    """The MuJoCo plant builder of `--plant mujoco` (None for the internal plant); options that need it
    are refused without it."""
    if args.plant != "mujoco":
        for option, value in (("--urdf", args.urdf), ("--plant-substeps", args.plant_substeps)):
            if value is not None and not (args.plant == "c" and option == "--plant-substeps"):
                raise UserError(f"option {option} needs --plant mujoco" + (" or c" if option == "--plant-substeps" else ""))
        return None
    return _mujoco_command().builder(args, model, experiment.mass_scale)


def _mujoco_command():
    """`tools.mujoco_plant.command`, imported on first use (MuJoCo is an optional dependency)."""
    try:
        from ..mujoco_plant import command
    except ImportError as exc:
        raise UserError(f"--plant mujoco needs the mujoco package ({exc})",
                        hint="pip install 'vsagen[mujoco]' (make setup installs it)") from None
    return command


def mujoco_report(builder) -> dict:
    return _mujoco_command().report(builder)


def _setup(args):
    """The model, its law for this run and the experiment (the model's or the default, with the
    command line's changes); `derived` when the compensated laws are derived for the run only."""
    spec = load_spec(Path(args.model))
    model = build_model(spec)
    if not (model.has("controller") or model.has("computed_torque")):
        raise UserError(f"{spec.name}: no controller to simulate")
    ranges = dict(spec.ranges)
    if spec.outputs and spec.experiment is None and not args.experiment:
        raise UserError(f"{spec.name} declares its outputs: simulate needs an experiment with a reference for each "
                        f"of them ({', '.join(o.name for o in spec.outputs)})",
                        Location(spec.path or spec.source),
                        "Add an 'experiment' section (reference: <output>: initial, moves, sine; guess: q) or "
                        "give one with --experiment FILE.")
    base = model_experiment(model)
    runtime = spec.runtime_names
    experiment = from_arguments(args, base, spec, runtime, ranges, {b.name: b.size for b in dict(model.layout)["x"]})
    physical_runtime_values(Path(args.model), dict(experiment.plant_parameters),
                            "the plant's runtime parameters (--plant-param, the experiment's mismatch)")
    physical_runtime_values(Path(args.model), dict(experiment.controller_parameters),
                            "the controller's runtime parameters (--controller-param)")
    if args.adaptive and not model.has("adaptive_step"):
        raise UserError(f"option --adaptive: {spec.name} has no adaptive_step",
                        hint="A rigid model with runtime parameters gets it from control.adaptive: "
                             "{lambda, kd, gamma}.")
    if (experiment.observer_gains is not None or experiment.compensate_load) and not model.has("observer_step"):
        raise UserError(f"{spec.name} has no momentum observer (a complete design model: its link momentum holds the "
                        "rotor coupling); leave out the observer gains and the load compensation")
    derived = experiment.compensate_load and not spec.compensate_load
    if derived:  # the compensated laws for this run; the model's own C keeps its signatures
        model = build_model(dataclasses.replace(spec, compensate_load=True))
    return model, experiment, derived


def _notes(args, model, experiment, note: str | None) -> None:
    """What the run is not: a committed build, the model's experiment, the sampled law, a safe rate."""
    spec = model.spec
    if note:
        print(note, file=sys.stderr)
    if spec.experiment is None and not args.experiment:
        print(f"{spec.name}: the model declares no experiment; running the default (a 0.3 rad move and back"
              + (", a sinusoidal stiffness" if spec.family in experiments.STIFFNESS_KEY else "") + ")",
              file=sys.stderr if args.json else sys.stdout)
    if model.linearizing_law == "controller" and model.has("controller") and not model.has(CONTINUOUS) \
            and not args.continuous:
        print(f"{spec.name}: no control rate (control.rate, experiment rate): the continuous-time controller runs, "
              "as the generated C has only that one", file=sys.stderr)
    warning = rate_warning(model.modes, experiment.rate, "the control rate", model.has(CONTINUOUS))
    if warning:
        print(f"{spec.name}: {warning}", file=sys.stderr)


def _laws(args, model) -> list[tuple[str, str | None]]:
    """(name, generated function) of the laws `--law` names, in order; None: the model's own law, which the
    loop runs by default (controller or computed_torque). No --law: the own law alone."""
    laws = model_laws(model)
    if not args.law:
        return [(laws[0][0], None)]
    known = dict(laws)
    for k, name in enumerate(args.law):
        if name not in known:
            raise UserError(f"option --law: {model.spec.name} has no law {name!r}; it has "
                            f"{', '.join(known)}", hint="Declare it in control.laws.")
        if name in args.law[:k]:
            raise UserError(f"option --law: {name} is given twice")
    if args.adaptive or args.compare or len(rates(args)) > 1:
        raise UserError("option --law: not with --adaptive, --compare or a rate sweep (each runs one law of its own)")
    return [(name, None if name == laws[0][0] else known[name]) for name in args.law]


def _law_runs(args, model, experiment, library, rendered, mujoco, laws) -> list[tuple[str, object]]:
    """The runs of the laws after the first of `--law` (reported, not judged), on the same plant."""
    runs = []
    for name, function in laws[1:]:
        other = dataclasses.replace(experiment, law=function)
        runs.append((name, run_c(model, other, library, rendered, substeps=_c_substeps(args)) if args.plant == "c"
                     else run(model, other, library, plant_builder=mujoco)))
    return runs


def _reported_laws(result, law_runs, laws, output: Path, plots: bool) -> tuple[str, list[Path]]:
    """The summary lines of the other laws and the figure of all (one row per law)."""
    if not law_runs:
        return "", []
    lines = [f"\n  law {name} on this plant: " + (f"diverged: {r.diverged}" if r.diverged else
                                                f"max |q - q_d| after the transient {r.metrics()['position_max']:.3e}")
             + " (reported, not judged)" for name, r in law_runs]
    return "".join(lines), ([write_law_comparison([(laws[0][0], result)] + law_runs, output)] if plots else [])


def _planned_runs(args, model, experiment, laws, other) -> list[PlannedRun]:
    """Every run the command makes (`budget`): each rate of a sweep; else the judged run, the further
    --law runs, the --compare run (`other`'s law) and the uncompensated run of a load compensation."""
    if len(rates(args)) > 1:
        return [planned_run(f"{rate:g} Hz", model, model, experiment, rate) for rate in rates(args)]
    runs = [planned_run(f"law {name}", model, model, dataclasses.replace(experiment, law=function))
            for name, function in laws]
    if other is not None:
        runs.append(planned_run(f"--compare {other.spec.name}", other, model, experiment))
    if experiment.compensate_load and experiment.load is not None:
        runs.append(planned_run("uncompensated", model, model, experiment))
    return runs


def simulate_command(args) -> int:
    """`vsagen simulate`: exit 0 when the run stays finite and meets its bounds after the transient (the
    experiment's `expect`, else `metrics.DEFAULT_BOUNDS`); a compared or uncompensated run, and the laws
    after the first of several --law, are reported only."""
    model, experiment, derived = _setup(args)
    spec = model.spec
    model = law_model(model, experiment.rate, args.continuous, args.rate is not None)
    laws = _laws(args, model)
    experiment = dataclasses.replace(experiment, law=laws[0][1])
    if args.plant == "c":
        _c_substeps(args)
        for option, given in (("--compare", args.compare), ("a rate sweep", len(rates(args)) > 1),
                              ("--adaptive", args.adaptive)):
            if given:
                raise UserError(f"--plant c: {option} is not covered by the C loop yet",
                                hint="Run it on the CVODES plant (leave out --plant c).")
    other = _compare_model(args.compare, model, experiment, args.continuous) \
        if args.compare and len(rates(args)) <= 1 else None
    if args.plant != "c":  # (the C loop holds its RK4 steps to `closed_loop.steps.within_budget`)
        within_work_budget(spec.name, _planned_runs(args, model, experiment, laws, other))
    if len(rates(args)) > 1:
        return sweep(args, model, experiment, rates(args))
    precision = args.precision or spec.precision
    output = Path(args.output) if args.output else Path("simulation") / spec.name
    generated = Path(args.generated) if args.generated else Path("generated") / spec.name
    claim(output, [spec.name + suffix for suffix in OUTPUT_SUFFIXES], args.force)
    rendered = render(model, precision)
    _notes(args, model, experiment,
           f"note: {spec.name} does not declare control.compensate_load: the compensated controller is derived for "
           "this run" if derived else committed_note(rendered, generated, spec.path))
    steps = int(round(experiment.duration * experiment.rate))
    with temporary_workdir() as work, bar(steps, f"simulating {spec.name}", "sample", not args.quiet) as shown:
        started = time.perf_counter()
        library = compile_library(rendered, Path(work))
        compile_time = time.perf_counter() - started
        mujoco = _mujoco(args, model, experiment)
        if args.plant == "c":
            result = run_c(model, experiment, library, rendered, substeps=_c_substeps(args))
            shown.advance_to(steps)
        else:
            result = run(model, experiment, library, progress=_advance(shown, steps), progress_every=0.01,
                         plant_builder=mujoco)
        other = _compare(other, model, experiment, Path(work), mujoco) if other is not None else None
        law_runs = _law_runs(args, model, experiment, library, rendered, mujoco, laws)
        unloaded = experiment.with_options(compensate_load=False)
        plain = (run_c(model, unloaded, library, rendered, substeps=_c_substeps(args)) if args.plant == "c" else
                 run(model, unloaded, library, plant_builder=mujoco)) \
            if experiment.compensate_load and experiment.load is not None else None
    with deferred_interruptions():  # the outputs as one set: a signal now is raised after them
        files = [write_csv(result, output / f"{spec.name}.csv")]
        if not args.no_plots:
            files = write_plots(result, output) + files
        text = summary(result)
        if mujoco is not None:
            written, lines = _mujoco_command().outputs(mujoco, result, output, None if args.no_plots else args.renderer)
            head, _, rest = text.partition("\n")  # the report right under the line naming the plant
            files, text = written + files, "\n".join([head] + ["  " + line.lstrip() for line in lines] + [rest])
        if other is not None:
            ratio = other.metrics()["position_max"] / result.metrics()["position_max"]
            text += (f"\n  the controller of {other.model} on this plant: max |q - q_d| after the transient "
                     f"{other.metrics()['position_max']:.3e} (ratio {ratio:.3g})"
                     + (f"; diverged: {other.diverged}" if other.diverged else "") + " (reported, not judged)")
            if not args.no_plots:
                files.insert(0, write_comparison(result, other, output))
        law_text, law_files = _reported_laws(result, law_runs, laws, output, not args.no_plots)
        text, files = text + law_text, law_files + files
        if plain is not None:
            text += "\n" + load_summary(result, plain)
            if not args.no_plots:
                files.insert(0, write_load_comparison(result, plain, output))
        failures = result.failures()
        text = "\n".join([text, verdict(result)] + [f"  FAILED: {failure}" for failure in failures])
        write_recorded(text + "\n", output / f"{spec.name}_summary.txt")
    out = sys.stderr if args.json else sys.stdout
    print(text + f"\n  compiled the {precision} controller in {compile_time:.1f} s; wrote "
          + ", ".join(str(f) for f in files), file=out)
    if args.json:
        print(json.dumps(_figures(args, result, files, failures, spec.limits, mujoco,
                                  [("uncompensated", plain), ("compare", other)] + [(f"law {n}", r) for n, r in law_runs])))
    return 1 if failures else 0


def _figures(args, result, files: list[Path], failures: list[str], limits, mujoco, reported) -> dict:
    """`--json`'s object: the run's report, the plant's, and the figures of the runs `reported` (not judged)."""
    figures = report(result, files, failures, limits)
    if mujoco is not None:
        figures |= mujoco_report(mujoco)
    if args.plant == "c":
        figures |= {"plant": "c", "plant_integrator": result.plant}
    for key, run_ in reported:
        if run_ is not None:
            figures[key] = {name: value for name, value in report(run_, [], run_.failures(), limits).items()
                            if name.endswith(("_max", "_rms", "_final", "_peak")) or name in ("diverged", "passed")}
    return figures


def _c_substeps(args) -> int | None:
    """--plant-substeps for the C loop, held to [1, MAX_SUBSTEPS] (None: chosen from the fastest mode)."""
    value = args.plant_substeps
    if value is not None and not 1 <= value <= MAX_SUBSTEPS:
        raise UserError(f"option --plant-substeps: must be in [1, {MAX_SUBSTEPS}], found {value}")
    return value


def _advance(shown, steps: int):
    """The loop's progress callback (the fraction of the run done) moving `shown` over `steps` samples;
    None where the bar is not drawn (the loop then reports nothing)."""
    return (lambda fraction: shown.advance_to(int(round(fraction * steps)))) if shown.shown else None


def law_model(model, rate: float, continuous: bool, explicit: bool):
    """The model whose `controller` runs: the continuous law for --continuous; else the sampled law,
    derived again for the run's rate when that differs from the model's control rate (the firmware
    would be built for it), and for any --rate given even where the model declares no rate."""
    if continuous or not model.has(model.linearizing_law):
        return continuous_only(model)
    if model.has(CONTINUOUS) and rate == model.spec.control_rate:
        return model
    if model.has(CONTINUOUS) or explicit:
        return with_sampled_controller(continuous_only(model), rate)
    return model


def sweep(args, model, experiment, values: tuple[float, ...]) -> int:
    """One run per control rate (the same experiment otherwise): a table of the errors after the
    transient, with the recommended minimum rate of the modal analysis; exit 1 when any run fails."""
    spec = model.spec
    rows, reports = [], []
    mujoco = _mujoco(args, model, experiment)
    with temporary_workdir() as work, bar(len(values), f"rate sweep of {spec.name}", "run", not args.quiet) as shown:
        library = compile_library(render(model, args.precision or spec.precision), Path(work))
        for rate in values:
            shown.note(f"{rate:g} Hz")
            law = law_model(model, rate, args.continuous, True)
            here = library
            if law is not model:  # the sampled law rebuilt for this rate
                (Path(work) / f"r{rate:g}").mkdir()
                here = compile_library(render(law, args.precision or spec.precision), Path(work) / f"r{rate:g}")
            result = run(law, experiment.with_options(rate=rate), here, plant_builder=mujoco)
            failures = result.failures()
            metrics = result.metrics()
            rows.append(f"  {rate:>10g}  {metrics['position_max']:>12.3e}"
                        + (f"  {metrics['stiffness_max']:>12.3e}" if "stiffness_max" in metrics else "")
                        + f"  {'diverged' if result.diverged else 'FAILED' if failures else 'ok'}")
            reports.append(report(result, [], failures, spec.limits) | (mujoco_report(mujoco) if mujoco else {}))
            shown.advance()
    stiffness = reports and "stiffness_error_max" in reports[0]
    head = f"  {'rate (Hz)':>10}  {'max |q - q_d|':>12}" + (f"  {'max stiff.':>12}" if stiffness else "") + "  result"
    text = "\n".join([f"{spec.name}: rate sweep, {experiment.duration:g} s, errors after {experiment.transient:g} s",
                      head] + rows)
    if model.modes is not None:
        text += f"\n  recommended control rate >= {model.modes['recommended_rate_hz']:g} Hz (vsagen info)"
    passed = all(r["passed"] for r in reports)
    text += "\n" + verdict(result, passed, "every rate" if passed else "a rate failed")
    print(text, file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps({"model": spec.name, "runs": reports, "passed": passed, "bounds": reports[0]["bounds"]}))
    return 0 if passed else 1


def report(result, files: list[Path], failures: list[str], limits=()) -> dict:
    """DESIGN 8.5 and 9.3: the run's figures after the transient, per joint (or per declared output
    component), the verdict and its bounds, the peak error over the whole run, max |u| / limit per input."""
    mask = result.after_transient()[:len(result.q)]
    err = np.abs(result.q - result.q_d)[mask]
    out = {"model": result.model, "plant": "internal", "rate": result.experiment.rate, "controller": result.law,
           "duration": result.experiment.duration, "transient": result.experiment.transient,
           "diverged": bool(result.diverged),
           "position_error_max": err.max(axis=0).tolist() if err.size else [],
           "position_error_rms": np.sqrt((err ** 2).mean(axis=0)).tolist() if err.size else [],
           "files": [str(f) for f in files], "failures": failures, "passed": not failures, "bounds": result.bounds(),
           "position_error_peak": result.peaks().tolist(), "peak_input_ratio": result.input_ratios(limits)}
    if result.output_names:
        out["task_error_max"] = out["position_error_max"]
        out["outputs"] = list(result.output_names)
    out["position_error_final"] = np.abs(result.q[-1] - result.q_d[-1]).tolist() if len(result.q) else []
    if result.estimation_error is not None:  # DESIGN 9.3: the estimator's error per state block
        out["estimation_error"] = result.estimation_error
    if result.tau_ext_hat is not None:  # the momentum observer ran: |tau_ext_hat - tau_ext| at the end, per joint
        out["load_estimate_error_final"] = np.abs(result.tau_ext_hat[-1] - result.tau_ext[-1]).tolist()
        out["load_compensated"] = bool(result.experiment.compensate_load)
    if result.stiffness_error is not None:
        serr = result.stiffness_error[result.after_transient()[:len(result.stiffness_error)]]
        out["stiffness_error_max"] = serr.max(axis=0).tolist() if serr.size else []
        out["stiffness_error_final"] = result.stiffness_error[-1].tolist() if len(result.stiffness_error) else []
    return out
