"""The `uncertainty:` section (DESIGN 9.1), its CLI override, the manifest entry, and the plant
parameter map of `spec.perturbation`: the plant's dynamics at its nominal parameters equal the
model's, at scaled factors the model scaled by hand (1e-12), for every family."""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from test_bad_input import line_of, mutate, run_bad
from vsagen.api import render
from vsagen.cli import main
from vsagen.laws import build_model
from vsagen.spec.perturbation import corner_count, plant_vector, uncertain_plant_spec, uncertainty_samples
from vsagen.spec.schema import load_spec
from vsagen.spec.uncertainty import Uncertainty, applicable, merge_uncertainty, parse_uncertainty_option
from vsagen.tools.simulate.plant import scaled_spec

MODELS = ROOT / "models"
# planar2_elastic without its own uncertainty section (and robust_fl, whose rho comes from it): the tests add theirs
ELASTIC = mutate(mutate((MODELS / "planar2_elastic.yaml").read_text(encoding="utf-8"),
                        "uncertainty: {mass: 0.2, stiffness: 0.1, motor_inertia: 0.1}\n", ""), ", robust_fl]", "]")
CLOSED = (MODELS / "planar2_closed_form.yaml").read_text(encoding="utf-8")
FRICTION = mutate(ELASTIC, "  motor_damping: [0.05, 0.05]    # N m s/rad",
                  "  motor_damping: [0.05, 0.05]\n  motor_friction: 0.3*tanh(dtheta/0.01)")
EXPLICIT_ELASTIC = mutate(mutate(CLOSED, "family: rigid", "family: elastic"),
                          "control:\n  computed_torque: {omega_n: 20, zeta: 1}",
                          "elastic: {stiffness: [800.0, 500.0], motor_inertia: [0.05, 0.03], motor_damping: 0.05}\n"
                          "control: {tracking: {poles: [-25, -25, [-20, 15]]}}")
SECTION = "uncertainty:\n  mass: 0.2\n  stiffness: 0.1\n  params: {m2: [1.2, 1.8]}\n"


def with_section(text: str, section: str) -> str:
    return text.rstrip("\n") + "\n" + section


