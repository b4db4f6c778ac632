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
      observer: {gains: 50}    # momentum observer gains L, 1/s (run with the load)
      compensate_load: true    # the estimate feeds the compensated controller and feedforward
      expect: {position: 1.0e-3, stiffness: 1.0e-3}    # max errors after the transient (rad, relative)

A model with declared outputs (`outputs:`) gives one reference per output block instead of q,
keyed by its name and sized like it (a task-space position in m), and may give `guess: [q...]`,
the joint configuration Newton's method starts the inverse kinematics at t = 0 from (default:
the middle of the q ranges); `initial_error` is then keyed by the output names too.

Every value is checked here with the file, line and field of a bad entry. The reference
signals are evaluated as jets (the value and its time derivatives) in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .yamlnode import Node

# output chain of the stiffness reference, by family
STIFFNESS_KEY = {"vsa": "k", "antagonistic": "sigma", "mixed": "k"}  # mixed: the vsa joints' k
# the blocks of the state x, by family (also the sampler's)
STATE_BLOCKS = {"rigid": ("q", "dq"), "elastic": ("q", "dq", "theta", "dtheta"),
                "vsa": ("q", "dq", "theta", "dtheta", "k", "dk"), "antagonistic": ("q", "dq", "p", "dp", "s", "ds"),
                "mixed": ("q", "dq", "theta", "dtheta", "k", "dk")}
MAX_DURATION = 3600.0
MAX_STEPS = 1_000_000  # samples of one run: the Panda's laws take ~0.5 ms a sample here, so ~8 minutes at most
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
    references: tuple[tuple[str, Reference], ...] = ()  # declared outputs: one reference per block
    guess: tuple[float, ...] | None = None  # declared outputs: q where the inverse kinematics at t = 0 starts
    compensate_load: bool = False  # the observer's estimate feeds the compensated controller and feedforward
    controller_parameters: tuple[tuple[str, float], ...] = ()  # the controller's params (default the model's)
    law: str | None = None  # the generated law the loop runs (`controller_<law>`); None: controller or computed_torque
    adaptive: bool = False  # the Slotine-Li law (`adaptive_step`) instead of computed torque
    # offsets of blocks of the physical state x at t = 0 (`simulate --initial-state`), unlike initial_error,
    # which shifts the reference jet's order 0 (z coordinates: the higher orders still match)
    initial_state: tuple[tuple[str, tuple[float, ...]], ...] = ()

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


def default(family: str, n: int, ranges: dict, stiffness_joints: tuple[int, ...] | None = None) -> Experiment:
    """No experiment declared: q as `default_q`, a stiffness (of `stiffness_joints`, default all) sine."""
    stiffness = None
    key = STIFFNESS_KEY.get(family) if stiffness_joints is None or stiffness_joints else None
    if key:
        lo, hi = np.array(ranges[key])[list(stiffness_joints or range(n))].T
        mid = tuple(float(v) for v in 0.5 * (lo + hi))
        stiffness = Reference(mid, sines=(Sine(tuple(float(v) for v in 0.2 * (hi - lo)), (0.5,) * len(lo),
                                               (0.0,) * len(lo), 0.2, 0.5),))
    return Experiment(3.0, 1000.0, 1.0, default_q(ranges, n), stiffness)


def _declared(fields: dict, outputs: tuple[tuple[str, int], ...], n: int, ranges: dict, key: str | None):
    """References, initial errors and the IK guess of a model with declared outputs (and the family's
    stiffness output `key`, whose reference stays per joint)."""
    names = tuple(name for name, _ in outputs) + ((key,) if key else ())
    refs = fields["reference"].mapping(names, names)
    references = tuple((name, _reference(refs[name], size)) for name, size in outputs)
    sizes = dict(outputs) | ({key: n} if key else {})
    errors = fields["initial_error"].mapping(names) if "initial_error" in fields else {}
    initial_error = tuple((name, _per_joint(value, sizes[name], name)) for name, value in errors.items())
    guess = _per_joint(fields["guess"], n, "guess") if "guess" in fields else \
        tuple(0.5 * (lo + hi) for lo, hi in ranges["q"])
    return references, initial_error, guess


