"""`vsagen simulate`: the generated C controller in closed loop with an independently integrated plant.

The controller is the compiled generated C (`controller`; `computed_torque` for rigid models),
called at a fixed rate with zero-order hold, as firmware calls it. For the direct VSA model the
extension states (k, k̇) are the controller's own and are advanced by the generated
`compensator_step`; the physical stiffness command τ_k = k is held over the sample interval.
With a load or observer gains in the experiment, the momentum observer runs as the generated
`observer_init` / `observer_step` on every sample (every family that has it).

The plant is the model's symbolic `dynamics` (built from a possibly mismatched spec: scaled
masses, other runtime parameter values), integrated by CVODES with tight tolerances between
samples; an external torque enters through `dynamics_load` or as M(q)⁻¹ τ_ext on q̈. Errors are
those of the true plant state, never of the noisy measurement.

With `--plant c` the whole loop runs in C instead (`tools.closed_loop`): the same law, observer and
compensator called from C, the plant input clipped at the model's limits, fixed-step RK4.

Modules, along the seams of a run: `controller` (the C library), `plant` (the integrated plant
and its initial state), `loop` (the sampled closed loop), `c_loop` (the same loop in C), `metrics` (the result and its error
figures), `plots` (CSV and figures), `arguments` and `command` (the command line).
"""

from importlib import import_module

_EXPORTS = {"Result": "metrics", "compile_library": "controller", "run": "loop", "simulate_command": "command",
            "summary": "metrics", "write_outputs": "plots"}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    """The package's exports, imported on first use: `vsagen build` reads only `arguments` and
    should not pay for the closed loop's modules (PEP 562)."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
