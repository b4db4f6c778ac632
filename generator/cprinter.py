"""Print a CasADi SX Function as a C function body, for double or true single precision.

CasADi's own printer keeps double literals and double libm calls when ``casadi_real`` is
float. Owning the printer fixes that: every constant is printed as a literal of the target
precision (``0.5`` / ``0.5f``) and every math call in its matching form (``sin`` / ``sinf``),
so the float build is clean under ``-Wdouble-promotion -Wfloat-conversion``.

The body walks the SX algorithm (`Function.instruction_*`): each instruction becomes one
assignment to a local temporary ``w<k>``; the register indices are CasADi's, which already
reuse dead temporaries.
"""

from __future__ import annotations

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
    if "." not in text and "e" not in text and "inf" not in text:
        text += ".0"
    return text + suffix


@dataclass(frozen=True)
class PrintedBody:
    """C statements of one function and what they use."""

    lines: tuple[str, ...]
    temporaries: int
    inputs_read: tuple[int, ...]
    outputs_written: tuple[int, ...]


def print_body(function: ca.Function, precision: str) -> PrintedBody:
    suffix = "f" if precision == "float" else ""
    one, zero = literal(1.0, precision), literal(0.0, precision)
    lines: list[str] = []
    used: set[int] = set()
    inputs_read: set[int] = set()
    written: dict[int, set[int]] = {}

    def w(index: int) -> str:
        used.add(index)
        return f"w{index}"

    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        ins = function.instruction_input(k)
        outs = function.instruction_output(k)
        if op == ca.OP_INPUT:
            inputs_read.add(ins[0])
            lines.append(f"{w(outs[0])} = x{ins[0]} ? x{ins[0]}[{ins[1]}] : {zero};")
            continue
        if op == ca.OP_OUTPUT:
            written.setdefault(outs[0], set()).add(outs[1])
            lines.append(f"if (r{outs[0]}) r{outs[0]}[{outs[1]}] = {w(ins[0])};")
            continue
        target = w(outs[0])
        if op == ca.OP_CONST:
            rhs = literal(function.instruction_constant(k), precision)
        elif op in _BINARY_OPERATORS:
            rhs = f"{w(ins[0])} {_BINARY_OPERATORS[op]} {w(ins[1])}"
        elif op in _UNARY_CALLS:
            rhs = f"{_UNARY_CALLS[op]}{suffix}({w(ins[0])})"
        elif op in _BINARY_CALLS:
            rhs = f"{_BINARY_CALLS[op]}{suffix}({w(ins[0])}, {w(ins[1])})"
        elif op in _COMPARISONS:
            rhs = f"(casadi_real)({w(ins[0])} {_COMPARISONS[op]} {w(ins[1])})"
        elif op == ca.OP_NEG:
            rhs = f"-{w(ins[0])}"
        elif op == ca.OP_SQ:
            rhs = f"{w(ins[0])} * {w(ins[0])}"
        elif op == ca.OP_TWICE:
            rhs = f"{w(ins[0])} + {w(ins[0])}"
        elif op == ca.OP_INV:
            rhs = f"{one} / {w(ins[0])}"
        elif op == ca.OP_ASSIGN:
            rhs = w(ins[0])
        elif op == ca.OP_NOT:
            rhs = f"(casadi_real)(!{w(ins[0])})"
        elif op == ca.OP_SIGN:
            a = w(ins[0])
            rhs = f"({a} > {zero} ? {one} : ({a} < {zero} ? -{one} : {zero}))"
        elif op == ca.OP_IF_ELSE_ZERO:
            rhs = f"({w(ins[0])} != {zero} ? {w(ins[1])} : {zero})"
        else:
            raise UnsupportedOperation(f"operation code {op} in function '{function.name()}' has no C form here")
        lines.append(f"{target} = {rhs};")

    for o in range(function.n_out()):
        missing = sorted(set(range(function.nnz_out(o))) - written.get(o, set()))
        for nz in missing:
            lines.append(f"if (r{o}) r{o}[{nz}] = {zero};")
        if missing:
            written.setdefault(o, set()).update(missing)
    declared = sorted(used)
    chunks = [declared[i:i + 12] for i in range(0, len(declared), 12)]
    declarations = tuple("casadi_real " + ", ".join(f"w{i}" for i in chunk) + ";" for chunk in chunks)
    return PrintedBody(declarations + tuple(lines), len(declared), tuple(sorted(inputs_read)), tuple(sorted(written)))
