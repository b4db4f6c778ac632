"""Print a CasADi SX Function as a C function body, for double or true single precision.

CasADi's own printer keeps double literals and double libm calls when ``casadi_real`` is
float. Owning the printer fixes that: every constant is printed as a literal of the target
precision (``0.5`` / ``0.5f``) and every math call in its matching form (``sin`` / ``sinf``),
so the float build is clean under ``-Wdouble-promotion -Wfloat-conversion``.

The body walks the SX algorithm (`Function.instruction_*`) and emits one assignment per
operation. Temporaries live in CasADi's work array ``w`` (the caller's memory, size
``sz_w``), not on the stack: each statement reads at most two operands and writes one slot,
so the compiler keeps only a handful of values in registers and the function's stack frame
is a small constant instead of growing with the expression (the straightforward emission of
Panda's elastic controller as locals needs ~12 KB of Cortex-M7 stack).

Slots are assigned here, not taken from CasADi: constants are printed inline as literals,
inputs are read in place (``x0[3]``), and a slot is freed after the last use of its value
and reused lowest-index first (a deterministic linear scan), which keeps ``sz_w`` at the
maximum number of simultaneously live intermediate values.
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
    work_size: int  # sz_w: slots of the work array w the statements use
    inputs_read: tuple[int, ...]
    outputs_written: tuple[int, ...]
    max_input_size: int  # largest nnz of an input read (for the all-zero stand-in of a NULL arg)


def print_body(function: ca.Function, precision: str) -> PrintedBody:
    suffix = "f" if precision == "float" else ""
    one, zero = literal(1.0, precision), literal(0.0, precision)
    n = function.n_instructions()
    ops = [function.instruction_id(k) for k in range(n)]
    ins = [function.instruction_input(k) for k in range(n)]
    outs = [function.instruction_output(k) for k in range(n)]

    # Values: one per defining instruction. CasADi's register numbers are mapped to the value
    # they currently hold; constants and inputs become operand text, the rest need a slot.
    operand: dict[int, str] = {}   # value (defining instruction) -> text, for constants/inputs
    register_value: dict[int, int] = {}
    uses: list[tuple[int, ...]] = [()] * n
    last_use: dict[int, int] = {}
    inputs_read: set[int] = set()
    max_input = 0
    for k in range(n):
        op = ops[k]
        if op == ca.OP_INPUT:
            inputs_read.add(ins[k][0])
            max_input = max(max_input, function.nnz_in(ins[k][0]))
            operand[k] = f"x{ins[k][0]}[{ins[k][1]}]"
        elif op == ca.OP_CONST:
            text = literal(function.instruction_constant(k), precision)
            operand[k] = f"({text})" if text.startswith("-") else text
        if op in (ca.OP_INPUT, ca.OP_CONST):
            register_value[outs[k][0]] = k
            continue
        if op not in _KNOWN:
            raise UnsupportedOperation(f"operation code {op} in function '{function.name()}' has no C form here")
        if op == ca.OP_OUTPUT:
            regs = (ins[k][0],)
        else:
            regs = tuple(r for r in ins[k][:_arity(op)])
        uses[k] = tuple(register_value[r] for r in regs)
        for v in uses[k]:
            last_use[v] = k
        if op != ca.OP_OUTPUT:
            register_value[outs[k][0]] = k

    slot: dict[int, int] = {}
    free: list[int] = []
    size = 0
    lines: list[str] = []
    written: dict[int, set[int]] = {}

    def text(v: int) -> str:
        return operand[v] if v in operand else f"w[{slot[v]}]"

    for k in range(n):
        op = ops[k]
        if op in (ca.OP_INPUT, ca.OP_CONST):
            continue
        args = [text(v) for v in uses[k]]
        for v in set(uses[k]):
            if last_use[v] == k and v in slot:
                heapq.heappush(free, slot[v])
        if op == ca.OP_OUTPUT:
            o, nz = outs[k]
            written.setdefault(o, set()).add(nz)
            lines.append(f"if (r{o}) r{o}[{nz}] = {args[0]};")
            continue
        rhs = _rhs(op, args, suffix, one, zero, function, k)
        if free:
            slot[k] = heapq.heappop(free)
        else:
            slot[k] = size
            size += 1
        if k not in last_use:  # never read again: free at once
            heapq.heappush(free, slot[k])
        lines.append(f"w[{slot[k]}] = {rhs};")

    for o in range(function.n_out()):
        missing = sorted(set(range(function.nnz_out(o))) - written.get(o, set()))
        for nz in missing:
            lines.append(f"if (r{o}) r{o}[{nz}] = {zero};")
        if missing:
            written.setdefault(o, set()).update(missing)
    return PrintedBody(tuple(lines), size, tuple(sorted(inputs_read)), tuple(sorted(written)), max_input)


def _arity(op: int) -> int:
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
