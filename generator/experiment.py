"""The `experiment` section of a model file: what `vsagen simulate` runs by default.

    experiment:
      duration: 4.0            # s
      rate: 1000               # Hz, controller sample rate (zero-order hold)
      transient: 1.0           # s excluded from the "after the transient" error figures
      reference:
        q:                     # link positions, rad (q_d must be C^4)
          initial: [0.0, 0.5]  # a number for every joint, or one list entry per joint
          moves:               # rest-to-rest, degree-9 polynomial (derivatives 1..4 vanish at both ends)
            - {to: [0.8, -0.4], start: 0.5, duration: 1.0}
          sine:                # smooth periodic terms (one mapping or a list), faded in by a degree-9 ramp
            - {amplitude: 0.1, frequency: 0.5, phase: 0.0, start: 0.0, ramp: 0.5}
        k:                     # vsa: joint stiffness k_d, N m/rad (C^2); antagonistic: `sigma`
          initial: 100
      initial_error: {q: [0.02, -0.02], k: [10, 10]}   # added to the reference at t = 0
      mismatch:                # plant differs from the controller's model
        mass_scale: 1.1        # every link mass and inertia x 1.1 in the plant
        runtime_parameters: {m2: 1.8}
      noise: {seed: 0, std: {q: 1.0e-5, dq: 1.0e-4}}   # Gaussian, per measured state block
      load: {start: 2.0, torque: [0.5, -0.3]}         # external joint torque step on the links
      observer: {gains: 50}    # antagonistic momentum observer, 1/s
      expect: {position: 1.0e-3, stiffness: 1.0e-3}    # max errors after the transient (rad, relative)

Every value is checked here with the file, line and field of a bad entry. The reference
signals are evaluated as jets (the value and its time derivatives) in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .yamlnode import Node

# output chain of the stiffness reference, by family
STIFFNESS_KEY = {"vsa": "k", "antagonistic": "sigma"}
# the blocks of the state x, by family (also the sampler's)
STATE_BLOCKS = {"rigid": ("q", "dq"), "elastic": ("q", "dq", "theta", "dtheta"),
                "vsa": ("q", "dq", "theta", "dtheta", "k", "dk"), "antagonistic": ("q", "dq", "p", "dp", "s", "ds")}
MAX_DURATION = 3600.0
MAX_STEPS = 10_000_000
MAX_TERMS = 100


def smoothstep(tau: np.ndarray, order: int) -> np.ndarray:
    """s(τ) = τ⁵(126 − 420τ + 540τ² − 315τ³ + 70τ⁴) on [0, 1] (0 before, 1 after) and its first
    `order` derivatives, shape (order + 1, len(tau)): s ∈ C⁴, s^(j)(0) = s^(j)(1) = 0 for j = 1..4."""
    poly = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
    tau = np.asarray(tau, dtype=float)
    inside = (tau > 0) & (tau < 1)
    out = np.zeros((order + 1,) + tau.shape)
    out[0] = np.where(tau >= 1, 1.0, 0.0)
    for j in range(order + 1):
        out[j][inside] = poly.deriv(j)(tau[inside]) if j else poly(tau[inside])
    return out


@dataclass(frozen=True)
class Move:
    to: tuple[float, ...]
    start: float
    duration: float


@dataclass(frozen=True)
class Sine:
    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]  # Hz
    phase: tuple[float, ...]  # rad
    start: float
    ramp: float  # s; 0: active from `start` on without fade-in (only allowed at start = 0)


@dataclass(frozen=True)
class Reference:
    """y_d(t) = initial + Σ moves (rest-to-rest) + Σ sines (faded in), per joint."""

    initial: tuple[float, ...]
    moves: tuple[Move, ...] = ()
    sines: tuple[Sine, ...] = ()

    def jet(self, t: np.ndarray, order: int) -> np.ndarray:
        """y_d and its first `order` derivatives at the times t: shape (order + 1, len(t), n)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = len(self.initial)
        out = np.zeros((order + 1, len(t), n))
        out[0] += np.array(self.initial)
        previous = np.array(self.initial)
        for move in self.moves:
            target = np.array(move.to)
            s = smoothstep((t - move.start) / move.duration, order)
            for j in range(order + 1):
                out[j] += s[j][:, None] * (target - previous) / move.duration ** j
            previous = target
        for sine in self.sines:
            omega = 2 * math.pi * np.array(sine.frequency)
            angle = omega * (t[:, None] - sine.start) + np.array(sine.phase)
            wave = [np.array(sine.amplitude) * omega ** m * np.sin(angle + m * math.pi / 2) for m in range(order + 1)]
            if sine.ramp > 0:
                window = smoothstep((t - sine.start) / sine.ramp, order)
                window = [window[j][:, None] / sine.ramp ** j for j in range(order + 1)]
            else:
                window = [np.ones((len(t), 1))] + [np.zeros((len(t), 1))] * order
            for k in range(order + 1):  # Leibniz: (w g)^(k) = Σ_j C(k, j) w^(j) g^(k−j)
                out[k] += sum(math.comb(k, j) * window[j] * wave[k - j] for j in range(k + 1))
        return out


