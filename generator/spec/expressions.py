"""User expressions: text -> sympy (by walking a whitelisted Python AST) -> CasADi SX.

Text is never evaluated: ``ast.parse(text, mode="eval")`` gives a tree, and only these node
kinds are accepted: numbers, names from the caller's symbol table or `CONSTANTS`, the
operators ``+ - * / **`` (unary ``+``/``-`` too), and calls of `FUNCTIONS` by plain name with
positional arguments. Everything else (attributes, subscripts, lambdas, comprehensions,
strings, keywords, ``__import__``) is rejected with a message. Length and depth are bounded.

Numbers are never left to sympy's own evaluation: it would work in arbitrary precision, so
``sin(exp(1.0e15))`` or ``cosh(cosh(cosh(20.0)))`` (an mpmath number of 10^10^8 digits) run for
hours. Every sub-expression that is a number is evaluated in double precision (CasADi's arithmetic,
`numeric_value`) as it is built, and refused unless it is finite and |v| ≤ MAX_MAGNITUDE (1e15, the
model file's limit for every number); sympy only ever sees numbers below that, where it is fast.
Small intermediates stay allowed (sin(pi) is exactly 0 for sympy and 1.2e-16 in double). Values of
expressions at parameter values (`value_at`) are computed the same way, never by `evalf`.

sympy is imported on the first expression parsed or converted (its import is a quarter of a second):
a model of plain numbers never loads it, its numbers stay Python floats (`Scope.expr`).
"""

from __future__ import annotations

import ast
import functools
import math
import re
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import casadi as ca

if TYPE_CHECKING:
    import sympy

MAX_LENGTH = 4000
MAX_DEPTH = 64

# name -> (the sympy function's name, arity)
FUNCTIONS: dict[str, tuple[str, int]] = {
    "sin": ("sin", 1), "cos": ("cos", 1), "tan": ("tan", 1), "asin": ("asin", 1), "acos": ("acos", 1),
    "atan": ("atan", 1), "atan2": ("atan2", 2), "sinh": ("sinh", 1), "cosh": ("cosh", 1), "tanh": ("tanh", 1),
    "exp": ("exp", 1), "log": ("log", 1), "sqrt": ("sqrt", 1), "abs": ("Abs", 1),
}
CONSTANTS: dict[str, str] = {"pi": "pi"}  # name -> the sympy constant's name


def sympy_module():
    """sympy, imported on first use."""
    import sympy
    return sympy


MAX_MAGNITUDE = 1e15  # the largest magnitude of any number of a model (yamlnode's door uses it too)


def value_at(expr: sympy.Expr | float, values: Mapping) -> float:
    """The number `expr` is with `values` (symbol -> number) substituted, in double precision (inf or
    nan where it overflows or leaves the reals, never an unbounded evaluation)."""
    return numeric_value(expr, {symbol: float(v) for symbol, v in values.items()})


def numeric_value(expr: sympy.Expr | float, values: Mapping | None = None) -> float:
    """`expr` evaluated in double precision by CasADi's arithmetic with `values` (symbol -> float)."""
    value = to_casadi(expr, values or {})
    return float(ca.DM(value)) if isinstance(value, (ca.SX, ca.DM)) else float(value)


MAX_POWER_DIGITS = 1000  # bounds exact powers of numbers: 10**10**10 must fail, not hang
MAX_EXP_ARGUMENT = MAX_POWER_DIGITS * math.log(10)  # exp(x) of |x| beyond it has more digits than that


def _power(base: sympy.Expr, exponent: sympy.Expr) -> sympy.Expr:
    """base ** exponent, refused before sympy evaluates it where both are numbers and the result would
    have more than MAX_POWER_DIGITS digits (sympy computes sqrt(2)**(10**12) as the exact integer
    2**(5·10^11); an exact rational's numerator and denominator count alike), or where it is not real
    (a negative number to a non-integer power)."""
    if base.is_number and exponent.is_number:
        b, e = numeric_value(base), numeric_value(exponent)
        if b < 0 and math.isfinite(e) and e != math.floor(e):
            raise ExpressionError(f"a negative number ({b:.6g}) to the non-integer power {e:.6g} is not real")
        size = abs(math.log10(abs(b))) if math.isfinite(b) and abs(b) not in (0.0, 1.0) else 0.0
        if base.is_Rational and base not in (0, 1, -1):
            size = math.log10(abs(base.p)) + math.log10(base.q)
        digits = abs(e) * size if math.isfinite(e) else (math.inf if size else 0.0)
        if digits > MAX_POWER_DIGITS:
            raise ExpressionError(f"an exact power of a number with about {min(digits, 1e300):.3g} digits; the limit "
                                  f"is {MAX_POWER_DIGITS} (write the base as a decimal, e.g. 2.0, for floating point)")
    return base ** exponent


