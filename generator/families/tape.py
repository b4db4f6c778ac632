"""The SX algorithm of a Function as plain lists: what the C printer prints and the float replay replays."""

from __future__ import annotations

import casadi as ca
from casadi import _casadi


def algorithm(function: ca.Function) -> tuple[list[int], list[list[int]], list[list[int]]]:
    """Per instruction of `function`'s SX algorithm: its operation code, input and output registers.
    Read through CasADi's SWIG functions directly (casadi is pinned): its Python wrappers add 0.4 µs
    to each of the 3 reads, which was a tenth of printing the Panda elastic."""
    n = function.n_instructions()
    get_id, get_input, get_output = (_casadi.Function_instruction_id, _casadi.Function_instruction_input,
                                     _casadi.Function_instruction_output)
    return ([get_id(function, k) for k in range(n)], [get_input(function, k) for k in range(n)],
            [get_output(function, k) for k in range(n)])
