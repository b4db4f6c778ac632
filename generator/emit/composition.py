"""Print a composed function (`families.model.compose`) as calls of C bodies.

A composed function is y = s_K(… s_1(x)): each step either calls another generated function's
body (its `callee`: the sampled controller calls `controller_continuous`'s, the observer's step
`observer_init`'s) or a body printed here for it (the sampled controller's prediction, the
observer's update). The values between the steps live in CasADi's work array `w`
(`w + offset`; the function's sz_w, the flat API's work after the outputs), not on the stack: on the
Cortex-M7 the Panda elastic controller's 63 reals of prediction would add 504 B to a call's stack.
Its inputs and outputs are passed on as the pointers `x<i>` and `r<o>`, so a callee writing an
output checks it for NULL itself. The C computes the same
operations on the same operands as the inlined Function (`compose` builds it from the same
steps); only the order differs between bodies, so results may differ in the last bit where the
compiler contracts differently (`vsagen check` compares the compiled C with the Function).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..families.model import GeneratedFunction
from .cprinter import PrintedBody, c_parameters, print_body


@dataclass(frozen=True)
class Call:
    """One body a composed function calls: its symbol and what its stack bound needs."""

    symbol: str
    printed: PrintedBody
    pointers: int  # its parameters (inputs read and outputs written)
    input_size: int  # reals it reads


@dataclass(frozen=True)
class ComposedBody:
    """The C of a composed function: its body's statements and the bodies it calls."""

    lines: tuple[str, ...]
    declarations: tuple[str, ...]  # none: the values between the steps are in w
    arrays: int  # their reals in w (sz_w)
    inputs_read: tuple[int, ...]
    outputs_written: tuple[int, ...]
    max_input_size: int
    calls: tuple[Call, ...]  # in order, a callee once per call
    private: tuple[dict, ...]  # the steps' own bodies: symbol, parameters, declarations, body
    prototypes: tuple[str, ...]  # the callees' bodies, declared before the call (they may come later)


def print_composition(model: str, generated: GeneratedFunction, precision: str, printed: dict[str, PrintedBody],
                      later: set[str]) -> ComposedBody:
    """The calls of `generated.steps`; `printed` holds the printed body of every callee, `later` names
    the functions whose bodies the file defines after this one (declared here first)."""
    f = generated.function
    inputs = {f.name_in(i): f"x{i}" for i in range(f.n_in())}
    outputs = {f.name_out(o): f"r{o}" for o in range(f.n_out())}
    arrays: dict[str, str] = {}  # name -> its place in w (C text)
    used = 0
    read: set[int] = set()
    written: set[int] = set()
    lines, calls, private, prototypes = [], [], [], []

    def operand(name: str) -> str:
        assert name not in outputs, f"{f.name()}: output {name} read by a later step (it may be NULL)"
        if name in inputs:
            read.add(f.name_in().index(name))
            return inputs[name]
        return arrays[name]

    def result(name: str, size: int) -> str:
        nonlocal used
        if name in outputs:
            written.add(f.name_out().index(name))
            return outputs[name]
        assert name not in arrays and name not in inputs, f"{f.name()}: {name} defined twice"
        arrays[name] = f"w + {used}" if used else "w"
        used += size
        return arrays[name]

    for k, step in enumerate(generated.steps):
        if step.callee is None:
            # stored in place where every result is in w; an output of the composed function may be NULL
            body = print_body(step.function, precision, outputs_given=not set(step.results) & set(outputs))
            symbol = f"{model}_{generated.name}_step{k}_body"
            private.append({"symbol": symbol, "parameters": c_parameters(body), "declarations": list(body.declarations),
                            "body": list(body.lines)})
        else:
            body = printed[step.callee]
            symbol = f"{model}_{step.callee}_body"
            prototype = f"static void {symbol}({c_parameters(body)});"
            if step.callee in later and prototype not in prototypes:
                prototypes.append(prototype)
        args = [operand(step.arguments[i]) for i in body.inputs_read]
        args += [result(step.results[o], step.function.nnz_out(o)) for o in body.outputs_written]
        lines.append(f"{symbol}({', '.join(args)});")
        calls.append(Call(symbol, body, len(args), sum(step.function.nnz_in(i) for i in body.inputs_read)))
    inputs_read = tuple(sorted(read))
    return ComposedBody(tuple(lines), (), used, inputs_read,
                        tuple(sorted(written)), max((f.nnz_in(i) for i in inputs_read), default=0), tuple(calls),
                        tuple(private), tuple(prototypes))
