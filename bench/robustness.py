"""`vsagen robustness` throughput: runs per second of the closed loop in C on Dask, 1 and 2 local
workers, medians of several commands. Not a test (timings are not asserted):
`python bench/robustness.py [MODEL] [REPEATS]`, default models/panda_elastic.yaml, 3 repeats.

Two studies: the acceptance's (mass ±20 %, stiffness and motor inertia ±10 %: most runs diverge early
and are short) and one of runs that all last the whole experiment (mass ±0.1 %)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile

STUDIES = {"mass=0.2,stiffness=0.1,motor_inertia=0.1": 200, "mass=0.001": 100}


def figures(model: str, uncertainty: str, samples: int, workers: int, out: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "vsagen", "robustness", model, "--uncertainty", uncertainty,
                           "--samples", str(samples), "--workers", str(workers), "--json", "--no-plots", "-o", out,
                           "--force"], capture_output=True, text=True, check=False)
    if done.returncode not in (0, 1):
        raise SystemExit(done.stderr)
    return json.loads(done.stdout)


def main(model: str = "models/panda_elastic.yaml", repeats: int = 3) -> None:
    print(f"{model}: vsagen robustness, runs per second of the runs (medians of {repeats} commands)")
    print(f"  {'uncertainty':42s} {'samples':>7s} {'workers':>7s} {'runs/s':>8s} {'wall (s)':>8s} {'stable':>7s}")
    with tempfile.TemporaryDirectory() as out:
        for uncertainty, samples in STUDIES.items():
            for workers in (1, 2):
                runs = [figures(model, uncertainty, samples, workers, out) for _ in range(repeats)]
                rate = statistics.median(r["engine"]["runs_per_s"] for r in runs)
                wall = statistics.median(r["engine"]["wall_s"] for r in runs)
                stable = runs[0]["laws"]["feedback_linearization"]["stable_fraction"]
                print(f"  {uncertainty:42s} {samples:7d} {workers:7d} {rate:8.1f} {wall:8.2f} {stable:7.1%}")


if __name__ == "__main__":
    main(*sys.argv[1:2], *[int(a) for a in sys.argv[2:3]])
