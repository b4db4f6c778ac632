"""What a URDF does not say, per family, for `vsagen import-urdf`: actuator data and gains as marked
placeholders, and the ranges that follow from them and the URDF's limits.

Each section is a top-level mapping with the comment lines (constant text) written above it. The
deflection range of a joint is ±τ_max / K with τ_max the URDF's effort limit (its `tau` range) and
K the placeholder's (smallest) stiffness, at most MAX_DEFLECTION; the stiffness ranges (k, sigma)
and the antagonistic motors' s are placeholders consistent with the placeholder transmission.
"""

from __future__ import annotations

from ..errors import UserError

MAX_DEFLECTION = 0.5  # rad: beyond it a spring model is not what the placeholders describe
ELASTIC_STIFFNESS = 5000.0  # N m/rad
VSA_STIFFNESS = (50.0, 500.0)  # N m/rad, k's placeholder range
STIFFNESS_MODELS = ("direct", "second_order")
# antagonistic presets (`spec.actuators.PRESETS`) with parameters and ranges that fit together:
# σ(s, φ) = f(s) g'(φ) over s, and the torque f(s) g(φ) over the deflection
TRANSMISSIONS = {
    "exponential": ({"a": 1.0, "b": 5.0, "c": 2.0, "d": 0.1}, (1.0, 3.0), (30.0, 150.0),
                    "f = exp(a s), g = b sinh(c (q - p)), h = d (cosh(c (q - p)) exp(a s) - 1)"),
    "quadratic": ({"a1": 20.0, "a2": 10.0, "b1": 1.0, "b2": 0.5}, (0.5, 2.0), (25.0, 45.0),
                  "f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2"),
    "cubic": ({"a1": 5.0, "a2": 10.0, "a3": 10.0, "b1": 0.5, "b2": 1.0, "b3": 2.0}, (0.5, 2.0), (25.0, 45.0),
              "f = a1 s^2 + a2 s + a3, g = q - p, h = b1 s^3 + b2 (q - p)^2 s + b3 s"),
}
POLES = {"control": {"tracking": {"poles": [-20, -20, -20, -20]}}}
POLES_COMMENT = ("PLACEHOLDER closed-loop poles of the tracking error: e^(4) + P3 e^(3) + ... + P0 e = 0.",)
STIFFNESS_POLES = {"stiffness_tracking": {"poles": [-30, -30]}}


def deflection(efforts: list[float], stiffness: float) -> tuple[list[list[float]], str]:
    """Per joint ±min(τ_max / K, MAX_DEFLECTION), and where it came from."""
    values = [round(min(effort / stiffness, MAX_DEFLECTION), 6) for effort in efforts]
    return [[-v, v] for v in values], f"tau_max / {stiffness:g} (placeholder stiffness), at most {MAX_DEFLECTION:g} rad"


def _elastic(n: int, efforts: list[float]) -> tuple[list, dict]:
    sections = [(("PLACEHOLDER actuator data, not in the URDF: edit stiffness (N m/rad or N/m), motor damping D_m",
                  "and the rotors for your robot (a scalar applies to every joint): rotor mass (kg), spin and",
                  "transverse inertia (kg m^2), gear ratio; B = ratio^2 spin_inertia (here 0.3 kg m^2). coupling:",
                  "complete adds the rotors' spin-link coupling (dynamic feedback linearization)."),
                 {"elastic": {"stiffness": ELASTIC_STIFFNESS, "motor_damping": 0.0,
                              "rotors": {"mass": 0.0, "spin_inertia": 3.0e-5, "transverse_inertia": 0.0,
                                         "gear_ratio": 100},
                              "coupling": "reduced"}}),
                (POLES_COMMENT, POLES)]
    return sections, {"deflection": deflection(efforts, ELASTIC_STIFFNESS)}


