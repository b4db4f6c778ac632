"""What a motor-side law needs of a model (seed 004, "PD Control – Motor Feedback"): the motor position θ
and speed θ̇ in the state x, and from the reference jets the motor reference with the nominal input that
holds the model on it, the generated function the law calls for them:

    elastic:  θ_d, θ̇_d, τ_d = feedforward(q_d, q̇_d, q̈_d, q_d^[3], q_d^[4])
              (θ_d = q_d + K⁻¹(M(q_d) q̈_d + N(q_d, q̇_d)), τ_d = B θ̈_d + K(θ_d − q_d) + D_m θ̇_d + f(θ̇_d))
    rigid:    θ = q:  q_d, q̇_d and τ_d = inverse_dynamics(q_d, q̇_d, q̈_d)

and at rest (q̇_d = q̈_d = … = 0) the static solution θ̄_d = q_d + K⁻¹ g(q_d), τ̄_d = g(q_d) (+ f(0)),
the set point of a regulator. `motor_side` says why where a model has no such pair.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..families.load import LOAD_INPUT
from ..families.model import BuiltModel, GeneratedFunction
from ..spec.outputs import PARAMS


@dataclass(frozen=True)
class MotorSide:
    """`motor`, `rate`: offsets of θ and θ̇ in x (n entries each); `jets`: the reference inputs (q_d, q̇_d,
    …) in order; `reference`: the function giving θ_d, θ̇_d, u_d, called with the jets (named
    `arguments` in its input order, LOAD_INPUT and PARAMS passed through), its outputs `outputs`
    (θ_d, θ̇_d, u_d by name; θ_d = q_d and θ̇_d = q̇_d on a rigid arm: None)."""

    motor: int
    rate: int
    jets: tuple[str, ...]
    load: bool
    reference: GeneratedFunction
    arguments: tuple[str, ...]
    outputs: tuple[str | None, str | None, str]
    input_name: str  # the law's output, the plant input u (tau)


def _elastic(model: BuiltModel) -> MotorSide | str:
    spec, n = model.spec, model.spec.n
    if spec.drive.design_model == "complete":
        return ("the complete design model's law commands the dynamic extension's input w, not the motor torque; "
                "a motor-side law is for the reduced design model")
    if spec.outputs:
        return "declared outputs: the motor reference needs the joint reference q_d, which their feedforward solves for"
    blocks = [(b.name, b.offset, b.size) for b in dict(model.layout)["x"]]
    if [name for name, _, _ in blocks] != ["q", "dq", "theta", "dtheta"]:
        return f"a state of blocks {[name for name, _, _ in blocks]}, not (q, dq, theta, dtheta)"
    feedforward = model.generated("feedforward")
    inputs = [name for name, _, _ in feedforward.inputs]
    outputs = [name for name, _, _ in feedforward.outputs]
    jets = tuple(name for name in inputs if name not in (LOAD_INPUT, PARAMS))
    if jets != ("q_d", "dq_d", "ddq_d", "q3_d", "q4_d") or not {"theta_d", "dtheta_d", "tau_d"} <= set(outputs):
        return ("a visco-elastic joint's feedforward integrates a deflection state of its own"
                if spec.transmission.spring_damping else f"a feedforward of inputs {inputs}")
    if model.function("dynamics").size1_in(1) != n:
        return "a plant input that is not the motor torque alone"
    return MotorSide(2 * n, 3 * n, jets, LOAD_INPUT in inputs, feedforward, tuple(inputs),
                     ("theta_d", "dtheta_d", "tau_d"), model.generated("controller").outputs[0][0])


def _rigid(model: BuiltModel) -> MotorSide | str:
    if model.spec.compensate_load:
        return "a compensated rigid arm: its inverse dynamics takes no load estimate"
    n = model.spec.n
    inverse = model.generated("inverse_dynamics")
    arguments = ("q_d", "dq_d", "ddq_d") + ((PARAMS,) if inverse.inputs[-1][0] == PARAMS else ())
    return MotorSide(0, n, ("q_d", "dq_d", "ddq_d"), False, inverse, arguments, (None, None, "tau"), "tau")


def motor_side(model: BuiltModel) -> MotorSide | str:
    """The model's motor side, or why a motor-side law does not apply to it."""
    family = model.spec.family
    if family == "rigid":
        return _rigid(model)
    if family == "elastic":
        return _elastic(model)
    return (f"the {family} family: its stiffness actuator needs a law of its own beside the motor-side PD "
            "(not built yet)")
