"""`vsagen simulate`: the generated C controller in closed loop with a CVODES-integrated plant.

Bounds, from the physics of the loop (planar2_vsa, default experiment of models/planar2_vsa.yaml):
- The only error source with the exact model is the zero-order hold (the plant is integrated to
  1e-11). Holding τ over a sample while the elastic chain moves is a forcing of q^[4] of about
  (dt/2) K/(M B) |τ̇_d| ≈ 5e-4 · 1e5 · 5 rad/s⁴ on joint 2, which the tracking polynomial
  (P_0 = 25² · 625 s⁻⁴) turns into |q − q_d| ~ 1e-4…1e-3 rad: bound 1e-3 rad at 1 kHz. The error is
  O(dt): at 2 kHz it must fall by more than 1.6×.
- Stiffness (direct model): the command τ_k = k is held over each sample interval while k_d moves,
  so |k − k_d| / k_d ≤ dt max|k̇_d| / k_d ≈ 1e-3 · 63 / 120 = 5e-4 (plus the tracking error): bound 1e-3.
- +10 % link mass in the plant (no integral action in the law): an acceleration estimate off by
  ~10 % of the gravity acceleration, ~2 rad/s², times P_2/P_0 ≈ 8e-3 gives ~2e-2 rad: the error must
  grow at least 10× and stay below 5e-2 rad; the stiffness chain lives in the controller and is unchanged.
- float build in the loop: within a factor 1.5 of the double build (single precision resolves
  q to ~1e-7, far below the ZOH error).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, built
from vsagen.cli import main
from vsagen.emit.codegen import render
from vsagen.laws.sampled import continuous_only
from vsagen.spec.experiment import Load
from vsagen.tools import simulate

MODELS = {p.stem: p for p in sorted((ROOT / "models").glob("*.yaml"))}
CONTROLLED = [name for name, path in MODELS.items()
              if built(path).spec.family in ("elastic", "vsa", "antagonistic", "mixed")]
PANDA_DURATION = 0.6

_LIBRARIES: dict = {}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("simulate-build")


def library(name: str, workdir, precision: str = "double"):
    """Compiled once per module, from a fresh rendering (equal to the committed generated/<model>/)."""
    if (name, precision) not in _LIBRARIES:
        _LIBRARIES[name, precision] = simulate.compile_library(render(built(MODELS[name]), precision), workdir)
    return _LIBRARIES[name, precision]


_RUNS: dict = {}


def default_run(workdir, precision="double"):
    if precision not in _RUNS:
        model = built(MODELS["planar2_vsa"])
        _RUNS[precision] = simulate.run(model, model.spec.experiment, library("planar2_vsa", workdir, precision))
    return _RUNS[precision]


def test_planar2_vsa_default_experiment_converges(workdir, tmp_path):
    result = default_run(workdir)
    m = result.metrics()
    assert result.diverged is None and result.calls == 5000
    assert np.max(np.abs(result.q[0] - result.q_d[0])) >= 0.019  # it starts 0.02 rad off
    assert m["position_max"] <= 1e-3, m
    assert m["stiffness_max"] <= 1e-3, m
    assert result.failures() == []
    files = simulate.write_outputs(result, tmp_path)
    names = {f.name for f in files}
    for suffix in ("positions", "stiffness", "errors", "torques", "states"):
        png = tmp_path / f"planar2_vsa_{suffix}.png"
        assert png.name in names
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, png
    csv = (tmp_path / "planar2_vsa.csv").read_text().splitlines()
    assert csv[0].startswith("t,q1,q_d1,q2,q_d2,k1,k_d1") and len(csv) == 5002
    assert "max |q - q_d|" in (tmp_path / "planar2_vsa_summary.txt").read_text()


def test_sampling_error_is_first_order_in_the_period(workdir):
    """The continuous law under a zero-order hold: halving the period halves the error."""
    model = continuous_only(built(MODELS["planar2_vsa"]))
    (workdir / "continuous").mkdir()
    lib = simulate.compile_library(render(model), workdir / "continuous")
    short = model.spec.experiment.with_options(duration=2.5)
    slow = simulate.run(model, short, lib).metrics()["position_max"]
    fast = simulate.run(model, short.with_options(rate=2000.0), lib).metrics()["position_max"]
    assert fast < slow / 1.6, (slow, fast)


def test_the_loop_refuses_a_sampled_law_built_for_another_rate(workdir):
    model = built(MODELS["planar2_vsa"])
    with pytest.raises(ValueError, match="built for 1000 Hz"):
        simulate.run(model, model.spec.experiment.with_options(rate=2000.0), library("planar2_vsa", workdir))


def test_mass_mismatch_grows_the_error_but_it_stays_bounded(workdir):
    model = built(MODELS["planar2_vsa"])
    nominal = default_run(workdir).metrics()
    heavier = simulate.run(model, model.spec.experiment.with_options(mass_scale=1.1), library("planar2_vsa", workdir))
    m = heavier.metrics()
    assert heavier.diverged is None
    assert 10 * nominal["position_max"] <= m["position_max"] <= 5e-2, (nominal["position_max"], m["position_max"])
    assert m["stiffness_max"] <= 1e-3


def test_runtime_parameter_mismatch(workdir):
    """The plant's m2 differs from the controller's: bounded, larger error."""
    model = built(MODELS["planar2_vsa"])
    experiment = dataclasses.replace(model.spec.experiment, plant_parameters=(("m2", 1.65),), duration=2.5)
    m = simulate.run(model, experiment, library("planar2_vsa", workdir)).metrics()
    assert 1e-3 < m["position_max"] <= 5e-2, m


def test_float_controller_tracks_within_a_factor_of_double(workdir):
    double, single = default_run(workdir).metrics(), default_run(workdir, "float").metrics()
    assert default_run(workdir, "float").precision == "float"
    for key in ("position_max", "position_rms", "stiffness_max"):
        assert single[key] <= 1.5 * double[key], (key, single[key], double[key])


def test_noise_is_seeded(workdir):
    model = built(MODELS["planar2_vsa"])
    experiment = dataclasses.replace(model.spec.experiment, duration=0.3, transient=0.1,
                                     noise=(("q", (1e-5, 1e-5)), ("dq", (1e-4, 1e-4))), seed=3)
    lib = library("planar2_vsa", workdir)
    a, b = simulate.run(model, experiment, lib), simulate.run(model, experiment, lib)
    c = simulate.run(model, dataclasses.replace(experiment, seed=4), lib)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("name", CONTROLLED)
def test_every_shipped_controller_converges(name, workdir):
    """Each model's own experiment (the 6- and 7-joint arms' shortened) meets its `expect` bounds."""
    model = built(MODELS[name])
    experiment = model.spec.experiment
    assert experiment is not None and experiment.expect, f"{name} ships no experiment with expected bounds"
    if model.spec.n >= 6:
        experiment = experiment.with_options(duration=PANDA_DURATION, transient=0.15)
    result = simulate.run(model, experiment, library(name, workdir))
    assert result.failures() == [], (name, result.failures(), result.metrics())
    errors = np.abs(result.q - result.q_d)
    assert np.max(errors[-50:]) <= dict(experiment.expect)["position"]


def test_load_step_and_observer_estimate(workdir, tmp_path):
    """A constant external torque from t = 1 s: the observer's estimate reaches it (L = 50/s)."""
    name = "planar2_antagonistic_exponential"
    model = built(MODELS[name])
    load = (0.5, -0.3)
    experiment = dataclasses.replace(model.spec.experiment, duration=2.0, load=Load(1.0, load), compensate_load=False)
    result = simulate.run(model, experiment, library(name, workdir))
    assert result.diverged is None
    assert np.max(np.abs(result.tau_ext_hat[-1] - np.array(load))) <= 1e-6 * np.max(np.abs(load))
    # no load: only the observer's discretization (dt = 1 ms) during the move, 1.1e-8 N m (forward
    # Euler, its discretization before: ~1e-2); in the first 0.2 s the springs' estimate κ̂ (control.estimate)
    # settles from the initial error's transient, and the observer, which runs at κ̂, reads its 1e-4 as a load
    assert np.max(np.abs(result.tau_ext_hat[200:900])) <= 1e-5 * np.max(np.abs(load))
    assert np.max(np.abs(result.tau_ext_hat[:200])) <= 1e-3 * np.max(np.abs(load))
    # the law does not use the estimate (tau_ext_hat = 0; tests/test_compensation.py feeds it): M^-1 tau_ext
    # biases its q̈ by ~6 rad/s², x P_2/P_0 ~ 8e-3 per joint
    assert result.metrics()["position_max"] <= 0.2
    files = simulate.write_outputs(result, tmp_path)
    assert (tmp_path / f"{name}_states.png") in files
    assert "tau_ext_hat1" in (tmp_path / f"{name}.csv").read_text().splitlines()[0]


