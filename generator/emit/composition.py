"""Print a composed function (`families.model.compose`) as calls of C bodies.

A composed function is y = s_K(… s_1(x)): each step either calls another body (its `callee`: a
generated function's, as the observer's step calls `observer_init`'s, or a shared one of
`emit.sharing`, as the laws call `state_terms` and their tails) or a body printed here for it (the
observer's update, a sampled prediction that shares nothing). The values between the steps live in
CasADi's work array `w` (`w + offset`; the function's sz_w, the flat API's work after the outputs),
not on the stack: on the Cortex-M7 the Panda elastic controller's 63 reals of prediction would add
504 B to a call's stack. A value's place is given up after the last step that reads it and taken by
the first later result that fits (the sampled controller's second `state_terms` writes where the
first one's terms were). Its inputs and outputs are passed on as the pointers `x<i>` and `r<o>`, so
a callee writing an output checks it for NULL itself; a result nothing reads gets NULL. The C
computes the same operations on the same operands as the inlined Function (`compose` builds it from
the same steps); only the order differs between bodies, so results may differ in the last bit where the
compiler contracts differently (`vsagen check` compares the compiled C with the Function).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..families.model import GeneratedFunction
from .cprinter import PrintedBody, c_parameters, print_body, real_type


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
    real: str  # the C type of its values (`cprinter.real_type`)


def print_composition(model: str, generated: GeneratedFunction, precision: str, printed: dict[str, PrintedBody],
                      later: set[str]) -> ComposedBody:
    """The calls of `generated.steps`; `printed` holds the printed body of every callee, `later` names
    the functions whose bodies the file defines after this one (declared here first)."""
    f = generated.function
    inputs = {f.name_in(i): f"x{i}" for i in range(f.n_in())}
    outputs = {f.name_out(o): f"r{o}" for o in range(f.n_out())}
    last_read = {name: k for k, step in enumerate(generated.steps) for name in step.arguments}
    arrays: dict[str, tuple[int, int]] = {}  # name -> its place in w: offset, size
    free: list[tuple[int, int]] = []  # places no later step reads
    used = 0
    read: set[int] = set()
    written: set[int] = set()
    lines, calls, private, prototypes = [], [], [], []

    def operand(name: str) -> str:
        assert name not in outputs, f"{f.name()}: output {name} read by a later step (it may be NULL)"
        if name in inputs:
            read.add(f.name_in().index(name))
            return inputs[name]
        return _place(arrays[name][0])

    def result(name: str, size: int) -> str:
        """The first free place that fits (a value no later step reads gives its place up), else w's end."""
        nonlocal used
        if name in outputs:
            written.add(f.name_out().index(name))
            return outputs[name]
        assert name not in arrays and name not in inputs, f"{f.name()}: {name} defined twice"
        fitting = [place for place in free if place[1] >= size]
        if fitting:
            offset, room = fitting[0]
            free.remove((offset, room))
            if room > size:
                free.append((offset + size, room - size))
        else:
            offset, used = used, used + size
        arrays[name] = (offset, size)
        return _place(offset)

    for k, step in enumerate(generated.steps):
        if step.callee is None:
            # stored in place where every result is in w; an output of the composed function may be NULL
            body = print_body(step.function, precision, real_type(model), outputs_given=not set(step.results) & set(outputs))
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
        given_up = [name for name, at in last_read.items() if at == k and name in arrays]
        args += ["0" if _discarded(step.results[o], body, last_read, outputs) else
                 result(step.results[o], step.function.nnz_out(o)) for o in body.outputs_written]
        free.extend(sorted(arrays[name] for name in given_up))  # read for the last time by this call
        free.sort()
        lines.append(f"{symbol}({', '.join(args)});")
        calls.append(Call(symbol, body, len(args), sum(step.function.nnz_in(i) for i in body.inputs_read)))
    inputs_read = tuple(sorted(read))
    return ComposedBody(tuple(lines), (), used, inputs_read,
                        tuple(sorted(written)), max((f.nnz_in(i) for i in inputs_read), default=0), tuple(calls),
                        tuple(private), tuple(prototypes), real_type(model))


def _discarded(name: str, body: PrintedBody, last_read: dict[str, int], outputs: dict[str, str]) -> bool:
    """A result no later step reads and no output is, of a body that takes NULL for it: the callee then
    skips what only that result needs (`alpha` calling `alpha_decoupling`'s body without Q)."""
    return body.null_outputs and name not in last_read and name not in outputs


def _place(offset: int) -> str:
    return f"w + {offset}" if offset else "w"
