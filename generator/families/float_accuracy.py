"""What a float build keeps of each function: its SX algorithm replayed in single precision.

The float C computes every operation of the algorithm on float operands into a float (round to
nearest; constants are float literals, math calls their float forms sinf, sqrtf, …; no contraction
under -std=c99). Replaying the same instructions with numpy float32 (libm's functions correctly
rounded from double, as glibc's float forms are), over SAMPLES seeded in-domain inputs at once (one
vectorized numpy operation per instruction; a composed function step by step, as its C calls the
bodies), gives those results without a compiler (the compiled float C has them: 0.7 to 1.04 times
the figure at the same points where it leaves 4 digits or more), and against the double graph at the same float-rounded inputs the error a float build has
there (`sample_points`):

    e = max over the samples and outputs of  max|y_float − y| / max(1, max|y|)

(`verify.results.relative_error`, the measure of `vsagen check`), and the significant digits it
leaves, d = −log10 e (at most float's 7.2). Well-conditioned functions keep 5 to 7 digits; a
function whose formula cancels in single precision keeps fewer (planar2_elastic_complete's
linearizing_control 1.3, panda_elastic_task's feedforward 1.0). It runs in a forked child during
emission (`emit.codegen.render`): 0.25–0.33 s of CPU for the Panda elastic, a third of it reading the tapes. The
figure is a property of the graph and the seed, so the manifest stays byte-identical on rebuild
(rounded to two significant digits against libm's last-bit differences between machines);
`vsagen check` evaluates the compiled float C at the same points and holds it to the figure
(`verify.rounding`). The figure is the worst of SAMPLES points, not a bound: a function whose
error has a heavy tail over its domain (a cancellation near some states) can exceed it elsewhere.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from casadi import _casadi

from ..spec.sampling import Sampler
from .model import BuiltModel, GeneratedFunction
from .samples import arguments, evaluate
from .tape import algorithm

SAMPLES = 8
SEED = 42
WARN_DIGITS = 4.0  # `vsagen build` of a float model warns about a function that keeps fewer
FLOAT_UNIT = 2.0 ** -24  # float's unit roundoff: no function is stated better than this
_F = np.float32


def _where(condition):
    return condition.astype(_F)


def _rounded(fn):
    """A libm function of float arguments as the C library's float form computes it: correctly rounded
    (glibc's sinf, expf, powf, … are, nearly always; numpy's own float32 loops may be off by an ulp or
    more, which an ill-conditioned graph amplifies like any rounding)."""
    return lambda *args: fn(*(a.astype(np.float64) for a in args)).astype(_F)


_UNARY = {
    **{op: _rounded(fn) for op, fn in (
        (ca.OP_SIN, np.sin), (ca.OP_COS, np.cos), (ca.OP_TAN, np.tan), (ca.OP_ASIN, np.arcsin),
        (ca.OP_ACOS, np.arccos), (ca.OP_ATAN, np.arctan), (ca.OP_SINH, np.sinh), (ca.OP_COSH, np.cosh),
        (ca.OP_TANH, np.tanh), (ca.OP_ASINH, np.arcsinh), (ca.OP_ACOSH, np.arccosh), (ca.OP_ATANH, np.arctanh),
        (ca.OP_EXP, np.exp), (ca.OP_LOG, np.log), (ca.OP_EXPM1, np.expm1), (ca.OP_LOG1P, np.log1p),
        (ca.OP_ERF, np.vectorize(math.erf, otypes=[float])))},
    ca.OP_SQRT: np.sqrt, ca.OP_FABS: np.abs, ca.OP_FLOOR: np.floor, ca.OP_CEIL: np.ceil,
    ca.OP_NEG: np.negative, ca.OP_ASSIGN: lambda a: a, ca.OP_SQ: lambda a: a * a, ca.OP_TWICE: lambda a: a + a,
    ca.OP_INV: lambda a: _F(1) / a, ca.OP_NOT: lambda a: _where(a == 0), ca.OP_SIGN: np.sign,
}
_BINARY = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
    ca.OP_POW: _rounded(np.power), ca.OP_CONSTPOW: _rounded(np.power), ca.OP_ATAN2: _rounded(np.arctan2),
    ca.OP_HYPOT: _rounded(np.hypot), ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax, ca.OP_FMOD: np.fmod,
    ca.OP_COPYSIGN: np.copysign,
    ca.OP_LT: lambda a, b: _where(a < b), ca.OP_LE: lambda a, b: _where(a <= b),
    ca.OP_EQ: lambda a, b: _where(a == b), ca.OP_NE: lambda a, b: _where(a != b),
    ca.OP_AND: lambda a, b: _where((a != 0) & (b != 0)), ca.OP_OR: lambda a, b: _where((a != 0) | (b != 0)),
    ca.OP_IF_ELSE_ZERO: lambda a, b: np.where(a != 0, b, _F(0)),
}


def replay_float(function: ca.Function, inputs: list[np.ndarray], tapes: dict | None = None) -> list[np.ndarray]:
    """`function` evaluated in float32, every instruction rounded as the float C rounds it; `inputs[i]`
    holds input i's nonzeros by sample (nnz × samples, float32), the outputs come back the same way
    (float32 operands give float32 results: numpy keeps the precision, as C does for float). `tapes`
    keeps each Function's algorithm once read (a body several functions call)."""
    if tapes is None:
        tapes = {}
    if id(function) not in tapes:
        tapes[id(function)] = (function, algorithm(function))
    ops, ins, outs = tapes[id(function)][1]
    samples = inputs[0].shape[1] if inputs else 1
    registers: list = [None] * function.sz_w()
    results = [np.zeros((function.nnz_out(o), samples), dtype=_F) for o in range(function.n_out())]
    constant = _casadi.Function_instruction_constant
    unary, binary = _UNARY.get, _BINARY.get
    with np.errstate(all="ignore"):  # an overflow is an error of the float build: it shows as inf
        for k, (op, i, o) in enumerate(zip(ops, ins, outs)):
            two = binary(op)
            if two is not None:
                registers[o[0]] = two(registers[i[0]], registers[i[1]])
            elif op == ca.OP_INPUT:
                registers[o[0]] = inputs[i[0]][i[1]]
            elif op == ca.OP_CONST:
                registers[o[0]] = _F(constant(function, k))
            elif op == ca.OP_OUTPUT:
                results[o[0]][o[1]] = registers[i[0]]
            else:
                registers[o[0]] = unary(op)(registers[i[0]])
    return results