def _vsa(n: int, efforts: list[float], stiffness_model: str) -> tuple[list, dict]:
    section: dict = {"stiffness_model": stiffness_model, "motor_inertia": 0.3, "motor_damping": 0.0}
    comments = ["PLACEHOLDER actuator data, not in the URDF: motor inertia reflected through the gear (kg m^2),",
                "motor damping (N m s/rad); the joint stiffness k of each joint is a state (range k below)."]
    sections = []
    if stiffness_model == "direct":
        comments.append("direct: k = tau_k, the stiffness actuator sets k (a dynamic extension tau_k'' = u_k).")
    else:
        comments += ["second_order: k'' = beta + gamma tau_k, here a stiffness servo of bandwidth wk (1/s) and",
                     "damping zk: replace beta and gamma by your actuator's model."]
        section["beta"] = [f"-2*zk*wk*dk{i + 1} - wk**2*k{i + 1}" for i in range(n)]
        section["gamma"] = ["wk**2"] * n
        sections.append((("PLACEHOLDER parameters of the stiffness servo (beta, gamma below).",),
                         {"parameters": {"wk": 50.0, "zk": 1.0}}))
    control = {"tracking": dict(POLES["control"]["tracking"]), **STIFFNESS_POLES}
    sections += [(tuple(comments), {"vsa": section}),
                 (POLES_COMMENT + ("PLACEHOLDER poles of the stiffness error: e'' + P1 e' + P0 e = 0.",),
                  {"control": control})]
    return sections, {"deflection": deflection(efforts, VSA_STIFFNESS[0])} | stiffness_ranges()


def stiffness_ranges() -> dict:
    """The vsa joints' placeholder ranges of k, k̇, k̈ (one pair for every vsa joint), with their source."""
    return {"k": (list(VSA_STIFFNESS), "placeholder: the stiffness the actuators reach (N m/rad)"),
            "dk": ([-100.0, 100.0], "placeholder"), "ddk": ([-1000.0, 1000.0], "placeholder")}


def _antagonistic(n: int, efforts: list[float], transmission: str) -> tuple[list, dict]:
    parameters, s_range, sigma_range, formula = TRANSMISSIONS[transmission]
    sections = [(("PLACEHOLDER antagonistic transmission, not in the URDF: motor inertia B per motor (kg m^2) and",
                  f"the preset's parameters ({formula}); s = theta_a + theta_b. Choose them and the ranges s, sigma",
                  "below so that sigma > c |tau| holds for the torques your robot needs."),
                 {"antagonistic": {"motor_inertia": 0.01, "transmission": transmission,
                                   "preset_parameters": dict(parameters)}}),
                (POLES_COMMENT + ("PLACEHOLDER poles of the stiffness error: e'' + P1 e' + P0 e = 0.",),
                 {"control": {"tracking": dict(POLES["control"]["tracking"]), **STIFFNESS_POLES}})]
    return sections, {"deflection": deflection(efforts, sigma_range[0]),
                      "s": (list(s_range), "placeholder, fits the preset's parameters"),
                      "ds": ([-2.0, 2.0], "placeholder"), "tau_k": ([-5.0, 5.0], "placeholder"),
                      "sigma": (list(sigma_range), "placeholder: what the preset reaches over s (N m/rad)"),
                      "dsigma": ([-50.0, 50.0], "placeholder"), "ddsigma": ([-500.0, 500.0], "placeholder")}


def family_sections(family: str, n: int, efforts: list[float], stiffness_model: str | None,
                    transmission: str | None) -> tuple[list, dict]:
    """(sections, ranges) for a whole-robot family: ranges maps a key to (its value, its source)."""
    if stiffness_model is not None and family != "vsa":
        raise UserError("--stiffness-model chooses the stiffness model of --family vsa")
    if transmission is not None and family != "antagonistic":
        raise UserError("--transmission chooses the preset of --family antagonistic")
    if family == "rigid":
        return [(("PLACEHOLDER gains, not derived from the URDF: edit them for your robot.",),
                 {"control": {"computed_torque": {"omega_n": 20, "zeta": 1}}})], {}
    if family == "elastic":
        return _elastic(n, efforts)
    if family == "vsa":
        if (stiffness_model or "direct") not in STIFFNESS_MODELS:
            raise UserError(f"--stiffness-model {stiffness_model}: use one of {', '.join(STIFFNESS_MODELS)}")
        return _vsa(n, efforts, stiffness_model or "direct")
    if (transmission or "exponential") not in TRANSMISSIONS:
        raise UserError(f"--transmission {transmission}: use one of {', '.join(TRANSMISSIONS)}")
    return _antagonistic(n, efforts, transmission or "exponential")
