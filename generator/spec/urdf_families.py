"""What a URDF does not say, per family, for `vsagen import-urdf`: actuator data and gains as marked
placeholders, sized per joint from the URDF's inertias and limits, and the ranges that follow.

Each section is a top-level mapping with the comment lines (constant text) written above it.
Per joint i, with M_ii the inertia it carries at the experiment's initial q (the CRBA diagonal,
`urdf_inertia`) and τ_max,i its effort limit (its `tau` range):

    motor inertia   B_i = τ_max,i / ROTOR_ACCELERATION       (the effort limit accelerates the
                                                              reflected rotor alone at 300 rad/s²)
    stiffness       K_i = c ω_t² M_ii B_i / (M_ii + B_i)     (its one-axis mode, seed 004's pole pair
                                                              ω_p = √(K (M_ii + B_i) / (M_ii B_i)), at √c ω_t)

and one factor c ≤ 1 for all joints that brings the coupled arm's fastest mode at that q (links
and motors, the mass matrix's off-diagonal terms included) down to ω_t,
ω_t = MODE_SHARE · RATE_PHASE · rate (rad/s; rate the declared control rate in Hz, so ω_t T =
0.15 rad, half of what the modal analysis's rule allows, leaving room for the other configurations
it samples), or 2π · mode_hz. A vsa joint's k range is [K_i / 10, K_i]. The deflection range of a joint is
±τ_max / K with K its (smallest) stiffness, at most MAX_DEFLECTION; the antagonistic presets keep
their stiffness ranges (σ, s), consistent with the preset transmission.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import Location, UserError
from .control import RATE_PHASE

MAX_DEFLECTION = 0.5  # rad: beyond it a spring model is not what the placeholders describe
ROTOR_ACCELERATION = 300.0  # rad/s²: τ_max / B, the rotor alone at the effort limit
MODE_SHARE = 0.5  # of the rate rule's ω_max T = RATE_PHASE, for the placeholder modes
VSA_SPAN = 10.0  # a vsa joint's k range: [K / VSA_SPAN, K]
GEAR_RATIO = 100  # the rotors' placeholder ratio: spin inertia B / ratio²
STIFFNESS_MODELS = ("direct", "second_order")
# antagonistic presets (`spec.presets.PRESETS`) with parameters and ranges that fit together:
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


def significant(value: float) -> float:
    return float(f"{value:.4g}")


@dataclass(frozen=True)
class Sizing:
    """Per joint the inertia it carries M_ii and its effort limit; the declared rate (Hz), the
    placeholder mode ω_t (rad/s) and the coupling factor c; the rules as text (`imported.placeholders`)."""

    inertias: tuple[float, ...]
    efforts: tuple[float, ...]
    rate: float
    omega: float
    coupling: float

    @classmethod
    def of(cls, mass: np.ndarray, efforts: list[float], rate: float, mode_hz: float | None, where: Location) -> Sizing:
        """The sizing for the mass matrix M at the experiment's initial q: c = ω_t² / ω_max², ω_max the
        fastest mode of the arm's links and motors, [M 0; 0 B] ẍ + [K −K; −K K] x = 0, under the diagonal
        rule (c ≤ 1: the arm's fastest mode is at least each joint's own, by interlacing). `where`: the
        URDF, named when its numbers give no finite positive stiffness."""
        omega = 2 * math.pi * mode_hz if mode_hz is not None else MODE_SHARE * RATE_PHASE * rate
        sizing = cls(tuple(float(v) for v in np.diag(mass)), tuple(efforts), rate, omega, 1.0)
        k, b = np.diag(sizing.stiffness), np.diag(sizing.motor_inertia)
        with np.errstate(all="ignore"):
            pencil_mass = np.block([[mass, np.zeros_like(mass)], [np.zeros_like(mass), b]])
            pencil = np.block([[k, -k], [-k, k]])
            usable = np.all(np.isfinite(pencil_mass)) and np.all(np.isfinite(pencil)) and np.all(np.diag(k) > 0)
            try:
                fastest = float(np.max(np.linalg.eigvals(np.linalg.solve(pencil_mass, pencil)).real)) if usable else 0.0
            except np.linalg.LinAlgError:  # M singular to working precision
                fastest = 0.0
        sizing = dataclasses.replace(sizing, coupling=min(1.0, omega ** 2 / fastest) if fastest > 0 else 0.0)
        if not (math.isfinite(fastest) and fastest > 0 and all(v > 0 and math.isfinite(v) for v in sizing.stiffness)):
            raise UserError("the URDF's inertias and effort limits give no finite positive placeholder stiffness "
                            "(K = c w^2 M_ii B / (M_ii + B), B = tau_max / 300)", where,
                            hint="Check the <inertial> and <limit effort> values (units: kg, kg m^2, N m).")
        return sizing

    @property
    def motor_inertia(self) -> list[float]:
        """B_i = τ_max,i / ROTOR_ACCELERATION."""
        return [significant(e / ROTOR_ACCELERATION) for e in self.efforts]

    @property
    def stiffness(self) -> list[float]:
        """K_i = c ω_t² M_ii B_i / (M_ii + B_i): the joint's one-axis mode (link and motor) at √c ω_t."""
        return [significant(self.coupling * self.omega ** 2 * m * b / (m + b))
                for m, b in zip(self.inertias, self.motor_inertia)]

    def rules(self) -> dict[str, str]:
        mode = (f"{self.omega / (2 * math.pi):.4g} Hz ({MODE_SHARE:g} x {RATE_PHASE:g} x the rate "
                f"{self.rate:g} Hz in rad/s, or --mode-hz)")
        return {"stiffness": f"K = c w^2 M_ii B / (M_ii + B), w the placeholder mode {mode}, M_ii the inertia the "
                             "joint carries at the experiment's initial q (CRBA diagonal), one factor "
                             f"c = {self.coupling:.4g} for all joints so that the arm's fastest mode there is at w",
                "motor_inertia": f"B = tau_max / {ROTOR_ACCELERATION:g} rad/s^2 (the effort limit accelerates the "
                                 "reflected rotor alone at that rate)",
                "control.rate": "--rate (default 1000 Hz)",
                "experiment": "from the middle of the q ranges, every joint moves rest-to-rest by up to 0.2 rad "
                              "(a quarter of its range)"}


