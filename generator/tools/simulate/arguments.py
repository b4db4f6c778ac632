"""The options of `vsagen simulate`: each overrides a field of the model's experiment section."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from ...errors import UserError
from ...spec.experiment import MAX_DURATION, MAX_STEPS, STATE_BLOCKS, STIFFNESS_KEY, Experiment, Load, parse
from ...spec.expressions import MAX_MAGNITUDE
from ...spec.yamlnode import load_file


def add_arguments(parser) -> None:
    """Options of `vsagen simulate`; each overrides the model's experiment section."""
    parser.add_argument("model")
    parser.add_argument("-o", "--output", help="directory for plots, CSV and summary (default simulation/<model>/)")
    parser.add_argument("--force", action="store_true", help="replace files in the output directory that vsagen did "
                        "not write there (a run replaces its own previous outputs without it)")
    parser.add_argument("--precision", choices=("double", "float"), help="controller build (default: the model's)")
    parser.add_argument("--duration", type=float, help="simulated time, s")
    parser.add_argument("--rate", help="controller sample rate, Hz (default the experiment's); several, comma-"
                        "separated (500,1000,2000), sweep them: one row per rate")
    parser.add_argument("--transient", type=float, help="s excluded from the after-transient error figures")
    parser.add_argument("--experiment", metavar="FILE", help="YAML file with an 'experiment' mapping to run instead "
                        "of the model's")
    parser.add_argument("--initial-error", action="append", default=[], metavar="OUTPUT=V[,V...]",
                        help="initial error added to the reference at t = 0, e.g. q=0.02,-0.02 or k=10")
    parser.add_argument("--initial-state", action="append", default=[], metavar="BLOCK=V[,V...]",
                        help="offset of a block of the state x (layout.x: q, dq, theta, k, ...) at t = 0, the "
                        "reference unchanged, e.g. q=0.01 (one value for every component, or one each)")
    parser.add_argument("--mass-scale", type=float, help="plant link masses and inertias x this factor")
    parser.add_argument("--plant-param", action="append", default=[], metavar="NAME=VALUE",
                        help="plant value of a runtime parameter (the controller keeps the model's)")
    parser.add_argument("--controller-param", action="append", default=[], metavar="NAME=VALUE",
                        help="the value of a runtime parameter the controller is called with (its params input; "
                        "default the model's), e.g. what vsagen identify estimated")
    parser.add_argument("--law", action="append", default=[], metavar="LAW",
                        help="the law to run (feedback_linearization, computed_torque or one of control.laws; default "
                             "the model's controller); several: each on the same plant, one figure with a row per "
                             "law, the first judged")
    parser.add_argument("--adaptive", action="store_true", help="run the Slotine-Li adaptive law (adaptive_step; "
                        "its parameter estimate starts at the controller's params) instead of computed torque")
    parser.add_argument("--noise", action="append", default=[], metavar="BLOCK=STD[,STD...]",
                        help="Gaussian measurement noise on a state block, e.g. q=1e-5 or dq=1e-4")
    parser.add_argument("--seed", type=int, help="seed of the measurement noise")
    parser.add_argument("--load", metavar="T[,T...]", help="external joint torque step on the links, N m")
    parser.add_argument("--load-start", type=float, help="time of the load step, s (default a third of the run)")
    parser.add_argument("--load-end", type=float, help="end of the load, s (default: stays on)")
    parser.add_argument("--observer-gain", metavar="L[,L...]", help="momentum observer gains, 1/s")
    parser.add_argument("--compensate-load", action="store_true", help="feed the observer's estimate to the "
                        "compensated controller and feedforward (derived here if the model does not declare "
                        "control.compensate_load); the run without it is reported alongside")
    parser.add_argument("--generated", metavar="DIR", help="committed output to compare with the simulated "
                        "fresh rendering; a note says when it is not current (default generated/<model>/)")
    parser.add_argument("--compare", metavar="MODEL", help="also run the controller of MODEL (another model of "
                        "the same robot, e.g. its reduced model) on this model's plant; one figure and the "
                        "error ratio")
    parser.add_argument("--plant", choices=("internal", "mujoco", "c"), default="internal",
                        help="what integrates the plant: the model's own dynamics by CVODES (default), or MuJoCo's "
                        "link dynamics with the model's transmission alongside (pip install 'vsagen[mujoco]'); "
                        "mujoco also compares M and bias with the model's, writes the MJCF and an animation; c: "
                        "the whole loop in C (law, saturation at the limits, fixed-step RK4 of the model's dynamics)")
    parser.add_argument("--urdf", metavar="FILE", help="with --plant mujoco: MuJoCo reads the links from this URDF "
                        "(the one the model was imported from) instead of the model's tree")
    parser.add_argument("--plant-substeps", type=int, metavar="N", help="with --plant mujoco or c: RK4 steps per "
                        "control sample (default: omega_max h <= 0.5 for the fastest mode; mujoco: at least 4)")
    parser.add_argument("--renderer", choices=("auto", "mujoco", "matplotlib"), default="auto",
                        help="with --plant mujoco: who draws the animation (auto: MuJoCo offscreen, EGL, else "
                        "matplotlib)")
    parser.add_argument("--no-plots", action="store_true", help="write only the CSV and the summary")
    parser.add_argument("--quiet", action="store_true", help="no progress bar (one is drawn on standard error only when it is a terminal)")
    parser.add_argument("--continuous", action="store_true",
                        help="run controller_continuous (the plain law) instead of the sampled-data controller")
    parser.add_argument("--json", action="store_true",
                        help="one JSON object with the figures on standard output (DESIGN 8.5); the text to stderr")


