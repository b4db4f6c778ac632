"""`vsagen robustness` (issue 44, DESIGN 9.5): the closed loop in C over the plants of the uncertainty, on Dask.

- A run of the study is the run `simulate --plant c` makes of that plant: planar2_elastic's all-high corner
  of mass ±10 % (both links x 1.1) has the error `simulate --mass-scale 1.1 --plant c` reports (1e-12).
- The same seed gives the same figures on a LocalCluster of one worker and on a real cluster of a
  `dask scheduler` and two `dask worker` processes (every figure but the engine's and the file names).
- Bad input: an explicit model with uncertainty.mass, an interval upside down, --samples 0, a law the
  model does not have, a scheduler that does not answer: exit 2 with the option named.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT
from vsagen.cli import main
from vsagen.errors import UserError

PLANAR = ROOT / "models" / "planar2_elastic.yaml"
STUDY = ["--uncertainty", "mass=0.1,stiffness=0,motor_inertia=0", "--samples", "6", "--seed", "3", "--substeps", "4", "--no-plots"]


def _figures(capsys, *argv) -> tuple[int, dict]:
    code = main(["robustness", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def _comparable(figures: dict) -> dict:
    return {key: value for key, value in figures.items() if key not in ("engine", "files")}


def test_a_corner_run_is_the_c_loop_of_simulate(tmp_path, capsys):
    code, figures = _figures(capsys, str(PLANAR), *STUDY, "--workers", "1", "-o", str(tmp_path / "r"))
    law = figures["laws"]["feedback_linearization"]
    assert figures["corners"] == 4 and figures["box_corners"] == 4 and figures["samples"] == 6
    lo, hi = figures["margins"]["feedback_linearization"]["mass"]  # tools.margins: [0.1, 1.084]
    assert list(figures["margins"]["feedback_linearization"]) == ["mass"] and lo < 1 < hi < 1.2
    assert code in (0, 1) and 0.0 < law["stable_fraction"] <= 1.0
    assert main(["simulate", str(PLANAR), "--plant", "c", "--plant-substeps", "4", "--mass-scale", "1.1", "--json",
                 "--no-plots", "--quiet", "-o", str(tmp_path / "s")]) in (0, 1)
    simulated = max(json.loads(capsys.readouterr().out)["position_error_max"])
    # corner 3 = both mass factors at their high end (bit i of 3 set for both links)
    assert figures["laws"]["feedback_linearization"]["worst"]["sample"] in range(6)
    by_sample = json.loads((tmp_path / "r" / "planar2_elastic_robustness.json").read_text())
    assert by_sample["laws"] == figures["laws"]
    from vsagen.spec.perturbation import uncertain_plant_spec, uncertainty_samples
    from vsagen.spec.schema import load_spec
    from vsagen.spec.uncertainty import merge_uncertainty
    spec = load_spec(PLANAR)
    plant = uncertain_plant_spec(spec, merge_uncertainty(spec, {"mass": 0.1, "stiffness": 0.0, "motor_inertia": 0.0}))
    corner = uncertainty_samples(plant, 6, 3)[3]
    assert list(corner.values[list(plant.uncertain)]) == [1.1, 1.1]
    rows = np.loadtxt(tmp_path / "r" / "planar2_elastic_robustness_runs.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "r" / "planar2_elastic_robustness_runs.csv").read_text().split("\n")[0].split(",")
    row = dict(zip(header, rows[3]))
    assert row["corner"] == 1 and row["mass_scale_1"] == row["mass_scale_2"] == 1.1
    assert abs(row["position_error"] - simulated) <= 1e-12 * simulated, (row["position_error"], simulated)


def test_the_same_figures_on_a_real_cluster(tmp_path, capsys):
    local_code, local = _figures(capsys, str(PLANAR), *STUDY, "--workers", "1", "-o", str(tmp_path / "local"))
    scheduler_file = tmp_path / "scheduler.json"
    processes = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                   "--port", "0", "--no-dashboard", "--scheduler-file", str(scheduler_file)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        processes += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                        "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                      for _ in range(2)]
        code, remote = _figures(capsys, str(PLANAR), *STUDY, "--scheduler", address, "--workers", "2", "-o",
                                str(tmp_path / "remote"))
    finally:
        for process in processes[::-1]:
            process.terminate()
        for process in processes:
            process.wait(timeout=60)
    assert remote["engine"]["kind"] == "cluster" and remote["engine"]["workers"] == 2
    assert local["engine"]["kind"] == "local" and local["engine"]["workers"] == 1
    assert (code, _comparable(remote)) == (local_code, _comparable(local))


@pytest.mark.parametrize("model, options, message", [
    ("planar2_closed_form", ["--uncertainty", "mass=0.1"], "option --uncertainty:"),
    ("planar2_elastic", ["--uncertainty", "params.m2=1.8:1.2"], "option --uncertainty:"),
    ("planar2_elastic", ["--uncertainty", "mass=0.1", "--samples", "0"], "option --samples: must be in [1, 100000]"),
    ("planar2_elastic", ["--uncertainty", "mass=0.1", "--law", "sliding_mode"], "option --law: planar2_elastic has no "
                                                                                "law 'sliding_mode'"),
    ("planar2_rigid", [], "planar2_rigid: no uncertainty to study"),
])
def test_bad_input_is_refused(tmp_path, capsys, model, options, message):
    assert main(["robustness", str(ROOT / "models" / f"{model}.yaml"), *options, "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert not (tmp_path / "r").exists()


def test_a_local_cluster_has_at_most_four_workers_per_core(tmp_path, capsys):
    """Issue 43 probe (H5): --workers accepted up to 1024 local worker processes (each a Python process).
    A local cluster gets at most 4 x os.cpu_count(), the message names the bound; a --scheduler's cluster
    (other machines, the count to wait for) keeps 1024."""
    import argparse
    import os
    from vsagen.tools.robustness import command
    bound = 4 * (os.cpu_count() or 1)
    assert main(["robustness", str(PLANAR), "--uncertainty", "mass=0.1", "--workers", str(bound + 1),
                 "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert f"option --workers: must be in [1, {bound}] (4 x the {os.cpu_count()} cores here" in err, err
    assert "Traceback" not in err and not (tmp_path / "r").exists()
    study = dict(samples=6, batch=None, substeps=None)
    command._counts(argparse.Namespace(**study, workers=bound, scheduler=None), 100)
    command._counts(argparse.Namespace(**study, workers=bound + 1, scheduler="tcp://127.0.0.1:8786"), 100)
    with pytest.raises(UserError, match=r"must be in \[1, 1024\], found 1025"):
        command._counts(argparse.Namespace(**study, workers=1025, scheduler="tcp://127.0.0.1:8786"), 100)


def test_a_listener_that_is_no_scheduler_and_other_schemes_are_refused(tmp_path):
    """The second outside re-run: --scheduler at an HTTP server hung (Dask's handshake never ends there), and
    ucx:// or tls:// addresses were tracebacks. The handshake runs on a thread with a deadline; tcp:// only."""
    server = subprocess.Popen([sys.executable, "-m", "http.server", "0", "--bind", "127.0.0.1"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        port = server.stdout.readline().split("port ")[1].split()[0]
        for address, message in ((f"tcp://127.0.0.1:{port}", "no Dask scheduler answered at"),
                                 (f"ucx://127.0.0.1:{port}", "is not tcp://HOST:PORT"),
                                 (f"tls://127.0.0.1:{port}", "is not tcp://HOST:PORT")):
            done = subprocess.run([sys.executable, "-m", "vsagen", "robustness", str(PLANAR), "--uncertainty",
                                   "mass=0.1", "--scheduler", address, "-o", str(tmp_path / "r")], capture_output=True,
                                  text=True, timeout=120)
            assert done.returncode == 2 and "option --scheduler: " in done.stderr and message in done.stderr
            assert "Traceback" not in done.stderr
    finally:
        server.terminate()
        server.wait(timeout=30)


def test_a_scheduler_that_does_not_answer_is_named(tmp_path):
    """Port 9 (discard) on localhost: nothing listens; the command gives up within its connect timeout (5 s)."""
    done = subprocess.run([sys.executable, "-m", "vsagen", "robustness", str(PLANAR), "--uncertainty", "mass=0.1",
                           "--scheduler", "tcp://127.0.0.1:9", "-o", str(tmp_path / "r")], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and "option --scheduler: no Dask scheduler answered at 'tcp://127.0.0.1:9'" in done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "r").exists()


@pytest.mark.parametrize("name", ["planar2_vsa", "planar2_vsa_second_order", "planar2_antagonistic_cubic"])
def test_the_stiffness_error_is_simulates(tmp_path, capsys, name):
    """The stiffness error of a run (the direct vsa model's held command, the vsa state k, the antagonistic
    plant's own σ(x) at its parameters) is what `simulate --plant c` reports for that plant (1e-9)."""
    model = ROOT / "models" / f"{name}.yaml"
    main(["robustness", str(model), "--uncertainty", "mass=0.01", "--samples", "4", "--substeps", "4", "--no-plots",
          "--workers", "1", "-o", str(tmp_path / "r")])
    capsys.readouterr()
    csv = tmp_path / "r" / f"{name}_robustness_runs.csv"
    header = csv.read_text().split("\n")[0].split(",")
    row = dict(zip(header, np.loadtxt(csv, delimiter=",", skiprows=1)[3]))  # corner 3: every mass x 1.01
    assert all(row[key] == 1.01 for key in header if key.startswith("mass_scale_"))
    assert main(["simulate", str(model), "--plant", "c", "--plant-substeps", "4", "--mass-scale", "1.01", "--json",
                 "--no-plots", "--quiet", "-o", str(tmp_path / "s")]) in (0, 1)
    report = json.loads(capsys.readouterr().out)
    assert abs(row["stiffness_error"] - max(report["stiffness_error_max"])) <= 1e-9 * row["stiffness_error"]
    assert abs(row["position_error"] - max(report["position_error_max"])) <= 1e-9 * row["position_error"]


def test_a_stiff_plant_is_refused_by_the_rk4_budget(tmp_path, capsys):
    """The second outside re-run: stiffness 1e9 and motor inertia 1e-6 made the default substeps (from the
    fastest mode) huge, and `simulate --plant c` and `robustness` ran for hours; samples x substeps is held
    to 1e8 RK4 steps per run and 1e9 per study, refused before the loop runs."""
    stiff = tmp_path / "stiff.yaml"
    stiff.write_text(PLANAR.read_text().replace("stiffness: [800.0, 500.0]", "stiffness: [1.0e9, 1.0e9]")
                     .replace("motor_inertia: [0.05, 0.03]", "motor_inertia: [1.0e-6, 1.0e-6]"))
    assert "1.0e-6" in stiff.read_text()
    for argv in (["simulate", str(stiff), "--plant", "c", "--no-plots", "--quiet", "-o", str(tmp_path / "s")],
                 ["robustness", str(stiff), "--uncertainty", "mass=0.1", "--samples", "2", "--workers", "1",
                  "-o", str(tmp_path / "r")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "RK4 substeps" in err and "beyond the budget of" in err and "Traceback" not in err, err


def test_the_local_cluster_closes_with_the_dask_loggers_muted(monkeypatch):
    """M5 of issue 43's fourth re-run: a worker's heartbeat racing the close logged a CommClosedError traceback at
    exit 0. While the client and cluster close, this process's distributed, tornado and asyncio loggers are at
    CRITICAL; after, their levels are what they were."""
    import logging

    import distributed
    from vsagen.tools.robustness.engine import SHUTDOWN_LOGGERS, client
    seen = {}
    original = distributed.Client.__exit__

    def exiting(self, *args):
        seen.update({name: logging.getLogger(name).getEffectiveLevel() for name in SHUTDOWN_LOGGERS})
        return original(self, *args)
    monkeypatch.setattr(distributed.Client, "__exit__", exiting)
    before = {name: logging.getLogger(name).level for name in SHUTDOWN_LOGGERS}
    with client(None, 1) as (dask_client, engine):
        assert engine.workers == 1 and dask_client.submit(abs, -2).result() == 2
        assert logging.getLogger("distributed").getEffectiveLevel() < logging.CRITICAL  # (Dask mutes tornado itself)
    assert seen == {name: logging.CRITICAL for name in SHUTDOWN_LOGGERS}
    assert {name: logging.getLogger(name).level for name in SHUTDOWN_LOGGERS} == before