def spec_of(tmp_path: Path, text: str, name: str = "model.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return load_spec(path)


# --- refusals: exit 2, file, line and field, nothing written ------------------------------------

@pytest.mark.parametrize("base, section, field, needle, contains", [
    (ELASTIC, "  mass: 1.0\n", "uncertainty.mass", "mass: 1.0", ("below 1",)),
    (ELASTIC, "  mass: -0.1\n", "uncertainty.mass", "mass: -0.1", ("non-negative",)),
    (ELASTIC, "  stiffness: .inf\n", "uncertainty.stiffness", "stiffness: .inf", ("finite",)),
    (ELASTIC, "  com: -0.01\n", "uncertainty.com", "com: -0.01", ("non-negative",)),
    (ELASTIC, "  mas: 0.1\n", "uncertainty.mas", "mas: 0.1", ("unknown key", "mass")),
    (ELASTIC, "  params: {m2: [1.8, 1.2]}\n", "uncertainty.params.m2", "params:", ("empty",)),
    (ELASTIC, "  params: {m2: [0.1, 1.8]}\n", "uncertainty.params.m2", "params:", ("[0.75, 2.25]",)),
    (ELASTIC, "  params: {m3: [1.2, 1.8]}\n", "uncertainty.params.m3", "params:", ("not a runtime parameter", "m2")),
    (ELASTIC, "  friction: 0.3\n", "uncertainty.friction", "friction: 0.3", ("motor_friction",)),
    (CLOSED, "  mass: 0.1\n", "uncertainty.mass", "mass: 0.1", ("kinematic tree", "params")),
    (CLOSED, "  com: 0.01\n", "uncertainty.com", "com: 0.01", ("kinematic tree",)),
    ((MODELS / "planar2_rigid.yaml").read_text(encoding="utf-8"), "  stiffness: 0.1\n", "uncertainty.stiffness",
     "stiffness: 0.1", ("elastic or antagonistic",)),
    ((MODELS / "planar2_vsa.yaml").read_text(encoding="utf-8"), "  stiffness: 0.1\n", "uncertainty.stiffness",
     "stiffness: 0.1", ("vsa",)),
    ((MODELS / "link1_elastic.yaml").read_text(encoding="utf-8"), "  damping: 0.3\n", "uncertainty.damping",
     "damping: 0.3", ("no damper",)),
])
def test_refused(tmp_path, capsys, base, section, field, needle, contains):
    text = with_section(base, "uncertainty:\n" + section)
    line = text.count("\n", 0, text.rindex(needle)) + 1
    run_bad(tmp_path, capsys, text, line=line, field=field, contains=contains)


def test_section_not_a_mapping(tmp_path, capsys):
    text = with_section(ELASTIC, "uncertainty: 0.2\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "uncertainty: 0.2"), field="uncertainty",
            contains=("expected a mapping",))


# --- the CLI override ----------------------------------------------------------------------------

def test_parse_option():
    assert parse_uncertainty_option("mass=0.2, stiffness=0.1,params.m2=1.2:1.8") == {
        "mass": 0.2, "stiffness": 0.1, "params.m2": (1.2, 1.8)}


@pytest.mark.parametrize("text, contains", [
    ("mass", "KEY=VALUE"), ("mass=0.2,mass=0.1", "twice"), ("weight=0.1", "unknown key 'weight'"),
    ("mass=abc", "expected a decimal number"), ("mass=nan", "expected a decimal number"),
    ("mass=1_0", "expected a decimal number"), ("mass=1e-400", "not rounded to 0"), ("params.m2=1.5", "LO:HI"),
    ("mass=1.5", "below 1"), ("params.m9=1:2", "not a runtime parameter"), ("params.m2=2:1", "empty"),
    ("friction=0.1", "motor_friction"), ("com=1e15", "at most 10 m"),
])
def test_option_refused(capsys, text, contains):
    rc = main(["info", str(MODELS / "planar2_elastic.yaml"), "--uncertainty", text])
    out, err = capsys.readouterr()
    assert rc == 2 and out == "" and "Traceback" not in err
    assert err.startswith("vsagen: error: option --uncertainty: ") and contains in err, err


def test_option_refuses_mass_without_tree(capsys):
    rc = main(["info", str(MODELS / "planar2_closed_form.yaml"), "--uncertainty", "mass=0.1"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == "" and "option --uncertainty: uncertainty.mass needs a kinematic tree" in err, err


def test_option_merges_over_the_section(tmp_path, capsys):
    path = tmp_path / "model.yaml"
    path.write_text(with_section(ELASTIC, SECTION), encoding="utf-8")
    spec = load_spec(path)
    assert spec.uncertainty == Uncertainty(mass=0.2, stiffness=0.1, params=(("m2", (1.2, 1.8)),))
    resolved = merge_uncertainty(spec, parse_uncertainty_option("mass=0.1,com=0.01,params.m2=1:2"))
    assert resolved == Uncertainty(mass=0.1, com=0.01, stiffness=0.1, params=(("m2", (1.0, 2.0)),))
    assert main(["info", str(path), "--uncertainty", "mass=0.1,com=0.01,params.m2=1:2"]) == 0
    out = capsys.readouterr().out
    assert ("uncertainty: mass ±0.1, com ±0.01 m, stiffness ±0.1, params m2 in [1, 2] (plant parameters p_plant: "
            "1 runtime + 10 factors or offsets; 11 uncertain, 2^11 corners)") in out, out


# --- the manifest ---------------------------------------------------------------------------------

def test_manifest_records_the_section(tmp_path):
    manifest = json.loads(render(build_model(spec_of(tmp_path, with_section(ELASTIC, SECTION)))).as_dict()[
        "manifest.json"])
    assert manifest["uncertainty"] == {"mass": 0.2, "stiffness": 0.1, "params": {"m2": [1.2, 1.8]}}
    declared = json.loads((ROOT / "generated" / "planar2_elastic" / "manifest.json").read_text(encoding="utf-8"))
    assert declared["uncertainty"] == {"mass": 0.2, "stiffness": 0.1, "motor_inertia": 0.1}
    undeclared = json.loads((ROOT / "generated" / "planar2_rigid" / "manifest.json").read_text(encoding="utf-8"))
    assert "uncertainty" not in undeclared  # only when declared


# --- the plant parameter map -----------------------------------------------------------------------

@lru_cache(maxsize=None)
def built(spec):
    return build_model(spec)


def dynamics_of(spec):
    return built(spec).function("dynamics")


def evaluate(function, p: np.ndarray, points: int = 3) -> np.ndarray:
    """The dynamics at seeded (x, u) in [-1, 1], stacked."""
    rng = np.random.default_rng(7)
    nx, nu = function.size1_in(0), function.size1_in(1)
    return np.concatenate([np.array(function(rng.uniform(-1, 1, nx), rng.uniform(-1, 1, nu),
                                             *([p] if p.size else []))).ravel() for _ in range(points)])


def assert_equal(a: np.ndarray, b: np.ndarray) -> None:
    assert np.all(np.isfinite(b))
    assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(b))), np.max(np.abs(a - b))


def assert_changed_as(spec, plant, entries: dict, by_hand) -> None:
    """The plant at `entries` differs from the model (the factor acts) and equals the model `by_hand`."""
    changed = evaluate(dynamics_of(plant.spec), plant_vector(plant, entries))
    nominal = evaluate(dynamics_of(spec), model_p(spec))
    assert np.max(np.abs(changed - nominal)) > 1e-6 * np.max(np.abs(nominal))
    assert_equal(changed, evaluate(dynamics_of(by_hand), model_p(spec)))


def model_p(spec) -> np.ndarray:
    return np.array([v for _, v in spec.runtime_parameters], dtype=float)


SHIPPED = ("planar2_rigid", "planar2_elastic", "planar2_vsa", "planar2_antagonistic_exponential", "planar3_mixed",
           "planar2_elastic_damped", "planar2_antagonistic_viscous", "planar2_elastic_complete", "planar2_elastic_reduced")


@pytest.mark.parametrize("name", SHIPPED + ("friction", "explicit_elastic"))
def test_plant_at_nominal_is_the_model(tmp_path, name):
    made = {"friction": FRICTION, "explicit_elastic": EXPLICIT_ELASTIC}
    spec = spec_of(tmp_path, made[name]) if name in made else load_spec(MODELS / f"{name}.yaml")
    keys = applicable(spec)
    params = tuple((s.name, (0.9 * v, 1.1 * v)) for s, v in spec.runtime_parameters)
    plant = uncertain_plant_spec(spec, Uncertainty(**{k: 0.1 for k in keys}, params=params))
    assert plant.bounds[:len(params)].tolist() == [list(b) for _, b in params]
    assert len(plant.parameters) > len(spec.runtime_parameters), keys
    assert plant.names[:len(spec.runtime_parameters)] == spec.runtime_names
    assert dynamics_of(plant.spec).size1_in(2) == len(plant.parameters)
    assert_equal(evaluate(dynamics_of(plant.spec), plant.nominal),
                 evaluate(dynamics_of(spec), model_p(spec)))
    if built(spec).plant is not None:  # the complete plant of a controller designed on the reduced model
        assert_equal(evaluate(built(plant.spec).plant, plant.nominal), evaluate(built(spec).plant, model_p(spec)))


@pytest.mark.parametrize("name", SHIPPED)
def test_mass_factor_is_the_scaled_model(name):
    spec = load_spec(MODELS / f"{name}.yaml")
    plant = uncertain_plant_spec(spec, Uncertainty(mass=0.2))
    assert_changed_as(spec, plant, {f"mass_scale_{i + 1}": 1.1 for i in range(spec.n)}, scaled_spec(spec, 1.1))


def _hand_scaled_stiffness(tmp_path, name: str):
    spec = load_spec(MODELS / f"{name}.yaml")
    if spec.antagonistic is not None:  # exponential preset: F g = exp(a s) b sinh(c phi), h = d (...)
        text = (MODELS / f"{name}.yaml").read_text(encoding="utf-8")
        return spec, spec_of(tmp_path, mutate(text, "b: 5.0, c: 2.0, d: 0.1", "b: 4.5, c: 2.0, d: 0.09"))
    stiffness = tuple(0.9 * k for k in spec.transmission.stiffness)
    return spec, dataclasses.replace(spec, transmission=dataclasses.replace(spec.transmission, stiffness=stiffness))


@pytest.mark.parametrize("name", ["planar2_elastic", "planar2_antagonistic_exponential", "planar3_mixed"])
def test_stiffness_factor_is_the_scaled_model(tmp_path, name):
    spec, by_hand = _hand_scaled_stiffness(tmp_path, name)
    plant = uncertain_plant_spec(spec, Uncertainty(stiffness=0.1))
    joints = spec.joints("elastic", "antagonistic")
    assert plant.names[len(spec.runtime_parameters):] == tuple(f"stiffness_scale_{j + 1}" for j in joints)
    assert_changed_as(spec, plant, {f"stiffness_scale_{j + 1}": 0.9 for j in joints}, by_hand)


def test_friction_factor_is_the_scaled_law(tmp_path):
    spec = spec_of(tmp_path, FRICTION)
    by_hand = spec_of(tmp_path, FRICTION.replace("0.3*tanh", "0.39*tanh"), "scaled.yaml")
    plant = uncertain_plant_spec(spec, Uncertainty(friction=0.3))
    assert_changed_as(spec, plant, {"friction_scale_1": 1.3, "friction_scale_2": 1.3}, by_hand)


def test_plant_parameters_order_and_bounds():
    spec = load_spec(MODELS / "planar2_elastic.yaml")
    plant = uncertain_plant_spec(spec, Uncertainty(mass=0.2, com=0.01, motor_inertia=0.1, damping=0.3,
                                                   params=(("m2", (1.2, 1.8)),)))
    assert plant.names == ("m2", "mass_scale_1", "mass_scale_2", "com_x_1", "com_y_1", "com_z_1", "com_x_2",
                           "com_y_2", "com_z_2", "motor_inertia_scale_1", "motor_inertia_scale_2",
                           "damping_scale_1", "damping_scale_2")
    np.testing.assert_array_equal(plant.nominal, [1.5, 1, 1, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(plant.bounds[[0, 1, 3, 11]], [[1.2, 1.8], [0.8, 1.2], [-0.01, 0.01], [0.7, 1.3]])
    with pytest.raises(ValueError, match="mass_scale_3"):
        plant_vector(plant, {"mass_scale_3": 1.0})


# --- the sampler ------------------------------------------------------------------------------------

def test_samples_corners_first_then_uniform():
    spec = load_spec(MODELS / "planar2_elastic.yaml")
    plant = uncertain_plant_spec(spec, Uncertainty(mass=0.2, params=(("m2", (1.2, 1.8)),)))
    samples = uncertainty_samples(plant, 12, seed=3)
    assert corner_count(plant) == 8 and [s.corner for s in samples] == [True] * 8 + [False] * 4
    corners = np.array([s.values for s in samples[:8]])
    expected = [[(1.2, 1.8)[k & 1], (0.8, 1.2)[k >> 1 & 1], (0.8, 1.2)[k >> 2 & 1]] for k in range(8)]
    np.testing.assert_allclose(corners, expected, rtol=0, atol=1e-15)
    interior = np.array([s.values for s in samples[8:]])
    assert np.all((interior > plant.bounds[:, 0]) & (interior < plant.bounds[:, 1]))
    again = uncertainty_samples(plant, 12, seed=3)
    assert all(np.array_equal(a.values, b.values) and a.noise_seed == b.noise_seed for a, b in zip(samples, again))
    assert len({s.noise_seed for s in samples}) == 12
    other = uncertainty_samples(plant, 12, seed=4)
    assert not np.array_equal(other[8].values, samples[8].values) and other[0].noise_seed != samples[0].noise_seed


def test_samples_with_more_corners_than_samples():
    spec = load_spec(MODELS / "planar2_elastic.yaml")
    plant = uncertain_plant_spec(spec, Uncertainty(mass=0.2, com=0.01, stiffness=0.1))  # d = 10
    samples = uncertainty_samples(plant, 9, seed=0)
    assert corner_count(plant) == 1024 and [s.corner for s in samples] == [True] * 5 + [False] * 4
    lo, hi = plant.bounds.T
    for s in samples[:5]:
        assert np.all(np.isclose(s.values, lo, rtol=0, atol=1e-15) | np.isclose(s.values, hi, rtol=0, atol=1e-15))
    assert len({tuple(s.values) for s in samples[:5]}) == 5
    assert all(np.array_equal(a.values, b.values) for a, b in zip(samples, uncertainty_samples(plant, 9, seed=0)))


def _model_text(name: str) -> str:
    return (MODELS / f"{name}.yaml").read_text(encoding="utf-8")


# each case: the model, the uncertainty, the plant's entries, the same change written into the model file
BY_HAND = {
    "motor inertia": ("planar2_elastic", Uncertainty(motor_inertia=0.1),
                      {"motor_inertia_scale_1": 1.1, "motor_inertia_scale_2": 1.1},
                      (("motor_inertia: [0.05, 0.03]", "motor_inertia: [0.055, 0.033]"),)),
    "rotor spin inertia": ("planar2_elastic_complete", Uncertainty(motor_inertia=0.1), {"motor_inertia_scale_1": 0.9,
                           "motor_inertia_scale_2": 0.9}, (("spin_inertia: 1.0e-4", "spin_inertia: 0.9e-4"),)),
    "damping": ("planar2_elastic_damped", Uncertainty(damping=0.3), {"damping_scale_1": 1.3, "damping_scale_2": 1.3},
                (("d1: 0.1", "d1: 0.13"), ("d2: 0.1", "d2: 0.13"), ("motor_damping: [0.05, 0.05]",
                 "motor_damping: [0.065, 0.065]"), ("spring_damping: [4.0, 2.5]", "spring_damping: [5.2, 3.25]"))),
    "declared spring": ("planar2_elastic_cubic", Uncertainty(stiffness=0.1),
                        {"stiffness_scale_1": 0.9, "stiffness_scale_2": 1.1},
                        (("spring: [800*phi + k3_1*phi**3, 500*phi + k3_2*phi**3]",
                          "spring: [0.9*(800*phi + k3_1*phi**3), 1.1*(500*phi + k3_2*phi**3)]"),)),
    "com": ("planar2_elastic_damped", Uncertainty(com=0.01), {"com_x_1": 0.01, "com_y_1": -0.01, "com_z_2": 0.005},
            (("com: [lc1, 0, 0]", "com: [lc1 + 0.01, -0.01, 0]"), ("com: [lc2, 0, 0]", "com: [lc2, 0, 0.005]"))),
}


@pytest.mark.parametrize("case", BY_HAND)
def test_factor_is_the_model_changed_by_hand(tmp_path, case):
    name, uncertainty, entries, edits = BY_HAND[case]
    spec, text = load_spec(MODELS / f"{name}.yaml"), _model_text(name)
    for old, new in edits:
        text = mutate(text, old, new)
    assert_changed_as(spec, uncertain_plant_spec(spec, uncertainty), entries, spec_of(tmp_path, text))
