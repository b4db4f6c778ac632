"""What a worker executes: a batch of runs of one `Job`, each reduced to its figures (`Outcome`).

The loop's library is compiled once per worker process and source (`closed_loop.compiled`, cached by
the source's sha256); a run's figures depend only on the job and the run, never on the worker or on
which other runs share its batch, so a study gives the same numbers on any number of workers.

Per run, after the transient (samples t ≥ transient): the position error max |y − y_d| (y = q, or the
declared outputs), and its rms; over the whole run: the peak input ratio max |u_i| / ū_i of the law's
output against the limits (above 1: the actuator saturates), the fraction of samples in which the
plant input was clipped, and whether the run stayed stable (every call succeeded, the state finite
and below 1e8, to the end).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..closed_loop.compiled import ClosedLoop, LoopRun, compile_source
from .job import Job, Run

_LOOPS: dict[str, ClosedLoop] = {}  # per worker process: sha256 of the source -> the loaded loop


@dataclass(frozen=True)
class Outcome:
    """The figures of one run (`index`: its sample's)."""

    index: int
    stable: bool
    failure: str  # why it stopped ("" when it ran to the end)
    done: int  # samples run
    position_error: float  # max |y - y_d| after the transient (nan without samples there)
    position_rms: float
    peak_input_ratio: float  # max |u_i| / limit_i of the law's output (nan without limits)
    saturated_fraction: float  # of the samples run, those with a clipped input
    stiffness_error: float = float("nan")  # max |s - s_d| / s_d after the transient (nan without a stiffness)


def loop_of(job: Job) -> ClosedLoop:
    """The compiled loop of `job`, compiled and loaded at most once per process."""
    loop = _LOOPS.get(job.sha256)
    if loop is None:
        loop = _LOOPS[job.sha256] = ClosedLoop(compile_source(job.source, job.layout.precision), job.layout)
    return loop


def execute(job: Job, run: Run) -> LoopRun:
    """The closed loop of one run."""
    return loop_of(job).run(run.x0, job.p_ctrl, run.p_plant, job.rows, job.tau_ext, job.dt, job.substeps,
                            job.u_min, job.u_max, job.gains, job.noise_std, run.noise_seed)


def tracked(job: Job, out: LoopRun) -> np.ndarray:
    """y at the samples run: q, or the declared outputs of the states (with ξ) at the controller's parameters."""
    if not job.tracked:
        return out.x[:, :job.layout.n]
    output = ca.Function.deserialize(job.tracked)
    states = np.concatenate([out.x, out.xi], axis=1) if job.layout.n_xi else out.x
    args = [states.T] + ([np.tile(job.p_ctrl[:, None], len(states))] if output.n_in() > 1 else [])
    return np.array(output.map(len(states))(*args)).T


def stiffness_error(job: Job, run: Run, out: LoopRun) -> float:
    """max |s − s_d| / s_d after the transient: the held command of the direct vsa model against s_d at
    both ends of its interval, else the plant's stiffness of its state (`job.stiffness_signal`)."""
    if not job.stiffness:
        return float("nan")
    n, s_d, first = job.layout.n, job.s_d, job.judged_from
    if job.stiffness == "input":
        held = out.plant_u[:, n:]
        start, end = s_d[:out.done], s_d[1:out.done + 1]
        error = np.maximum(np.abs(held - start) / start, np.abs(held - end) / end)[first:]
    else:
        stiffness = ca.Function.deserialize(job.stiffness_of).map(len(out.x))
        s = np.array(stiffness(out.x.T, np.tile(run.p_plant[:, None], len(out.x)))).T
        error = (np.abs(s - s_d[:len(s)]) / s_d[:len(s)])[first:]
    return float(np.max(error)) if error.size else float("nan")


def demanded(job: Job, out: LoopRun) -> np.ndarray:
    """The plant input before clipping: the law's output (with a compensator, whose output the loop logs
    clipped only, the clipped input: its ratio then stays at most 1 and the clipping shows in the
    saturated fraction)."""
    return out.u if job.layout.nu_law == job.layout.nu and not job.layout.compensator else out.plant_u


def outcome(job: Job, run: Run, out: LoopRun) -> Outcome:
    steps = len(job.tau_ext)
    stable = out.failure is None and out.done == steps
    error = np.abs(tracked(job, out) - job.y_d[:out.done + 1])[job.judged_from:]
    limited = np.isfinite(job.u_max)
    ratio = (float(np.max(np.abs(demanded(job, out)[:, limited]) / job.u_max[limited]))
             if np.any(limited) and out.done else float("nan"))
    return Outcome(run.index, stable, out.failure or "", out.done,
                   float(np.max(error)) if error.size else float("nan"),
                   float(np.sqrt(np.mean(error ** 2))) if error.size else float("nan"),
                   ratio, float(np.count_nonzero(out.clipped) / out.done) if out.done else 0.0,
                   stiffness_error(job, run, out))


def run_batch(job: Job, runs: list[Run]) -> list[Outcome]:
    """The figures of every run of a batch, in its order (the task a Dask worker executes)."""
    return [outcome(job, run, execute(job, run)) for run in runs]