_BINARY = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b, ast.Pow: _power,
}
_HINTS = {
    ast.BitXor: "use ** for powers, not ^",
    ast.Attribute: "attribute access is not allowed",
    ast.Lambda: "lambdas are not allowed",
    ast.Subscript: "indexing is not allowed",
}



ROUNDING = 16 * 2.0 ** -52  # a sum of numbers this small against its largest term is their rounding: 0.1 + 0.2 - 0.3
MIN_RESIDUE = 1e-15  # ... when the door would refuse it (yamlnode.MIN_MAGNITUDE): 1e15 + 1 - 1e15 is the 1 it is


def _sum(first: sympy.Expr, terms: list) -> sympy.Expr:
    """first + Σ terms as one sympy Add, the numbers among them folded with a rounding residue taken as the 0 it is
    (0.1 + 0.2 - 0.3 is 5.6e-17 in double precision; the door would refuse that magnitude, not the 0 meant): a
    sum below the door's least magnitude and within 16 ulps of its largest term."""
    sympy = sympy_module()
    parts = [first, *terms]
    numbers = [t for t in parts if t.is_number and not t.is_Rational]
    if numbers:
        folded = sympy.Add(*numbers) + sympy.Add(*[t for t in parts if t.is_number and t.is_Rational])
        try:
            largest = max(abs(numeric_value(t)) for t in parts if t.is_number)
            residue = abs(numeric_value(folded)) if folded.is_number else float("inf")
            if 0 < residue < MIN_RESIDUE and residue <= ROUNDING * largest:
                folded = sympy.Integer(0)
        except ExpressionError:  # (not real: the caller's checks name it)
            pass
        parts = [t for t in parts if not t.is_number] + [folded]
    return sympy.Add(*parts)

class ExpressionError(ValueError):
    """An expression that is not in the accepted language; the message says why."""


def _depth_ok(text: str) -> bool:
    depth = peak = 0
    for ch in text:
        depth += ch in "(["
        depth -= ch in ")]"
        peak = max(peak, depth)
    return peak <= MAX_DEPTH


def parse(text: str, symbols: Mapping[str, sympy.Symbol]) -> sympy.Expr:
    """Parse `text` into a sympy expression over `symbols` (name -> sympy Symbol)."""
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression is {len(text)} characters long, the limit is {MAX_LENGTH}")
    if not text.strip():
        raise ExpressionError("expression is empty")
    if not _depth_ok(text):
        raise ExpressionError(f"expression nests deeper than {MAX_DEPTH} levels")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"not a valid expression ({exc.msg})") from None
    except (RecursionError, MemoryError, ValueError):
        raise ExpressionError("expression is too complex to parse") from None
    return _Builder(symbols, text.strip()).build(tree.body, 0)


# Number literals, here and as the YAML file's numbers (yamlnode): decimal only (Python's 0o10, 0b11, 0x1f and
# 1_000 are refused, as YAML 1.1's forms are; a typo must not silently change a value).
DECIMAL_LITERAL = re.compile(r"((0|[1-9][0-9]*)(\.[0-9]*)?|\.[0-9]+)([eE][-+]?[0-9]+)?")