def deflection(efforts: list[float], stiffness: list[float]) -> tuple[list[list[float]], str]:
    """Per joint ±min(τ_max / K, MAX_DEFLECTION), and where it came from."""
    values = [round(min(effort / k, MAX_DEFLECTION), 6) for effort, k in zip(efforts, stiffness)]
    return [[-v, v] for v in values], f"tau_max / K (the joint's placeholder stiffness), at most {MAX_DEFLECTION:g} rad"


def _elastic(sizing: Sizing) -> tuple[list, dict]:
    inertia = sizing.motor_inertia
    sections = [(("PLACEHOLDER actuator data, not in the URDF (imported.placeholders gives the rules): per joint the",
                  "stiffness K (N m/rad or N/m) that puts its mode where the control rate serves it, the rotors",
                  "(rotor mass (kg), spin and transverse inertia (kg m^2), gear ratio; B = ratio^2 spin_inertia,",
                  "from the effort limit), motor damping D_m. coupling: complete adds the rotors' spin-link coupling."),
                 {"elastic": {"stiffness": sizing.stiffness, "motor_damping": 0.0,
                              "rotors": {"mass": 0.0, "spin_inertia": [significant(b / GEAR_RATIO ** 2)
                                                                       for b in inertia],
                                         "transverse_inertia": 0.0, "gear_ratio": GEAR_RATIO},
                              "coupling": "reduced"}})]
    return sections, {"deflection": deflection(list(sizing.efforts), sizing.stiffness)}


def _vsa(sizing: Sizing, stiffness_model: str) -> tuple[list, dict]:
    n = len(sizing.efforts)
    section: dict = {"stiffness_model": stiffness_model, "motor_inertia": sizing.motor_inertia, "motor_damping": 0.0}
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
    sections.append((tuple(comments), {"vsa": section}))
    k = stiffness_ranges(sizing.stiffness)
    return sections, {"deflection": deflection(list(sizing.efforts), [lo for lo, _ in k["k"][0]])} | k


