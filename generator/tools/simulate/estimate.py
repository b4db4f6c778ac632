"""The on-line parameter estimate of a run (`control.estimate`: `laws.estimation`), as a firmware loop
runs it: started at the first sample, then stepped at each next one with the input held before it, its
params_hat the laws' (and the observer's) params from then on."""

from __future__ import annotations

import numpy as np

from ...laws.adaptive import ESTIMATE
from ...laws.estimation import INIT, STEP
from ...verify.ccompile import Library


class ParameterEstimate:
    """The estimator's state over a run (inactive where the library has no parameter_estimator)."""

    def __init__(self, library: Library, names: tuple[str, ...], estimated: tuple[str, ...], nominal: np.ndarray,
                 dt: float):
        self.library, self.nominal, self.dt = library, nominal, dt
        self.recorded = [(name, names.index(name)) for name in estimated]
        self.active = INIT in library.functions
        self.state = None

    def update(self, i: int, x: np.ndarray, u_prev: np.ndarray | None, records: dict[str, list]) -> np.ndarray:
        """The params the law runs with at sample i (the nominal ones without an estimator); the estimated
        ones recorded per parameter as `params_hat:<name>`."""
        if not self.active:
            return self.nominal
        if i == 0:
            self.state = self.library.call(INIT, x, self.nominal)[0]
            estimate = self.nominal
        else:
            self.state, estimate = self.library.call(STEP, self.state, x, u_prev, [self.dt], self.nominal)
        for name, k in self.recorded:
            records.setdefault(f"{ESTIMATE}:{name}", []).append(estimate[k])
        return estimate