def _noise(node: Node | None, family: str, n: int) -> tuple[tuple, int]:
    """`noise: {seed, std: {block: per-joint std}}`: Gaussian measurement noise per state block."""
    if node is None:
        return (), 0
    if family == "mixed":
        raise node.error("measurement noise is not supported for mixed arms yet")
    nf = node.mapping(("seed", "std"), ("std",))
    seed = nf["seed"].integer() if "seed" in nf else 0
    if seed < 0:
        raise nf["seed"].error("seed must not be negative")
    std = nf["std"].mapping(STATE_BLOCKS[family])
    return tuple((name, _per_joint(value, n, f"noise std of {name}", nonnegative=True))
                 for name, value in std.items()), seed


def parse(node: Node | None, family: str, n: int, runtime_parameters: tuple[str, ...],
          ranges: dict, outputs: tuple[tuple[str, int], ...] = (), stiffness_size: int | None = None) -> Experiment | None:
    """The validated experiment section, or None when the model declares none; `outputs` are the
    declared output blocks (name, size), empty for the family's own outputs; `stiffness_size`: the
    number of stiffness outputs when not every joint has one (a mixed arm's vsa joints)."""
    if node is None:
        return None
    ns = n if stiffness_size is None else stiffness_size
    keys = ("duration", "rate", "transient", "reference", "initial_error", "mismatch", "noise", "load",
            "observer", "compensate_load", "expect") + (("guess",) if outputs else ())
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
    key = STIFFNESS_KEY.get(family) if ns else None
    references, guess, stiffness, initial_error = (), None, None, ()
    if outputs:
        references, initial_error, guess = _declared(fields, outputs, n, ranges, key)
        q = Reference(guess)
        if key:
            node_k = dict(fields["reference"].entries())[key]
            stiffness = _reference(node_k, n)
            _check_positive(stiffness, node_k, duration, "stiffness")
    else:
        names = ("q",) + ((key,) if key else ())
        refs = fields["reference"].mapping(names, names)
        q = _reference(refs["q"], n)
        stiffness = _reference(refs[key], ns) if key else None
        if stiffness is not None:
            _check_positive(stiffness, refs[key], duration, "stiffness")
        if "initial_error" in fields:
            errors = fields["initial_error"].mapping(names)
            initial_error = tuple((name, _per_joint(value, n if name == "q" else ns, name))
                                  for name, value in errors.items())
    mass_scale, plant_parameters = 1.0, ()
    if "mismatch" in fields:
        mismatch = fields["mismatch"].mapping(("mass_scale", "runtime_parameters"))
        if "mass_scale" in mismatch:
            mass_scale = mismatch["mass_scale"].number()
            if not 0.1 <= mass_scale <= 10:
                raise mismatch["mass_scale"].error(f"mass_scale must be in [0.1, 10], found {mass_scale:g}")
        if "runtime_parameters" in mismatch:
            plant_parameters = parameter_overrides(mismatch["runtime_parameters"], runtime_parameters)
    noise, seed = _noise(fields.get("noise"), family, n)
    load = None
    if "load" in fields:
        lf = fields["load"].mapping(("start", "torque", "end"), ("start", "torque"))
        load = Load(_time(lf["start"], "start"), _per_joint(lf["torque"], n, "torque"),
                    _time(lf["end"], "end") if "end" in lf else None)
        if load.end is not None and load.end <= load.start:
            raise lf["end"].error("the load must end after it starts")
    observer = None
    if "observer" in fields:
        of = fields["observer"].mapping(("gains",), ("gains",))
        observer = _per_joint(of["gains"], n, "observer gains", positive=True)
    expect = ()
    if "expect" in fields:
        ef = fields["expect"].mapping(("position", "stiffness") if key else ("position",))
        expect = tuple((name, value.number()) for name, value in ef.items())
        for (name, value), item in zip(expect, ef.values()):
            if value <= 0:
                raise item.error(f"expected bound {name} must be positive")
    compensate = fields["compensate_load"].boolean() if "compensate_load" in fields else False
    return Experiment(duration, rate, transient, q, stiffness, initial_error, mass_scale, plant_parameters,
                      noise, seed, load, observer, expect, references, guess, compensate)


def parameter_overrides(node: Node, runtime_parameters: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    out = []
    for name, value in node.entries():
        if name not in runtime_parameters:
            hint = f"Runtime parameters: {', '.join(runtime_parameters)}." if runtime_parameters else \
                "The model declares no runtime parameters."
            raise value.error(f"'{name}' is not a runtime parameter of the model", hint)
        out.append((name, value.number()))
    return tuple(out)