def stiffness_ranges(top: list[float]) -> dict:
    """The vsa joints' placeholder ranges of k, k̇, k̈ (k up to the joint's placeholder stiffness), with their source."""
    k = [[significant(t / VSA_SPAN), t] for t in top]
    return {"k": (k, f"placeholder: [K / {VSA_SPAN:g}, K], K the joint's placeholder stiffness (N m/rad)"),
            "dk": ([[-significant(0.2 * hi), significant(0.2 * hi)] for _, hi in k], "placeholder: 0.2 K per s"),
            "ddk": ([[-significant(2 * hi), significant(2 * hi)] for _, hi in k], "placeholder: 2 K per s^2")}


def _antagonistic(n: int, efforts: list[float], transmission: str) -> tuple[list, dict]:
    parameters, s_range, sigma_range, formula = TRANSMISSIONS[transmission]
    sections = [(("PLACEHOLDER antagonistic transmission, not in the URDF: motor inertia B per motor (kg m^2) and",
                  f"the preset's parameters ({formula}); s = theta_a + theta_b. Choose them and the ranges s, sigma",
                  "below so that sigma > c |tau| holds for the torques your robot needs."),
                 {"antagonistic": {"motor_inertia": 0.01, "transmission": transmission,
                                   "preset_parameters": dict(parameters)}})]
    return sections, {"deflection": deflection(efforts, [sigma_range[0]] * n),
                      "s": (list(s_range), "placeholder, fits the preset's parameters"),
                      "ds": ([-2.0, 2.0], "placeholder"), "tau_k": ([-5.0, 5.0], "placeholder"),
                      "sigma": (list(sigma_range), "placeholder: what the preset reaches over s (N m/rad)"),
                      "dsigma": ([-50.0, 50.0], "placeholder"), "ddsigma": ([-500.0, 500.0], "placeholder")}


def control_section(family: str, rate: float, vsa: bool) -> tuple:
    """The placeholder gains (and stiffness poles where there is a stiffness output) with the declared rate."""
    if family == "rigid":
        return (("PLACEHOLDER gains, not derived from the URDF: edit them for your robot; rate: the firmware's loop",
                 "(Hz), `controller` is the sampled-data law for it."),
                {"control": {"computed_torque": {"omega_n": 20, "zeta": 1}, "rate": rate}})
    control = {"tracking": dict(POLES["control"]["tracking"])}
    comments = POLES_COMMENT + (("PLACEHOLDER poles of the stiffness error: e'' + P1 e' + P0 e = 0.",) if vsa else ())
    if vsa:
        control |= STIFFNESS_POLES
    return comments + ("rate: the firmware's loop (Hz), `controller` is the sampled-data law for it.",), \
        {"control": control | {"rate": rate}}


def family_sections(family: str, sizing: Sizing, stiffness_model: str | None,
                    transmission: str | None) -> tuple[list, dict]:
    """(sections, ranges) for a whole-robot family: ranges maps a key to (its value, its source)."""
    if stiffness_model is not None and family != "vsa":
        raise UserError("--stiffness-model chooses the stiffness model of --family vsa")
    if transmission is not None and family != "antagonistic":
        raise UserError("--transmission chooses the preset of --family antagonistic")
    stiff = family in ("vsa", "antagonistic")
    if family == "rigid":
        sections, ranges = [], {}
    elif family == "elastic":
        sections, ranges = _elastic(sizing)
    elif family == "vsa":
        if (stiffness_model or "direct") not in STIFFNESS_MODELS:
            raise UserError(f"--stiffness-model {stiffness_model}: use one of {', '.join(STIFFNESS_MODELS)}")
        sections, ranges = _vsa(sizing, stiffness_model or "direct")
    else:
        if (transmission or "exponential") not in TRANSMISSIONS:
            raise UserError(f"--transmission {transmission}: use one of {', '.join(TRANSMISSIONS)}")
        sections, ranges = _antagonistic(len(sizing.efforts), list(sizing.efforts), transmission or "exponential")
    return sections + [control_section(family, sizing.rate, stiff)], ranges
