"""Feedback linearization robustified by Lyapunov's second method (seed 004, "Robustification of Feedback
Linearization"; seed 003's robust inverse dynamics), in its boundary-layer continuous form:

    u = sat(c(x, J) + Q(x)⁻¹ δa),   δa_o = −ρ_o w_o / max(‖w_o‖, ε_o),   w_t = B_tᵀ P_t e_t,

c the model's own continuous law (`controller`, or `controller_continuous` where a rate makes `controller`
the sampled one: its T/2 prediction runs the mismatched model, and the robust term is for a mismatch;
u = Q⁻¹(v − α)), Q its decoupling
matrix, e_t = (y_t − y_d,t, …, y_t^(r−1) − y_d,t^(r−1)) the error of each output component t from Ψ(x)
and the jets, P_t the solution of A_tᵀ P_t + P_t A_t = −I for the companion matrix A_t of the tracking
polynomial s^r + P_{r−1} s^{r−1} + … + P_0, B_tᵀ P_t e_t its last row times e_t, and o an output block
(q; k or σ), whose components share one norm. With the model's α̂, Q̂ and the plant's α, Q the top
derivatives are y^(r) = v + δa + η, η = (Q Q̂⁻¹ − I)(v + δa − α̂) + α − α̂: when ‖η_o‖ ≤ ρ_o,
V = Σ_t e_tᵀ P_t e_t decreases outside the boundary layer ‖w_o‖ ≤ ε_o. With ρ = 0, or on the reference
(e = 0), u is the feedback-linearization law.

ρ_o, when not given (`gains.robust_fl.rho`), comes from the model's `uncertainty` section: the largest
‖η_o‖ of the uncertain plant (`spec.perturbation`: the section's corners and seeded draws) at rest at the
model's static solutions x̄ = Ψ⁻¹(q, 0, …) under their static inputs ū (the design configuration and
seeded q in the range), where η = α(x̄) + Q(x̄) ū, divided by 1 − δ_Q, δ_Q = max |λ(Q Q̂⁻¹) − 1| there
(refused when δ_Q ≥ 1: the term could not dominate). δ_Q is an eigenvalue bound, not ‖Q Q̂⁻¹ − I‖₂: per-link
mass factors make M⁻¹M̂ non-normal (planar2_elastic: eigenvalues within 0.25 of 1, 2-norm 5.3), and
the norm that makes the argument exact is M̂'s energy metric, in which the two agree for a common factor. ε_o, when not given, puts the term's gain inside the
layer, ρ_o/ε_o · (P_t)_{rr}, at the top tracking coefficient P_{r−1} of the block's components (at most
doubling it).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import UserError
from ..families import build_model as build_family_model
from .sampled import CONTINUOUS
from ..families.model import BuiltModel, GeneratedFunction, Step, compose, tracking_gains
from ..spec.laws import LawDeclaration
from ..spec.outputs import PARAMS
from ..spec.perturbation import uncertain_plant_spec, uncertainty_samples
from ..spec.sampling import Sampler
from .gains import design_configuration
from .law import saturated, torque_bound
from .pd import reference_guards

PLANT_SAMPLES, REST_POINTS = 16, 4
EQUATION = ("u = sat(controller(x, J) + Q(x)^-1 da), da_o = -rho_o w_o / max(|w_o|, eps_o), w_t = B^T P_t e_t, "
            "e_t = Psi(x) - J, A_t^T P_t + P_t A_t = -I")


def lyapunov(coefficients: tuple[float, ...]) -> np.ndarray:
    """P of Aᵀ P + P A = −I, A the companion matrix of s^r + c_{r−1} s^{r−1} + … + c_0 (Kronecker form)."""
    r = len(coefficients)
    a = np.eye(r, k=1)
    a[-1] = -np.array(coefficients)
    lhs = np.kron(np.eye(r), a.T) + np.kron(a.T, np.eye(r))
    p = np.linalg.solve(lhs, -np.eye(r).ravel()).reshape(r, r)
    return 0.5 * (p + p.T)


def components(model: BuiltModel) -> list[tuple[str, int, int, np.ndarray]]:
    """Per row of top_map: (output block, component, relative degree r, the last row of its P)."""
    gains = tracking_gains(model)
    return [(t["output"], t["component"], t["order"],
             lyapunov(tuple(gains[t["output"]][j][t["component"]] for j in range(t["order"])))[-1])
            for t in model.top_map]


def own_law(model: BuiltModel) -> str:
    """The continuous feedback-linearization law robust_fl adds its term to."""
    return CONTINUOUS if model.has(CONTINUOUS) else model.linearizing_law


def applies(model: BuiltModel) -> str | None:
    if not all(model.has(name) for name in ("controller", "psi", "decoupling")):
        return "it has no feedback-linearization law (psi, decoupling, controller)"
    u_size = model.generated(own_law(model)).outputs[0][1]
    if model.function("decoupling").size_out(0) != (len(model.top_map), u_size):
        return "its decoupling matrix Q is not square in the law's input (a dynamic extension's)"
    return None


def _rest_points(model: BuiltModel) -> list[np.ndarray]:
    """x̄ = Ψ⁻¹(z̄) at rest: the q output at the design configuration and seeded q, other outputs at their
    range's centre (only for the joint outputs: q, k, σ)."""
    spec, p = model.spec, np.array(model.parameter_defaults)
    centre = Sampler(spec, 0, at="centre")
    seeded = Sampler(spec, 7)
    qs = [design_configuration(spec)] + [seeded.range("q") for _ in range(REST_POINTS)]
    psi_inv = model.function("psi_inv")
    points = []
    for q in qs:
        z = np.array([(q[e["component"]] if e["output"] == "q" else centre.range(e["output"])[e["component"]])
                      if e["order"] == 0 else 0.0 for e in model.z_map])
        points.append(np.array(psi_inv(z, *([p] if p.size else []))).ravel())
    return points


