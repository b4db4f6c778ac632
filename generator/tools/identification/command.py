"""`vsagen identify MODEL DATA.csv`: the runtime parameters from a logged run, as a YAML snippet."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import yaml

from ...emit.writer import write_file
from ...errors import UserError
from ...families.model import BuiltModel
from ...progress import bar
from ...spec.experiment import MAX_DURATION, MAX_STEPS
from ..simulate.arguments import noise_option
from .data import DEFAULT_WINDOW, POLYNOMIAL_DEGREE, Log, differentiated, read_log
from .estimate import Estimate, identify
from .excite import RANGE_MARGIN, design, experiment_text
from .regressor import equation_regressor


def _noisy(model: BuiltModel, log: Log, items: list[str], seed: int) -> Log:
    """The log's states with Gaussian noise added per block (before any filtering)."""
    blocks = [b for b in dict(model.layout)["x"] if b.offset + b.size <= log.x.shape[1]]
    noise = noise_option(items, {b.name: b.size for b in blocks})
    std = np.zeros(log.x.shape[1])
    for b in blocks:
        std[b.offset:b.offset + b.size] = noise.get(b.name, (0.0,) * b.size)
    rng = np.random.default_rng(seed)
    return dataclasses.replace(log, x=log.x + rng.standard_normal(log.x.shape) * std)


def snippet(model: BuiltModel, estimate: Estimate, source: str) -> str:
    """The estimates as the model file's `runtime_parameters` section (names are the spec's identifiers)."""
    head = (f"# identified by vsagen identify from {source!r}: {estimate.equations} equations, condition number "
            f"{estimate.condition:.3g}\n")
    return head + yaml.safe_dump({"runtime_parameters": estimate.parameters()}, sort_keys=False)


def identify_command(model: BuiltModel, data: Path, output: Path | None, window: int | None, noise: list[str],
                     seed: int, force: bool = False) -> int:
    """Print the estimates and write the snippet (default `<model>_identified.yaml` beside the log)."""
    with bar(4, f"identifying {model.spec.name}", "stage") as shown:
        shown.note("regressor")
        equations = equation_regressor(model)
        shown.advance()
        shown.note("reading the log")
        raw = read_log(model, data, equations)
        shown.advance()
        shown.note("differentiating")
        log = differentiated(_noisy(model, raw, noise, seed) if noise else raw, equations.rates, window)
        shown.advance()
        shown.note("least squares")
        estimate = identify(model, equations, log)
        shown.advance()
    for note in raw.beyond:
        print(f"vsagen: warning: {data}: {note}; the model was checked inside the ranges only", file=sys.stderr)
    what = "q''" + (" and the motor accelerations" if equations.n_rows > model.spec.n else "")
    how = (f"{what} by a zero-phase Savitzky-Golay filter (window {window or DEFAULT_WINDOW}, degree "
           f"{POLYNOMIAL_DEGREE})" if log.filtered else f"{what} from the log")
    rows = (f"the link equation and the motor equations of {', '.join(equations.labels[model.spec.n:])}"
            if not equations.motor_note else f"the link equation (motor equations: {equations.motor_note})")
    print(f"{model.spec.name}: {len(log.t)} samples of {data.name}, {estimate.equations} equations from {rows}, "
          f"{how}" + (f", noise added: {' '.join(noise)} (seed {seed})" if noise else ""))
    print("\n".join(estimate.lines()))
    problems = estimate.implausible()
    if problems:
        for problem in problems:
            print(f"vsagen: identification failed: {problem}", file=sys.stderr)
        print("nothing written: the estimate is not a model of this robot", file=sys.stderr)
        return 1
    output = output or data.with_name(f"{model.spec.name}_identified.yaml")
    write_file(snippet(model, estimate, data.name), output, force=force)
    print(f"wrote {output}")
    return 0


def excite_command(model: BuiltModel, output: Path | None, harmonics: int, period: float, periods: int, seed: int,
                   force: bool = False) -> int:
    """Design the excitation, print its condition number and write it as an experiment file."""
    if not 1 <= harmonics <= 20 or not 0.1 <= period <= 600 or not 1 <= periods <= 100:
        raise UserError("options: --harmonics in [1, 20], --period in [0.1, 600] s, --periods in [1, 100]")
    rate = model.spec.control_rate or 1000.0
    duration = period * (periods + 1)
    if duration > MAX_DURATION or duration * rate > MAX_STEPS:
        raise UserError(f"options --period and --periods: the experiment would last {duration:g} s ({duration * rate:g} "
                        f"samples at {rate:g} Hz), beyond what simulate runs ({MAX_DURATION:g} s, {MAX_STEPS} samples)")
    excitation = design(model, harmonics, period, seed)
    output = output or Path(f"{model.spec.name}_excitation.yaml")
    write_file(experiment_text(model, excitation, periods, rate), output, force=force)
    print(f"{model.spec.name}: {harmonics} harmonics of {1 / period:g} Hz within {RANGE_MARGIN:.0%} of the declared "
          f"q, dq, ddq ranges: condition number {excitation.condition:.3g} (the seeded start: "
          f"{excitation.condition_start:.3g})")
    if excitation.not_excited:
        print(f"  not shaped by the design (not in the link regressor; identify estimates them from the motor "
              f"equations): {', '.join(excitation.not_excited)}")
    print(f"wrote {output}; run it with: vsagen simulate MODEL --experiment {output}")
    return 0
