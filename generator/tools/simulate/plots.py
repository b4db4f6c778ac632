"""What a run writes: the CSV of every signal, the figures (positions, stiffness, errors, torques,
internal states) and the summary."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ...emit.writer import write_recorded
from ...laws.adaptive import ESTIMATE
from ..table import table_text
from .metrics import Result, summary


# What a run writes into its directory, after the model's name (`emit.writer.claim` checks them first)
OUTPUT_SUFFIXES = (".csv", "_summary.txt", "_positions.png", "_stiffness.png", "_errors.png", "_torques.png",
                   "_states.png", "_compare.png", "_load.png", "_mujoco.xml", "_animation.gif", "_laws.png")


def write_csv(result: Result, path: Path) -> Path:
    n = result.n
    cols = {"t": result.t}
    for j, label in enumerate(result.output_names or [f"q{j + 1}" for j in range(n)]):
        cols[label] = result.q[:, j]
        cols[f"{label}_d" if result.output_names else f"q_d{j + 1}"] = result.q_d[:, j]
    if result.stiffness is not None:
        s = result.stiffness_name
        for j in range(result.stiffness.shape[1]):
            cols[f"{s}{j + 1}"] = result.stiffness[:, j]
            cols[f"{s}_d{j + 1}"] = result.stiffness_d[:, j]
    rows = len(result.t)
    for j, name in enumerate(result.x_names):
        cols.setdefault(name, result.x[:, j])
    for j, name in enumerate(result.input_names):
        cols[name] = _pad(result.plant_input[:, j], rows)
    if result.tau_ext_hat is not None:
        for j in range(n):
            cols[f"tau_ext{j + 1}"] = _pad(result.tau_ext[:, j], rows)
            cols[f"tau_ext_hat{j + 1}"] = _pad(result.tau_ext_hat[:, j], rows)
    for key, values in result.feedforward.items():  # the adaptive law's estimates, per parameter
        if key.startswith(ESTIMATE + ":"):
            cols[f"{key.partition(':')[2]}_hat"] = _pad(np.asarray(values), rows)
    notes = (f"diverged: {result.diverged}",) if result.diverged else ()  # `identify` refuses such a log
    write_recorded(table_text(cols, "%.12g", notes), path)
    return path


def _pad(values: np.ndarray, rows: int) -> np.ndarray:
    """Per-interval values (N) on the sample grid (N + 1): the last one is repeated."""
    if len(values) >= rows:
        return values[:rows]
    if len(values) == 0:
        return np.full(rows, np.nan)
    return np.concatenate([values, np.full(rows - len(values), values[-1])])


def _log_floor(values: np.ndarray) -> float:
    """Lower limit of a log axis: exact zeros (a run that starts on the reference) would squash it."""
    positive = values[values > 0]
    return max(1e-12, 0.1 * float(np.percentile(positive, 1))) if positive.size else 1e-12


class _Figures:
    """One PNG per figure in `directory`, named <model>_<suffix>.png, in a common style."""

    def __init__(self, result: Result, directory: Path):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        self.plt, self.result, self.directory = plt, result, directory
        self.colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        self.written: list[Path] = []

    def panels(self, rows: int, height: float):
        return self.plt.subplots(rows, 1, figsize=(8, height * rows), sharex=True, squeeze=False)

    def save(self, fig, suffix: str) -> None:
        fig.tight_layout()
        path = self.directory / f"{self.result.model}_{suffix}.png"
        image = io.BytesIO()
        fig.savefig(image, format="png", dpi=110)
        self.plt.close(fig)
        write_recorded(image.getvalue(), path)
        self.written.append(path)

    def lines(self, ax, time, actual, reference, label, unit, ref_label="reference") -> None:
        """One line per column of `actual` (joints, or a mixed arm's motor or vsa joints); `reference`
        dashed where it has as many columns."""
        n = actual.shape[1]
        if reference is not None and np.shape(reference)[1:] != (n,):
            reference = None
        for j in range(n):
            c = self.colors[j % len(self.colors)]
            ax.plot(time, actual[:, j], color=c, lw=1.4, label=f"{label}{j + 1}")
            if reference is not None:
                ax.plot(time, reference[:, j], color="k", lw=0.9, ls="--",
                        label=f"{label}{j + 1} {ref_label}" if j == 0 else None)
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=min(n + 1, 4), loc="best")


def _positions(f: _Figures) -> None:
    r = f.result
    fig, axes = f.panels(1, 4)
    symbol, unit = r.tracked
    f.lines(axes[0, 0], r.t, r.q, r.q_d, symbol, f"{'output' if r.output_names else 'link position'} ({unit})")
    axes[0, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(f"{r.model}: {'outputs y' if r.output_names else 'link positions q'} (solid) and "
                         f"references {symbol}_d (dashed)")
    f.save(fig, "positions")


def _stiffness(f: _Figures) -> None:
    r = f.result
    if r.stiffness is None:
        return
    s = r.stiffness_name
    fig, axes = f.panels(1, 4)
    f.lines(axes[0, 0], r.t, r.stiffness, r.stiffness_d, s, f"joint stiffness ({r.unit('k')})")
    axes[0, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(f"{r.model}: joint stiffness {s} (solid) and references {s}_d (dashed)")
    f.save(fig, "stiffness")


def _errors(f: _Figures) -> None:
    """Tracking errors on log axes, with the end of the transient marked."""
    r, n, transient = f.result, f.result.n, f.result.experiment.transient
    fig, axes = f.panels(2 if r.stiffness_error is not None else 1, 3.2)
    err = np.abs(r.q - r.q_d)
    err = np.maximum(err, _log_floor(err))
    symbol, unit = r.tracked
    for j, label in enumerate(r.labels()):
        axes[0, 0].semilogy(r.t, err[:, j], color=f.colors[j % len(f.colors)], lw=1,
                            label=f"|{label} - {label}_d|" if r.output_names else f"|q{j + 1} - q_d{j + 1}|")
    axes[0, 0].set_ylabel(f"{'output' if r.output_names else 'position'} error ({unit})")
    if r.stiffness_error is not None:
        s = r.stiffness_name
        serr = np.maximum(r.stiffness_error, _log_floor(r.stiffness_error))
        for j in range(serr.shape[1]):
            axes[1, 0].semilogy(r.t[:len(serr)], serr[:, j], color=f.colors[j % len(f.colors)], lw=1,
                                label=f"|{s}{j + 1} - {s}_d| / {s}_d")
        axes[1, 0].set_ylabel("relative stiffness error")
    for ax in axes[:, 0]:
        ax.axvline(transient, color="gray", ls=":", lw=1)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=min(n, 4), loc="best")
    axes[0, 0].set_title(f"{r.model}: tracking errors (dotted line: end of the transient, {transient:g} s)")
    axes[-1, 0].set_xlabel("t (s)")
    f.save(fig, "errors")


def _torques(f: _Figures) -> None:
    """Motor torques with the feedforward; the stiffness input in a second panel where there is one."""
    r, n = f.result, f.result.n
    if not len(r.plant_input):
        return
    tu = r.t[:len(r.plant_input)]
    fig, axes = f.panels(2 if r.plant_input.shape[1] > n else 1, 3.2)
    ff = r.feedforward
    f.lines(axes[0, 0], tu, r.plant_input[:, :n], ff.get("tau_d"), "tau", f"motor torque tau ({r.unit('tau')})",
            "feedforward")
    if axes.shape[0] == 2:
        ref, ref_label, label = ff.get("tau_k_d"), "feedforward", "tau_k (N m)"
        if r.extension is not None:  # vsa direct: tau_k is the commanded stiffness
            ref, ref_label, label = r.stiffness_d[:len(tu)], "k_d", f"tau_k = k commanded ({r.unit('k')})"
        elif r.family == "vsa":
            label = "stiffness input tau_k"
        f.lines(axes[1, 0], tu, r.plant_input[:, n:], ref, "tau_k", label, ref_label)
    axes[0, 0].set_title(f"{r.model}: motor torques (held over each sample interval)")
    axes[-1, 0].set_xlabel("t (s)")
    f.save(fig, "torques")


def _state_panels(r: Result) -> list[tuple[str, np.ndarray, np.ndarray | None, str]]:
    """(label, signal, its feedforward or true value, axis label) of the motor, extension and observer states."""
    blocks: dict[str, list[int]] = {}
    for j, name in enumerate(r.x_names):
        blocks.setdefault(name.rstrip("0123456789"), []).append(j)
    ff = r.feedforward
    panels = []
    if "theta" in blocks:
        panels.append(("theta", r.x[:, blocks["theta"]], ff.get("theta_d"), f"motor position theta ({r.unit('q')})"))
    if r.family == "antagonistic":
        panels.append(("p", r.x[:, blocks["p"]], ff.get("p_d"), "p = (theta_a - theta_b)/2 (rad)"))
        panels.append(("s", r.x[:, blocks["s"]], ff.get("s_d"), "s = theta_a + theta_b (rad)"))
    if r.extension is not None and r.family == "vsa":
        panels.append(("dk", r.extension[:, r.n:], None, "extension state dk (N m/rad/s)"))
    if r.tau_ext_hat is not None:
        panels.append(("tau_ext_hat", r.tau_ext_hat, r.tau_ext, f"observer estimate ({r.unit('tau')})"))
    return panels


def _states(f: _Figures) -> None:
    r = f.result
    panels = _state_panels(r)
    if not panels:
        return
    fig, axes = f.panels(len(panels), 2.8)
    for ax, (label, actual, ref, unit) in zip(axes[:, 0], panels):
        size = len(actual) if ref is None else min(len(actual), len(ref))
        f.lines(ax, r.t[:size], actual[:size], None if ref is None else ref[:size], label, unit,
                "true load" if label == "tau_ext_hat" else "feedforward")
    kinds = [k for k, present in (("motor", True), ("extension", r.extension is not None),
                                  ("observer", r.tau_ext_hat is not None)) if present]
    axes[0, 0].set_title(f"{r.model}: {', '.join(kinds)} states (dashed: feedforward" +
                         (", true load" if r.tau_ext_hat is not None else "") + ")")
    axes[-1, 0].set_xlabel("t (s)")
    f.save(fig, "states")


def write_plots(result: Result, directory: Path) -> list[Path]:
    figures = _Figures(result, directory)
    for figure in (_positions, _stiffness, _errors, _torques, _states):
        figure(figures)
    return figures.written


def write_comparison(result: Result, other: Result, directory: Path) -> Path:
    """One figure: max_i |q_i − q_d,i| of this model's controller and of another model's controller
    on the same plant, with the ratio of their maxima after the transient in the title."""
    figures = _Figures(result, directory)
    fig, axes = figures.panels(1, 3.6)
    ax = axes[0, 0]
    for r, color in ((result, figures.colors[0]), (other, figures.colors[1])):
        err = np.max(np.abs(r.q - r.q_d), axis=1)
        ax.semilogy(r.t, np.maximum(err, _log_floor(err)), color=color, lw=1,
                    label=f"controller of {r.model} (after the transient: max {r.metrics()['position_max']:.2e})")
    ratio = other.metrics()["position_max"] / result.metrics()["position_max"]
    ax.axvline(result.experiment.transient, color="gray", ls=":", lw=1)
    ax.set(xlabel="t (s)", ylabel=f"max |{result.tracked[0]} - {result.tracked[0]}_d| ({result.tracked[1]})",
           title=f"plant: {result.model}\nerror ratio {other.model} / {result.model} = {ratio:.3g}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best")
    figures.save(fig, "compare")
    return figures.written[0]


def write_law_comparison(results: list[tuple[str, Result]], directory: Path) -> Path:
    """One figure, one row per law (`simulate --law`, several): max_i |q_i − q_d,i| of each law on the same
    plant and experiment, its maximum after the transient in the row's title."""
    first = results[0][1]
    figures = _Figures(first, directory)
    fig, axes = figures.panels(len(results), 2.4)
    for ax, (label, r), color in zip(axes[:, 0], results, figures.colors * len(results)):
        err = np.max(np.abs(r.q - r.q_d), axis=1) if len(r.q) else np.zeros(0)
        ax.semilogy(r.t[:len(err)], np.maximum(err, _log_floor(err)), color=color, lw=1)
        ax.axvline(r.experiment.transient, color="gray", ls=":", lw=1)
        verdict = f"diverged: {r.diverged}" if r.diverged else f"max after the transient {r.metrics()['position_max']:.2e}"
        ax.set(ylabel=f"max |{first.tracked[0]} - {first.tracked[0]}_d| ({first.tracked[1]})", title=f"{label}: {verdict}")
        ax.grid(alpha=0.3, which="both")
    axes[-1, 0].set_xlabel("t (s)")
    figures.save(fig, "laws")
    return figures.written[0]


def write_load_comparison(compensated: Result, plain: Result, directory: Path) -> Path:
    """One figure, both runs under the same load: max_i |q_i − q_d,i| (and the stiffness error) with the
    observer's estimate fed to the compensated laws and without."""
    figures = _Figures(compensated, directory)
    errors = [("position", lambda r: np.max(np.abs(r.q - r.q_d), axis=1),
               f"max |{compensated.tracked[0]} - {compensated.tracked[0]}_d| ({compensated.tracked[1]})")]
    if compensated.stiffness_error is not None:
        s = compensated.stiffness_name
        errors.append(("stiffness", lambda r: np.max(r.stiffness_error, axis=1), f"max |{s} - {s}_d| / {s}_d"))
    fig, axes = figures.panels(len(errors), 3.2)
    for ax, (_, error, label) in zip(axes[:, 0], errors):
        for r, color, name in ((compensated, figures.colors[0], "compensated"), (plain, figures.colors[1], "without")):
            err = error(r)
            ax.semilogy(r.t[:len(err)], np.maximum(err, _log_floor(err)), color=color, lw=1,
                        label=f"{name} (at the end {err[-1]:.2e})")
        ax.axvline(compensated.experiment.load.start, color="gray", ls=":", lw=1)
        ax.set(ylabel=label)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="best")
    axes[0, 0].set_title(f"{compensated.model}: load {list(compensated.experiment.load.torque)} N m from "
                         f"{compensated.experiment.load.start:g} s (dotted), with and without its compensation")
    axes[-1, 0].set_xlabel("t (s)")
    figures.save(fig, "load")
    return figures.written[0]


def write_outputs(result: Result, directory: Path) -> list[Path]:
    files = write_plots(result, directory)
    files.append(write_csv(result, directory / f"{result.model}.csv"))
    write_recorded(summary(result) + "\n", directory / f"{result.model}_summary.txt")
    files.append(directory / f"{result.model}_summary.txt")
    return files
