"""The C source of the closed loop: the model's generated C (the firmware's), the plant printed as a C
function of its own, and the loop that calls them (`templates/closed_loop.c.j2`).

Per sample i, with the measured state x̃_i = x_i + n_i (n_i seeded Gaussian noise):

    [estimator]    e_i, p_c = parameter_estimator_step(e_(i−1), x̃_i, u_(i−1), dt, p_0)   (_init at i = 0, p_c = p_0)
    [observer]     p̂_i, τ̂_i = observer_step(x̃_i, [u_(i−1)], p̂_(i−1), L, dt, p_c)   (observer_init at i = 0)
    law            u_i = controller(x̃_i, ξ_i, rows_i, [τ̂_i], p_c)  or computed_torque(q̃_i, q̃̇_i, rows_i, p_c)
    [compensator]  v_i, ξ_(i+1) = compensator_step((x̃_i, ξ_i), u_i, dt, p_c)           (else v_i = u_i)
    saturation     v_i ← min(max(v_i, u_min), u_max)
    plant          x_(i+1) = RK4^S (ẋ = f(x, v_i, p_plant, τ_ext,i)) over dt, h = dt / S

rows_i holds every other input of the law at sample i (reference jets, the stiffness jets), computed
in Python beforehand: they depend on the reference only. The source is one self-contained string (the
model's header inlined), so it can be compiled anywhere (`compiled.compile_source`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ...emit.codegen import _environment
from ...emit.cprinter import c_parameters, print_body, real_type
from ...errors import UserError
from ...families.load import LOAD_INPUT
from ...laws.estimation import INIT, STEP
from ...laws.state_estimator import INIT as STATE_INIT
from ...laws.state_estimator import STEP as STATE_STEP
from ...spec.outputs import PARAMS
from ...verify.ccompile import FunctionInfo

STATUS = {1: "the law", 2: "the momentum observer", 3: "the compensator step", 4: "the plant state",
          5: "the parameter estimator", 6: "the state estimator"}


@dataclass(frozen=True)
class LoopLayout:
    """Which generated functions the loop calls and the sizes of its vectors. `rows`: the law's inputs
    read from the per-sample rows, (name, size) in row order."""

    model: str
    precision: str
    law: str
    observer: bool
    compensate: bool  # the law reads the observer's estimate (else zeros)
    compensator: bool
    nx: int
    nu: int
    n: int
    n_xi: int
    nu_law: int
    rows: tuple[tuple[str, int], ...]
    np_ctrl: int
    np_plant: int
    n_hat: int
    n_e: int = 0  # the parameter estimator's state (0: none)
    n_y: int = 0  # the sensors' measurements (0: the law reads the state, plus its noise)
    n_s: int = 0  # the state estimator's state
    delay: int = 0  # samples from the law's output to the plant's input

    @property
    def n_row(self) -> int:
        return sum(size for _, size in self.rows)

    @property
    def sizes(self) -> tuple[int, ...]:
        return (self.nx, self.nu, self.n, self.n_xi, self.nu_law, self.n_row, self.np_ctrl, self.np_plant,
                self.n_hat, self.n_e, self.n_y, self.n_s, self.delay)

    @property
    def symbol(self) -> str:
        return f"{self.model}_closed_loop"


def as_plant(dynamics: ca.Function, n: int) -> ca.Function:
    """f(x, u, p, τ_ext) of a plant given as dynamics(x, u[, p]) (no load input: its τ_ext, n entries,
    is not read; a load needs the plant's M(q)⁻¹ τ_ext, as `simulate.plant.plant_ode` adds it)."""
    if dynamics.n_in() == 4:
        return dynamics
    if dynamics.n_in() not in (2, 3) or dynamics.n_out() != 1:
        raise ValueError(f"a plant is dynamics(x, u[, p]) -> dx, not {dynamics.n_in()} inputs, {dynamics.n_out()} outputs")
    x, u = ca.SX.sym("x", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    p = ca.SX.sym("p", dynamics.size1_in(2) if dynamics.n_in() == 3 else 0)
    dx = dynamics(*([x, u, p] if dynamics.n_in() == 3 else [x, u]))
    return ca.Function("plant_ode", [x, u, p, ca.SX.sym("tau_ext", n)], [dx], ["x", "u", "p", "tau_ext"], ["dx"])


def _refuse(model: str, what: str) -> UserError:
    return UserError(f"{model}: the C closed loop does not cover {what}",
                     hint="Simulate with the CVODES plant (leave out --plant c).")


def layout(model: str, precision: str, functions: dict[str, FunctionInfo], law: str, observer: bool,
           compensate: bool, plant: ca.Function, n: int, n_xi: int, delay: int = 0) -> LoopLayout:
    """The loop of the law `law` (`controller` or `computed_torque`) of a model's generated functions on
    the plant f(x, u, p, τ_ext); refused (UserError) where the functions are not of the shapes it calls."""
    if law not in ("controller", "computed_torque") and not law.startswith("controller_"):
        raise _refuse(model, f"the law {law} (the adaptive law's estimate is a state of its own)")
    nx, nu, np_plant = plant.size1_in(0), plant.size1_in(1), plant.size1_in(2)
    info = functions[law]
    state = 2 if law == "computed_torque" else 1
    if len(info.outputs) != 1 or any(c != 1 for _, _, c in info.inputs + info.outputs):
        raise _refuse(model, f"{law} with matrix inputs or several outputs")
    rows = tuple((name, r) for name, r, _ in info.inputs[state:] if name not in (PARAMS, LOAD_INPUT))
    params = [r for name, r, _ in info.inputs if name == PARAMS]
    n_hat = functions["observer_init"].outputs[0][1] if observer else 0
    nu_law = info.outputs[0][1]
    if n_xi == 0 and nu_law != nu:
        raise _refuse(model, f"a law of {nu_law} outputs on a plant of {nu} inputs")
    n_e = functions[INIT].outputs[0][1] if INIT in functions else 0
    n_y, n_s = (functions[STATE_STEP].inputs[1][1], functions[STATE_STEP].inputs[0][1]) if STATE_STEP in functions \
        else (0, 0)
    return LoopLayout(model, precision, law, observer, compensate, n_xi > 0, nx, nu, n, n_xi, nu_law, rows,
                      params[0] if params else 0, np_plant, n_hat, n_e, n_y, n_s, delay)


def _call(layout: LoopLayout, info: FunctionInfo, names: dict[str, str]) -> str:
    """`<symbol>_flat(...)` with each input and output given by its name (`names`), then the work array."""
    row_offsets, offset = {}, 0
    for name, size in layout.rows:
        row_offsets[name], offset = f"row + {offset}", offset + size
    arguments = []
    for name, _, _ in info.inputs + info.outputs:
        expression = names.get(name) or row_offsets.get(name)
        if expression is None:
            raise _refuse(layout.model, f"the input or output '{name}' of {info.name}")
        arguments.append(expression)
    return f"{info.symbol}_flat({', '.join(arguments + ['work'])})"


def _calls(layout: LoopLayout, functions: dict[str, FunctionInfo]) -> dict[str, str]:
    """The C calls of the law, the observer and the compensator, their arguments by input name."""
    common = {"x": "meas", PARAMS: "p_run" if layout.n_e else "p_ctrl_r", "dt": "dt_r"}
    law = common | {"q": "meas", "dq": f"meas + {layout.n}", LOAD_INPUT: "tau_hat" if layout.compensate else "zero_n",
                    functions[layout.law].outputs[0][0]: "u"}
    calls = {"law": _call(layout, functions[layout.law], law)}
    if layout.n_y:  # the state estimator: the law then reads x_hat from `meas`
        calls["state_init"] = _call(layout, functions[STATE_INIT], common | {"meas": "meas_y", "s": "s_est"})
        calls["state_step"] = _call(layout, functions[STATE_STEP], common | {
            "s": "s_est", "meas": "meas_y", "u_prev": "u_prev", "s_next": "s_next", "x_hat": "x_hat"})
    if layout.n_e:  # the estimator reads the controller's own values and gives the laws their estimate
        own = common | {PARAMS: "p_ctrl_r"}
        calls["estimator_init"] = _call(layout, functions[INIT], own | {"e": "e_state"})
        calls["estimator_step"] = _call(layout, functions[STEP], own | {
            "e": "e_state", "u": "u_prev", "e_next": "e_next", "params_hat": "p_run"})
    if layout.observer:
        calls["observer_init"] = _call(layout, functions["observer_init"], common | {"p_hat": "p_hat"})
        calls["observer_step"] = _call(layout, functions["observer_step"], common | {
            "u": "u_prev", "p_hat": "p_hat", "L": "gains_r", "p_hat_next": "p_hat_next", LOAD_INPUT: "tau_hat"})
    if layout.compensator:
        step = functions["compensator_step"]  # (x, w, dt[, params]) -> (the plant's input, ξ_next)
        calls["compensator"] = _call(layout, step, common | {
            step.inputs[1][0]: "u", step.outputs[0][0]: "plant_u", step.outputs[1][0]: "xi_next"})
    return calls


def _sensing_context(layout: LoopLayout, prefix: str, sensing: tuple | None) -> dict:
    """The template's sensor model: h(x, p_plant) printed, the quantization steps and noise per entry, the
    input delay's ring buffer (`sensing`: (h, steps, stds) of `simulate.sensing.Sensing.for_c`)."""
    context = {"n_y": layout.n_y, "n_s": layout.n_s, "delay": layout.delay, "n_y_alloc": max(1, layout.n_y),
               "n_s_alloc": max(1, layout.n_s), "queue_alloc": max(1, layout.delay * layout.nu)}
    if not layout.n_y:
        return context
    measure, steps, stds = sensing
    signature, declarations, lines, call = _printed(measure, f"{prefix}_measure", ("x", "p_plant"), "y")
    return context | {"measure_signature": signature, "measure_declarations": declarations, "measure_lines": lines,
                      "measure_symbol": f"{prefix}_measure", "measure_call": call,
                      "y_step": ", ".join(repr(float(v)) for v in steps), "y_std": ", ".join(repr(float(v)) for v in stds)}


def _inlined(model_c: str, model_h: str, model: str) -> str:
    """The model's C with its header in place of `#include "<model>.h"`: one translation unit."""
    include = f'#include "{model}.h"'
    if include not in model_c.splitlines():
        raise RuntimeError(f"{model}.c does not include its header")  # a vsagen bug, not input
    return model_c.replace(include, model_h, 1)


def _printed(function: ca.Function, symbol: str, buffers: tuple[str, ...], written: str):
    """(signature, declarations, lines, call arguments) of `function` printed in double as `symbol`."""
    printed = print_body(ca.Function(symbol, function.sx_in(), function.call(function.sx_in())), "double", "double")
    call = [buffers[k] for k in printed.inputs_read] + [written] * len(printed.outputs_written)
    return f"static void {symbol}({c_parameters(printed)})", printed.declarations, printed.lines, ", ".join(call)


def harness_source(layout: LoopLayout, functions: dict[str, FunctionInfo], model_c: str, model_h: str,
                   plant: ca.Function, sensing: tuple | None = None) -> str:
    """The loop's C: `_POSIX_C_SOURCE` (clock_gettime), the model's C (only the functions called: its
    `<MODEL>_SELECT`, `<MODEL>_WITH_<FN>`), the plant as
    `<model>_closed_loop_plant` (printed in double by `emit.cprinter`), the loop `<model>_closed_loop`
    and `<model>_closed_loop_sizes`."""
    plant = plant.expand() if plant.is_a("MXFunction") else plant
    prefix = layout.symbol
    signature, declarations, lines, call = _printed(plant, f"{prefix}_plant", ("x", "u", "p", "tau_ext"), "dx")
    real = real_type(layout.model)
    upper = layout.model.upper()
    called = [layout.law] + ([INIT, STEP] if layout.n_e else []) + ([STATE_INIT, STATE_STEP] if layout.n_y else []) \
        + (["observer_init", "observer_step"] if layout.observer else []) \
        + (["compensator_step"] if layout.compensator else [])
    select = "".join(f"#define {upper}_{name}\n" for name in ["SELECT"] + [f"WITH_{c.upper()}" for c in called])
    context = {
        "model": layout.model, "precision": layout.precision, "prefix": prefix, "observer": layout.observer,
        "compensator": layout.compensator, "model_source": "#define _POSIX_C_SOURCE 199309L\n" + select
        + _inlined(model_c, model_h, layout.model),
        "plant_signature": signature, "plant_symbol": f"{prefix}_plant",
        "plant_declarations": declarations, "plant_lines": lines, "plant_call": call, "sizes": layout.sizes, "real": real,
        "nx": layout.nx, "nu": layout.nu, "n": layout.n, "n_xi": layout.n_xi, "nu_law": layout.nu_law,
        "n_row": layout.n_row, "np_ctrl": layout.np_ctrl, "n_hat": layout.n_hat,
        "n_meas": layout.nx + layout.n_xi, "n_row_alloc": max(1, layout.n_row), "np_ctrl_alloc": max(1, layout.np_ctrl),
        "n_xi_alloc": max(1, layout.n_xi), "n_hat_alloc": max(1, layout.n_hat), "n_e": layout.n_e,
        "n_e_alloc": max(1, layout.n_e),
        "work": f"{layout.model.upper()}_SZ_WORK_MAX",
    } | _calls(layout, functions) | _sensing_context(layout, prefix, sensing)
    return _environment().get_template("closed_loop.c.j2").render(context)
