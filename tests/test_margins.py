"""Stability margins (DESIGN 9.5, `tools.margins`): the linearized sampled loop's map is the plant over
one period (CVODES, 1e-9 with fine substeps) with an exact Jacobian (central differences, 1e-6); planar2_elastic's mass
margin is where `vsagen simulate` stops settling; the nominal loop is stable at every rest
configuration of the shipped models; margins are consistent; the refusals are messages."""

from __future__ import annotations

import csv
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from vsagen.cli import main
from vsagen.errors import UserError
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.tools.margins import loop_analysis, loop_margins, margin_lines, quantities
from vsagen.tools.simulate.plant import build_plant

MODELS = ROOT / "models"
HELD = """experiment:
  duration: 4.0
  rate: 1000
  transient: 1.0
  reference:
    q: {initial: [0.0, 0.0]}
  initial_error: {q: [0.02, -0.02]}
"""


@lru_cache(maxsize=None)
def model_of(name: str):
    return build_model(load_spec(MODELS / f"{name}.yaml"))


@lru_cache(maxsize=None)
def analysis_of(name: str):
    return loop_analysis(model_of(name))


def _simulate(tmp_path: Path, factor: float, experiment: str | None, capsys) -> tuple[dict, np.ndarray]:
    """`vsagen simulate planar2_elastic --mass-scale factor` (JSON summary, q per sample from the CSV)."""
    out = tmp_path / f"run_{factor:.4f}_{experiment is not None}"
    args = ["simulate", str(MODELS / "planar2_elastic.yaml"), "--mass-scale", f"{factor:.6f}", "--no-plots",
            "--quiet", "--json", "-o", str(out)]
    if experiment:
        path = tmp_path / "held.yaml"
        path.write_text(experiment, encoding="utf-8")
        args += ["--experiment", str(path)]
    capsys.readouterr()
    main(args)
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    with open(out / "planar2_elastic.csv", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    return summary, np.array([[float(r["q1"]), float(r["q2"])] for r in rows])


def test_planar2_elastic_mass_margin_is_where_simulation_stops_settling(tmp_path, capsys):
    """Acceptance (issue 44): the bisected mass margin hi (measured 1.084) against `simulate --mass-scale`
    at 0.95 hi and 1.05 hi: with the reference held at the rest configuration of t = 0 the run inside
    settles (its last second within 1e-6 rad) at the loop's fixed point under that plant (1e-5 rad:
    CVODES vs the map's RK4), the run outside leaves it (> 0.1 rad of motion over the last 2 s); on
    the model's own experiment the error after the transient grows from < 0.15 rad to > 0.5 rad."""
    margins = loop_margins(model_of("planar2_elastic"), names=("mass",))
    lo, hi = dict(margins.intervals)["mass"]
    assert 1.05 < hi < 1.12 and lo == pytest.approx(0.1)
    analysis = analysis_of("planar2_elastic")
    mass = next(q for q in quantities(analysis.plant) if q.name == "mass")
    inside, outside = 0.95 * hi, 1.05 * hi
    rest = analysis.equilibria[0]
    assert rest.time == 0 and np.allclose(rest.y_d, 0)
    z, radius = analysis.fixed_point(rest.z, rest.y_d, analysis.nominal + (inside - 1) * mass.direction)
    assert radius < 1
    summary, q = _simulate(tmp_path, inside, HELD, capsys)
    assert not summary["diverged"]
    assert np.ptp(q[-1000:], axis=0).max() < 1e-6
    assert np.abs(q[-1] - z[:2]).max() < 1e-5
    summary, q = _simulate(tmp_path, outside, HELD, capsys)
    assert summary["diverged"] or np.ptp(q[-2000:], axis=0).max() > 0.1
    summary, _ = _simulate(tmp_path, inside, None, capsys)
    assert not summary["diverged"] and max(summary["position_error_max"]) < 0.15
    summary, _ = _simulate(tmp_path, outside, None, capsys)
    assert summary["diverged"] or max(summary["position_error_max"]) > 0.5


@pytest.mark.parametrize("name", ["planar2_elastic", "planar2_vsa"])
def test_the_map_is_the_plant_over_one_period_with_its_exact_jacobian(name):
    """F(z) against CVODES (tol 1e-12) over T with the law's (and compensator's) held output, at a perturbed
    plant and state: within RK4's error, and 1e-9 with 8 times the substeps; ∂F/∂z against central
    differences (h = 1e-6)."""
    analysis = analysis_of(name)
    sampled, rest = analysis.sampled, analysis.equilibria[0]
    rng = np.random.default_rng(44)
    p = analysis.nominal * (1 + 0.05 * rng.uniform(-1, 1, len(analysis.nominal)))
    z = rest.z + 1e-3 * rng.standard_normal(len(rest.z))
    z_next, jacobian = sampled.evaluate(z, rest.y_d, p)
    w = np.array(sampled.control(z, rest.y_d)[0]).ravel()
    plant_model = build_model(analysis.plant.spec)
    plant = build_plant(plant_model, analysis.period, 1e-12)
    x_next = plant.advance(z[:sampled.nx], w, p, np.zeros(model_of(name).spec.n))
    scale = 1 + np.abs(x_next).max()
    assert np.abs(z_next[:sampled.nx] - x_next).max() < 1e-5 * scale  # RK4 at ω_max h ≤ 0.25: (ω h)^5/120
    fine = sampled.evaluate(z, rest.y_d, p, 8 * sampled.substeps(z, w, p))[0]
    assert np.abs(fine[:sampled.nx] - x_next).max() < 1e-9 * scale  # its error falls as h^4
    h = 1e-6
    columns = [(sampled.evaluate(z + h * e, rest.y_d, p)[0] - sampled.evaluate(z - h * e, rest.y_d, p)[0]) / (2 * h)
               for e in np.eye(len(z))]
    assert np.abs(jacobian - np.array(columns).T).max() < 1e-6 * np.abs(jacobian).max()


NOMINAL = ["link1_elastic", "planar2_elastic", "planar2_elastic_cubic", "planar2_elastic_damped",
           "planar2_elastic_reduced", "planar2_elastic_tip", "planar2_elastic_complete", "planar2_rigid",
           "planar2_closed_form", "planar2_point_masses", "planar2_vsa", "planar2_vsa_damped",
           "planar2_vsa_second_order", "planar2_vsa_complete", "planar2_antagonistic_cubic",
           "planar2_antagonistic_quadratic", "planar2_antagonistic_viscous", "planar2_antagonistic_complete",
           "planar3_mixed", "ur5_elastic", "panda_elastic", "panda_elastic_complete", "panda_elastic_friction",
           "panda_elastic_task", "panda_mixed", "panda_rigid", "panda_vsa"]


@pytest.mark.parametrize("name", NOMINAL)
def test_the_nominal_loop_is_stable_at_every_rest_configuration(name):
    """Every shipped model with a law but the load-compensating one (refused below): ρ < 1 at the
    experiment's rest configurations, the fixed point the rest state the simulation starts from."""
    analysis = loop_analysis(model_of(name), uncertain=False)
    assert analysis.equilibria
    for rest in analysis.equilibria:
        assert rest.radius < 1, (name, rest.time, rest.radius)


def test_margins_are_consistent():
    """The nominal factor lies inside every interval; a plant just outside a bound it found is unstable
    or has no fixed point, one just inside is stable; a runtime parameter's interval is in values, inside
    its checked range."""
    analysis = analysis_of("planar2_elastic")
    margins = loop_margins(model_of("planar2_elastic"), names=("stiffness", "params.m2"))
    assert [name for name, _ in margins.intervals] == ["stiffness", "params.m2"]
    for quantity in quantities(analysis.plant):
        if quantity.name not in dict(margins.intervals):
            continue
        lo, hi = dict(margins.intervals)[quantity.name]
        assert lo < quantity.unit < hi
        for bound, sign in ((lo, -1), (hi, 1)):
            delta = abs(bound / quantity.unit - 1)
            cap = quantity.caps[sign > 0]
            assert analysis.stable(analysis.nominal + sign * delta * quantity.direction) is not None
            if delta < cap:  # (the bisection's last step: at most 2 % of δ, at least 1e-4)
                beyond = analysis.nominal + sign * max(1.02 * delta, delta + 1e-4) * quantity.direction
                assert analysis.stable(beyond) is None
    assert 0.75 <= dict(margins.intervals)["params.m2"][0] < 1.5 < dict(margins.intervals)["params.m2"][1] <= 2.25
    assert margins.as_dict() == {"feedback_linearization": {name: [round(lo, 5), round(hi, 5)]
                                                            for name, (lo, hi) in margins.intervals}}


def test_info_prints_the_margins_and_refuses_in_a_line(capsys):
    assert main(["info", str(MODELS / "link1_elastic.yaml"), "--margins"]) == 0
    out = capsys.readouterr().out
    assert "margins of feedback_linearization" in out and "stiffness: [" in out
    assert main(["info", str(MODELS / "link1_elastic.yaml")]) == 0
    assert "margins" not in capsys.readouterr().out
    (line,) = margin_lines(model_of("planar2_antagonistic_exponential"))
    assert line.startswith("margins: not computed: the load-compensating law's momentum observer")


def test_declared_outputs_without_an_experiment_are_refused(tmp_path):
    text = (MODELS / "planar2_elastic_tip.yaml").read_text(encoding="utf-8")
    path = tmp_path / "tip.yaml"
    path.write_text(text[:text.index("\nexperiment:")] + "\n", encoding="utf-8")
    model = build_model(load_spec(path))
    (line,) = margin_lines(model)
    assert line == ("margins: not computed: a model with declared outputs needs an experiment whose references "
                    "give its equilibria")
    with pytest.raises(UserError) as caught:
        loop_margins(model)
    assert caught.value.location is not None and caught.value.location.file.endswith("tip.yaml")
