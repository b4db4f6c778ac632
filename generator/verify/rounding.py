"""How far rounding at a precision moves a function's outputs: Monte-Carlo arithmetic on its graph.

A float build computes every operation of the graph with a relative error |δ| ≤ u = 2^-24
(round to nearest). The error of its outputs therefore depends on the conditioning of the whole
computation, not on the operation count alone. `RoundingModel` rebuilds the SX algorithm with
each rounded result v replaced by v (1 + δ_k), δ a new input vector (Parker's Monte-Carlo
arithmetic); evaluating it with δ_k drawn uniformly from [−ε, ε] (ε = 2u, the machine epsilon:
twice the largest rounding error, a margin by construction) gives, over a few draws, the spread
of the outputs that float arithmetic can produce at that input. The float C is then compared
with the double graph against a tolerance proportional to that spread: a well-conditioned
function gets a tight one, an ill-conditioned one a loose one with the reason stated.

Exact operations (copies, negation, |x|, comparisons, selections) are not perturbed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..families.float_accuracy import FLOAT_UNIT, WARN_DIGITS, sample_points
from ..families.samples import arguments, evaluate
from .results import CheckResult, measured, relative_error, worst

_EXACT = {ca.OP_ASSIGN, ca.OP_NEG, ca.OP_FABS, ca.OP_SIGN, ca.OP_NOT, ca.OP_IF_ELSE_ZERO, ca.OP_LT, ca.OP_LE,
          ca.OP_EQ, ca.OP_NE, ca.OP_AND, ca.OP_OR}


class RoundingModel:
    """The graph of `function` with a relative perturbation after every rounded operation."""

    def __init__(self, function: ca.Function):
        inputs = [ca.SX.sym(f"x{i}", function.nnz_in(i)) for i in range(function.n_in())]
        rounded = [k for k in range(function.n_instructions())
                   if function.instruction_id(k) not in _EXACT | {ca.OP_INPUT, ca.OP_OUTPUT}]
        delta = ca.SX.sym("delta", len(rounded))
        slot = {k: j for j, k in enumerate(rounded)}
        registers: dict[int, ca.SX] = {}
        outputs = [[ca.SX(0)] * function.nnz_out(o) for o in range(function.n_out())]
        for k in range(function.n_instructions()):
            op, ins, out = function.instruction_id(k), function.instruction_input(k), function.instruction_output(k)
            if op == ca.OP_INPUT:
                registers[out[0]] = inputs[ins[0]][ins[1]]
                continue
            if op == ca.OP_OUTPUT:
                outputs[out[0]][out[1]] = registers[ins[0]]
                continue
            if op == ca.OP_CONST:
                value = ca.SX(function.instruction_constant(k))
            else:
                args = [registers[i] for i in ins]
                value = ca.SX.unary(op, args[0]) if len(args) == 1 else ca.SX.binary(op, args[0], args[1])
            registers[out[0]] = value * (1 + delta[slot[k]]) if k in slot else value
        self.size = len(rounded)
        self.function = ca.Function(f"{function.name()}_rounding", [*inputs, delta],
                                    [ca.vertcat(*o) for o in outputs])

    def spread(self, args, exact: list[np.ndarray], epsilon: float, rng: np.random.Generator, draws: int = 4) -> float:
        """Largest relative change of the outputs over `draws` perturbations |δ_k| ≤ `epsilon`."""
        flat = [ca.DM(np.asarray(a, dtype=float).reshape(-1, order="F")) for a in args]
        largest = 0.0
        for _ in range(draws):
            delta = ca.DM(rng.uniform(-epsilon, epsilon, self.size))
            values = [np.array(v).ravel() for v in self.function.call([*flat, delta])]
            largest = max(largest, max(relative_error(v, np.asarray(e).reshape(-1, order="F"))
                                       for v, e in zip(values, exact)))
        return largest


FLOAT_EPSILON = float(np.finfo(np.float32).eps)
# The float C's error was at most 1.5 times the spread over every function of the shipped models
# and a 16-joint chain (measured: 0.3 to 1.43); 8 leaves a margin. The floor covers functions
# whose graph is (nearly) exact.
SPREAD_SAFETY = 8.0
FLOAT_FLOOR = 16 * FLOAT_EPSILON
# a spread above this makes a function ill-conditioned in single precision (fails a float model)
ILL_CONDITIONED = 1e-3


# The compiled float C's error at the points of the manifest's `float_accuracy` (the graph replayed in
# float32 there, `families.float_accuracy`) against that figure: 0.7 to 1.04 times it on the functions
# the figure gives 4 digits or more (panda_elastic, panda_elastic_complete, panda_elastic_friction,
# link1_elastic, panda_elastic_task); where it gives fewer the rounding is chaotic (a Newton solve in
# float: a last-bit difference of libm takes another path), panda_elastic_task's feedforward 3.8 times.
STATED_FACTOR = 2.0
ILL_STATED_FACTOR = 8.0


def _compiled_error(model, library, generated, args) -> float:
    exact = evaluate(generated.function, args)
    return max((relative_error(a, b) for a, b in zip(library.call(generated.name, *args), exact)), default=0.0)


def stated_checks(model, library, stated: dict[str, dict]) -> list[CheckResult]:
    """Per function the compiled float C's error at the points of the manifest's float_accuracy
    (`sample_points`) within STATED_FACTOR times the stated relative error (ILL_STATED_FACTOR where the
    figure leaves fewer than WARN_DIGITS digits; at least FLOAT_FLOOR)."""
    results = []
    for name, points in sample_points(model).items():
        generated = model.generated(name)
        largest = worst([min(1.0, max(_compiled_error(model, library, generated, args), FLOAT_UNIT)) for args in points])
        figure = stated[name]["relative_error"]
        factor = STATED_FACTOR if stated[name]["significant_digits"] >= WARN_DIGITS else ILL_STATED_FACTOR
        results.append(measured(f"C float {name} error <= {factor:g} x manifest float_accuracy ({figure:.1e})",
                                largest, max(FLOAT_FLOOR, factor * figure),
                                "the manifest understates the float error at its own points: a vsagen bug"))
    return results


def float_checks(model, library, sampler, samples: int, seed: int = 0) -> list[CheckResult]:
    """Every function of the float build against its double graph at float-rounded inputs, within
    SPREAD_SAFETY times the Monte-Carlo rounding spread at each input (at least FLOAT_FLOOR)."""
    rng = np.random.default_rng(seed)
    results = []
    for generated in model.functions:
        rounding = RoundingModel(generated.function)
        worst_ratio, error, tolerance, spread = -1.0, 0.0, FLOAT_FLOOR, 0.0
        for _ in range(samples):
            args = arguments(model, generated, sampler, np.float32)
            exact = evaluate(generated.function, args)
            e = max(relative_error(a, b) for a, b in zip(library.call(generated.name, *args), exact))
            s = rounding.spread(args, exact, FLOAT_EPSILON, rng)
            t = max(FLOAT_FLOOR, SPREAD_SAFETY * s)
            spread = max(spread, s)
            if not e / t <= worst_ratio:  # NaN or a new worst: keep this sample's pair
                worst_ratio, error, tolerance = (np.inf if e != e else e / t), e, t
        name = f"C float {generated.name} = CasADi graph (within {SPREAD_SAFETY:g} x rounding spread)"
        ill = spread > ILL_CONDITIONED
        detail = (f"ill-conditioned in single precision: rounding at float resolution alone moves its outputs by "
                  f"up to {spread:.2e} (relative)") if ill else ""
        result = measured(name, error, tolerance, detail)
        if ill and model.spec.precision == "float":
            result = CheckResult(name, False, result.error, result.tolerance,
                                 detail + "; the model is declared float: use precision: double, or rescale")
        results.append(result)
    return results