def rates(args) -> tuple[float, ...]:
    """The --rate values (Hz), in the order given; empty without --rate."""
    if args.rate is None:
        return ()
    values = _cli_values("--rate", args.rate, len(args.rate.split(",")))
    if len(values) > MAX_SWEEP:
        raise _cli_error("--rate", f"at most {MAX_SWEEP} rates in a sweep, found {len(values)}")
    return values


MAX_SWEEP = 16


def _cli_error(option: str, message: str) -> UserError:
    return UserError(f"option {option}: {message}")


def _cli_values(option: str, text: str, n: int, each: str = "joint") -> tuple[float, ...]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise _cli_error(option, f"expected numbers separated by commas, found '{text}'") from None
    if not all(abs(v) <= MAX_MAGNITUDE for v in values):  # the model file's door: finite, at most 1e15
        raise _cli_error(option, f"values must be finite and at most {MAX_MAGNITUDE:g} in magnitude, found '{text}'")
    if len(values) == 1:
        values *= n
    if len(values) != n:
        raise _cli_error(option, f"expected 1 or {n} values (one per {each}), found {len(values)}")
    return tuple(values)


def noise_option(items: list[str], sizes: dict[str, int]) -> dict[str, tuple[float, ...]]:
    """`--noise BLOCK=STD[,STD...]` options: per state block (of `sizes` entries) its standard deviations."""
    noise = {}
    for name, value in _cli_pairs("--noise", items):
        if name not in sizes:
            raise _cli_error("--noise", f"unknown state block '{name}'; use one of {', '.join(sizes)}")
        values = _cli_values("--noise", value, sizes[name])
        if min(values) < 0:
            raise _cli_error("--noise", "standard deviations must not be negative")
        noise[name] = values
    return noise


def initial_state_option(items: list[str], sizes: dict[str, int]) -> dict[str, tuple[float, ...]]:
    """`--initial-state BLOCK=V[,V...]` options: per block of x (of `sizes` entries) its offsets at t = 0."""
    offsets = {}
    for name, value in _cli_pairs("--initial-state", items):
        if name not in sizes:
            raise _cli_error("--initial-state", f"unknown state block '{name}'; use one of {', '.join(sizes)}")
        offsets[name] = _cli_values("--initial-state", value, sizes[name], f"component of {name}")
    return offsets


def _parameter_values(option: str, items: list[str], runtime_parameters: tuple[str, ...]) -> dict[str, float]:
    """NAME=VALUE options naming runtime parameters."""
    values = {}
    for name, value in _cli_pairs(option, items):
        if name not in runtime_parameters:
            raise _cli_error(option, f"'{name}' is not a runtime parameter of the model"
                             + (f" (runtime parameters: {', '.join(runtime_parameters)})" if runtime_parameters
                                else " (it declares none)"))
        values[name] = _cli_values(option, value, 1)[0]
    return values


