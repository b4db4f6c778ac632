"""Check of `controller_sampled` on compiled code: it is the continuous `controller` evaluated at the
one-step prediction x + (T/2) dynamics(x, controller(x, J)) with the jets J shifted by T/2 along
their Taylor series (T = 1 / control.rate), composed here from the compiled functions themselves."""

from __future__ import annotations

from math import factorial

from ..families.model import BuiltModel
from ..families.samples import arguments
from ..spec.outputs import jet_names
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import IDENTITY_TOLERANCE
from .results import measured, relative_error, worst


def sampled(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    period = 1.0 / model.spec.control_rate
    generated = next(g for g in model.functions if g.name == "controller_sampled")
    names = [name for name, _, _ in generated.inputs]
    where = {jet: (block, j) for block, degrees in model.chains for j, jet in enumerate(jet_names(block, max(degrees)))}
    p = ["p"] if "p" in names else []

    def error() -> float:
        args = dict(zip(names, arguments(model, generated, sampler)))
        extra = [args["p"]] if p else []
        u0 = lib.call("controller", *[args[n] for n in names])[0]
        predicted = args["x"] + period / 2 * lib.call("dynamics", args["x"], u0, *extra)[0]
        jets = {}
        for name in names:
            if name in where:
                jets.setdefault(where[name][0], []).append(args[name])
        moved = {block: [sum(jet[j + m] * (period / 2) ** m / factorial(m) for m in range(len(jet) - j))
                         for j in range(len(jet))] for block, jet in jets.items()}
        composed = [predicted if n == "x" else moved[where[n][0]][where[n][1]] if n in where else args[n] for n in names]
        expected = lib.call("controller", *composed)[0]
        return relative_error(lib.call("controller_sampled", *[args[n] for n in names])[0], expected)
    return [measured("controller_sampled = controller at x + T/2 dynamics, jets shifted by T/2",
                     worst(error() for _ in range(samples)), IDENTITY_TOLERANCE)]
