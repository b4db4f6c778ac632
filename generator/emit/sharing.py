"""Print the state terms of the control laws once: one shared body of x (and p), a tail per law.

Every law u = c(x, w[, p]) (w the other inputs: v, the reference jets, τ̂_ext) spends almost all
of its operations on terms of the state alone. For the elastic family

    linearizing_control:   u = B K⁻¹ M(q) (v − α(x)),
    controller_continuous: u = B K⁻¹ M(q) (q_d^[4] + Σ_j P_j (q_d^[j] − z_j(x)) − α(x)),

and the sampled controller's prediction evaluates the same law at x and then f(x, u_0). The *cut* of a
law is the set of values of its SX algorithm that depend on x and p only and are read by an operation
that depends on w (or are outputs): M(q)'s entries, α(x), z(x), … (`cut`). `share_state_terms` gives
the union of the cuts of the laws one body, `state_terms(x, p) -> k`, and writes each law as two
calls, state_terms then its tail t(k, x, w, p) (the law's remaining operations, on the cut read from
k): the C holds the state terms once instead of once per law (the Panda elastic: 47,076 -> 34,925
lines, gcc -O2 13.5 -> 9.3 s of CPU on one machine).
A law joins only where this costs at most SLACK more operations than its own body (the union may
hold terms it does not need); with fewer than two laws nothing is shared. The Functions are not
touched: CasADi's export, `vsagen check` and the simulator see the same laws; the C computes the
same operations on the same operands in another order (the last bit may differ, as for every
composed function).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca

from ..families.model import OWN_CONTROLLER, GeneratedFunction, Step
from ..families.tape import algorithm
from ..spec.outputs import PARAMS
from .cprinter import ARITY

LAWS = ("linearizing_control", "controller", "controller_continuous", OWN_CONTROLLER)
STATE_TERMS = "state_terms"
SLACK = 0.05
FIXED = ("x", PARAMS)


@dataclass(frozen=True)
class SharedBody:
    """A body printed once and called by several composed functions (`callers`)."""

    name: str
    function: ca.Function
    callers: tuple[str, ...]
    in_place: bool  # every call stores its results in w (never a caller's output, which may be NULL)


@dataclass(frozen=True)
class _Cut:
    """A law's algorithm split at its cut: `nodes` the cut values (SX of the law's fixed inputs), and
    what rebuilding the tail needs."""

    function: ca.Function
    algorithm: tuple[tuple[int, list, list], ...]  # per instruction: operation, input and output registers
    nodes: list  # SX of the cut values, in the law's own input symbols
    positions: dict[int, int]  # instruction -> its index in nodes
    dependent: frozenset[int]  # the operations that depend on an input other than x and p


def cut(function: ca.Function) -> _Cut:
    """The values of `function` that depend on its inputs x and p only and are read by an operation
    depending on another input, or are outputs."""
    names = function.name_in()
    fixed = tuple(names.index(name) for name in FIXED if name in names)
    depends: dict[int, bool] = {}  # instruction -> depends on an input not fixed
    register: dict[int, int] = {}
    positions: dict[int, int] = {}
    instructions = tuple(zip(*algorithm(function)))
    plain = (ca.OP_INPUT, ca.OP_CONST)
    for k, (op, ins, outs) in enumerate(instructions):
        if op == ca.OP_INPUT:
            depends[k] = ins[0] not in fixed
        elif op == ca.OP_CONST:
            depends[k] = False
        else:
            operands = (register[ins[0]], register[ins[1]]) if ARITY.get(op, 1) == 2 else (register[ins[0]],)
            dependent = depends[operands[0]] or (len(operands) == 2 and depends[operands[1]])
            if op == ca.OP_OUTPUT or dependent:
                for v in operands:
                    if not depends[v] and instructions[v][0] not in plain:
                        positions.setdefault(v, len(positions))
            if op == ca.OP_OUTPUT:
                continue
            depends[k] = dependent
        register[outs[0]] = k
    values = function.instructions_sx()
    return _Cut(function, instructions, [values[k] for k in positions], positions,
                frozenset(k for k, d in depends.items() if d))


def tail(law: _Cut, index: dict[int, int], size: int, name: str) -> ca.Function:
    """t(k, inputs…) with law = t(state_terms(x, p), inputs…): the law's operations that depend on an
    input other than x and p, the cut values read from k (entry index[position])."""
    f = law.function
    terms = ca.SX.sym("k", size)
    inputs = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    nz = [[s.nz[j] for j in range(s.nnz())] for s in inputs]
    outputs = [ca.SX.zeros(f.sparsity_out(o)) for o in range(f.n_out())]
    register: dict[int, ca.SX] = {}
    for k, (op, ins, outs) in enumerate(law.algorithm):
        if op == ca.OP_INPUT:
            value = nz[ins[0]][ins[1]]
        elif op == ca.OP_CONST:
            value = ca.SX(f.instruction_constant(k))
        elif op == ca.OP_OUTPUT:
            outputs[outs[0]].nz[outs[1]] = register[ins[0]]
            continue
        elif k in law.positions:
            value = terms[index[law.positions[k]]]
        elif k not in law.dependent:  # a state term read by state terms only: not in the tail
            continue
        elif ARITY.get(op, 1) == 2:
            value = ca.SX.binary(op, register[ins[0]], register[ins[1]])
        else:
            value = ca.SX.unary(op, register[ins[0]])
        register[outs[0]] = value
    return ca.Function(name, [terms, *inputs], outputs, ["k", *f.name_in()], f.name_out(), {"cse": True})


def _union(cuts: dict[str, _Cut]) -> tuple[ca.Function, dict[str, dict[int, int]]]:
    """state_terms(x, p): every cut value of `cuts` once (equal ones merged by CasADi's cse), and
    per law where its cut values are in the output. Laws of the first one's symbols (the family's,
    made from one graph by `make_functions`) bring their nodes as they are, shared: the Panda
    elastic's union is 11,889 nodes to reduce instead of 17,667 (42 ms instead of 80)."""
    first = next(iter(cuts.values())).function
    common = [first.sx_in(first.name_in().index(name)) for name in FIXED if name in first.name_in()]
    nodes, owners = [], []
    for key, law in cuts.items():
        f = law.function
        own = ca.vertcat(*[f.sx_in(f.name_in().index(name)) for name in FIXED if name in f.name_in()])
        if not law.nodes:
            continue
        if ca.is_equal(own, ca.vertcat(*common)):  # laws of the same symbols share their graph's nodes
            nodes += law.nodes
        else:
            nodes += ca.vertsplit(ca.substitute([ca.vertcat(*law.nodes)], [own], [ca.vertcat(*common)])[0])
        owners += [(key, position) for position in range(len(law.nodes))]
    merged = ca.Function(STATE_TERMS, common, [ca.vertcat(*nodes)], {"cse": True})
    register, defined_by = {}, {}
    for k, (op, ins, outs) in enumerate(zip(*algorithm(merged))):  # output entries defined by one value are one
        if op == ca.OP_OUTPUT:
            defined_by[outs[1]] = register[ins[0]]
        elif op == ca.OP_INPUT:
            register[outs[0]] = ("input", ins[0], ins[1])
        else:
            register[outs[0]] = ("value", k)
    unique: dict = {}
    index: dict[str, dict[int, int]] = {key: {} for key in cuts}
    kept = []
    merged_values = merged.instructions_sx()  # of the merged graph: no second cse needed
    for entry, (key, position) in enumerate(owners):
        value = defined_by[entry]
        if value not in unique:
            unique[value] = len(kept)
            kept.append(merged_values[value[1]] if value[0] == "value" else nodes[entry])
        index[key][position] = unique[value]
    terms = ca.Function(STATE_TERMS, merged.sx_in(), [ca.vertcat(*kept)],
                        [name for name in FIXED if name in first.name_in()], ["k"])
    return terms, index