@dataclass(frozen=True)
class Load:
    start: float
    torque: tuple[float, ...]
    end: float | None = None


@dataclass(frozen=True)
class Experiment:
    duration: float
    rate: float
    transient: float
    q: Reference
    stiffness: Reference | None = None  # k (vsa) or sigma (antagonistic)
    initial_error: tuple[tuple[str, tuple[float, ...]], ...] = ()  # ("q", …), ("k" | "sigma", …)
    mass_scale: float = 1.0
    plant_parameters: tuple[tuple[str, float], ...] = ()
    noise: tuple[tuple[str, tuple[float, ...]], ...] = ()
    seed: int = 0
    load: Load | None = None
    observer_gains: tuple[float, ...] | None = None
    expect: tuple[tuple[str, float], ...] = field(default=())

    def with_options(self, **changes) -> Experiment:
        return replace(self, **{k: v for k, v in changes.items() if v is not None})


def _per_joint(node: Node, n: int, what: str, positive: bool = False, nonnegative: bool = False) -> tuple[float, ...]:
    values = [item.number() for item in node.sequence(n)] if node.is_sequence() else [node.number()] * n
    if positive and any(v <= 0 for v in values):
        raise node.error(f"{what} must be positive, found {values}")
    if nonnegative and any(v < 0 for v in values):
        raise node.error(f"{what} must not be negative, found {values}")
    return tuple(values)


def _time(node: Node, what: str, positive: bool = False) -> float:
    value = node.number()
    if value < 0 or (positive and value == 0) or value > MAX_DURATION:
        bound = "positive" if positive else "non-negative"
        raise node.error(f"{what} must be {bound} and at most {MAX_DURATION:g} s, found {value:g}")
    return value


def _terms(node: Node) -> list[Node]:
    items = node.sequence() if node.is_sequence() else [node]
    if len(items) > MAX_TERMS:
        raise node.error(f"{len(items)} terms, the limit is {MAX_TERMS}")
    return items


def _reference(node: Node, n: int) -> Reference:
    fields = node.mapping(("initial", "moves", "sine"), ("initial",))
    initial = _per_joint(fields["initial"], n, "initial")
    moves: list[Move] = []
    end = 0.0
    for item in (_terms(fields["moves"]) if "moves" in fields else []):
        m = item.mapping(("to", "start", "duration"), ("to", "start", "duration"))
        move = Move(_per_joint(m["to"], n, "to"), _time(m["start"], "start"), _time(m["duration"], "duration", True))
        if move.start < end - 1e-12:
            raise m["start"].error(f"move starts at {move.start:g} s, before the previous one ends at {end:g} s",
                                   "Rest-to-rest moves follow one another; start each after the previous one ends.")
        end = move.start + move.duration
        moves.append(move)
    sines: list[Sine] = []
    for item in (_terms(fields["sine"]) if "sine" in fields else []):
        s = item.mapping(("amplitude", "frequency", "phase", "start", "ramp"), ("amplitude", "frequency"))
        start = _time(s["start"], "start") if "start" in s else 0.0
        ramp = _time(s["ramp"], "ramp") if "ramp" in s else 0.0
        if ramp == 0 and start > 0:
            raise (s["ramp"] if "ramp" in s else s["start"]).error(
                "a sine that starts after t = 0 needs a positive 'ramp' (otherwise its derivatives jump)")
        sines.append(Sine(_per_joint(s["amplitude"], n, "amplitude"),
                          _per_joint(s["frequency"], n, "frequency", nonnegative=True),
                          _per_joint(s["phase"], n, "phase") if "phase" in s else (0.0,) * n, start, ramp))
    return Reference(initial, tuple(moves), tuple(sines))


