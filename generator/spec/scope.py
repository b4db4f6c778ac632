"""Names and values an expression in a model file may use, and the helpers that read fields with them."""

from __future__ import annotations

import itertools
import keyword
import math
import re

import numpy as np

from .expressions import ExpressionError, parse, sympy_module, to_casadi, value_at
from .expressions import MAX_MAGNITUDE
from .yamlnode import MIN_MAGNITUDE, Node

# Annotations of the spec's values for modules that do not import sympy (it loads on the first expression)
Expr = "sympy.Expr | float"  # a field's value: a float for a plain number
Symbol = "sympy.Symbol"
C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto
if inline int long register restrict return short signed sizeof static struct switch typedef union unsigned
void volatile while _Bool _Complex _Imaginary""".split())
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# C99 guarantees 63 significant characters of an internal identifier; the model name also prefixes
# every external symbol (<model>_linearizing_control_flat) and names the output directory.
MAX_IDENTIFIER = 63
MAX_PARAMETERS = 1000  # parameters and runtime parameters of a model
MAX_JOINTS = 32  # moving joints of a model (links of a kinematic tree, rows of an explicit M)
CHECKED_SCALE = (0.5, 1.5)  # the checks sample a runtime parameter at its nominal value times this range
RANGE_DRAWS = 8  # seeded uniform points of that range at which a formula of runtime parameters is evaluated


def is_identifier_name(name: str) -> bool:
    """A valid C identifier that is no C or Python keyword."""
    return bool(_IDENTIFIER.match(name)) and name not in C_KEYWORDS and not keyword.iskeyword(name)


def check_identifier(node: Node, what: str) -> str:
    value = node.string()
    if len(value) > MAX_IDENTIFIER:
        raise node.error(f"{what} is {len(value)} characters long, the limit is {MAX_IDENTIFIER}")
    if not is_identifier_name(value):
        raise node.error(f"{what} '{value}' is not a valid C identifier (letters, digits, '_', not starting "
                         "with a digit, not a C keyword)")
    return value


# All expression text of one model, each YAML alias counted where it is used: bounds the symbolic
# work (an alias repeats a 4,000-character formula without making the file any longer).
MAX_EXPRESSION_TEXT = 256 << 10


class Scope:
    """Names an expression may use, with numeric values folded in for constant parameters."""

    def __init__(self) -> None:
        self.text = 0  # characters of expression text parsed so far
        self.symbols: dict[str, Symbol] = {}
        self.values: dict[Symbol, float] = {}
        self.runtime: list[tuple[Symbol, float]] = []
        self._names: dict | None = None  # what an expression may name, kept up to date once first used

    def define(self, node: Node, name: str, value: float, runtime: bool) -> None:
        if name in self.symbols:
            raise node.error(f"parameter '{name}' is defined twice")
        if len(self.symbols) >= MAX_PARAMETERS:
            raise node.error(f"more than {MAX_PARAMETERS} parameters", "Fold constants into fewer parameters.")
        symbol = sympy_module().Symbol(name, real=True)
        self.symbols[name] = symbol
        if runtime:
            self.runtime.append((symbol, value))
        else:
            self.values[symbol] = value
        if self._names is not None:
            self._names[name] = self._named(symbol)

    def _named(self, symbol: Symbol):
        """What `symbol` stands for in an expression: its value (a constant parameter, folded in) or itself."""
        return sympy_module().Float(self.values[symbol]) if symbol in self.values else symbol

    def expr(self, node: Node, extra: dict[str, Symbol] | None = None) -> Expr:
        """A number (a float) or an expression over the parameters (constants folded)."""
        value = node.number_or_text()
        if isinstance(value, float):
            return value
        shown = value if len(value) <= 60 else value[:57] + "..."
        self.text += len(value)
        if self.text > MAX_EXPRESSION_TEXT:
            raise node.error(f"the model's expressions exceed {MAX_EXPRESSION_TEXT // 1024} kB of text in all (a YAML "
                             "alias counts each time it is used)", "Simplify the formulas.")
        sympy = sympy_module()
        if self._names is None:  # constant parameters folded in as they are parsed
            self._names = {name: self._named(symbol) for name, symbol in self.symbols.items()}
        try:
            folded = parse(value, self._names | extra if extra else self._names)
        except ExpressionError as exc:
            raise node.error(str(exc)) from None
        if folded.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
            raise node.error(f"expression '{shown}' is not finite (or too large for a double)")
        if folded.has(sympy.I):
            raise node.error(f"expression '{shown}' is not real")
        for atom in folded.atoms(sympy.Number):
            node.sane(float(atom), f"the number in '{shown}'")
        if folded.free_symbols <= {s for s, _ in self.runtime}:
            at_defaults = self.at_defaults(folded)
            if not math.isfinite(at_defaults):
                raise node.error(f"expression '{shown}' evaluates to {at_defaults}, expected a finite real number")
            node.sane(at_defaults, f"the value of '{shown}'")
            self._check_over_range(node, folded, shown)
        return folded

    def _check_over_range(self, node: Node, folded: Expr, shown: str) -> None:
        """A formula of runtime parameters holds the door's rule (finite; 0 or a magnitude in the supported
        range) over the range the checks sample, each parameter p at p_nominal * CHECKED_SCALE: at every
        corner of that box (each axis's ends alone past 6 parameters) and at RANGE_DRAWS seeded points, so
        that (2.5 - m2)**(10**6), 1 at the nominal m2 = 1.5 and inf at 0.75, is refused here and not by a
        traceback of the checks."""
        sampled = self.range_values((folded,))
        if sampled is None:
            return
        symbols, points, values = sampled
        values = values[:, 0]
        sane = np.isfinite(values) & ((values == 0) | ((np.abs(values) >= MIN_MAGNITUDE) & (np.abs(values) <= MAX_MAGNITUDE)))
        if sane.all():
            return
        bad = int(np.argmin(sane))
        where = _where(symbols, points[bad])
        if not math.isfinite(values[bad]):
            raise node.error(f"expression '{shown}' evaluates to {values[bad]} {where}",
                             "Keep the formula finite over that range.")
        node.sane(float(values[bad]), f"the value of '{shown}' {where}")

    def range_values(self, exprs) -> tuple[list[Symbol], np.ndarray, np.ndarray] | None:
        """The expressions at the points `_check_over_range` samples (the runtime parameters they read, each at its
        nominal value times CHECKED_SCALE): (those parameters, the points, values per point and expression), or
        None when no expression reads one (its value at the defaults is all there is to check)."""
        free = set().union(*(e.free_symbols for e in exprs if not isinstance(e, float)))
        used = [(s, v) for s, v in self.runtime if s in free]
        if not used:
            return None
        points = np.array([v for _, v in used]) * _range_points(len(used))
        symbols = [s for s, _ in used]
        return symbols, points, _values_at(list(exprs), symbols, points).reshape(len(points), len(exprs))

    def hold_over_range(self, node: Node, exprs, rule, what: str) -> None:
        """`rule(values) -> bool` (a point's values of `exprs`) holds at every point of `range_values`; else the
        field's error names `what` and the point."""
        sampled = self.range_values(exprs)
        if sampled is None:
            return
        symbols, points, values = sampled
        for k, row in enumerate(values):
            if not rule(row):
                raise node.error(f"{what}, found {_shown(row)} {_where(symbols, points[k])}",
                                 "Keep the formula physical over that range, or narrow its parameters' use.")

    def number(self, node: Node) -> float:
        """The numeric value of a field, runtime parameters at their defaults."""
        expr = self.expr(node)
        if isinstance(expr, float):
            return expr
        value = self.at_defaults(expr)
        if not math.isfinite(value):
            raise node.error(f"value evaluates to {value}, expected a finite real number")
        return value

    def at_defaults(self, expr: Expr) -> float:
        """`expr` at the runtime parameters' defaults, in double precision (nan outside the reals)."""
        return value_at(expr, dict(self.runtime))


def _where(symbols: list[Symbol], point: np.ndarray) -> str:
    shown_at = ", ".join(f"{s} = {p:g}" for s, p in list(zip(symbols, point))[:8])
    return (f"at {shown_at}{', ...' if len(symbols) > 8 else ''} (the checks sample each runtime parameter at its "
            f"nominal value times [{CHECKED_SCALE[0]:g}, {CHECKED_SCALE[1]:g}])")


def _shown(row: np.ndarray) -> str:
    return f"{row[0]:g}" if row.size == 1 else "[" + ", ".join(f"{v:g}" for v in row) + "]"


def _values_at(expr, symbols: list[Symbol], points: np.ndarray) -> np.ndarray:
    """`expr` (one expression, or a list of them) at every row of `points` (values of `symbols`) in double
    precision: converted to CasADi once and evaluated for all rows in one call (a formula over 990 parameters
    at its 2,000 points: milliseconds); a list gives the values point by point, expression by expression."""
    import casadi as ca
    sx = ca.SX.sym("p", len(symbols))
    subs = {s: sx[k] for k, s in enumerate(symbols)}
    exprs = expr if isinstance(expr, list) else [expr]
    out = ca.vertcat(*[ca.SX(e) if isinstance(e, float) else to_casadi(e, subs) for e in exprs])
    function = ca.Function("formula", [sx], [out])
    return np.array(function.map(len(points))(points.T)).T.ravel()


def _range_points(count: int) -> np.ndarray:
    """Factors of the nominal values: the corners of CHECKED_SCALE^count (up to 6 parameters; beyond, each
    axis's two ends with the others nominal, and all low, all high), then RANGE_DRAWS seeded draws."""
    low, high = CHECKED_SCALE
    if count <= 6:
        corners = np.array(list(itertools.product((low, high), repeat=count)), dtype=float)
    else:
        ends = [np.where(np.arange(count) == i, end, 1.0) for i in range(count) for end in (low, high)]
        corners = np.array(ends + [np.full(count, low), np.full(count, high)])
    draws = np.random.default_rng(0).uniform(low, high, (RANGE_DRAWS, count))
    return np.concatenate([corners, draws])


def vector(scope: Scope, node: Node, length: int) -> tuple[Expr, ...]:
    return tuple(scope.expr(item) for item in node.sequence(length))


def per_joint_exprs(scope: Scope, fields: dict[str, Node], key: str, n: int, positive: bool,
                     extra: dict[str, Symbol] | None = None) -> tuple[Expr, ...]:
    """A scalar or a list of n expressions; `positive` / non-negative checked at the defaults."""
    if key not in fields:
        return (0.0,) * n
    item = fields[key]
    exprs = tuple(scope.expr(e, extra) for e in item.sequence(n)) if item.is_sequence() else (scope.expr(item, extra),) * n
    if extra:
        return exprs
    values = [scope.at_defaults(e) for e in exprs]
    rule = "positive" if positive else "non-negative"
    if any(v <= 0 if positive else v < 0 for v in values):
        raise item.error(f"{key} must be {rule} for every joint, found {values}")
    scope.hold_over_range(item, exprs, (lambda row: bool(np.all(row > 0))) if positive else
                          (lambda row: bool(np.all(row >= 0))), f"{key} must be {rule} for every joint")
    return exprs
