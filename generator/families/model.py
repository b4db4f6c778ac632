"""The typed result of a family builder: CasADi functions plus the layout that names their data."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..linearize.zero_dynamics import ZeroDynamics
from ..spec.outputs import jet_names
from ..spec.schema import ModelSpec


@dataclass(frozen=True)
class Block:
    """A named slice [offset, offset + size) of a stacked vector such as x or z."""

    name: str
    offset: int
    size: int


def stack(*blocks: tuple[str, int]) -> tuple[Block, ...]:
    """Blocks laid end to end: stack(("q", n), ("dq", n))."""
    out, offset = [], 0
    for name, size in blocks:
        out.append(Block(name, offset, size))
        offset += size
    return tuple(out)


@dataclass(frozen=True)
class Step:
    """One call of a composed function (`compose`): `function` on the values named `arguments` (the
    composed function's inputs or earlier steps' results, in `function`'s input order), its outputs
    named `results`. With a `callee` the call is of that generated function's C body (printed once
    however often it is called); without one the step is printed as a body of the composed function."""

    function: ca.Function
    arguments: tuple[str, ...]
    results: tuple[str, ...]
    callee: str | None = None


@dataclass(frozen=True)
class GeneratedFunction:
    """One function to emit. `equation` is the math it computes, printed in the header.

    `guard` (if any) has the same inputs and one output per domain condition, named by the
    status it returns: every entry must be > 0 for the flat API to evaluate the function
    (k_i > 0, |γ_i| above a threshold, a solvable inversion, …). NaN fails it too.
    """

    name: str
    function: ca.Function
    equation: str
    guard: ca.Function | None = None
    float_guard: ca.Function | None = None  # where a condition depends on the precision (a tolerance)
    steps: tuple[Step, ...] = ()  # when given, the C calls these in order (`function` is them inlined)

    def guard_for(self, precision: str) -> ca.Function | None:
        """The domain check of the build in `precision`."""
        return self.float_guard if precision == "float" and self.float_guard is not None else self.guard

    @property
    def inputs(self) -> tuple[tuple[str, int, int], ...]:
        f = self.function
        return tuple((f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in()))

    @property
    def outputs(self) -> tuple[tuple[str, int, int], ...]:
        f = self.function
        return tuple((f.name_out(i), f.size1_out(i), f.size2_out(i)) for i in range(f.n_out()))


OWN_CONTROLLER = "controller_feedback_linearization"  # feedback linearization where `controller` is another law


@dataclass(frozen=True)
class BuiltModel:
    spec: ModelSpec
    layout: tuple[tuple[str, tuple[Block, ...]], ...]  # ("x", blocks), ("u", ...), ...
    functions: tuple[GeneratedFunction, ...]
    notes: tuple[str, ...] = ()
    linearization: tuple[str, ...] = ()  # the linearize stage's report, for `vsagen info`
    chains: tuple[tuple[str, tuple[int, ...]], ...] = ()  # output blocks of z: (name, per-component relative degree)
    frames: tuple[str, ...] = ()  # links whose frames forward_kinematics and jacobian give, in order
    extension: tuple[dict, ...] = ()  # the dynamic extension's steps (DESIGN 8.2), empty without one
    plant: ca.Function | None = None  # with an extension: the physical plant dx = f(x, u[, p]) before it (not emitted)
    xi_inputs: tuple[int, ...] = ()  # per compensator state: the plant input it equals (ξ = u_j), or −1
    modes: dict | None = None  # the elastic modes and the recommended control rate (`families.modes`)
    disturbance: dict | None = None  # where an external joint torque reaches the outputs (`families.disturbance`)
    link_force: ca.Function | None = None  # F(x, u[, p]) with M q̈ + N = F + τ_ext: the momentum observer's model
    zero_dynamics: ZeroDynamics | None = None  # input-output linearization: the zero dynamics at sample equilibria
    laws: tuple = ()  # the laws stage's records (`laws.law.Law`) of the laws beside the family's own
    estimator: dict | None = None  # the state estimator's design figures (`laws.state_estimator`), with sensors

    def generated(self, name: str) -> GeneratedFunction:
        for generated in self.functions:
            if generated.name == name:
                return generated
        raise KeyError(name)

    def function(self, name: str) -> ca.Function:
        return self.generated(name).function

    def has(self, name: str) -> bool:
        return any(g.name == name for g in self.functions)

    @property
    def own_law(self) -> str:
        """The generated function of the family's own law: `computed_torque` on a rigid arm (but with declared
        outputs), else `controller`,
        or `controller_feedback_linearization` once the laws stage made another declared law `controller`."""
        if self.spec.family == "rigid" and self.has("computed_torque"):  # (declared outputs: feedback linearization)
            return "computed_torque"
        return OWN_CONTROLLER if self.has(OWN_CONTROLLER) else "controller"

    @property
    def linearizing_law(self) -> str:
        """The feedback-linearization law's function (sampled where a rate is known): `controller`, or
        `controller_feedback_linearization` once the laws stage made another declared law `controller`."""
        return OWN_CONTROLLER if self.has(OWN_CONTROLLER) else "controller"

    @property
    def z_map(self) -> tuple[dict, ...]:
        """One entry per element of z: z[k] = d^order/dt^order y_output[component] (DESIGN 8.1).
        Ψ stacks, block after block, each output's derivatives order by order, the order-j part
        holding the components whose relative degree exceeds j."""
        return tuple({"output": name, "component": i, "order": j} for name, degrees in self.chains
                     for j in range(max(degrees)) for i in range(len(degrees)) if degrees[i] > j)

    @property
    def top_map(self) -> tuple[dict, ...]:
        """One entry per row of alpha and decoupling: the top derivative y^(r) that α + Q u gives."""
        return tuple({"output": name, "component": i, "order": degree}
                     for name, degrees in self.chains for i, degree in enumerate(degrees))

    @property
    def jet_positions(self) -> dict[str, tuple[str, int]]:
        """The reference-jet input names of the controller and feedforward (q_d, dq_d, …, k_d, …):
        name -> (output block, derivative order)."""
        return {jet: (block, j) for block, degrees in self.chains for j, jet in enumerate(jet_names(block, max(degrees)))}

    @property
    def extra_state(self) -> tuple[tuple, ...]:
        """Blocks of x beyond the family's physical state (the compensator states of an extension):
        (name, size), and for the extension's `xi` block the plant input each entry equals (or −1)."""
        layout = dict(self.layout)
        physical = {"q", "dq", "theta", "dtheta", "k", "dk", "p", "dp", "s", "ds"}
        return tuple((b.name, b.size) + ((self.xi_inputs,) if b.name == "xi" and self.xi_inputs else ())
                     for b in layout["x"] if b.name not in physical)

    @property
    def parameter_defaults(self) -> tuple[float, ...]:
        return tuple(v for _, v in self.spec.runtime_parameters)


