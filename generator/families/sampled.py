"""The sampled-data controller: feedback linearization under a zero-order hold at a known rate.

The continuous law u = c(x, y_d jets) is exact only while u may change continuously; held over
[t_k, t_k + T) its error grows with ω_max T. `controller_sampled` evaluates the law at the middle
of the hold interval instead, by a one-step prediction through the model's own dynamics
(the prediction-based compensation of the hold in the sampled-data literature):

    u_0 = c(x_k, J(t_k)),   x_mid = x_k + (T/2) f(x_k, u_0),   u_k = c(x_mid, J(t_k + T/2)),

with the reference jets moved to t_k + T/2 by their Taylor series, y^(j)(t + h) ≈
Σ_{m ≤ r − j} y^(j+m)(t) h^m / m! (the jets the controller takes, nothing more). The held u_k then
matches the continuous law at the interval's midpoint, which removes most of the first-order term
of the hold's error: measured on the Panda elastic at 1 kHz, 7.1e-3 rad with `controller` and
1.2e-4 with this law; on planar2_elastic 68x and 95x better at 500 and 1000 Hz, its error falling
by 2.8 per halving of T (the continuous law's by 2.0). It is a pure function of (x, jets, p), T fixed at build time (`control.rate`).
"""

from __future__ import annotations

from math import factorial

import casadi as ca

from .model import BuiltModel, GeneratedFunction, make_function


def shifted(jets: dict[str, list], h: float) -> dict[str, list]:
    """Each block's jet [y, ẏ, …, y^(r)] moved by h along its Taylor series (truncated at y^(r));
    the entries may be CasADi or numpy values."""
    return {name: [sum((jet[j + m] * (h ** m / factorial(m)) for m in range(1, len(jet) - j)), jet[j])
                   for j in range(len(jet))] for name, jet in jets.items()}


def sampled_controller(model: BuiltModel, rate: float) -> GeneratedFunction:
    """`controller_sampled(x, jets…[, p]) -> u` for the sample period T = 1 / rate."""
    controller, dynamics = model.function("controller"), model.function("dynamics")
    names = [controller.name_in(i) for i in range(controller.n_in())]
    symbols = [ca.SX.sym(name, controller.size1_in(i)) for i, name in enumerate(names)]
    by_name = dict(zip(names, symbols))
    where = model.jet_positions
    blocks: dict[str, list[ca.SX]] = {}
    for name in names:
        if name in where:
            blocks.setdefault(where[name][0], []).append(by_name[name])
    period = 1.0 / rate
    p = [by_name["p"]] if "p" in by_name else []
    predicted = by_name["x"] + (period / 2) * dynamics(by_name["x"], controller(*symbols), *p)
    middle = shifted(blocks, period / 2)
    args = [predicted if name == "x" else middle[where[name][0]][where[name][1]] if name in where else by_name[name]
            for name in names]
    return make_function("controller_sampled", list(zip(names, symbols)), [(controller.name_out(0), controller(*args))],
                         f"u = controller(x + T/2 dynamics(x, controller(x, J)), J shifted by T/2), T = 1/{rate:g} s: "
                         "the continuous law at the middle of the zero-order hold")