def _check_positive(reference: Reference, node: Node, duration: float, what: str) -> None:
    t = np.linspace(0.0, duration, 2001)
    values = reference.jet(t, 0)[0]
    if np.min(values) <= 0:
        i, j = np.unravel_index(np.argmin(values), values.shape)
        raise node.error(f"the {what} reference must stay positive; joint {j + 1} reaches {values[i, j]:g} "
                         f"at t = {t[i]:g} s")


def default_q(ranges: dict, n: int) -> Reference:
    """No experiment declared: from the middle of the q range, a 0.3 rad rest-to-rest move and back."""
    mid = tuple(0.5 * (lo + hi) for lo, hi in ranges["q"])
    return Reference(mid, (Move(tuple(m + 0.3 for m in mid), 0.2, 1.0), Move(mid, 1.6, 1.0)))


def default(family: str, n: int, ranges: dict) -> Experiment:
    stiffness = None
    key = STIFFNESS_KEY.get(family)
    if key:
        lo, hi = np.array(ranges[key]).T
        mid = tuple(float(v) for v in 0.5 * (lo + hi))
        stiffness = Reference(mid, sines=(Sine(tuple(float(v) for v in 0.2 * (hi - lo)), (0.5,) * n, (0.0,) * n,
                                               0.2, 0.5),))
    return Experiment(3.0, 1000.0, 1.0, default_q(ranges, n), stiffness)


def parse(node: Node | None, family: str, n: int, runtime_parameters: tuple[str, ...],
          ranges: dict) -> Experiment | None:
    """The validated experiment section, or None when the model declares none."""
    if node is None:
        return None
    keys = ("duration", "rate", "transient", "reference", "initial_error", "mismatch", "noise", "load",
            "observer", "expect")
    fields = node.mapping(keys, ("reference",))
    duration = _time(fields["duration"], "duration", True) if "duration" in fields else 3.0
    rate = fields["rate"].number() if "rate" in fields else 1000.0
    if not 0 < rate <= 1e6 or duration * rate > MAX_STEPS:
        raise fields.get("rate", node).error(f"rate must be in (0, 1e6] Hz with at most {MAX_STEPS} samples "
                                             f"in the run, found {rate:g} Hz over {duration:g} s")
    transient = _time(fields["transient"], "transient") if "transient" in fields else min(1.0, duration / 2)
    if transient >= duration:
        raise fields["transient"].error(f"transient ({transient:g} s) must be shorter than the duration "
                                        f"({duration:g} s)")
    key = STIFFNESS_KEY.get(family)
    outputs = ("q",) + ((key,) if key else ())
    refs = fields["reference"].mapping(outputs, outputs)
    q = _reference(refs["q"], n)
    stiffness = _reference(refs[key], n) if key else None
    if stiffness is not None:
        _check_positive(stiffness, refs[key], duration, "stiffness")
    initial_error = ()
    if "initial_error" in fields:
        errors = fields["initial_error"].mapping(outputs)
        initial_error = tuple((name, _per_joint(value, n, name)) for name, value in errors.items())
    mass_scale, plant_parameters = 1.0, ()
    if "mismatch" in fields:
        mismatch = fields["mismatch"].mapping(("mass_scale", "runtime_parameters"))
        if "mass_scale" in mismatch:
            mass_scale = mismatch["mass_scale"].number()
            if not 0.1 <= mass_scale <= 10:
                raise mismatch["mass_scale"].error(f"mass_scale must be in [0.1, 10], found {mass_scale:g}")
        if "runtime_parameters" in mismatch:
            plant_parameters = parameter_overrides(mismatch["runtime_parameters"], runtime_parameters)
    noise, seed = (), 0
    if "noise" in fields:
        nf = fields["noise"].mapping(("seed", "std"), ("std",))
        seed = nf["seed"].integer() if "seed" in nf else 0
        if seed < 0:
            raise nf["seed"].error("seed must not be negative")
        std = nf["std"].mapping(STATE_BLOCKS[family])
        noise = tuple((name, _per_joint(value, n, f"noise std of {name}", nonnegative=True))
                      for name, value in std.items())
    load = None
    if "load" in fields:
        lf = fields["load"].mapping(("start", "torque", "end"), ("start", "torque"))
        load = Load(_time(lf["start"], "start"), _per_joint(lf["torque"], n, "torque"),
                    _time(lf["end"], "end") if "end" in lf else None)
        if load.end is not None and load.end <= load.start:
            raise lf["end"].error("the load must end after it starts")
    observer = None
    if "observer" in fields:
        if family != "antagonistic":
            raise fields["observer"].error("the momentum observer exists for the antagonistic family only")
        of = fields["observer"].mapping(("gains",), ("gains",))
        observer = _per_joint(of["gains"], n, "observer gains", positive=True)
    expect = ()
    if "expect" in fields:
        ef = fields["expect"].mapping(("position", "stiffness") if key else ("position",))
        expect = tuple((name, value.number()) for name, value in ef.items())
        for (name, value), item in zip(expect, ef.values()):
            if value <= 0:
                raise item.error(f"expected bound {name} must be positive")
    return Experiment(duration, rate, transient, q, stiffness, initial_error, mass_scale, plant_parameters,
                      noise, seed, load, observer, expect)