def derived_rho(model: BuiltModel, declared: LawDeclaration) -> tuple[dict[str, float], str]:
    """ρ_o per output block from the model's uncertainty section (the module's rule) and the rule's text."""
    spec = model.spec
    if not spec.uncertainty:
        raise UserError(f"robust_fl's rho comes from the model's uncertainty section, which {spec.name} does not "
                        "declare", declared.location, "Declare `uncertainty:` (e.g. {mass: 0.2}) or give "
                        "control.gains.robust_fl.rho.")
    if spec.outputs:
        raise UserError("robust_fl's rho is derived at the static solutions of a joint-space output; with declared "
                        "outputs give it", declared.location, "Give control.gains.robust_fl.rho.")
    plant = uncertain_plant_spec(spec)
    built = build_family_model(plant.spec)
    p = np.array(model.parameter_defaults)
    pp = [p] if p.size else []
    blocks = [t["output"] for t in model.top_map]
    eta, spread = {name: 0.0 for name in blocks}, 0.0
    for x in _rest_points(model):
        q_hat = np.array(model.function("decoupling")(x, *pp))
        u_bar = np.linalg.solve(q_hat, -np.array(model.function("alpha")(x, *pp)).ravel())
        for sample in uncertainty_samples(plant, PLANT_SAMPLES, 0):
            q_plant = np.array(built.function("decoupling")(x, sample.values))
            top = np.array(built.function("alpha")(x, sample.values)).ravel() + q_plant @ u_bar
            scaled = np.linalg.solve(q_hat.T, q_plant.T).T  # Q Q̂⁻¹
            spread = max(spread, float(np.max(np.abs(np.linalg.eigvals(scaled) - 1))))
            for name in eta:
                eta[name] = max(eta[name], float(np.linalg.norm(top[[k for k, b in enumerate(blocks) if b == name]])))
    if spread >= 1:
        raise UserError(f"robust_fl on {spec.name}: the uncertainty scales the decoupling matrix by up to "
                        f"|eig(Q Q_hat^-1) - 1| = {spread:.3g} >= 1, where no bound rho can dominate", declared.location,
                        "Narrow the uncertainty section, or give control.gains.robust_fl.rho.")
    rule = (f"rho = max |eta| / (1 - {spread:.3g}) of the uncertain plant at rest at {1 + REST_POINTS} static solutions "
            f"({PLANT_SAMPLES} plants of the uncertainty section)")
    return {name: value / (1 - spread) for name, value in eta.items()}, rule