def _cli_pairs(option: str, items: list[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise _cli_error(option, f"expected NAME=VALUE, found '{item}'")
        out.append((name.strip(), value.strip()))
    return out


def from_arguments(args, base: Experiment, spec, runtime_parameters: tuple[str, ...], ranges: dict,
                   state_blocks: dict[str, int]) -> Experiment:
    """The experiment to run: `--experiment FILE` or `base`, with the command-line overrides applied
    (a model with declared outputs reads references for them from the file); `state_blocks` the
    blocks of x and their sizes (layout.x), which --initial-state offsets."""
    family, n = spec.family, spec.n
    if args.experiment:
        root = load_file(Path(args.experiment)).mapping(("experiment",), ("experiment",))
        base = parse(root["experiment"], family, n, runtime_parameters, ranges,
                     tuple((o.name, o.size) for o in spec.outputs))
    changes: dict = {}
    for option, name in (("--duration", "duration"), ("--rate", "rate"), ("--transient", "transient")):
        value = max(rates(args)) if name == "rate" and args.rate is not None else getattr(args, name)
        if value is not None:
            if not math.isfinite(value) or value < 0 or (name != "transient" and value == 0):
                raise _cli_error(option, f"must be {'non-negative' if name == 'transient' else 'positive'}, "
                                 f"found {value:g}")
            changes[name] = value
    duration = changes.get("duration", base.duration)
    rate = changes.get("rate", base.rate)
    if duration > MAX_DURATION or duration * rate > MAX_STEPS or rate > 1e6:
        raise _cli_error("--duration/--rate", f"at most {MAX_DURATION:g} s, 1e6 Hz and {MAX_STEPS} samples")
    if "transient" not in changes and base.transient >= duration:
        changes["transient"] = 0.25 * duration  # a shortened run keeps a window to judge
    if changes.get("transient", base.transient) >= duration:
        raise _cli_error("--transient", "must be shorter than the duration")
    changes.update(_state_changes(args, base, spec, runtime_parameters))
    if args.initial_state:
        changes["initial_state"] = tuple(initial_state_option(args.initial_state, state_blocks).items())
    changes.update(_load_changes(args, base, n, duration))
    return replace(base, **changes)


def _state_changes(args, base: Experiment, spec, runtime_parameters: tuple[str, ...]) -> dict:
    """Initial errors (per output: q, or the declared ones; and k or sigma), the plant's mismatch,
    measurement noise and its seed."""
    changes: dict = {}
    family, n = spec.family, spec.n
    key = STIFFNESS_KEY.get(family)
    stiffness = len(spec.joints("vsa")) if spec.transmissions else n  # a mixed arm: its vsa joints
    sizes = ({o.name: o.size for o in spec.outputs} or {"q": n}) | ({key: stiffness} if key and stiffness else {})
    if args.initial_error:
        errors = dict(base.initial_error)
        for name, value in _cli_pairs("--initial-error", args.initial_error):
            if name not in sizes:
                raise _cli_error("--initial-error", f"unknown output '{name}'; use {' or '.join(sizes)}")
            errors[name] = _cli_values("--initial-error", value, sizes[name])
        changes["initial_error"] = tuple(errors.items())
    if args.mass_scale is not None:
        if not 0.1 <= args.mass_scale <= 10:
            raise _cli_error("--mass-scale", f"must be in [0.1, 10], found {args.mass_scale:g}")
        changes["mass_scale"] = args.mass_scale
    if args.adaptive:
        changes["adaptive"] = True
    for option, field in (("--plant-param", "plant_parameters"), ("--controller-param", "controller_parameters")):
        items = getattr(args, option[2:].replace("-", "_"))
        if items:
            changes[field] = tuple((dict(getattr(base, field)) | _parameter_values(option, items, runtime_parameters))
                                   .items())
    if args.noise:
        changes["noise"] = tuple((dict(base.noise) | noise_option(args.noise, dict.fromkeys(STATE_BLOCKS[family], n)))
                                 .items())
    if args.seed is not None:
        if args.seed < 0:
            raise _cli_error("--seed", "must not be negative")
        changes["seed"] = args.seed
    return changes


def _load_changes(args, base: Experiment, n: int, duration: float) -> dict:
    """The external load step and the momentum observer's gains."""
    changes: dict = {}
    if args.load is not None or args.load_start is not None or args.load_end is not None:
        torque = _cli_values("--load", args.load, n) if args.load is not None else (base.load.torque if base.load else None)
        if torque is None:
            raise _cli_error("--load-start", "give the torque with --load")
        for option, value in (("--load-start", args.load_start), ("--load-end", args.load_end)):
            if value is not None and not math.isfinite(value):
                raise _cli_error(option, f"must be a finite time, found {value:g}")
        start = args.load_start if args.load_start is not None else (base.load.start if base.load else duration / 3)
        end = args.load_end if args.load_end is not None else (base.load.end if base.load else None)
        if start < 0 or (end is not None and end <= start):
            raise _cli_error("--load-start/--load-end", "the load must start at t >= 0 and end after it starts")
        changes["load"] = Load(start, torque, end)
    if args.observer_gain is not None:
        gains = _cli_values("--observer-gain", args.observer_gain, n)
        if min(gains) <= 0:
            raise _cli_error("--observer-gain", "gains must be positive")
        changes["observer_gains"] = gains
    if args.compensate_load:
        changes["compensate_load"] = True
    return changes