def test_cli_simulate_rigid_writes_plots_and_summary(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["simulate", str(MODELS["planar2_rigid"]), "-o", str(out), "--duration", "0.5", "--quiet",
                 "--generated", str(ROOT / "generated" / "planar2_rigid"), "--initial-error", "q=0.01",
                 "--noise", "q=1e-6", "--seed", "1", "--load", "0.2,0.1"])
    captured = capsys.readouterr()
    text = captured.out
    assert code == 0, text
    assert "is not a current" not in captured.err  # the committed output is current
    assert "max |q - q_d|" in text and "controller calls 500" in text and "wall time" in text
    for suffix in ("positions.png", "errors.png", "torques.png"):
        assert (out / f"planar2_rigid_{suffix}").stat().st_size > 10_000
    assert (out / "planar2_rigid.csv").is_file()


def test_cli_exit_1_when_expected_bound_is_missed(tmp_path, capsys):
    """+10 % link mass breaks the shipped bound of planar2_elastic (2e-4 rad; measured 0.51 rad after the
    transient, +50 % diverges): exit 1 with the reason."""
    code = main(["simulate", str(MODELS["planar2_elastic"]), "-o", str(tmp_path), "--duration", "1.5", "--quiet",
                 "--no-plots", "--mass-scale", "1.1"])
    assert code == 1
    out = capsys.readouterr().out
    assert "FAILED: max position error 0.51 exceeds the expected bound 0.0002" in out
    assert "FAILED: the experiment's expect, after the transient: position 0.0002 rad" in out