def tracking_gains(model: BuiltModel) -> dict[str, tuple[tuple[float, ...], ...]]:
    """Per output block, P_j per order j (one entry per component) of v = y_d^(r) + Σ_j P_j (y_d^(j) − y^(j)):
    the joint gains for the family's q, the stiffness gains for k or sigma; the components of
    declared outputs take the tracking gains' entries in order (entry i for the i-th component of y)."""
    spec = model.spec
    stiffness = spec.stiffness_gains.coefficients if spec.stiffness_gains else ()
    if not spec.outputs:
        return {name: spec.gains.coefficients if name == "q" else stiffness for name, _ in model.chains}
    gains, offset = {}, 0
    for name, degrees in model.chains:
        if name in ("k", "sigma"):
            gains[name] = stiffness
            continue
        gains[name] = tuple(order[offset:offset + len(degrees)] for order in spec.gains.coefficients)
        offset += len(degrees)
    return gains


# Domain statuses of the flat API (after 0 ok, 1 non-finite input, 2 non-finite output, 3 a NULL argument)
GUARD_STATUSES = {"nonpositive_stiffness": 4, "singular_decoupling": 5, "outside_domain": 6, "not_converged": 7}
# A stiffness (vsa k, antagonistic sigma) at or below this is treated as zero by the guards: the
# control laws divide by it, and k = 1e-300 gave torques of 1e304 with status 0 (issue 9 fuzzing).
STIFFNESS_MIN = 1e-9


