"""What a motor-side law needs of a model (seed 004, "PD Control – Motor Feedback"): its channels, each a
position and speed in the state x with the reference they should follow and the nominal input that
holds the model on it, all given by one generated function of the reference jets:

    elastic:       θ, θ̇ → θ_d, θ̇_d;  τ_d               (`feedforward`: θ_d = q_d + K⁻¹(M q̈_d + N), τ_d = B θ̈_d + …)
    vsa:           θ, θ̇ as elastic, and k, k̇ → k_d, k̇_d;  u_k_d (k̈ of the ideal actuator) or τ_k_d
    antagonistic:  p, ṗ → p_d, ṗ_d;  τ_d   and  s, ṡ → s_d, ṡ_d;  τ_k_d   (the motors' common and
                   differential positions; s sets the pretension, hence the stiffness σ)
    rigid:         q, q̇ → q_d, q̇_d;  τ_d = inverse_dynamics(q_d, q̇_d, q̈_d)

At rest (every derivative of the reference zero) the same function gives the static solution, e.g.
θ̄_d = q_d + K⁻¹ g(q_d), τ̄_d = g(q_d): the set point of a regulator. `motor_side` says why where a
model has no such channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel, GeneratedFunction
from ..spec.outputs import PARAMS

# per family, each channel: (position block of x, its rate block, the input block of u it drives); the first
# is the motor's (or a rigid arm's link), the others a stiffness's (k, s) or a mixed arm's rigid torques τ_r
CHANNELS = {"elastic": (("theta", "dtheta", "tau"),),
            "vsa": (("theta", "dtheta", "tau"), ("k", "dk", "u_k"), ("k", "dk", "tau_k")),
            "antagonistic": (("p", "dp", "tau"), ("s", "ds", "tau_k")),
            "rigid": (("q", "dq", "tau"),),
            "mixed": (("theta", "dtheta", "tau"), ("k", "dk", "u_k"), ("tau_r", "dtau_r", "ddtau_r"))}
# a mixed arm's channel of blocks over some joints only: the transmissions of its joints
MIXED_JOINTS = {"theta": ("elastic", "vsa"), "k": ("vsa",), "tau_r": ("rigid",)}


@dataclass(frozen=True)
class Channel:
    """One loop: x[position:position+size] and x[rate:rate+size] should follow the values named `reference`
    and `reference_rate` (outputs of the reference function or jets), with the nominal input `nominal`
    (an output of the reference function) in u[output:output+size]."""

    name: str
    position: int  # offsets in x
    rate: int
    size: int
    reference: str
    reference_rate: str
    nominal: str
    output: int  # offset in u
    block: str = ""  # the input block of u (tau, u_k, tau_k), whose limits bound it
    joints: tuple[int, ...] = ()  # the joint of each entry

    @property
    def link_pd(self) -> bool:
        """A mixed arm's rigid joints: the channel is the compensator's torque state τ_r, whose reference
        carries a PD on the links, τ_r,d + K_P,q (q_d − q) + K_D,q (q̇_d − q̇) over its joints."""
        return self.name == "tau_r"


@dataclass(frozen=True)
class MotorSide:
    """The channels of a model, the reference function giving their references (called with `arguments`,
    the values named in its input order: jets, LOAD_INPUT, PARAMS; its outputs named `results`), the jets
    (`jets`; at rest only `rest_jets`, the order-0 ones, the others zero), and the law's output
    `input_name` (u, `nu` entries)."""

    channels: tuple[Channel, ...]
    jets: tuple[str, ...]
    rest_jets: tuple[str, ...]
    load: bool
    reference: GeneratedFunction
    arguments: tuple[str, ...]
    results: tuple[str, ...]
    input_name: str
    nu: int

    @property
    def sizes(self) -> dict[str, int]:
        """Rows of each value the reference is called with, by the name the law gives it."""
        return {argument: rows for argument, (_, rows, _) in zip(self.arguments, self.reference.inputs)}

    def law_inputs(self, x: ca.SX, jets: tuple[str, ...]) -> list[tuple[str, ca.SX]]:
        """A law's inputs: x, the jets `jets`, the load estimate where the reference takes one, params."""
        extra = ((LOAD_INPUT,) if self.load else ()) + ((PARAMS,) if PARAMS in self.arguments else ())
        return [("x", x)] + [(name, ca.SX.sym(name, self.sizes[name])) for name in jets + extra]