class _Builder:
    def __init__(self, symbols: Mapping[str, sympy.Symbol], text: str):
        self.symbols = symbols
        self.text = text

    def build(self, node: ast.AST, depth: int) -> sympy.Expr:
        """The sympy expression of `node`; a numeric one is held to MAX_MAGNITUDE before it is used."""
        result = self._build(node, depth)
        if not getattr(result, "is_Rational", True) and result.is_number:
            self._bounded(result, node)
        return result

    def _bounded(self, number: sympy.Expr, node: ast.AST) -> None:
        """Refuse a numeric sub-expression beyond MAX_MAGNITUDE in double precision. Exact rationals
        are exempt as results (2**1000 / 2**999 is exact and fast, `_power` bounds their digits), not
        as arguments of a function; nan (outside the reals: asin(2)) is left to the caller's checks."""
        try:
            value = numeric_value(number)
        except ExpressionError:  # not real (sqrt(-1) is I): the caller's own checks name it
            return
        if abs(value) > MAX_MAGNITUDE:
            segment = ast.get_source_segment(self.text, node) or "a number"
            shown = segment if len(segment) <= 40 else segment[:37] + "..."
            amount = f"{value:.4g}" if math.isfinite(value) else "infinite in double precision"
            raise ExpressionError(f"the value of '{shown}' is {amount}, beyond the largest supported magnitude "
                                  f"{MAX_MAGNITUDE:g} (intermediates too)")

    def _build(self, node: ast.AST, depth: int) -> sympy.Expr:
        if depth > MAX_DEPTH:
            raise ExpressionError(f"expression nests deeper than {MAX_DEPTH} levels")
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ExpressionError(f"literal {value!r} is not allowed: only numbers are")
            literal = ast.get_source_segment(self.text, node) or ""
            if not DECIMAL_LITERAL.fullmatch(literal):
                raise ExpressionError(f"number '{literal}' is not a plain decimal (octal, binary, hexadecimal and "
                                      "'_' separators are refused); write it in decimal")
            return sympy_module().Integer(value) if isinstance(value, int) else sympy_module().Float(value)
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.build(node.operand, depth + 1)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            # a chain a + b - c + ... nests to the left in the tree but is long, not deep: walk it
            chain = []
            while isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
                chain.append(node)
                node = node.left
            result, terms = self.build(node, depth + 1), []
            for link in reversed(chain):  # a run of + and - is one sum: sympy's Add of n terms sorts once, not n times
                right = self.build(link.right, depth + 1)
                if isinstance(link.op, (ast.Add, ast.Sub)):
                    terms.append(right if isinstance(link.op, ast.Add) else -right)
                    continue
                if terms:
                    result, terms = _sum(result, terms), []
                result = _BINARY[type(link.op)](result, right)
            return _sum(result, terms) if terms else result
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        kind = type(node.op).__name__ if isinstance(node, (ast.BinOp, ast.UnaryOp)) else type(node).__name__
        hint = _HINTS.get(type(node.op) if isinstance(node, (ast.BinOp, ast.UnaryOp)) else type(node))
        raise ExpressionError(f"'{kind}' is not allowed in an expression" + (f": {hint}" if hint else ""))

    def name(self, name: str) -> sympy.Expr:
        if name in self.symbols:
            return self.symbols[name]
        if name in CONSTANTS:
            return getattr(sympy_module(), CONSTANTS[name])
        known = sorted(self.symbols) + sorted(CONSTANTS)
        raise ExpressionError(f"unknown symbol '{name}' (known here: {', '.join(known) or 'none'})")

    def call(self, node: ast.Call, depth: int) -> sympy.Expr:
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            what = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)[:40]
            raise ExpressionError(f"call of '{what}' is not allowed; allowed functions: {', '.join(sorted(FUNCTIONS))}")
        if node.keywords:
            raise ExpressionError(f"keyword arguments are not allowed in a call of '{node.func.id}'")
        function_name, arity = FUNCTIONS[node.func.id]
        function = getattr(sympy_module(), function_name)
        if len(node.args) != arity:
            raise ExpressionError(f"'{node.func.id}' takes {arity} argument(s), {len(node.args)} given")
        args = [self.build(arg, depth + 1) for arg in node.args]
        for arg, tree in zip(args, node.args):
            if getattr(arg, "is_Rational", False):  # sympy would evaluate exp(10**15) in full precision
                self._bounded(arg, tree)
        if function_name == "exp" and args[0].is_number and not args[0].is_Float:  # exp(n*log(2)) is sympy's 2**n
            exponent = numeric_value(args[0])
            if not abs(exponent) <= MAX_EXP_ARGUMENT:
                raise ExpressionError(f"exp of {exponent:.4g}: a number of about {abs(exponent) / math.log(10):.3g} "
                                      f"digits (the limit is {MAX_POWER_DIGITS}; intermediates too)")
        return function(*args)


@functools.cache
def _casadi_functions() -> dict[type, Callable]:
    sympy = sympy_module()
    return {sympy.sin: ca.sin, sympy.cos: ca.cos, sympy.tan: ca.tan, sympy.asin: ca.asin,
            sympy.acos: ca.acos, sympy.atan: ca.atan, sympy.atan2: ca.atan2, sympy.sinh: ca.sinh,
            sympy.cosh: ca.cosh, sympy.tanh: ca.tanh, sympy.exp: ca.exp, sympy.log: ca.log,
            sympy.Abs: ca.fabs, sympy.sign: ca.sign}


def to_casadi(expr: sympy.Expr | float, symbols: Mapping[sympy.Symbol, ca.SX | float]) -> ca.SX | float:
    """Convert a number, or a sympy expression built by `parse`, to CasADi, substituting `symbols`."""
    if isinstance(expr, (int, float)):
        return float(expr)
    sympy = sympy_module()
    if expr.is_Symbol:
        return symbols[expr]
    if expr.is_Number or expr in (sympy.pi, sympy.E):
        try:
            return float(expr)
        except OverflowError:  # an exact integer beyond a double
            return math.copysign(math.inf, expr)
    args = [to_casadi(a, symbols) for a in expr.args]
    if expr.is_Add:
        total = args[0]
        for a in args[1:]:
            total = total + a
        return total
    if expr.is_Mul:
        product = args[0]
        for a in args[1:]:
            product = product * a
        return product
    if expr.is_Pow:
        base, exponent = args
        if isinstance(exponent, float) and exponent == 0.5:
            return ca.sqrt(base)
        if isinstance(base, float) and isinstance(exponent, float):  # IEEE: inf beyond a double, nan off the reals
            return float(ca.power(ca.DM(base), ca.DM(exponent)))
        return base ** exponent
    convert = _casadi_functions().get(expr.func)
    if convert is not None:
        return convert(*args)
    raise ExpressionError(f"cannot convert '{expr.func.__name__}' to CasADi")
