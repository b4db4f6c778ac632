"""alpha_decoupling: α(x) and Q(x) from one evaluation, and `alpha` and `decoupling` through its C body.

A control law needs both terms of y^(r) = α(x) + Q(x) u, and the two share almost everything (for
the elastic family M(q), its LDLᵀ factor, q̈ and q^[3]: α = M⁻¹ (S̈ − w₂), Q = M⁻¹ K B⁻¹ from the same
factor), so `alpha_decoupling(x) -> (alpha, Q)` is one Function of both (cse merges what the two
graphs repeat: the Panda elastic 5,500 + 1,096 -> 5,841 operations; a family that makes its functions
in one `make_functions` batch makes this one there too, from the batch's reduced nodes, with no cse of
its own: `fused_definitions`). `alpha` and `decoupling` keep
their Functions and are printed as calls of that body with the other's pointer NULL: the printer puts
the operations only one output needs in that output's own branch (`cprinter.BRANCH_MIN_OPERATIONS`),
so each call skips the other's (`decoupling` computes M(q), its factor and M⁻¹, the Panda's 289
operations of Q's branch after the 674 both need), and the C file holds every operation once.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from .model import BuiltModel, Step, make_function

FUSED = "alpha_decoupling"


def _same_inputs(a: ca.Function, b: ca.Function) -> bool:
    return a.name_in() == b.name_in() and all(a.sparsity_in(i) == b.sparsity_in(i) for i in range(a.n_in()))


def with_alpha_decoupling(model: BuiltModel) -> BuiltModel:
    """Adds alpha_decoupling after `decoupling` where the model has `alpha` and `decoupling` of the
    same inputs and without domain guards (no family guards them), and makes both calls of its body
    (each discarding the other's output)."""
    if not (model.has("alpha") and model.has("decoupling")):
        return model
    alpha, decoupling = model.generated("alpha"), model.generated("decoupling")
    a, q = alpha.function, decoupling.function
    if alpha.steps or alpha.guard or decoupling.guard or not _same_inputs(a, q):
        return model
    names = list(a.name_in())
    if model.has(FUSED):  # made with the family's functions (`fused_definitions`)
        fused = model.generated(FUSED)
    else:
        symbols = [ca.SX.sym(a.name_in(i), a.sparsity_in(i)) for i in range(a.n_in())]
        fused = make_function(FUSED, list(zip(names, symbols)), [(a.name_out(0), *a.call(symbols)),
                                                                 (q.name_out(0), *q.call(symbols))],
                              f"({alpha.equation}) and ({decoupling.equation}), one evaluation")
    function = fused.function
    calls = {"alpha": Step(function, tuple(names), (a.name_out(0), "~" + q.name_out(0)), callee=FUSED),
             "decoupling": Step(function, tuple(names), ("~" + a.name_out(0), q.name_out(0)), callee=FUSED)}
    functions = []
    for g in model.functions:
        if g.name != FUSED:
            functions.append(dataclasses.replace(g, steps=(calls[g.name],)) if g.name in calls else g)
        if g.name == "decoupling":
            functions.append(fused)
    return dataclasses.replace(model, functions=tuple(functions))


def fused_definitions(alpha: tuple, decoupling: tuple) -> list[tuple]:
    """For a family's `make_functions` batch, from the definitions of alpha and decoupling (the same
    inputs): that of alpha_decoupling, whose outputs are then the batch's reduced nodes of both (no cse
    of its own: the Panda elastic 21 ms less), or none where either is guarded."""
    if len(alpha) > 4 and alpha[4] or len(decoupling) > 4 and decoupling[4]:
        return []
    return [(FUSED, alpha[1], alpha[2] + decoupling[2], f"({alpha[3]}) and ({decoupling[3]}), one evaluation")]
