"""`vsagen info`: what a model is, as text: layout, functions, operation counts."""

from __future__ import annotations

from ..errors import UserError
from ..families.float_accuracy import WARN_DIGITS, float_accuracy
from ..families.model import BuiltModel
from ..spec.outputs import PARAMS
from ..spec.perturbation import uncertain_plant_spec
from .identification.regressor import equation_regressor, structural_base
from .retime import limit_text


def describe(model: BuiltModel) -> str:
    spec = model.spec
    lines = [f"model {spec.name} (family {spec.family}, {spec.n} joints, precision {spec.precision})"]
    if spec.description:
        lines.append(f"  {spec.description}")
    lines.append(f"  joints: {', '.join(spec.joint_names)}")
    lines.append("layout:")
    for key, blocks in model.layout:
        size = sum(b.size for b in blocks)
        parts = ", ".join(f"{b.name}[{b.offset}:{b.offset + b.size}]" for b in blocks)
        lines.append(f"  {key} ({size}): {parts}")
    if spec.runtime_parameters:
        parts = ", ".join(f"{s.name}={v:g}" for s, v in spec.runtime_parameters)
        lines.append(f"  {PARAMS} ({len(spec.runtime_parameters)}): {parts}")
    if spec.uncertainty:
        lines.append(_uncertainty(spec))
    lines.append("functions:")
    width = max(len(g.name) for g in model.functions)
    lines.append(f"  {'name'.ljust(width)}  {'operations':>10}  {'float':>7}  {'digits':>6}  equation")
    total = 0
    accuracy = float_accuracy(model)
    for g in model.functions:
        count = g.function.n_instructions()
        total += count
        a = accuracy[g.name]
        digits = f"{a['significant_digits']:.1f}" + ("*" if a["significant_digits"] < WARN_DIGITS else " ")
        lines.append(f"  {g.name.ljust(width)}  {count:>10}  {a['relative_error']:7.1e}  {digits:>6}  {g.equation}")
    lines.append(f"  {'total'.ljust(width)}  {total:>10}")
    lines.append(f"  float: the relative error of a float build and the significant digits it keeps (* fewer than "
                 f"{WARN_DIGITS:g})")
    if model.linearization:
        lines.append("linearization:")
        lines.extend(f"  {line}" for line in model.linearization)
    if model.modes is not None:
        lines += _modes(model.modes, spec.unit("rad", "m"))
    if model.disturbance is not None:
        lines += _disturbance(model.disturbance)
    if model.spec.compensate_load:
        laws = ", ".join(g.name for g in model.functions if "tau_ext_hat" in [n for n, _, _ in g.inputs])
        lines.append(f"load compensation (control.compensate_load): {laws} take tau_ext_hat, derived for "
                     "M ddq + N = F + tau_ext_hat")
    for limit in spec.limits:
        lines.append(f"limit: {limit_text(spec, limit)} (joints "
                     f"{', '.join(spec.joint_names[j] for j in limit.joints)}; vsagen retime checks the feedforward's "
                     f"{limit.feedforward_output} along a reference)")
    if model.has("regressor"):
        lines += _identification(model)
    lines += _laws(model)
    if spec.sensors is not None:
        lines += _sensors(model)
    estimation = spec.estimation
    if estimation is not None:
        lines.append(f"parameter estimate (control.estimate): {', '.join(estimation.params)} by recursive least squares "
                     f"on the rates of {', '.join(estimation.rows)} (parameter_estimator_step), forgetting "
                     + (f"time {estimation.forgetting_time:g} s" if estimation.forgetting_time else "none")
                     + "; the laws and the observer run at the estimate")
    for note in model.notes:
        lines.append(f"note: {note}")
    return "\n".join(lines)


def _sensors(model: BuiltModel) -> list[str]:
    """What is measured, and the estimator (`laws.state_estimator`) with the rule of its gain."""
    sensors, design = model.spec.sensors, model.estimator
    measured = ", ".join(f"{name} ({'resolution %g' % step if step else 'continuous'}"
                         + (f", noise {std:g}" if std else "") + ")" for name, step, std in sensors.blocks)
    return [f"sensors: {measured}; delay {sensors.delay} sample(s)",
            f"  estimator_step: constant-gain extended Kalman filter, RK4 prediction in {design['substeps']} "
            f"substep(s), gain of the stationary filter at rest at the design configuration with a random "
            f"acceleration of {design['sigma_a']:.3g} on every rate row (spectral radius {design['spectral_radius']:.4f}, "
            f"target {design['target_radius']:.4f}: 5 x the tracking poles' magnitude)"]


