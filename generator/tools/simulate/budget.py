"""The work budget of one `vsagen simulate` command, over every run it makes, checked before any runs.

A sample of the loop (`loop.run`) calls the law, integrates the plant over the interval (CVODES
evaluating the dynamics many times) and keeps its records; its cost is taken as the operation counts
(`n_instructions`) of the law that runs and of the plant's dynamics plus a constant for the rest:

    W = Σ_runs N_r (n_law,r + n_dynamics + C),   N_r = round(T f_r) samples,   W ≤ MAX_WORK,

the runs being the judged one, each rate of a sweep, the --compare run, the uncompensated run of a
load compensation and every further --law. A per-run bound on samples alone (`MAX_STEPS`) let a
command run for an hour (1e6 samples of the Panda; 16 rates of a sweep each at its bound).
"""

from __future__ import annotations

from dataclasses import dataclass

from ...errors import UserError
from ...families.model import BuiltModel
from ...spec.experiment import Experiment
from ..sampled_map import law_name

# Measured with `vsagen simulate models/<m>.yaml --no-plots` (2 shared cores): planar2_elastic 0.59 ms a
# sample (794 + 116 + 3000 = 3,910 per sample: 639,000 samples, 6.3 min at the budget), panda_elastic
# 2.47 ms (11,500 + 1,932 + 3,000 = 16,432: 152,000 samples, 6.3 min); on a busier machine (the probe's
# 0.78 and 3.3 ms) 8.3 and 8.4 min. Their shipped experiments take 1.6e7 and 3.3e7.
SAMPLE_OVERHEAD = 3000  # operations a sample costs besides the law's and the dynamics'
MAX_WORK = 2.5e9


@dataclass(frozen=True)
class PlannedRun:
    """One run of a command: what it is, its samples and the operation counts of its law and plant."""

    label: str
    samples: int
    law: int
    plant: int

    @property
    def work(self) -> float:
        return float(self.samples) * (self.law + self.plant + SAMPLE_OVERHEAD)

    def describe(self) -> str:
        return f"{self.label}: {self.samples} samples x ({self.law} + {self.plant} + {SAMPLE_OVERHEAD})"


def law_operations(model: BuiltModel, experiment: Experiment) -> int:
    """n_instructions of the law the loop runs for `experiment` (`loop.Controller.law`'s choice)."""
    name = "adaptive_step" if experiment.adaptive else experiment.law or law_name(model)
    return model.function(name).n_instructions() if model.has(name) else 0


def plant_operations(model: BuiltModel) -> int:
    """n_instructions of the plant's dynamics (with a compensator, the plant's before it)."""
    return (model.plant or model.function("dynamics")).n_instructions()


def planned_run(label: str, model: BuiltModel, plant: BuiltModel, experiment: Experiment,
                rate: float | None = None) -> PlannedRun:
    """The run of `model`'s law for `experiment` (at `rate`, default the experiment's) on `plant`."""
    samples = int(round(experiment.duration * (rate or experiment.rate)))
    return PlannedRun(label, samples, law_operations(model, experiment), plant_operations(plant))


def within_work_budget(name: str, runs: list[PlannedRun]) -> None:
    """Refuse (UserError, exit 2) the runs of a command whose work W (the module's) exceeds MAX_WORK,
    naming the runs, their figures and what to shorten."""
    total = sum(run.work for run in runs)
    if total <= MAX_WORK:
        return
    shown = "; ".join(run.describe() for run in runs[:4]) + (f"; and {len(runs) - 4} more" if len(runs) > 4 else "")
    raise UserError(f"{name}: {len(runs)} run(s) of {sum(run.samples for run in runs)} samples in all would take "
                    f"{total:.3g} operations (samples x (law + dynamics + {SAMPLE_OVERHEAD} a sample): {shown}), "
                    f"beyond the budget of {MAX_WORK:g} (6 to 8 minutes of planar2_elastic or panda_elastic here)",
                    hint="Shorten the experiment (experiment.duration, --duration), lower the rate, or make fewer "
                         "runs (rates of a sweep, --law, --compare, the uncompensated run of a load compensation).")