def _blocks(model: BuiltModel, key: str) -> dict[str, tuple[int, int]]:
    return {b.name: (b.offset, b.size) for b in dict(model.layout)[key]}


def _refusal(model: BuiltModel) -> str | None:
    spec = model.spec
    if spec.drive.design_model == "complete":
        return ("the complete design model's law commands the dynamic extension's input w, not the motor torque; "
                "a motor-side law is for the reduced design model")
    if spec.outputs:
        return "declared outputs: the motor reference needs the joint reference q_d, which their feedforward solves for"
    if spec.family != "rigid" and not model.has("feedforward"):
        return ("it has no feedforward function (a visco-elastic transmission's reference integrates a deflection "
                "state of its own)")
    return None


def _reference(model: BuiltModel) -> tuple[GeneratedFunction, tuple[str, ...], dict[str, str]]:
    """The reference function, its arguments, and value renames (a rigid arm's inverse_dynamics of q_d, …)."""
    if model.spec.family == "rigid":
        inverse = model.generated("inverse_dynamics")
        return inverse, ("q_d", "dq_d", "ddq_d") + ((PARAMS,) if inverse.inputs[-1][0] == PARAMS else ()), \
            {"tau": "tau_d"}
    feedforward = model.generated("feedforward")
    return feedforward, tuple(name for name, _, _ in feedforward.inputs), {}


def motor_side(model: BuiltModel) -> MotorSide | str:
    """The model's motor side, or why a motor-side law does not apply to it."""
    why = _refusal(model)
    if why:
        return why
    if model.spec.family == "rigid" and model.spec.compensate_load:
        return "a compensated rigid arm: its inverse dynamics takes no load estimate"
    reference, arguments, renamed = _reference(model)
    results = tuple(renamed.get(name, name) for name, _, _ in reference.outputs)
    outputs = set(results)
    jets = tuple(name for name in arguments if name not in (LOAD_INPUT, PARAMS))
    positions = model.jet_positions
    if any(name not in positions for name in jets):
        return ("a visco-elastic joint's feedforward integrates a deflection state of its own"
                if "phi_d" in jets else f"a reference function of inputs {list(arguments)}")
    x, u = _blocks(model, "x"), _blocks(model, "u")
    known = set(outputs) | set(jets)
    channels, covered = [], {"q", "dq"}
    for position, rate, block in CHANNELS[model.spec.family]:
        if block not in u or position not in x:
            continue
        wanted = (f"{position}_d", f"d{position}_d", f"{block}_d")
        if not set(wanted) <= known or wanted[2] not in outputs:
            return f"no reference for the channel {position} -> {block} (needs {', '.join(wanted)})"
        joints = (model.spec.joints(*MIXED_JOINTS[position]) if model.spec.family == "mixed"
                  else tuple(range(model.spec.n)))
        channels.append(Channel(position, x[position][0], x[rate][0], x[position][1], *wanted, u[block][0], block,
                                joints))
        covered |= {position, rate}
    if set(x) - covered or sum(c.size for c in channels) != sum(size for _, size in u.values()):
        return f"a state of blocks {list(x)} and inputs {list(u)}, beyond the motor-side channels"
    rest = tuple(name for name in jets if positions[name][1] == 0)
    output = model.generated("controller" if model.has("controller") else "computed_torque").outputs[0][0]
    return MotorSide(tuple(channels), jets, rest, LOAD_INPUT in arguments, reference, arguments, results, output,
                     sum(size for _, size in u.values()))