def _laws(model: BuiltModel) -> list[str]:
    """The laws beside the family's own (control.laws): kind, function, per-joint gains and their rules."""
    first = model.spec.law_names[0] if model.spec.law_names else ""
    lines = [f"laws (control.laws; the first, {first}, is also `controller`):"] if model.laws else []
    for law in model.laws:
        lines.append(f"  {law.name} ({law.kind}): {law.function}, from {'; '.join(law.uses)}")
        for key, values in law.gains:
            if values and isinstance(values[0], tuple):  # a matrix: its shape and largest entry
                shown = f"{len(values)} x {len(values[0])} matrix, max |entry| {max(abs(v) for row in values for v in row):.4g}"
            else:
                shown = f"[{', '.join(f'{v:.4g}' for v in values)}]"
            lines.append(f"    {key} = {shown}  ({dict(law.rules)[key]})")
    return lines


def _uncertainty(spec) -> str:
    """The declared uncertainty and the plant parameter vector it gives (`spec.perturbation`)."""
    plant = uncertain_plant_spec(spec)
    extra = len(plant.parameters) - len(spec.runtime_parameters)
    return (f"uncertainty: {spec.uncertainty.text() or 'none'} (plant parameters p_plant: "
            f"{len(spec.runtime_parameters)} runtime + {extra} factors or offsets; {len(plant.uncertain)} uncertain, "
            f"2^{len(plant.uncertain)} corners)")


def _identification(model: BuiltModel) -> list[str]:
    """What `vsagen identify` can estimate: the base parameters of its equations, or why nothing."""
    try:
        equations = equation_regressor(model)
        base = structural_base(model, equations=equations)
    except UserError as exc:
        return [f"identification (vsagen identify): not possible: {exc.message}"]
    motors = (f"and the motor equations of {', '.join(equations.labels[model.spec.n:])}" if not equations.motor_note
              else f"(no motor equations: {equations.motor_note})")
    return [f"identification (vsagen identify): the link equation M ddq + N = F(x, u) {motors}, linear in the "
            "runtime parameters"] + base.lines()


def _disturbance(disturbance: dict) -> list[str]:
    """Per output block: the components' relative degrees, the load's, and the verdict."""
    lines = ["external joint torque (load) on the outputs: its relative degree vs the input's"]
    rows = disturbance["outputs"]
    for name in dict.fromkeys(r["output"] for r in rows):
        block = [r for r in rows if r["output"] == name]
        degrees = ", ".join(f"{r['load_degree'] if r['load_degree'] is not None else 'none'}/{r['relative_degree']}"
                            for r in block)
        verdicts = sorted({r["verdict"] for r in block})
        lines.append(f"  {name}: {degrees} ({'; '.join(verdicts)})")
    lines.append("  decoupled: the load does not reach y^(r); cancelled with the estimate: it enters y^(r) with u; "
                 "steady state only: it enters below u (not decouplable, compensable through the feedforward)")
    return lines


def _modes(modes: dict, q_unit: str) -> list[str]:
    """The elastic modes table, then the damped poles at the first configuration (Hz, damping ratio,
    dominant joint) and the fastest over all; `q_unit` the configurations' unit (rad, m, or both)."""
    lines = ["elastic modes (Hz; rigid joints locked, vsa joints at the top of their k range):"]
    unit = f"({q_unit})" if ";" in q_unit else q_unit
    for q, free, locked in zip(modes["configurations"], modes["frequencies_hz"], modes["locked_motor_hz"]):
        lines.append(f"  at q = [{', '.join(f'{v:.3g}' for v in q)}] {unit}: {', '.join(f'{f:.1f}' for f in free)}"
                     f" (motors locked: {', '.join(f'{f:.1f}' for f in locked)})")
    lines.append("poles of the damped linearization at the first q (Hz, damping ratio zeta, dominant joint; "
                 "rigid joints free):")
    lines.extend(f"  {_pole(pole)}" for pole in modes["poles"][0])
    fastest = max((pole for poles in modes["poles"] for pole in poles), key=lambda pole: pole["hz"], default=None)
    if fastest is not None:
        lines.append(f"  fastest over the configurations: {_pole(fastest)}")
    if "one_axis" in modes:
        axis = modes["one_axis"]
        lines.append(f"  one axis (seed 004, J_a = M_11 at the first q, J_m = B, d = D_s): poles omega_p = "
                     f"{axis['omega_p']:.4g} rad/s, zeta_p = {axis['zeta_p']:.3g}; zeros omega_z = {axis['omega_z']:.4g}"
                     f" rad/s, zeta_z = {axis['zeta_z']:.3g}")
    lines.append(f"  fastest closed-loop pole {modes['fastest_pole_rad_s']:.1f} rad/s; recommended control rate "
                 f">= {modes['recommended_rate_hz']:g} Hz ({modes['rule']})")
    return lines


def _pole(pole: dict) -> str:
    kind = "real" if pole["zeta"] >= 1 - 1e-12 or pole["zeta"] <= -1 + 1e-12 else "mode"
    return f"{pole['hz']:.1f} Hz, zeta {pole['zeta']:.3g} ({kind}), {pole['joint']}"
