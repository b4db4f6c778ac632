"""Print a CasADi SX Function as a C function body, for double or true single precision.

CasADi's own printer keeps double literals and double libm calls when ``casadi_real`` is
float, and its ``casadi_real`` is one global name per translation unit. Owning the printer fixes
both: every value has the model's own scalar type ``<model>_real`` (`real_type`, a typedef in its
header), every constant is printed as a literal of the target precision (``0.5`` / ``0.5f``) and
every math call in its matching form (``sin`` / ``sinf``), so the float build is clean under ``-Wdouble-promotion -Wfloat-conversion``.

The body walks the SX algorithm (`Function.instruction_*`) in the order `schedule` gives (few
values live at once) and emits one assignment per operation. Temporaries are scalar locals
(`w3`), not slots of CasADi's work array (`w[3]`, what this printer emitted before): locals let
the compiler keep values in registers. The outputs are stored after the operations they share, one
branch per output (`if (r0) {...}`) that also holds the operations only that output needs when they
are many, so a caller passing NULL for an output skips them. Measured on panda_elastic's controller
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

from ..families.tape import algorithm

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
_INPUT, _OUTPUT, _CONST = ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST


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
    real: str  # the C type of its values (`real_type`)
    null_outputs: bool = True  # a caller may pass NULL for an output (it is stored under `if (r<o>)`)


LOCALS_PER_LINE = 16


def real_type(model: str) -> str:
    """The C scalar type of a model's values, `<model>_real`: its header typedefs it to double or float,
    so headers of two precisions declare their functions with two types in one translation unit."""
    return f"{model}_real"


def int_type(model: str) -> str:
    """The model's name for CasADi's integer type (`casadi_int`, long long int), `<model>_int`."""
    return f"{model}_int"


def c_parameters(printed) -> str:
    """The C parameters of a printed body: its input pointers x<i>, then its output pointers r<o>."""
    names = [f"const {printed.real}* x{i}" for i in printed.inputs_read]
    names += [f"{printed.real}* r{o}" for o in printed.outputs_written]
    return ", ".join(names) or "void"


@dataclass(frozen=True)
class _Graph:
    """The SX algorithm as values: one per defining instruction, `uses` its operand values (constants
    and inputs are operand text instead, in `operand`)."""
    ops: list[int]
    outs: list[tuple[int, ...]]
    uses: dict[int, tuple[int, ...]]  # every instruction that is printed (operations and outputs)
    operand: dict[int, str]
    inputs_read: tuple[int, ...]
    max_input: int


def _graph(function: ca.Function, precision: str) -> _Graph:
    ops, ins, outs_lists = algorithm(function)
    outs = [tuple(o) for o in outs_lists]
    operand: dict[int, str] = {}
    register_value: dict[int, int] = {}  # CasADi's register -> the value it holds now
    uses: dict[int, tuple[int, ...]] = {}
    inputs_read: set[int] = set()
    max_input = 0
    for k, op in enumerate(ops):
        if op == _INPUT:
            inputs_read.add(ins[k][0])
            max_input = max(max_input, function.nnz_in(ins[k][0]))
            operand[k] = f"x{ins[k][0]}[{ins[k][1]}]"
            register_value[outs[k][0]] = k
            continue
        if op == _CONST:
            text = literal(function.instruction_constant(k), precision)
            operand[k] = f"({text})" if text.startswith("-") else text
            register_value[outs[k][0]] = k
            continue
        count = ARITY.get(op)
        if count is None:
            raise UnsupportedOperation(f"operation code {op} in function '{function.name()}' has no C form here")
        regs = ins[k]
        if op == _OUTPUT:
            uses[k] = (register_value[regs[0]],)
            continue
        uses[k] = (register_value[regs[0]], register_value[regs[1]]) if count == 2 else (register_value[regs[0]],)
        register_value[outs[k][0]] = k
    return _Graph(ops, outs, uses, operand, tuple(sorted(inputs_read)), max_input)


def schedule(graph: _Graph) -> list[int]:
    """An order of the printed instructions with few values live at once (Sethi–Ullman on the DAG).

    Each value gets the label ℓ = max_i (ℓ_(i) + i) over its operands sorted by decreasing label
    (ℓ = 1 for a value of inputs and constants only): the registers that evaluating it as a tree
    needs. The outputs are printed in CasADi's order, each after its operands depth first, the
    operand of larger label first, so that the values it holds while evaluating the other are
    few. A value shared by several outputs is computed where it is first needed. Every value is
    still computed by the same operation from the same operands: the results are bitwise equal."""
    uses = graph.uses  # in CasADi's order, which is topological
    label: dict[int, int] = {}
    operands: dict[int, tuple[int, ...]] = {}
    for k, used in uses.items():
        if len(used) == 2 and used[0] != used[1]:
            a, b = used
            if a in uses and b in uses:
                la, lb = label[a], label[b]
                operands[k] = (a, b) if la <= lb else (b, a)  # by label, ties in operand order
                label[k] = max(la, lb) if la != lb else la + 1
                continue
            used = (a,) if a in uses else (b,) if b in uses else ()
        elif used[0] not in uses:
            used = ()
        operands[k] = used[:1]
        label[k] = label[used[0]] if used else 1
    order: list[int] = []
    done: set[int] = set()
    ops = graph.ops
    for root in uses:
        if ops[root] != _OUTPUT:
            continue
        stack = [(root, False)]
        while stack:  # iterative depth-first post-order, the operand of larger label visited first
            k, expanded = stack.pop()
            if k in done:
                continue
            if expanded:
                done.add(k)
                order.append(k)
                continue
            stack.append((k, True))
            for v in operands[k]:
                if v not in done:
                    stack.append((v, False))
    return order


# An output whose own operations (read by no other output) number at least this is computed inside
# its `if (r<o>)` branch, so a caller that passes NULL for it skips them (`alpha` through the body of
# `alpha_decoupling`); smaller ones stay in the common part, in the schedule's order.
BRANCH_MIN_OPERATIONS = 64


def _own_operations(graph: _Graph, order: list[int], written: tuple[int, ...]) -> dict[int, list[int]]:
    """Output o -> the operations only its stores read (in `order`), for outputs with at least
    BRANCH_MIN_OPERATIONS of them: a value's owners are the outputs it reaches (a bit mask). Only for
    a body of several outputs (with one, a caller that wants nothing does not call)."""
    owners: dict[int, int] = {}
    for k in reversed(order):
        mask = 1 << graph.outs[k][0] if graph.ops[k] == ca.OP_OUTPUT else owners.get(k, 0)
        owners[k] = mask
        for v in graph.uses[k]:
            if v in graph.uses:
                owners[v] = owners.get(v, 0) | mask
    own = {o: [k for k in order if graph.ops[k] != ca.OP_OUTPUT and owners[k] == 1 << o] for o in written}
    return {o: ks for o, ks in own.items() if len(ks) >= BRANCH_MIN_OPERATIONS}


def _branched(graph: _Graph, order: list[int], written: tuple[int, ...]) -> list:
    """The printing sequence: the common operations, then per output ("begin", o) if it has a branch
    of its own operations, those, its stores (OP_OUTPUT) and ("end", o)."""
    own = _own_operations(graph, order, written) if len(written) > 1 else {}
    in_branch = {k for ks in own.values() for k in ks}
    sequence: list = [k for k in order if graph.ops[k] != ca.OP_OUTPUT and k not in in_branch]
    for o in written:
        sequence += [("begin", o)] if o in own else []
        sequence += own.get(o, []) + [k for k in order if graph.ops[k] == ca.OP_OUTPUT and graph.outs[k][0] == o]
        sequence.append(("end", o))
    return sequence


def _last_uses(graph: _Graph, sequence: list, outputs_given: bool) -> dict[int, int]:
    """Value -> the position in `sequence` of its last read; an output's value stays live to its
    branch's end (its stores) unless `outputs_given`."""
    ends = {entry[1]: position for position, entry in enumerate(sequence) if isinstance(entry, tuple)
            and entry[0] == "end"}
    uses, ops, outs = graph.uses, graph.ops, graph.outs
    last_use: dict[int, int] = {}
    for position, k in enumerate(sequence):
        if k.__class__ is tuple:
            continue
        until = ends[outs[k][0]] if ops[k] == _OUTPUT and not outputs_given else position
        for v in uses[k]:
            if last_use.get(v, -1) < until:
                last_use[v] = until
    return last_use