def _units(functions: tuple[GeneratedFunction, ...]) -> dict[str, ca.Function]:
    """What may be split: the plain laws, and the own steps (the sampled prediction) of composed ones."""
    units = {}
    for g in functions:
        if g.name not in LAWS or "x" not in g.function.name_in():
            continue
        if not g.steps:
            units[g.name] = g.function
        for k, step in enumerate(g.steps):
            if step.callee is None and "x" in step.function.name_in():
                units[f"{g.name}_step{k}"] = step.function
    return units


def share_state_terms(functions: tuple[GeneratedFunction, ...]
                      ) -> tuple[tuple[GeneratedFunction, ...], tuple[SharedBody, ...]]:
    """The laws among `functions` rewritten as calls of one state_terms body and their tails (module
    docstring), and those bodies; `functions` unchanged where fewer than two laws gain."""
    units = _units(functions)
    cuts = {key: cut(f) for key, f in units.items()}
    members = list(cuts)
    while len(members) >= 2:
        terms, index = _union({key: cuts[key] for key in members})
        size = terms.nnz_out(0)
        tails = {key: tail(cuts[key], index[key], size, f"{key}_tail") for key in members}
        keep = [key for key in members if terms.n_instructions() + tails[key].n_instructions()
                <= (1 + SLACK) * units[key].n_instructions()]
        if keep == members:
            break
        members = keep
    if len(members) < 2 or not terms.nnz_out(0):  # nothing to share: a law of its other inputs alone
        return functions, ()
    return _rewritten(functions, terms, tails)


def _rewritten(functions: tuple[GeneratedFunction, ...], terms: ca.Function, tails: dict[str, ca.Function]
               ) -> tuple[tuple[GeneratedFunction, ...], tuple[SharedBody, ...]]:
    """Each law's call (or step) of a split unit as state_terms then its tail."""
    names = {g.name for g in functions}
    assert STATE_TERMS not in names and not names & {f"{key}_tail" for key in tails}, "a shared body's name is taken"
    callers: dict[str, list[str]] = {STATE_TERMS: []}
    in_place: dict[str, bool] = {STATE_TERMS: True}
    out = []
    for g in functions:
        units = [(g.name, Step(g.function, tuple(g.function.name_in()), tuple(g.function.name_out())))] \
            if g.name in tails else [(f"{g.name}_step{j}" if s.callee is None else s.callee, s)
                                     for j, s in enumerate(g.steps)]
        if not any(key in tails for key, _ in units):
            out.append(g)
            continue
        steps = []
        for j, (key, step) in enumerate(units):
            if key not in tails:
                steps.append(step)
                continue
            argument = dict(zip(step.function.name_in(), step.arguments))
            k = f"~k{j}"
            steps += [Step(terms, tuple(argument[name] for name in terms.name_in()), (k,), STATE_TERMS),
                      Step(tails[key], (k, *step.arguments), step.results, f"{key}_tail")]
            for body in (STATE_TERMS, f"{key}_tail"):
                if g.name not in callers.setdefault(body, []):
                    callers[body].append(g.name)
            stored = not set(step.results) & set(g.function.name_out())
            in_place[f"{key}_tail"] = in_place.get(f"{key}_tail", True) and stored
        out.append(dataclasses.replace(g, steps=tuple(steps)))
    bodies = [SharedBody(STATE_TERMS, terms, tuple(callers[STATE_TERMS]), True)]
    bodies += [SharedBody(f"{key}_tail", f, tuple(callers[f"{key}_tail"]), in_place[f"{key}_tail"])
               for key, f in tails.items()]
    return tuple(out), tuple(bodies)