@pytest.mark.parametrize("old, new, message", [
    ("  transient: 1.0\n", "  transiant: 1.0\n", "unknown key 'transiant'. Did you mean 'transient'?"),
    ("      initial: [120, 80]\n", "      initial: [20, 80]\n", "the stiffness reference must stay positive"),
    ("        - {to: [0.0, 0.0], start: 3.0, duration: 1.5}\n", "        - {to: [0.0, 0.0], start: 1.0, duration: 1.5}\n",
     "move starts at 1 s, before the previous one ends at 2 s"),
    ("  expect: {", "  mismatch: {runtime_parameters: {m3: 2.0}}\n  expect: {", "'m3' is not a runtime parameter"),
    ("  duration: 5.0\n", "  duration: -5.0\n", "duration must be positive"),
    ("      sine: {amplitude: [40, 30], frequency: 0.25, start: 0.25, ramp: 0.5}\n",
     "      sine: {amplitude: [40, 30], frequency: 0.25, start: 0.25}\n", "needs a positive 'ramp'"),
])
def test_bad_experiment_section(tmp_path, capsys, old, new, message):
    source = MODELS["planar2_vsa"].read_text()
    assert old in source
    path = tmp_path / "bad.yaml"
    path.write_text(source.replace(old, new, 1))
    assert main(["simulate", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "bad.yaml:" in err and "field 'experiment" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, message", [
    (["--plant-param", "m9=1"], "'m9' is not a runtime parameter"),
    (["--initial-error", "q=1,2,3"], "expected 1 or 2 values"),
    (["--noise", "x=1"], "unknown state block 'x'"),
    (["--observer-gain", "0"], "gains must be positive"),
    (["--mass-scale", "0"], "must be in [0.1, 10]"),
])
def test_bad_command_line(tmp_path, capsys, args, message):
    assert main(["simulate", str(MODELS["planar2_vsa"]), "-o", str(tmp_path / "out"), *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("name, keys, extra", [("planar2_vsa", {"stiffness_error_max"}, []),
                                               ("planar2_elastic_tip", {"task_error_max", "outputs"}, []),
                                               ("planar2_elastic", {"load_estimate_error_final"},
                                                ["--load", "0.5,-0.3", "--load-start", "0.5"])])
def test_simulate_json_is_one_object_on_stdout(tmp_path, capsys, name, keys, extra):
    """DESIGN 8.5: `--json` prints exactly one JSON object on standard output, the text goes to stderr;
    with a load the momentum observer runs (every family) and its final error is reported."""
    code = main(["simulate", str(MODELS[name]), "-o", str(tmp_path), "--duration", "1.5", "--quiet", "--no-plots",
                 "--json"] + extra)
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert {"model", "plant", "rate", "duration", "transient", "diverged", "position_error_max", "position_error_rms",
            "files", "passed", "bounds", "position_error_peak", "peak_input_ratio"} | keys <= set(report)
    assert report["passed"] == (code == 0) == (not report["failures"]) and report["bounds"]["source"] == "expect"
    assert all(p >= e for p, e in zip(report["position_error_peak"], report["position_error_max"]))
    assert report["model"] == name and report["plant"] == "internal" and report["duration"] == 1.5
    assert report["diverged"] is False and code == (1 if report["failures"] else 0)
    assert len(report["position_error_max"]) == 2 and all(0 <= e < (2.0 if extra else 1e-1)
                                                          for e in report["position_error_max"])
    assert all(e <= 1e-6 for e in report.get("load_estimate_error_final", []))
    assert "max |" in err and all(Path(f).exists() for f in report["files"])


def test_rate_sweep_prints_one_row_per_rate(tmp_path, capsys):
    """`--rate 500,1000,2000 --continuous`: one run per rate, a row each; the zero-order-hold error of
    the continuous law is first order in the period (halves when the rate doubles, within 20 %)."""
    code = main(["simulate", str(MODELS["planar2_elastic"]), "-o", str(tmp_path), "--duration", "2", "--quiet",
                 "--rate", "500,1000,2000", "--json", "--continuous"])
    out, err = capsys.readouterr()
    runs = json.loads(out)["runs"]
    assert [r["rate"] for r in runs] == [500.0, 1000.0, 2000.0] and code == 1  # 500 Hz misses the bound
    assert json.loads(out)["passed"] is False and runs[0]["passed"] is False  # a sweep fails when any rate fails
    assert json.loads(out)["bounds"] == {"position": 2e-4, "source": "expect"} and "FAILED (a rate failed)" in err
    errors = [max(r["position_error_max"]) for r in runs]
    assert all(1.6 < a / b < 2.4 for a, b in zip(errors, errors[1:])), errors
    assert err.count(" Hz") >= 1 and "recommended control rate" in err
    assert sum(1 for line in err.splitlines() if line.strip().split(" ")[0] in ("500", "1000", "2000")) == 3


@pytest.mark.parametrize("name", ["panda_elastic", "panda_vsa", "ur5_elastic"])
def test_sampled_controller_tracks_the_arms_at_1khz(tmp_path, capsys, name):
    """The shipped elastic and VSA arms at 1 kHz: the sampled `controller` within 1e-3 rad after the
    transient on every joint, controller_continuous (--continuous) at least five times worse (over the
    full runs: 1.2e-4 vs 7.1e-3 rad on panda_elastic, 1.3e-4 vs 6.8e-3 on panda_vsa, 1.2e-5 vs 1.2e-3
    on ur5_elastic)."""
    errors = {}
    for extra in ([], ["--continuous"]):
        code = main(["simulate", str(MODELS[name]), "-o", str(tmp_path), "--duration", "0.9", "--transient", "0.5",
                     "--quiet", "--no-plots", "--json"] + extra)
        report = json.loads(capsys.readouterr().out)
        assert report["rate"] == 1000 and report["controller"] == ("continuous" if extra else "sampled")
        errors[bool(extra)] = max(report["position_error_max"])
        assert extra or code == 0, report["failures"]
    assert errors[False] <= 1e-3 and errors[True] > 5 * errors[False], errors


def test_sampled_controller_is_rebuilt_for_each_rate_of_a_sweep(tmp_path, capsys):
    """planar2_elastic (control rate: the experiment's 1000 Hz, no control.rate): a sweep builds the
    sampled law for each rate; at 500 and 1000 Hz it is 68x and 95x better than the continuous law, and
    its error falls faster than first order in the period (measured 6.1e-5 -> 2.2e-5, a factor 2.8 per
    halving; the continuous law 2.0)."""
    path = MODELS["planar2_elastic"]
    reports = {}
    for extra in ([], ["--continuous"]):
        main(["simulate", str(path), "-o", str(tmp_path / "out"), "--duration", "2", "--quiet", "--rate", "500,1000",
              "--json"] + extra)
        reports[bool(extra)] = [max(r["position_error_max"]) for r in json.loads(capsys.readouterr().out)["runs"]]
    sampled, continuous = reports[False], reports[True]
    assert all(s < c / 10 for s, c in zip(sampled, continuous)), reports
    assert sampled[0] / sampled[1] > 2.4, reports


def test_compare_pairs_that_made_tracebacks(tmp_path, capsys):
    """Issue 43 item 6: --compare of a damped model (no psi_inv), of a model with other runtime parameters,
    and of a model of other outputs (KeyError 'tip'): the first two run, the third is refused."""
    base = ROOT / "models" / "planar2_elastic.yaml"
    fixed = tmp_path / "planar2_fixed_m2.yaml"  # m2 a constant: no params input
    fixed.write_text(base.read_text().replace("name: planar2_elastic\n", "name: planar2_fixed_m2\n")
                     .replace("runtime_parameters:\n  m2: 1.5", "  m2: 1.5\nruntime_parameters: {}\n#"))
    short = ["--duration", "0.5", "--transient", "0.2", "--quiet", "--no-plots", "--json", "-o", str(tmp_path / "o")]
    for other in (ROOT / "models" / "planar2_elastic_damped.yaml", fixed):
        main(["simulate", str(base), "--compare", str(other), *short])
        compared = json.loads(capsys.readouterr().out)["compare"]
        assert not compared["diverged"] and max(compared["position_error_max"]) < 1e-2, (other, compared)
    assert main(["simulate", str(base), "--compare", str(ROOT / "models" / "planar2_elastic_tip.yaml"), *short]) == 2
    assert "tracks the outputs tip" in capsys.readouterr().err


@pytest.mark.parametrize("change, args, message", [
    ("  duration: 4.0\n", [], "1 run(s) of 1000000 samples in all would take 3.91e+09 operations"),
    (None, ["--rate", ",".join(["9000"] * 16), "--duration", "100"], "16 run(s) of 14400000 samples in all"),
    (None, ["--duration", "200", *[f"--law={law}" for law in ("feedback_linearization", "feedforward_pd",
                                                              "motor_pd", "lqr", "passivity")]],
     "5 run(s) of 1000000 samples in all would take 3.49e+09 operations"),
])
def test_a_command_beyond_its_work_budget_is_refused_before_it_runs(tmp_path, capsys, change, args, message):
    """Issue 43 probe (H2): simulate bounded each run's samples only (1e6): `experiment.duration: 1000.0` of
    planar2_elastic ran ~13 minutes, the Panda's ~55, a sweep of 16 rates of 9000 Hz over 100 s (1.44e7
    samples) was accepted. The command's runs together are held to 2.5e9 operations (samples x (law +
    dynamics + 3000)): 794 + 116 + 3000 a sample of planar2_elastic's own law; five laws of 200 s each fit
    alone, not together. Refused before anything is compiled or written (exit 2)."""
    path = MODELS["planar2_elastic"]
    if change:
        source = path.read_text()
        assert change in source
        path = tmp_path / "long.yaml"
        path.write_text(source.replace(change, "  duration: 1000.0\n", 1))
    assert main(["simulate", str(path), "-o", str(tmp_path / "out"), "--quiet", "--no-plots", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "beyond the budget of 2.5e+09" in err and "Traceback" not in err, err
    assert "Shorten the experiment" in err and not (tmp_path / "out").exists()


def test_an_interrupt_inside_the_integrator_is_not_swallowed():
    """Issue 43 probe (H3): SIGTERM arriving while CVODES integrates is raised inside it (the CLI's handler
    runs from CasADi's interrupt check), and CVODES reports "rhs failed: KeyboardInterrupt": the loop took
    that for a diverged plant. `Plant.advance` raises the recorded interruption again. A long interval
    of a fast oscillator keeps CVODES busy for seconds; the signal comes after 0.3 s."""
    import contextlib
    import os
    import signal
    import threading

    import casadi as ca
    from vsagen import cli, errors
    from vsagen.tools.simulate.plant import Plant

    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    step = ca.integrator("oscillator", "cvodes", {"x": x, "p": p, "ode": ca.vertcat(x[1], -p * x[0])}, 0.0, 1000.0,
                         {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 10 ** 9})
    plant = Plant(None, 2, 0, step, 1)
    saved = signal.signal(signal.SIGTERM, cli._terminated)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM))
    try:
        timer.start()
        with pytest.raises(errors.Terminated):
            plant.advance(np.array([1.0, 0.0]), np.zeros(0), np.array([1e6]), np.zeros(0))
    finally:
        timer.join()
        signal.signal(signal.SIGTERM, saved)
        with contextlib.suppress(KeyboardInterrupt):
            errors.reraise_interruption()  # (forgets the record: nothing left for later tests' plants)


@pytest.mark.parametrize("signum, status", [("SIGTERM", 143), ("SIGINT", 130)])
def test_a_signalled_simulate_stops_and_writes_nothing(tmp_path, signum, status):
    """Issue 43 probe (H3), the command: `simulate` signalled in its loop went on (the run 'DIVERGED: plant
    integration failed', exit 1, the CSV written; a rate sweep ignored repeated SIGTERMs). It now ends
    with 128 + the signal, its temporary directory removed, no output written. The signal is sent 1 s
    after the controller is compiled (the library in the temporary directory), in a 300 s run."""
    import os
    import signal
    import subprocess
    import sys
    import time
    scratch, output = tmp_path / "tmp", tmp_path / "out"
    scratch.mkdir()
    child = subprocess.Popen([sys.executable, "-m", "vsagen", "simulate", str(MODELS["planar2_elastic"]),
                              "--duration", "300", "-o", str(output), "--quiet", "--no-plots"],
                             env=dict(os.environ, TMPDIR=str(scratch)), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True,
                             # a background job inherits SIGINT ignored, which the CLI then leaves ignored
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while not list(scratch.glob("vsagen-simulate-*/*.so")) and time.monotonic() < deadline \
                and child.poll() is None:
            time.sleep(0.05)
        assert list(scratch.glob("vsagen-simulate-*/*.so")), "no controller compiled"
        time.sleep(1.0)
        child.send_signal(getattr(signal, signum))
        _, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == status and "Traceback" not in err and "DIVERGED" not in err, (child.returncode, err)
    assert not output.exists() and not any(scratch.iterdir())
