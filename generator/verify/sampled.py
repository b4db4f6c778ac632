"""Check of the sampled-data `controller` on compiled code: it is `controller_continuous` evaluated
at the one-step prediction x + (T/2) dynamics(x, controller_continuous(x, J)) with the jets J
shifted by T/2 along their Taylor series (`laws.sampled.shifted`, T = 1 / control rate),
composed here from the compiled functions themselves (a compensated law predicts by
dynamics_load at its tau_ext_hat)."""

from __future__ import annotations

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel
from ..laws.sampled import CONTINUOUS, shifted
from ..families.samples import arguments
from ..spec.outputs import PARAMS
from ..spec.sampling import Sampler
from .ccompile import Library
from .consistency import IDENTITY_TOLERANCE, caller
from .results import measured, relative_error, worst


def sampled(lib: Library, model: BuiltModel, sampler: Sampler, samples: int) -> list:
    period = 1.0 / model.spec.control_rate
    generated = model.generated(model.linearizing_law)  # the sampled feedback-linearization law
    names = [name for name, _, _ in generated.inputs]
    where = model.jet_positions
    call = caller(lib, model)

    def error() -> float:
        args = dict(zip(names, arguments(model, generated, sampler)))
        p = args.get(PARAMS)
        inputs = [args[n] for n in names if n != PARAMS]
        u = call(CONTINUOUS, *inputs, p=p)[0]
        flow = call("dynamics_load", args["x"], u, args[LOAD_INPUT], p=p) if LOAD_INPUT in args else \
            call("dynamics", args["x"], u, p=p)
        predicted = args["x"] + period / 2 * flow[0]
        jets: dict[str, list] = {}
        for name in names:
            if name in where:
                jets.setdefault(where[name][0], []).append(args[name])
        moved = shifted(jets, period / 2)
        composed = [predicted if n == "x" else moved[where[n][0]][where[n][1]] if n in where else args[n]
                    for n in names if n != PARAMS]
        return relative_error(call(generated.name, *inputs, p=p)[0], call(CONTINUOUS, *composed, p=p)[0])
    return [measured(f"{generated.name} = {CONTINUOUS} at x + T/2 dynamics, jets shifted by T/2",
                     worst(error() for _ in range(samples)), IDENTITY_TOLERANCE)]