def robust_gains(model: BuiltModel, declared: LawDeclaration) -> tuple[tuple, tuple]:
    """rho and epsilon per output block (one entry each, in the chains' order), given or derived."""
    names = [name for name, _ in model.chains]
    given = {}
    for key in ("rho", "epsilon"):
        values = declared.gain(key)
        if values is not None and len(values) not in (1, len(names)):
            raise UserError(f"robust_fl's {key}: one number, or one per output block ({', '.join(names)}), found "
                            f"{len(values)}", declared.location)
        if values is not None:
            given[key] = dict(zip(names, values * len(names) if len(values) == 1 else values))
    rho, rho_rule = (given["rho"], "given") if "rho" in given else derived_rho(model, declared)
    gains = tracking_gains(model)
    ratio = {name: 0.0 for name in names}
    for name, component, order, last in components(model):
        ratio[name] = max(ratio[name], last[-1] / gains[name][order - 1][component])
    epsilon = given.get("epsilon") or {name: max(rho[name] * ratio[name], 1e-12) for name in names}
    return ((("rho", tuple(float(rho[name]) for name in names)), ("epsilon", tuple(float(epsilon[name]) for name in names))),
            (("rho", rho_rule), ("epsilon", "given" if "epsilon" in given else
                                 "eps = rho (P_t)_rr / P_(r-1): the term adds at most the top tracking gain in the layer")))


def _term(model: BuiltModel, gains: dict, jets: list[tuple[str, int]]) -> ca.Function:
    """u0, z, Q and the jets -> sat(u0 + Q⁻¹ δa)."""
    u_size = model.generated(own_law(model)).outputs[0][1]
    u0, z, q = ca.SX.sym("u0", u_size), ca.SX.sym("z", len(model.z_map)), ca.SX.sym("Q", len(model.top_map), u_size)
    symbols = {name: ca.SX.sym(name, size) for name, size in jets}
    index = {(e["output"], e["component"], e["order"]): k for k, e in enumerate(model.z_map)}
    where = {position: name for name, position in model.jet_positions.items()}
    names = [name for name, _ in model.chains]
    w = []
    for name, component, order, last in components(model):
        errors = [z[index[(name, component, j)]] - symbols[where[(name, j)]][component] for j in range(order)]
        w.append(sum((float(last[j]) * errors[j] for j in range(order)), ca.SX(0)))
    delta = []
    for k, name in enumerate(names):
        rows = [i for i, t in enumerate(model.top_map) if t["output"] == name]
        block = ca.vertcat(*[w[i] for i in rows])
        delta.append(-gains["rho"][k] * block / ca.fmax(ca.norm_2(block), gains["epsilon"][k]))
    u = u0 + ca.solve(q, ca.vertcat(*delta))
    layout, parts = dict(model.layout)["u"], []
    for b in layout:
        parts.append(saturated(u[b.offset:b.offset + b.size], torque_bound(model.spec, b.name)))
    return ca.Function("robust_term", [u0, z, q] + list(symbols.values()), [ca.vertcat(*parts)], {"cse": True})


def _called(model: BuiltModel, name: str, result: str, p: tuple[str, ...]) -> Step:
    """A step computing the output of the model's function `name` as `result`, calling the plain body that holds
    it (`decoupling` is a composition of the fused `alpha_decoupling`: the call is of that body)."""
    generated = model.generated(name)
    if not generated.steps:
        return Step(generated.function, ("x",) + p, (result,), callee=name)
    assert len(generated.steps) == 1 and generated.steps[0].callee, f"{name}: one call of a plain body"
    inner = generated.steps[0]
    wanted = generated.function.name_out(0)
    results = tuple(result if r == wanted else f"~{name}_{r}" for r in inner.results)
    return Step(inner.function, ("x",) + p, results, callee=inner.callee)


def robust_fl_law(model: BuiltModel, gains: dict) -> GeneratedFunction:
    """`controller_robust_fl`, of the inputs of the model's `controller`, `own_law` and the term."""
    controller = model.generated(own_law(model))
    inputs = [(name, ca.SX.sym(name, rows)) for name, rows, _ in controller.inputs]
    names = tuple(name for name, _ in inputs)
    p = (PARAMS,) if PARAMS in names else ()
    jets = [(name, rows) for name, rows, _ in controller.inputs if name in model.jet_positions]
    output = controller.outputs[0][0]
    steps = [Step(controller.function, names, ("~u0",), callee=controller.name),
             _called(model, "psi", "~z", p), _called(model, "decoupling", "~Q", p),
             Step(_term(model, gains, jets), ("~u0", "~z", "~Q") + tuple(name for name, _ in jets), (output,))]
    return compose("controller_robust_fl", inputs, steps, [output], EQUATION, reference_guards(controller, names))
