"""Print a CasADi SX Function as a C function body, for double or true single precision.

CasADi's own printer keeps double literals and double libm calls when ``casadi_real`` is
float. Owning the printer fixes that: every constant is printed as a literal of the target
precision (``0.5`` / ``0.5f``) and every math call in its matching form (``sin`` / ``sinf``),
so the float build is clean under ``-Wdouble-promotion -Wfloat-conversion``.

The body walks the SX algorithm (`Function.instruction_*`) in the order `schedule` gives (few
values live at once) and emits one assignment per operation. Temporaries are scalar locals
(`w3`), not slots of CasADi's work array (`w[3]`, what this printer emitted before): locals let
the compiler keep values in registers. The outputs are stored after the body, one branch per
output (`if (r0) {...}`), so the body is one basic block. Measured on panda_elastic's controller
under qemu at -O2 (`vsagen firmware-report`), work array in CasADi's order -> locals in this order:
Cortex-M7 38,422 -> 29,890 instructions per call, stack 4,808 -> 4,304 B, work 5,776 -> 56 B
(the outputs only), flash 153 -> 120 KB; Cortex-M4F (float) 35,095 -> 28,005 instructions, stack
3,056 -> 2,288 B, work 2,888 -> 28 B.

Slots are assigned here, not taken from CasADi: constants are printed inline as literals,
inputs are read in place (``x0[3]``), and a slot is freed after the last use of its value
and reused lowest-index first (a deterministic linear scan), which keeps the number of
locals at the maximum number of simultaneously live intermediate values.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import casadi as ca
import numpy as np

_UNARY_CALLS = {
    ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos",
    ca.OP_ATAN: "atan", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_TANH: "tanh",
    ca.OP_ASINH: "asinh", ca.OP_ACOSH: "acosh", ca.OP_ATANH: "atanh", ca.OP_EXP: "exp",
    ca.OP_LOG: "log", ca.OP_SQRT: "sqrt", ca.OP_FABS: "fabs", ca.OP_FLOOR: "floor",
    ca.OP_CEIL: "ceil", ca.OP_ERF: "erf", ca.OP_EXPM1: "expm1", ca.OP_LOG1P: "log1p",
}
_BINARY_CALLS = {
    ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_ATAN2: "atan2", ca.OP_FMIN: "fmin",
    ca.OP_FMAX: "fmax", ca.OP_HYPOT: "hypot", ca.OP_FMOD: "fmod", ca.OP_COPYSIGN: "copysign",
}
_BINARY_OPERATORS = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARISONS = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!=", ca.OP_AND: "&&", ca.OP_OR: "||"}


_OTHER = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_INV, ca.OP_ASSIGN,
          ca.OP_NOT, ca.OP_SIGN, ca.OP_IF_ELSE_ZERO}
_KNOWN = set(_UNARY_CALLS) | set(_BINARY_CALLS) | set(_BINARY_OPERATORS) | set(_COMPARISONS) | _OTHER


class UnsupportedOperation(RuntimeError):
    """The SX graph holds an operation this printer does not emit (a vsagen bug, not user input)."""


def literal(value: float, precision: str) -> str:
    """A C literal of `value` that round-trips in the target precision."""
    if not np.isfinite(value):
        raise UnsupportedOperation(f"non-finite constant {value} in the expression graph")
    if precision == "float":
        text = str(np.float32(value))
        suffix = "f"
    else:
        text = repr(float(value))
        suffix = ""
    if "." not in text and "e" not in text:
        text += ".0"
    return text + suffix


@dataclass(frozen=True)
class PrintedBody:
    """C statements of one function and what they use."""

    lines: tuple[str, ...]
    live: int  # the most intermediate values live at once: the locals w0, w1, ...
    declarations: tuple[str, ...]  # their declarations
    inputs_read: tuple[int, ...]
    outputs_written: tuple[int, ...]
    max_input_size: int  # largest nnz of an input read (for the all-zero stand-in of a NULL arg)


LOCALS_PER_LINE = 16


def c_parameters(printed) -> str:
    """The C parameters of a printed body: its input pointers x<i>, then its output pointers r<o>."""
    names = [f"const casadi_real* x{i}" for i in printed.inputs_read]
    names += [f"casadi_real* r{o}" for o in printed.outputs_written]
    return ", ".join(names) or "void"


@dataclass(frozen=True)
class _Graph:
    """The SX algorithm as values: one per defining instruction, `uses` its operand values (constants
    and inputs are operand text instead, in `operand`); `order` lists the printed ones topologically."""
    ops: dict[int, int]
    outs: list[tuple[int, ...]]
    uses: dict[int, tuple[int, ...]]  # every instruction that is printed (operations and outputs)
    operand: dict[int, str]
    inputs_read: tuple[int, ...]
    max_input: int
    order: tuple[int, ...]


def _graph(function: ca.Function, precision: str) -> _Graph:
    n = function.n_instructions()
    ops = [function.instruction_id(k) for k in range(n)]
    ins = [function.instruction_input(k) for k in range(n)]
    outs = [tuple(function.instruction_output(k)) for k in range(n)]
    operand: dict[int, str] = {}
    register_value: dict[int, int] = {}  # CasADi's register -> the value it holds now
    uses: dict[int, tuple[int, ...]] = {}
    inputs_read: set[int] = set()
    max_input = 0
    for k in range(n):
        op = ops[k]
        if op == ca.OP_INPUT:
            inputs_read.add(ins[k][0])
            max_input = max(max_input, function.nnz_in(ins[k][0]))
            operand[k] = f"x{ins[k][0]}[{ins[k][1]}]"
        elif op == ca.OP_CONST:
            operand[k] = _operand_literal(function.instruction_constant(k), precision)
        if op in (ca.OP_INPUT, ca.OP_CONST):
            register_value[outs[k][0]] = k
            continue
        if op not in _KNOWN:
            raise UnsupportedOperation(f"operation code {op} in function '{function.name()}' has no C form here")
        regs = (ins[k][0],) if op == ca.OP_OUTPUT else tuple(ins[k][:arity(op)])
        uses[k] = tuple(register_value[r] for r in regs)
        if op != ca.OP_OUTPUT:
            register_value[outs[k][0]] = k
    codes = dict(enumerate(ops))
    order = _shared_reciprocals(codes, uses, operand, n)
    _constant_reciprocals(function, codes, uses, operand, precision)
    return _Graph(codes, outs, uses, operand, tuple(sorted(inputs_read)), max_input, order)


def _shared_reciprocals(ops: dict[int, int], uses: dict[int, tuple[int, ...]], operand: dict[int, str],
                        n: int) -> tuple[int, ...]:
    """Rewrite x_j / d (j = 1..m, d not a constant) as x_j * r with r = 1 / d, when m ≥ 2 or the graph
    has r already; returns the topological order of the printed values, r right after d's definition.

    CasADi simplifies x * (1/d) back to x / d, so an LDLᵀ solve written with D⁻¹ costs one division
    per pivot per right-hand side in its graph. A division takes 13 cycles on this host's x86-64 (4
    of issue), about 30 on a Cortex-M7 in double and 14 on an M4F in float, a multiplication 3 / 1-2
    / 1, so sharing the reciprocal is the cheaper program (measured, gcc -O3 -DNDEBUG, panda_elastic's
    α: 49 divisions -> 7 and 7 by constants, 1,709 -> 1,671 ns). A quotient then rounds twice (≤ 2
    units in the last place instead of ≤ 1). Constant divisors: `_constant_reciprocals`."""
    divisions: dict[int, list[int]] = {}
    inverse: dict[int, int] = {}
    for k in sorted(uses):
        if ops[k] == ca.OP_DIV and ops[uses[k][1]] != ca.OP_CONST:
            divisions.setdefault(uses[k][1], []).append(k)
        elif ops[k] == ca.OP_INV:
            inverse.setdefault(uses[k][0], k)
    moved: dict[int, int] = {}  # divisor -> its reciprocal, printed right after the divisor
    for d, quotients in divisions.items():
        if d not in inverse and len(quotients) < 2:
            continue
        if d not in inverse:
            inverse[d] = n + len(moved)
            ops[inverse[d]], uses[inverse[d]] = ca.OP_INV, (d,)
        moved[d] = inverse[d]
        for k in quotients:
            ops[k], uses[k] = ca.OP_MUL, (uses[k][0], inverse[d])
    late = set(moved.values())
    order = [moved[d] for d in sorted(moved) if d in operand]  # reciprocals of inputs first
    for k in sorted(uses):
        if k < n and k not in late:
            order += [k] + ([moved[k]] if k in moved else [])
    return tuple(order)


def _constant_reciprocals(function: ca.Function, ops: dict[int, int], uses: dict[int, tuple[int, ...]],
                          operand: dict[int, str], precision: str) -> None:
    """Rewrite x / c for a constant c as x * (1/c), 1/c rounded once here to the target precision,
    where 1/c is a normal number of it (so x / 0.4 prints as x * 2.5): on a Cortex-M7 a double
    division takes about 30 cycles and a multiplication 3 (14 and 1 in float on an M4F); the
    quotient rounds twice (≤ 2 units in the last place). Divisions by the motor inertias, for
    one, are in every law of the elastic families."""
    tiny, huge = (np.finfo(np.float32).tiny, np.finfo(np.float32).max) if precision == "float" else (
        np.finfo(float).tiny, np.finfo(float).max)
    for k in sorted(uses):
        if ops[k] != ca.OP_DIV or ops[uses[k][1]] != ca.OP_CONST:
            continue
        c = function.instruction_constant(uses[k][1])
        if c != 0 and tiny <= abs(1.0 / c) <= huge:
            key = -1 - len(operand)  # operand ids below 0 are the printer's own constants
            operand[key] = _operand_literal(1.0 / c, precision)
            ops[k], uses[k] = ca.OP_MUL, (uses[k][0], key)


def _operand_literal(value: float, precision: str) -> str:
    text = literal(value, precision)
    return f"({text})" if text.startswith("-") else text


def schedule(graph: _Graph) -> list[int]:
    """An order of the printed instructions with few values live at once (Sethi–Ullman on the DAG).

    Each value gets the label ℓ = max_i (ℓ_(i) + i) over its operands sorted by decreasing label
    (ℓ = 1 for a value of inputs and constants only): the registers that evaluating it as a tree
    needs. The outputs are printed in CasADi's order, each after its operands depth first, the
    operand of larger label first, so that the values it holds while evaluating the other are
    few. A value shared by several outputs is computed where it is first needed. Every value is
    still computed by the same operation from the same operands (`_shared_reciprocals` aside): the
    schedule changes no result."""
    label: dict[int, int] = {}
    operands = {k: [v for v in dict.fromkeys(used) if v in graph.uses] for k, used in graph.uses.items()}
    for k in graph.order:
        needs = sorted((label[v] for v in operands[k]), reverse=True)
        label[k] = max([1] + [need + i for i, need in enumerate(needs)])
    order: list[int] = []
    done: set[int] = set()
    for root in (k for k in graph.order if graph.ops[k] == ca.OP_OUTPUT):
        stack = [(root, False)]
        while stack:  # iterative depth-first post-order
            k, expanded = stack.pop()
            if k in done:
                continue
            if expanded:
                done.add(k)
                order.append(k)
                continue
            stack.append((k, True))
            for v in sorted(operands[k], key=lambda v: label[v]):  # pushed last = visited first
                if v not in done:
                    stack.append((v, False))
    return order


def print_body(function: ca.Function, precision: str, outputs_given: bool = False) -> PrintedBody:
    """The statements of `function` in `schedule`'s order, its temporaries scalar locals (`w3`).

    With `outputs_given` (a body only ever called with every output pointer set: a step of a composed
    function) each output entry is stored as soon as it is known, so it need not stay live to the end
    (the sampled controller's prediction, 63 outputs: 80 B less Cortex-M7 stack than its whole law)."""
    suffix = "f" if precision == "float" else ""
    one, zero = literal(1.0, precision), literal(0.0, precision)
    graph = _graph(function, precision)
    order = schedule(graph)
    last_use: dict[int, int] = {}
    for position, k in enumerate(order):  # an output's value stays live to the end, where it is stored
        for v in graph.uses[k]:
            at_end = graph.ops[k] == ca.OP_OUTPUT and not outputs_given
            last_use[v] = max(last_use.get(v, -1), len(order) if at_end else position)
    slot: dict[int, int] = {}
    free: list[int] = []
    size = 0
    lines: list[str] = []
    stores: dict[int, dict[int, str]] = {o: {} for o in range(function.n_out())}

    def text(v: int) -> str:
        return graph.operand[v] if v in graph.operand else f"w{slot[v]}"

    for position, k in enumerate(order):
        op, used = graph.ops[k], graph.uses[k]
        args = [text(v) for v in used]
        for v in set(used):
            if last_use[v] == position and v in slot:
                heapq.heappush(free, slot[v])
        if op == ca.OP_OUTPUT:
            o, nz = graph.outs[k]
            stores[o][nz] = args[0]
            if outputs_given:
                lines.append(f"r{o}[{nz}] = {args[0]};")
            continue
        rhs = _rhs(op, args, suffix, one, zero, function, k)
        slot[k] = heapq.heappop(free) if free else size
        size = max(size, slot[k] + 1)
        if k not in last_use:  # never read again: free at once
            heapq.heappush(free, slot[k])
        lines.append(f"w{slot[k]} = {rhs};")

    written = tuple(o for o in range(function.n_out()) if function.nnz_out(o))
    for o in written:  # one branch per output, after the body: the body is one basic block
        if outputs_given:
            lines += [f"r{o}[{nz}] = {zero};" for nz in range(function.nnz_out(o)) if nz not in stores[o]]
            continue
        lines.append(f"if (r{o}) {{")
        lines += [f"  r{o}[{nz}] = {stores[o].get(nz, zero)};" for nz in range(function.nnz_out(o))]
        lines.append("}")
    names = [f"w{i}" for i in range(size)]
    declarations = tuple(f"casadi_real {', '.join(names[i:i + LOCALS_PER_LINE])};"
                         for i in range(0, len(names), LOCALS_PER_LINE))
    return PrintedBody(tuple(lines), size, declarations, graph.inputs_read, written, graph.max_input)


def arity(op: int) -> int:
    return 2 if (op in _BINARY_OPERATORS or op in _BINARY_CALLS or op in _COMPARISONS
                 or op == ca.OP_IF_ELSE_ZERO) else 1


def _rhs(op: int, a: list[str], suffix: str, one: str, zero: str, function: ca.Function, k: int) -> str:
    if op in _BINARY_OPERATORS:
        return f"{a[0]} {_BINARY_OPERATORS[op]} {a[1]}"
    if op in _UNARY_CALLS:
        return f"{_UNARY_CALLS[op]}{suffix}({a[0]})"
    if op in _BINARY_CALLS:
        return f"{_BINARY_CALLS[op]}{suffix}({a[0]}, {a[1]})"
    if op in _COMPARISONS:
        return f"(casadi_real)({a[0]} {_COMPARISONS[op]} {a[1]})"
    if op == ca.OP_NEG:
        return f"-{a[0]}"
    if op == ca.OP_SQ:
        return f"{a[0]} * {a[0]}"
    if op == ca.OP_TWICE:
        return f"{a[0]} + {a[0]}"
    if op == ca.OP_INV:
        return f"{one} / {a[0]}"
    if op == ca.OP_ASSIGN:
        return a[0]
    if op == ca.OP_NOT:
        return f"(casadi_real)(!{a[0]})"
    if op == ca.OP_SIGN:
        return f"({a[0]} > {zero} ? {one} : ({a[0]} < {zero} ? -{one} : {zero}))"
    if op == ca.OP_IF_ELSE_ZERO:
        return f"({a[0]} != {zero} ? {a[1]} : {zero})"
    raise UnsupportedOperation(f"operation code {op} in function '{function.name()}' has no C form here")