def replay_generated(generated: GeneratedFunction, inputs: list[np.ndarray], tapes: dict) -> list[np.ndarray]:
    """`replay_float` of a generated function; a composed one step by step, as its C calls the bodies."""
    f = generated.function
    if not generated.steps:
        return replay_float(f, inputs, tapes)
    values = {f.name_in(i): inputs[i] for i in range(f.n_in())}
    for step in generated.steps:
        values.update(zip(step.results, replay_float(step.function, [values[a] for a in step.arguments], tapes)))
    return [values[f.name_out(o)] for o in range(f.n_out())]


def function_accuracy(generated: GeneratedFunction, samples: list[list[np.ndarray]], tapes: dict) -> float:
    """e of the docstring for `generated` at `samples` (each a list of float-rounded input arrays)."""
    function = generated.function
    stacked = [np.stack([np.asarray(s[i], dtype=float).reshape(-1, order="F") for s in samples], axis=1).astype(_F)
               for i in range(function.n_in())]
    floats = replay_generated(generated, stacked, tapes)
    error = 0.0
    for j, args in enumerate(samples):
        for o, exact in enumerate(evaluate(function, args)):
            exact = np.asarray(exact, dtype=float).reshape(-1, order="F")
            if exact.size == 0:
                continue
            got = floats[o][:, j].astype(float)
            scale = max(1.0, float(np.max(np.abs(exact))))
            error = max(error, float(np.max(np.abs(got - exact))) / scale if np.all(np.isfinite(got)) else 1.0)
    return min(1.0, max(error, FLOAT_UNIT))


def sample_points(model: BuiltModel) -> dict[str, list[list[np.ndarray]]]:
    """Per function (the manifest's order) the SAMPLES float-rounded input lists the figures are taken at
    (Sampler seed SEED): `vsagen check` evaluates the compiled float C at the same points."""
    sampler = Sampler(model.spec, SEED, model.extra_state)
    return {g.name: [arguments(model, g, sampler, np.float32) for _ in range(SAMPLES)] for g in model.functions}


def stated_figures(error: float) -> dict[str, float]:
    """A function's manifest entry: e to two significant digits, and −log10 of that to one decimal."""
    error = float(f"{error:.2g}")
    return {"relative_error": error, "significant_digits": round(-math.log10(error), 1)}


def float_accuracy(model: BuiltModel) -> dict[str, dict[str, float]]:
    """Per function (the manifest's order) its float `relative_error` and `significant_digits`."""
    points, tapes = sample_points(model), {}
    return {g.name: stated_figures(function_accuracy(g, points[g.name], tapes)) for g in model.functions}


def float_warning(accuracy: dict[str, dict[str, float]]) -> str | None:
    """One line naming the functions a float build leaves fewer than WARN_DIGITS digits, or None."""
    few = [f"{name} {a['significant_digits']:.1f} (relative error {a['relative_error']:.1e})"
           for name, a in accuracy.items() if a["significant_digits"] < WARN_DIGITS]
    if not few:
        return None
    return (f"warning: in float, {', '.join(few)} significant digits, fewer than {WARN_DIGITS:g}: "
            "ill-conditioned in single precision (use precision: double, or rescale)")