def print_body(function: ca.Function, precision: str, real: str, outputs_given: bool = False) -> PrintedBody:
    """The statements of `function` in `schedule`'s order, its temporaries scalar locals (`w3`) of the
    C type `real` (`real_type`).

    The operations every output needs come first; each output is then stored in a branch of its own
    (`if (r0) {...}`), which also holds the operations only that output needs when they are many
    (`_own_operations`). With `outputs_given` (a body only ever called with every output pointer set: a
    step of a composed function) each output entry is stored as soon as it is known, so it need not
    stay live to the end (the sampled controller's prediction, 63 outputs: 80 B less Cortex-M7 stack
    than its whole law)."""
    suffix = "f" if precision == "float" else ""
    one, zero = literal(1.0, precision), literal(0.0, precision)
    graph = _graph(function, precision)
    order = schedule(graph)
    written = tuple(o for o in range(function.n_out()) if function.nnz_out(o))
    sequence = list(order) if outputs_given else _branched(graph, order, written)
    uses, ops, outs = graph.uses, graph.ops, graph.outs
    last_use = _last_uses(graph, sequence, outputs_given)
    slot: dict[int, int] = {}
    text = dict(graph.operand)  # a value's C text: a literal, an input entry or its local
    free: list[int] = []
    push, pop = heapq.heappush, heapq.heappop
    size = 0
    lines: list[str] = []
    indent = ""
    stores: dict[int, dict[int, str]] = {o: {} for o in range(function.n_out())}
    stored: dict[int, list[int]] = {o: [] for o in range(function.n_out())}  # the values each output stores

    def release(position: int, values) -> None:
        for v in set(values):
            if last_use[v] == position and v in slot:
                push(free, slot[v])

    for position, k in enumerate(sequence):
        if k.__class__ is tuple:
            kind, o = k
            if kind == "begin":
                lines.append(f"if (r{o}) {{")
                indent = "  "
                continue
            if not indent:
                lines.append(f"if (r{o}) {{")
            lines += [f"  r{o}[{nz}] = {stores[o].get(nz, zero)};" for nz in range(function.nnz_out(o))]
            lines.append("}")
            indent = ""
            release(position, stored[o])
            continue
        op, used = ops[k], uses[k]
        args = [text[v] for v in used]
        release(position, used)
        if op == _OUTPUT:
            o, nz = outs[k]
            stores[o][nz] = args[0]
            stored[o] += used
            if outputs_given:
                lines.append(f"r{o}[{nz}] = {args[0]};")
            continue
        rhs = f"{args[0]} {_BINARY_OPERATORS[op]} {args[1]}" if op in _BINARY_OPERATORS \
            else _rhs(op, args, suffix, one, zero, real, function, k)
        here = pop(free) if free else size
        slot[k] = here
        text[k] = f"w{here}"
        if here == size:
            size += 1
        if k not in last_use:  # never read again: free at once
            push(free, here)
        lines.append(f"{indent}w{here} = {rhs};")

    if outputs_given:
        for o in written:
            lines += [f"r{o}[{nz}] = {zero};" for nz in range(function.nnz_out(o)) if nz not in stores[o]]
    names = [f"w{i}" for i in range(size)]
    declarations = tuple(f"{real} {', '.join(names[i:i + LOCALS_PER_LINE])};"
                         for i in range(0, len(names), LOCALS_PER_LINE))
    return PrintedBody(tuple(lines), size, declarations, graph.inputs_read, written, graph.max_input, real,
                       not outputs_given)