def parameter_overrides(node: Node, runtime_parameters: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    out = []
    for name, value in node.entries():
        if name not in runtime_parameters:
            hint = f"Runtime parameters: {', '.join(runtime_parameters)}." if runtime_parameters else \
                "The model declares no runtime parameters."
            raise value.error(f"'{name}' is not a runtime parameter of the model", hint)
        out.append((name, value.number()))
    return tuple(out)


# ---------------------------------------------------------------- command-line overrides

def add_arguments(parser) -> None:
    """Options of `vsagen simulate`; each overrides the model's experiment section."""
    parser.add_argument("model")
    parser.add_argument("-o", "--output", help="directory for plots, CSV and summary (default simulation/<model>/)")
    parser.add_argument("--precision", choices=("double", "float"), help="controller build (default: the model's)")
    parser.add_argument("--duration", type=float, help="simulated time, s")
    parser.add_argument("--rate", type=float, help="controller sample rate, Hz (default 1000)")
    parser.add_argument("--transient", type=float, help="s excluded from the after-transient error figures")
    parser.add_argument("--experiment", metavar="FILE", help="YAML file with an 'experiment' mapping to run instead "
                        "of the model's")
    parser.add_argument("--initial-error", action="append", default=[], metavar="OUTPUT=V[,V...]",
                        help="initial error added to the reference at t = 0, e.g. q=0.02,-0.02 or k=10")
    parser.add_argument("--mass-scale", type=float, help="plant link masses and inertias x this factor")
    parser.add_argument("--plant-param", action="append", default=[], metavar="NAME=VALUE",
                        help="plant value of a runtime parameter (the controller keeps the model's)")
    parser.add_argument("--noise", action="append", default=[], metavar="BLOCK=STD[,STD...]",
                        help="Gaussian measurement noise on a state block, e.g. q=1e-5 or dq=1e-4")
    parser.add_argument("--seed", type=int, help="seed of the measurement noise")
    parser.add_argument("--load", metavar="T[,T...]", help="external joint torque step on the links, N m")
    parser.add_argument("--load-start", type=float, help="time of the load step, s (default a third of the run)")
    parser.add_argument("--load-end", type=float, help="end of the load, s (default: stays on)")
    parser.add_argument("--observer-gain", metavar="L[,L...]", help="momentum observer gains, 1/s (antagonistic)")
    parser.add_argument("--generated", metavar="DIR", help="committed output to compare with the simulated "
                        "fresh rendering; a note says when it is not current (default generated/<model>/)")
    parser.add_argument("--no-plots", action="store_true", help="write only the CSV and the summary")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def _cli_error(option: str, message: str):
    from .errors import UserError
    return UserError(f"option {option}: {message}")


def _cli_values(option: str, text: str, n: int) -> tuple[float, ...]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise _cli_error(option, f"expected numbers separated by commas, found '{text}'") from None
    if not all(math.isfinite(v) for v in values):
        raise _cli_error(option, f"values must be finite, found '{text}'")
    if len(values) == 1:
        values *= n
    if len(values) != n:
        raise _cli_error(option, f"expected 1 or {n} values (one per joint), found {len(values)}")
    return tuple(values)


def _cli_pairs(option: str, items: list[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise _cli_error(option, f"expected NAME=VALUE, found '{item}'")
        out.append((name.strip(), value.strip()))
    return out


def from_arguments(args, base: Experiment, family: str, n: int, runtime_parameters: tuple[str, ...],
                   ranges: dict) -> Experiment:
    """The experiment to run: `--experiment FILE` or `base`, with the command-line overrides applied."""
    if args.experiment:
        from pathlib import Path
        from .yamlnode import load_file
        root = load_file(Path(args.experiment)).mapping(("experiment",), ("experiment",))
        base = parse(root["experiment"], family, n, runtime_parameters, ranges)
    changes: dict = {}
    for option, name in (("--duration", "duration"), ("--rate", "rate"), ("--transient", "transient")):
        value = getattr(args, name)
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
    key = STIFFNESS_KEY.get(family)
    if args.initial_error:
        errors = dict(base.initial_error)
        for name, value in _cli_pairs("--initial-error", args.initial_error):
            if name not in ("q",) + ((key,) if key else ()):
                raise _cli_error("--initial-error", f"unknown output '{name}'; use q" + (f" or {key}" if key else ""))
            errors[name] = _cli_values("--initial-error", value, n)
        changes["initial_error"] = tuple(errors.items())
    if args.mass_scale is not None:
        if not 0.1 <= args.mass_scale <= 10:
            raise _cli_error("--mass-scale", f"must be in [0.1, 10], found {args.mass_scale:g}")
        changes["mass_scale"] = args.mass_scale
    if args.plant_param:
        params = dict(base.plant_parameters)
        for name, value in _cli_pairs("--plant-param", args.plant_param):
            if name not in runtime_parameters:
                raise _cli_error("--plant-param", f"'{name}' is not a runtime parameter of the model"
                                 + (f" (runtime parameters: {', '.join(runtime_parameters)})" if runtime_parameters
                                    else " (it declares none)"))
            params[name] = _cli_values("--plant-param", value, 1)[0]
        changes["plant_parameters"] = tuple(params.items())
    if args.noise:
        noise = dict(base.noise)
        for name, value in _cli_pairs("--noise", args.noise):
            if name not in STATE_BLOCKS[family]:
                raise _cli_error("--noise", f"unknown state block '{name}'; use one of {', '.join(STATE_BLOCKS[family])}")
            values = _cli_values("--noise", value, n)
            if min(values) < 0:
                raise _cli_error("--noise", "standard deviations must not be negative")
            noise[name] = values
        changes["noise"] = tuple(noise.items())
    if args.seed is not None:
        if args.seed < 0:
            raise _cli_error("--seed", "must not be negative")
        changes["seed"] = args.seed
    if args.load is not None or args.load_start is not None or args.load_end is not None:
        torque = _cli_values("--load", args.load, n) if args.load is not None else (base.load.torque if base.load else None)
        if torque is None:
            raise _cli_error("--load-start", "give the torque with --load")
        start = args.load_start if args.load_start is not None else (base.load.start if base.load else duration / 3)
        end = args.load_end if args.load_end is not None else (base.load.end if base.load else None)
        if start < 0 or (end is not None and end <= start):
            raise _cli_error("--load-start/--load-end", "the load must start at t >= 0 and end after it starts")
        changes["load"] = Load(start, torque, end)
    if args.observer_gain is not None:
        if family != "antagonistic":
            raise _cli_error("--observer-gain", "the momentum observer exists for the antagonistic family only")
        gains = _cli_values("--observer-gain", args.observer_gain, n)
        if min(gains) <= 0:
            raise _cli_error("--observer-gain", "gains must be positive")
        changes["observer_gains"] = gains
    return replace(base, **changes)