def make_function(name: str, inputs: list[tuple[str, ca.SX]], outputs: list[tuple[str, ca.SX]],
                  equation: str, guards: list[tuple[str, ca.SX | dict[str, ca.SX]]] = (),
                  cse: bool = True) -> GeneratedFunction:
    """A dense SX Function with named inputs and outputs, CSE-reduced unless `cse` is False (outputs
    built only from calls of CSE-reduced Functions: CasADi's cse costs ~3 µs per node, 20 ms for the
    Panda's α, and finds nothing there), and its guard function.
    A guard entry may be a dict precision -> expression (a tolerance at the precision's resolution):
    the double and float builds then get guard functions of their own."""
    in_names, in_symbols = [n for n, _ in inputs], [s for _, s in inputs]
    function = ca.Function(name, in_symbols, [ca.densify(e) for _, e in outputs], in_names,
                           [n for n, _ in outputs], {"cse": cse})
    unknown = [status for status, _ in guards if status not in GUARD_STATUSES]
    assert not unknown, f"unknown guard statuses {unknown}"

    def guard(precision: str) -> ca.Function:
        entries = [e[precision] if isinstance(e, dict) else e for _, e in guards]
        return ca.Function(f"{name}_guard", in_symbols, [ca.densify(e) for e in entries], in_names,
                           [status for status, _ in guards], {"cse": True})
    per_precision = any(isinstance(e, dict) for _, e in guards)
    return GeneratedFunction(name, function, equation, guard("double") if guards else None,
                             guard("float") if per_precision else None)


def make_functions(definitions: list[tuple]) -> tuple[GeneratedFunction, ...]:
    """make_function(*d) for every definition, after one cse of all their outputs together: functions
    of the same symbols share most of their graph (ψ, α, the laws), and CasADi's cse costs ~5 µs per
    node it visits, so once for the union instead of once per function (the Panda elastic's 7: 85 ms
    instead of 157)."""
    merged = iter(ca.cse([ca.densify(e) for d in definitions for _, e in d[2]]))
    return tuple(make_function(d[0], d[1], [(name, next(merged)) for name, _ in d[2]], *d[3:], cse=False)
                 for d in definitions)


def compose(name: str, inputs: list[tuple[str, ca.SX]], steps: list[Step], outputs: list[str], equation: str,
            guards: Callable[[dict[str, ca.SX]], list] = lambda values: []) -> GeneratedFunction:
    """`name` as the calls `steps`, in order: y = s_k(values named by its arguments), the results
    joining the named values; `outputs` name the results that are the function's outputs, and
    `guards(values)` gives its domain conditions (as for `make_function`). The Function (CasADi's
    export, the checks, the simulator) is the composition inlined; the emitter prints the calls, so
    a law evaluated twice (the sampled controller) or a function another contains (the observer's
    step contains its start) is compiled once."""
    values = dict(inputs)
    for step in steps:
        f = step.function
        assert len(step.arguments) == f.n_in() and len(step.results) == f.n_out(), f"{name}: {f.name()}'s arity"
        assert all(f.sparsity_out(o).is_dense() for o in range(f.n_out())), f"{name}: {f.name()} has sparse outputs"
        assert not set(step.results) & set(values), f"{name}: a step of {f.name()} redefines a value"
        values.update(zip(step.results, step.function.call([values[a] for a in step.arguments])))
    generated = make_function(name, inputs, [(o, values[o]) for o in outputs], equation, guards(values), cse=False)
    return dataclasses.replace(generated, steps=tuple(steps))