def arity(op: int) -> int:
    return 2 if (op in _BINARY_OPERATORS or op in _BINARY_CALLS or op in _COMPARISONS
                 or op == ca.OP_IF_ELSE_ZERO) else 1


ARITY = {op: arity(op) for op in _KNOWN - {ca.OP_INPUT, ca.OP_CONST}}  # an operation's operand count (output: 1)


def _rhs(op: int, a: list[str], suffix: str, one: str, zero: str, real: str, function: ca.Function, k: int) -> str:
    if op in _BINARY_OPERATORS:
        return f"{a[0]} {_BINARY_OPERATORS[op]} {a[1]}"
    if op in _UNARY_CALLS:
        return f"{_UNARY_CALLS[op]}{suffix}({a[0]})"
    if op in _BINARY_CALLS:
        return f"{_BINARY_CALLS[op]}{suffix}({a[0]}, {a[1]})"
    if op in _COMPARISONS:
        return f"({real})({a[0]} {_COMPARISONS[op]} {a[1]})"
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
        return f"({real})(!{a[0]})"
    if op == ca.OP_SIGN:
        return f"({a[0]} > {zero} ? {one} : ({a[0]} < {zero} ? -{one} : {zero}))"
    if op == ca.OP_IF_ELSE_ZERO:
        return f"({a[0]} != {zero} ? {a[1]} : {zero})"
    raise UnsupportedOperation(f"operation code {op} in function '{function.name()}' has no C form here")
