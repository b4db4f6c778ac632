"""The sampled law's rate in C: `<MODEL>_CONTROL_RATE_HZ`, `<MODEL>_CONTROL_PERIOD` and a call that
refuses any other period.

The sampled `controller` (`laws.sampled`) holds its period T = 1 / rate inside: it predicts the
state at the middle of the zero-order hold, x_mid = x_k + (T/2) f(x_k, u_0), so called at another
rate it is a wrong law that still returns 0. `<model>_controller_checked(dt, <controller_flat's
arguments>)` compares the caller's sample time with the built period first:

    |dt − T| > RATE_TOLERANCE · T (a NaN dt included)  ->  <MODEL>_ERR_RATE_MISMATCH, outputs untouched,
    otherwise                                          ->  exactly what <model>_controller_flat returns.

The comparison is made in the model's precision (float: T and the tolerance are float literals; the
relative 1e-6 is 8 float ulps).
"""

from __future__ import annotations

from .cprinter import literal, real_type

RATE_TOLERANCE = 1e-6
RATE_MISMATCH = ("rate_mismatch", 8)  # the status controller_checked returns (after the guard statuses)


def rate_check(model: str, rate: float | None, functions: list[dict], precision: str,
               checked: str = "controller") -> dict | None:
    """What the templates print of the rate check, or None for a model without a sampled law;
    `functions` are the function data of the build (the controller's flat parameters among them), `checked`
    the sampled law's function (`controller`, or `controller_feedback_linearization` where `controller` is
    another declared law: its continuous form, `controller_continuous`, has no period)."""
    law = next((f for f in functions if f["name"] == checked), None)
    if rate is None or law is None or not any(f["name"] == "controller_continuous" for f in functions):
        return None
    names = [i["name"] for i in law["inputs"]] + [o["name"] for o in law["outputs"]] + ["work"]
    return {"law": checked, "symbol": f"{model}_{checked}_checked", "flat_symbol": f"{law['symbol']}_flat",
            "guard": law["guard"], "status": RATE_MISMATCH[0].upper(),
            "parameters": f"{real_type(model)} dt, {law['flat_parameters']}", "arguments": ", ".join(names),
            "rate": literal(rate, precision), "period": literal(1.0 / rate, precision),
            "tolerance": literal(RATE_TOLERANCE, precision), "fabs": "fabsf" if precision == "float" else "fabs",
            "manifest": {"symbol": f"{model}_{checked}_checked", "law": checked, "rate_hz": rate,
                         "period_s": 1.0 / rate, "relative_tolerance": RATE_TOLERANCE,
                         "status": RATE_MISMATCH[0]}}
