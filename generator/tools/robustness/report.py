"""The figures of a study: per law the stable fraction, the error quantiles of the stable runs after
the transient, the peak input ratio, the saturated fraction, the worst run and its plant; as the JSON
of DESIGN 9.5, a table, and plots (box plots of the errors, the worst run's trajectories).

The worst run: the unstable one that failed first (ties: the lowest sample), else the stable one of
the largest error.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...emit.writer import write_recorded
from ...spec.perturbation import Sample
from ..table import table_text
from .job import Run
from .runs import Outcome

QUANTILES = {"p50": 50, "p95": 95}


def _quantiles(values: list[float]) -> dict:
    finite = np.array([v for v in values if math.isfinite(v)])
    if not finite.size:
        return {key: None for key in (*QUANTILES, "max")}
    return {key: float(np.percentile(finite, q)) for key, q in QUANTILES.items()} | {"max": float(np.max(finite))}


def worst(outcomes: list[Outcome]) -> Outcome:
    unstable = [o for o in outcomes if not o.stable]
    if unstable:
        return min(unstable, key=lambda o: (o.done, o.index))
    return max(outcomes, key=lambda o: (o.position_error if math.isfinite(o.position_error) else -1.0, -o.index))


def law_figures(outcomes: list[Outcome], runs: list[Run], names: tuple[str, ...]) -> dict:
    """The JSON entry of one law."""
    stable = [o for o in outcomes if o.stable]
    bad = worst(outcomes)
    plant = dict(zip(names, (float(v) for v in runs[bad.index].p_plant)))
    return {"stable_fraction": len(stable) / len(outcomes),
            "position_error": _quantiles([o.position_error for o in stable]),
            "position_rms": _quantiles([o.position_rms for o in stable]),
            **({"stiffness_error": _quantiles([o.stiffness_error for o in stable])}
               if any(math.isfinite(o.stiffness_error) for o in outcomes) else {}),
            "peak_input_ratio": {key: value for key, value in _quantiles([o.peak_input_ratio for o in outcomes]).items()
                                 if key != "p50"},
            "saturated_fraction": float(np.mean([o.saturated_fraction for o in outcomes])),
            "worst": {"sample": bad.index, "stable": bad.stable, "failure": bad.failure,
                      "position_error": bad.position_error if math.isfinite(bad.position_error) else None,
                      "plant": plant}}


def _number(value) -> str:
    return "-" if value is None else f"{value:.3g}"


def table(model: str, figures: dict, samples: int, engine: dict) -> str:
    """The report printed on the terminal."""
    lines = [f"{model}: {samples} plants ({engine['kind']}, {engine['workers']} workers, {engine['wall_s']:.1f} s, "
             f"{engine['runs_per_s']:.1f} runs/s)",
             f"  {'law':24s} {'stable':>7s} {'err p50':>9s} {'err p95':>9s} {'err max':>9s} {'|u|/lim':>8s} "
             f"{'saturated':>9s}"]
    for law, f in figures.items():
        e = f["position_error"]
        lines.append(f"  {law:24s} {f['stable_fraction']:7.1%} {_number(e['p50']):>9s} {_number(e['p95']):>9s} "
                     f"{_number(e['max']):>9s} {_number(f['peak_input_ratio']['max']):>8s} "
                     f"{f['saturated_fraction']:9.1%}")
        w = f["worst"]
        what = f"failed: {w['failure']}" if not w["stable"] else f"error {_number(w['position_error'])}"
        lines.append(f"    worst: sample {w['sample']} ({what})")
    return "\n".join(lines)


def margin_text(margins: dict, why: str | None) -> list[str]:
    """The margins' lines of the report: per law and quantity the interval of factors (params: values)."""
    if why:
        return [f"  margins: not computed: {why}"]
    lines = []
    for law, intervals in margins.items():
        lines.append(f"  margins of {law} (linearized sampled loop at the rest configurations): " + (", ".join(
            f"{name} [{lo:.4g}, {hi:.4g}]" for name, (lo, hi) in intervals.items()) or "the nominal loop is unstable"))
    return lines


def write_box_plot(path: Path, model: str, outcomes: dict[str, list[Outcome]]) -> Path:
    """The stable runs' position errors after the transient, one box per law (log scale)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 4))
    data = [[o.position_error for o in runs if o.stable and math.isfinite(o.position_error) and o.position_error > 0]
            or [float("nan")] for runs in outcomes.values()]
    axes.boxplot(data, tick_labels=[f"{law}\n{sum(o.stable for o in runs)}/{len(runs)} stable"
                                    for law, runs in outcomes.items()])
    axes.set_yscale("log")
    axes.set_ylabel("max |y - y_d| after the transient")
    axes.set_title(f"{model}: the stable runs' errors")
    figure.tight_layout()
    return _save(figure, path)


def write_worst_plot(path: Path, model: str, t: np.ndarray, y: np.ndarray, y_d: np.ndarray, u: np.ndarray,
                     label: str) -> Path:
    """The worst run's tracked outputs against their reference, and its plant inputs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    count = len(y)
    for j in range(y.shape[1]):
        line, = top.plot(t[:count], y[:, j], label=f"y{j + 1}")
        top.plot(t[:count], y_d[:count, j], "--", color=line.get_color())
    top.set_ylabel("y, y_d (dashed)")
    top.set_title(f"{model}: the worst run ({label})")
    for j in range(u.shape[1]):
        bottom.plot(t[:len(u)], u[:, j], label=f"u{j + 1}")
    bottom.set_ylabel("plant input")
    bottom.set_xlabel("t (s)")
    figure.tight_layout()
    return _save(figure, path)


def _save(figure, path: Path) -> Path:
    import io

    import matplotlib.pyplot as plt
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, metadata={"Software": None})
    plt.close(figure)
    write_recorded(buffer.getvalue(), path)
    return path


def write_runs_csv(path: Path, by_law: dict[str, list[Outcome]], samples: list[Sample], names: tuple[str, ...]) -> Path:
    """One row per run of each law: the law (its index in the study's laws, in order), its sample, whether a
    corner, its figures (`runs.Outcome`), then its p_plant."""
    outcomes = [o for runs in by_law.values() for o in runs]
    columns = {"law": np.array([k for k, runs in enumerate(by_law.values()) for _ in runs], dtype=float),
               "sample": np.array([o.index for o in outcomes], dtype=float),
               "corner": np.array([samples[o.index].corner for o in outcomes], dtype=float),
               "stable": np.array([o.stable for o in outcomes], dtype=float),
               "samples_run": np.array([o.done for o in outcomes], dtype=float)}
    for key in ("position_error", "position_rms", "peak_input_ratio", "saturated_fraction", "stiffness_error"):
        columns[key] = np.array([getattr(o, key) for o in outcomes], dtype=float)
    for k, name in enumerate(names):
        columns[name] = np.array([samples[o.index].values[k] for o in outcomes], dtype=float)
    write_recorded(table_text(columns, "%.17g"), path)
    return path
