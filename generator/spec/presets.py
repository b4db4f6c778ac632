"""The antagonistic transmission presets (Palli et al. 2007; seed 000): f(s), g(φ), h(φ, s) of each, the
rules their parameters must keep, and the per-joint expressions of a declared preset."""

from __future__ import annotations

from .expressions import parse, sympy_module
from .scope import Expr
from .yamlnode import Node

PRESETS: dict[str, tuple[tuple[str, ...], str, str, str]] = {
    "exponential": (("a", "b", "c", "d"), "exp(a*s)", "b*sinh(c*phi)", "d*(cosh(c*phi)*exp(a*s) - 1)"),
    "quadratic": (("a1", "a2", "b1", "b2"), "a1*s + a2", "phi", "b1*s**2 + b2*phi**2"),
    "cubic": (("a1", "a2", "a3", "b1", "b2", "b3"), "a1*s**2 + a2*s + a3", "phi", "b1*s**3 + b2*phi**2*s + b3*s"),
}
# what each preset needs of its parameters for g to increase and Q to be regular (checked per joint)
PRESET_RULES: dict[str, tuple[tuple[str, str], ...]] = {
    "exponential": (("a", "nonzero"), ("b", "positive"), ("c", "positive"), ("d", "positive")),
    "quadratic": (("a1", "nonzero"),),
    "cubic": (("a1", "nonzero"),),
}


def preset_transmission(fields: dict[str, Node], node: Node, preset: str, n: int, local: dict):
    """(f, g, h) per joint of the antagonistic preset `preset` with its `preset_parameters`, and the values."""
    names, f_text, g_text, h_text = PRESETS[preset]
    for key in ("f", "g", "h", "newton"):
        if key in fields:
            raise fields[key].error(f"'{key}' belongs to transmission 'custom'; preset '{preset}' defines f, g, h itself")
    if "preset_parameters" not in fields:
        raise node.error(f"missing required field 'preset_parameters' ({', '.join(names)}) for preset '{preset}'")
    given = fields["preset_parameters"].mapping(names, names)
    values = {}
    for name in names:
        item = given[name]
        values[name] = tuple(v.number() for v in item.sequence(n)) if item.is_sequence() else (item.number(),) * n
    for name, rule in PRESET_RULES[preset]:
        bad = [v for v in values[name] if (v <= 0 if rule == "positive" else v == 0)]
        if bad:
            raise given[name].error(f"preset '{preset}' needs {name} {rule} (valid range: "
                                    f"{'> 0' if rule == 'positive' else '!= 0'}), found {bad[0]:g}")
    exprs = [tuple(_preset_expr(text, local, {k: values[k][i] for k in names}) for i in range(n))
             for text in (f_text, g_text, h_text)]
    return exprs, tuple((k, values[k]) for k in names)


def _preset_expr(text: str, local: dict, values: dict[str, float]) -> Expr:
    """A preset formula (our own text, parsed like user text) with one joint's parameter values."""
    return parse(text, dict(local, **{k: sympy_module().Float(v) for k, v in values.items()}))
