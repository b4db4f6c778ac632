"""Bad input: every path ends in exit code 2 and one clear message naming file, line and field.

Each case mutates the text of a shipped model, runs `vsagen build` (or `info` / `check`) on it
and checks the message format (section 2 and 6 of the design), that no traceback escaped and
that nothing was written. The last part tests the expression parser on accepted input.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import casadi as ca
import pytest
import sympy
from conftest import ROOT
from vsagen.cli import main
from vsagen.spec.expressions import MAX_DEPTH, MAX_LENGTH, parse, to_casadi

RIGID = (ROOT / "models" / "planar2_rigid.yaml").read_text(encoding="utf-8")
CLOSED = (ROOT / "models" / "planar2_closed_form.yaml").read_text(encoding="utf-8")


def mutate(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"{old!r} must occur exactly once in the model"
    return text.replace(old, new)


def line_of(text: str, needle: str) -> int:
    """1-based line of the (unique) first occurrence of `needle`."""
    assert text.count(needle) == 1, needle
    return text.count("\n", 0, text.index(needle)) + 1


def expr_yaml(expression: str) -> str:
    """`expression` as a YAML scalar (a JSON string is a valid double-quoted YAML string)."""
    return json.dumps(expression)


def run_bad(tmp_path, capsys, content: str | bytes, *, line: int | None = None, field: str | None = None,
            contains: tuple[str, ...] = (), command: str = "build") -> str:
    """Write `content`, run the command, and check the bad-input contract; return the message."""
    path = tmp_path / "model.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    out_dir = tmp_path / "out"
    argv = {"build": ["build", str(path), "-o", str(out_dir)],
            "info": ["info", str(path)],
            "check": ["check", str(path), "--root", str(out_dir)]}[command]
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in out + err
    assert out == ""
    assert err.startswith("vsagen: error: "), err
    assert err.endswith("\n") and "\n" not in err[:-1], f"not a single paragraph: {err!r}"
    assert f"vsagen: error: {path}" in err, err
    if line is not None:
        assert f"{path}:{line}:" in err, f"expected line {line}: {err}"
    if field is not None:
        assert f"field '{field}'" in err, f"expected field {field}: {err}"
    for text in contains:
        assert text in err, f"expected {text!r} in: {err}"
    assert not out_dir.exists(), "something was written for bad input"
    return err


MASS_LINE = line_of(RIGID, "mass: m1")  # links[0].mass


# --- YAML level ---------------------------------------------------------------------------------

def test_not_yaml(tmp_path, capsys):
    text = mutate(RIGID, "name: planar2_rigid", "name: planar2_rigid: extra")
    run_bad(tmp_path, capsys, text, line=line_of(text, "name: planar2_rigid"), contains=("not valid YAML",))


def test_unclosed_bracket(tmp_path, capsys):
    text = mutate(RIGID, "gravity: [0, -9.81, 0]", "gravity: [0, -9.81, 0")
    run_bad(tmp_path, capsys, text, contains=("not valid YAML",))


def test_empty_file(tmp_path, capsys):
    run_bad(tmp_path, capsys, "", line=1, contains=("empty",))


def test_comment_only_file(tmp_path, capsys):
    run_bad(tmp_path, capsys, "# nothing here\n   \n\n# still nothing\n", line=1, contains=("empty",))


def test_not_utf8(tmp_path, capsys):
    data = mutate(RIGID, "description: Two-link", "description: Two-link \xe9").encode("latin-1")
    run_bad(tmp_path, capsys, data, line=line_of(RIGID, "description:"), contains=("not UTF-8",))


def test_control_character(tmp_path, capsys):
    text = mutate(RIGID, "mass: m1", "mass: m1\x00")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, contains=("not valid YAML", "U+0000"))


def test_second_document(tmp_path, capsys):
    text = RIGID + "---\nname: other\n"
    run_bad(tmp_path, capsys, text, line=line_of(text, "---"), contains=("single document",))


@pytest.mark.parametrize("tag", ['!!python/object/apply:os.system ["touch PWNED"]', "!!python/name:os.system ''",
                                 '!!python/object/new:os.system ["touch PWNED"]'])
def test_python_tags(tmp_path, capsys, monkeypatch, tag):
    monkeypatch.chdir(tmp_path)
    text = mutate(RIGID, "mass: m1", f"mass: {tag}")
    err = run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("YAML tag", "not allowed"))
    assert "Quote" not in err
    assert not list(tmp_path.rglob("PWNED"))


def test_python_tag_on_document(tmp_path, capsys):
    text = "--- !!python/object/apply:os.system\nargs: [touch PWNED]\n"
    run_bad(tmp_path, capsys, text, line=1, contains=("YAML tag",))
    assert not list(tmp_path.rglob("PWNED"))


def test_implicit_timestamp_gets_quote_hint(tmp_path, capsys):
    text = mutate(RIGID, "description: Two-link planar arm (seed 003), kinematic tree; payload mass m2 "
                  "estimated at run time.", "description: 2024-01-01")
    run_bad(tmp_path, capsys, text, line=line_of(text, "description:"), field="description",
            contains=("Quote the value",))


@pytest.mark.parametrize("value", ["!!int abc", "!!float abc", "!!bool maybe"])
def test_core_tag_with_bad_value(tmp_path, capsys, value):
    text = mutate(RIGID, "mass: m1", f"mass: {value}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("'abc'" if "abc" in value
                                                                                    else "'maybe'",))


def test_duplicate_key_in_link(tmp_path, capsys):
    text = mutate(RIGID, "    mass: m1\n", "    mass: m1\n    mass: 3.0\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "mass: 3.0"), field="links[0].mass",
            contains=("duplicate key 'mass'",))


def test_duplicate_top_level_key(tmp_path, capsys):
    text = RIGID + "name: other\n"
    run_bad(tmp_path, capsys, text, line=line_of(text, "name: other"), field="name",
            contains=("duplicate key 'name'",))


def test_duplicate_parameter(tmp_path, capsys):
    text = mutate(RIGID, "  d2: 0.1\n", "  d2: 0.1\n  d1: 0.2\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "d1: 0.2"), field="parameters.d1",
            contains=("duplicate key 'd1'",))


def test_recursive_alias_does_not_hang(tmp_path, capsys):
    text = mutate(RIGID, "gravity: [0, -9.81, 0]", "gravity: &g [0, *g, 0]")
    start = time.monotonic()
    run_bad(tmp_path, capsys, text, line=line_of(text, "gravity:"), field="gravity[1]")
    assert time.monotonic() - start < 10


def test_alias_bomb_does_not_hang(tmp_path, capsys):
    levels = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]
    text = "bomb:\n" + "".join(f"  {level}\n" for level in levels) + RIGID
    start = time.monotonic()
    run_bad(tmp_path, capsys, text, line=1, field="bomb", contains=("unknown key 'bomb'",))
    assert time.monotonic() - start < 10


# --- structure and types ------------------------------------------------------------------------

def test_unknown_top_level_key(tmp_path, capsys):
    text = mutate(RIGID, "family: rigid", "familly: rigid")
    run_bad(tmp_path, capsys, text, line=line_of(text, "familly"), field="familly",
            contains=("unknown key 'familly'", "Did you mean 'family'?"))


def test_unknown_nested_key(tmp_path, capsys):
    text = mutate(RIGID, "type: revolute, axis: [0, 0, 1], damping: d1", "type: revolute, axsi: [0, 0, 1], damping: d1")
    run_bad(tmp_path, capsys, text, line=line_of(text, "axsi"), field="links[0].joint.axsi",
            contains=("unknown key 'axsi'", "Did you mean 'axis'?"))


def test_unknown_key_without_close_match_lists_allowed(tmp_path, capsys):
    text = mutate(RIGID, "    mass: m1\n", "    mass: m1\n    zzzzz: 1\n")
    run_bad(tmp_path, capsys, text, line=line_of(text, "zzzzz"), field="links[0].zzzzz",
            contains=("Allowed keys:", "inertia"))


def test_mass_is_a_list(tmp_path, capsys):
    text = mutate(RIGID, "mass: m1", "mass: [1, 2]")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("found a list",))


def test_gravity_is_a_string(tmp_path, capsys):
    text = mutate(RIGID, "gravity: [0, -9.81, 0]", "gravity: down")
    run_bad(tmp_path, capsys, text, line=line_of(text, "gravity:"), field="gravity",
            contains=("expected a list", "'down'"))


def test_gravity_wrong_length(tmp_path, capsys):
    text = mutate(RIGID, "gravity: [0, -9.81, 0]", "gravity: [0, -9.81]")
    run_bad(tmp_path, capsys, text, line=line_of(text, "gravity:"), field="gravity", contains=("3 entries",))


def test_top_level_not_a_mapping(tmp_path, capsys):
    run_bad(tmp_path, capsys, "- just\n- a list\n", line=1, contains=("expected a mapping",))


def test_missing_family(tmp_path, capsys):
    text = mutate(RIGID, "family: rigid\n", "")
    run_bad(tmp_path, capsys, text, line=line_of(text, "name: planar2_rigid"), field="family",
            contains=("missing required field 'family'",))


def test_missing_link_mass(tmp_path, capsys):
    text = mutate(RIGID, "    mass: m2\n", "")
    run_bad(tmp_path, capsys, text, line=line_of(text, "- name: link2"), field="links[1].mass",
            contains=("missing required field 'mass'",))


def test_links_and_explicit_both_missing(tmp_path, capsys):
    start = RIGID.index("gravity:")
    text = RIGID[:start] + RIGID[RIGID.index("ranges:"):]
    run_bad(tmp_path, capsys, text, line=line_of(text, "name: planar2_rigid"), contains=("'links'", "'explicit'"))


@pytest.mark.parametrize("name", ["../x", "int", "1abc", "a-b", '""', "while", "def", "a b"])
def test_bad_model_name(tmp_path, capsys, name):
    text = mutate(RIGID, "name: planar2_rigid", f"name: {name}")
    run_bad(tmp_path, capsys, text, line=line_of(text, f"name: {name}"), field="name",
            contains=("not a valid C identifier",))


def test_model_name_not_a_string(tmp_path, capsys):
    text = mutate(RIGID, "name: planar2_rigid", "name: 12")
    run_bad(tmp_path, capsys, text, line=line_of(text, "name: 12"), field="name", contains=("expected a string",))


def test_unknown_family(tmp_path, capsys):
    text = mutate(RIGID, "family: rigid", "family: rigd")
    run_bad(tmp_path, capsys, text, line=line_of(text, "family:"), field="family", contains=("supported: rigid",))


# --- physics ------------------------------------------------------------------------------------

@pytest.mark.parametrize("mass", ["-1.0", "0", "0.0", '"m1 - 2"'])
def test_non_positive_mass(tmp_path, capsys, mass):
    text = mutate(RIGID, "mass: m1", f"mass: {mass}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("mass must be positive",))


def test_negative_runtime_mass_default(tmp_path, capsys):
    text = mutate(RIGID, "m2: 1.5", "m2: -1.5")
    run_bad(tmp_path, capsys, text, line=line_of(text, "mass: m2"), field="links[1].mass",
            contains=("mass must be positive",))


def test_inertia_not_positive_definite(tmp_path, capsys):
    text = mutate(RIGID, "inertia: {ixx: 1.0e-4, iyy: I1, izz: I1}", "inertia: {ixx: -1.0e-4, iyy: I1, izz: I1}")
    run_bad(tmp_path, capsys, text, line=line_of(text, "ixx: -1.0e-4"), field="links[0].inertia",
            contains=("not positive semidefinite", "negative principal moment -0.0001"))


def test_inertia_triangle_inequality(tmp_path, capsys):
    text = mutate(RIGID, "inertia: {ixx: 1.0e-4, iyy: I1, izz: I1}", "inertia: {ixx: 1, iyy: 1, izz: 3}")
    run_bad(tmp_path, capsys, text, line=line_of(text, "izz: 3"), field="links[0].inertia",
            contains=("triangle inequality",))


def test_zero_joint_axis(tmp_path, capsys):
    text = mutate(RIGID, "axis: [0, 0, 1], damping: d1", "axis: [0, 0, 0], damping: d1")
    run_bad(tmp_path, capsys, text, line=line_of(text, "axis: [0, 0, 0]"), field="links[0].joint.axis",
            contains=("axis must not be zero",))


def test_parent_not_declared_above(tmp_path, capsys):
    text = mutate(RIGID, "parent: base", "parent: link2")
    run_bad(tmp_path, capsys, text, line=line_of(text, "parent: link2"), field="links[0].parent",
            contains=("'link2' is not a link declared above",))


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf", ".NaN"])
def test_non_finite_number(tmp_path, capsys, value):
    text = mutate(RIGID, "mass: m1", f"mass: {value}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("expected a finite number",))


def test_non_finite_gravity(tmp_path, capsys):
    text = mutate(RIGID, "gravity: [0, -9.81, 0]", "gravity: [0, .inf, 0]")
    run_bad(tmp_path, capsys, text, line=line_of(text, "gravity:"), field="gravity[1]",
            contains=("expected a finite number",))


@pytest.mark.parametrize("expression", ["1/0", "1e999", "1e308*10", "9" * 400, "exp(10**300)"])
def test_non_finite_expression(tmp_path, capsys, expression):
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    err = run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass")
    assert any(reason in err for reason in (" is not finite", "expected a finite real number",
                                             "outside the supported magnitudes",
                                             "beyond the largest supported magnitude")), err


@pytest.mark.parametrize("expression", ["sin(exp(1.0e15))", "cosh(cosh(cosh(20.0)))", "exp(exp(exp(exp(10.0))))",
                                        "sin(exp(1000000000000000))", "0*cosh(cosh(30.0)) + m1", "1.0e15*10 - 1.0e16 + m1"])
def test_huge_intermediate_is_refused_at_once(tmp_path, capsys, expression):
    """Short formulas whose intermediates sympy would evaluate in arbitrary precision (hours) or overflow:
    every numeric intermediate is held to 1e15 in double precision as it is built (issue 43, item 4)."""
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    started = time.monotonic()
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass",
            contains=("1e+15", "intermediates too"))
    assert time.monotonic() - started < 30  # before the fix: no end (sin(exp(1e15))) or an OverflowError


@pytest.mark.parametrize("expression, reason", [
    ("sqrt(2)**(10**12)", "an exact power of a number with about 1.51e+11 digits"),
    ("(2**(1/2))**(10**12)", "an exact power of a number with about 1.51e+11 digits"),
    ("sqrt(2)**(-10**12)", "an exact power of a number with about 1.51e+11 digits"),
    ("cos(sqrt(2)**(2**40))", "an exact power of a number with about 1.65e+11 digits"),
    ("(1+sqrt(2))**1000", "is infinite in double precision"),
    ("exp(log(2)*10**12)", "exp of 6.931e+11: a number of about 3.01e+11 digits"),
    ("exp(-10**14*log(2))", "exp of -6.931e+13: a number of about 3.01e+13 digits"),
    ("sqrt(exp(10**14*log(2)))", "exp of 6.931e+13"),
    ("(-1)**(1/3)", "a negative number (-1) to the non-integer power 0.333333 is not real"),
    ("(-8)**(1/3)", "a negative number (-8) to the non-integer power 0.333333 is not real"),
])
def test_powers_of_numbers_are_bounded_before_sympy_evaluates_them(tmp_path, capsys, expression, reason):
    """The outside re-run of issue 43: sympy computes sqrt(2)**(10**12) as the exact integer 2**(5e11) (no
    end), (1+sqrt(2))**1000 overflowed a Python float (a traceback), (-1)**(1/3) became complex (a
    traceback). A power of two numbers is judged in double precision first: its digits, and whether it is real."""
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=(reason,))


def test_tiny_intermediates_stay_exact():
    """sin(pi) is 0 for sympy and 1.2e-16 in double: a small intermediate is not refused."""
    m = sympy.Symbol("m", real=True)
    assert parse("m + sin(pi)", {"m": m}) == m and parse("m*exp(-40.0)", {"m": m}) != 0


@pytest.mark.parametrize("expression", ["sqrt(-1)", "log(-1)", "asin(2)"])
def test_complex_expression(tmp_path, capsys, expression):
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("real",))


def test_complex_explicit_entry(tmp_path, capsys):
    text = mutate(CLOSED, '"I2 + m2*lc2**2"]', '"I2 + m2*lc2**2 + sqrt(-1)*cos(q1)"]')
    run_bad(tmp_path, capsys, text, line=line_of(text, "sqrt(-1)"), field="explicit.mass_matrix[1][1]",
            contains=("not real",))


def test_bad_range(tmp_path, capsys):
    text = mutate(RIGID, "q: [-3.14159, 3.14159]", "q: [1, 0]")
    run_bad(tmp_path, capsys, text, line=line_of(text, "q: [1, 0]"), field="ranges.q", contains=("empty",))


def test_kp_without_kv(tmp_path, capsys):
    text = mutate(RIGID, "computed_torque: {omega_n: 20, zeta: 1}", "computed_torque: {kp: 100}")
    run_bad(tmp_path, capsys, text, line=line_of(text, "computed_torque: {"), field="control.computed_torque",
            contains=("'kp' and 'kv'",))


def test_negative_gain(tmp_path, capsys):
    text = mutate(RIGID, "computed_torque: {omega_n: 20, zeta: 1}", "computed_torque: {kp: 100, kv: [20, -1]}")
    run_bad(tmp_path, capsys, text, line=line_of(text, "computed_torque: {"), field="control.computed_torque.kv",
            contains=("must be positive",))


def test_missing_control(tmp_path, capsys):
    text = RIGID[:RIGID.index("control:")]
    run_bad(tmp_path, capsys, text, line=line_of(text, "name: planar2_rigid"), contains=("'control'",))


def test_asymmetric_explicit_mass_matrix(tmp_path, capsys):
    text = mutate(CLOSED, '["I2 + m2*(lc2**2 + l1*lc2*cos(q2))", "I2 + m2*lc2**2"]',
                  '["I2 + m2*(lc2**2 + 2*l1*lc2*cos(q2))", "I2 + m2*lc2**2"]')
    run_bad(tmp_path, capsys, text, line=line_of(text, "2*l1*lc2*cos(q2))\", \"I2 + m2*lc2**2\""),
            field="explicit.mass_matrix[1][0]", contains=("not symmetric",))


def test_dq_in_explicit_mass_matrix(tmp_path, capsys):
    text = mutate(CLOSED, '"I2 + m2*lc2**2"]', '"I2 + m2*lc2**2 + dq1"]')
    run_bad(tmp_path, capsys, text, line=line_of(text, "+ dq1"), field="explicit.mass_matrix[1][1]",
            contains=("unknown symbol 'dq1'", "q1", "q2"))


# --- expressions --------------------------------------------------------------------------------

def test_unknown_symbol(tmp_path, capsys):
    text = mutate(RIGID, "mass: m1", "mass: m3")
    err = run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("unknown symbol 'm3'",))
    known = err.split("known here:")[1]
    for name in ("I1", "d1", "l1", "m1", "m2", "pi"):
        assert name in known


ATTACKS = {
    "__import__('os').system('touch PWNED')": "call of '__import__('os').system' is not allowed",
    "m1.__class__": "attribute access is not allowed",
    "lambda: 1": "lambdas are not allowed",
    "m1[0]": "indexing is not allowed",
    "().__class__.__bases__[0].__subclasses__()": "not allowed",
    "eval('1')": "call of 'eval' is not allowed",
    "exec('x=1')": "call of 'exec' is not allowed",
    "Function('eval')(1)": "not allowed",
    "sympify('1')": "call of 'sympify' is not allowed",
    "'abc'": "only numbers are",
    "2^3": "use ** for powers",
    "[m1 for m1 in ()]": "not allowed",
    "m1 if 1 else 2": "not allowed",
    "sin(x=1)": "keyword arguments",
    "sin(1, 2)": "takes 1 argument",
    "m1 < 2": "not allowed",
    "1j": "only numbers",
    "True": "only numbers",
    "": "empty",
}


@pytest.mark.parametrize("expression", list(ATTACKS), ids=range(len(ATTACKS)))
def test_expression_rejected(tmp_path, capsys, monkeypatch, expression):
    cwd = Path.cwd()
    before = (cwd / "PWNED").exists()
    monkeypatch.chdir(tmp_path)
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=(ATTACKS[expression],))
    assert not list(tmp_path.rglob("PWNED"))
    assert (cwd / "PWNED").exists() == before


@pytest.mark.parametrize("where", ["parameter", "explicit", "runtime"])
def test_code_execution_elsewhere(tmp_path, capsys, monkeypatch, where):
    monkeypatch.chdir(tmp_path)
    attack = expr_yaml("__import__('os').system('touch PWNED')")
    if where == "parameter":
        text = mutate(RIGID, "I1: m1*l1**2/12", f"I1: {attack}")
        line, field = line_of(text, "I1: "), "parameters.I1"
    elif where == "explicit":
        text = mutate(CLOSED, '"I2 + m2*lc2**2"]', f"{attack}]")
        line, field = line_of(text, "__import__"), "explicit.mass_matrix[1][1]"
    else:
        text = mutate(RIGID, "m2: 1.5", f"m2: {attack}")
        line, field = line_of(text, "m2: "), "runtime_parameters.m2"
    run_bad(tmp_path, capsys, text, line=line, field=field)
    assert not list(tmp_path.rglob("PWNED"))


def test_expression_too_long(tmp_path, capsys):
    expression = " + ".join(["m1"] * (MAX_LENGTH // 4))
    assert len(expression) > MAX_LENGTH
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=(f"limit is {MAX_LENGTH}",))


@pytest.mark.parametrize("expression", ["(" * (MAX_DEPTH + 5) + "m1" + ")" * (MAX_DEPTH + 5),
                                        "-" * (MAX_DEPTH + 5) + "m1",
                                        "sin(" * (MAX_DEPTH + 5) + "m1" + ")" * (MAX_DEPTH + 5),
                                        "**".join(["m1"] * (MAX_DEPTH + 5)),
                                        "-" * 3000 + "m1"])
def test_expression_too_deep(tmp_path, capsys, expression):
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    err = run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass")
    assert f"deeper than {MAX_DEPTH}" in err or "too complex" in err


def test_huge_exact_power_fails_fast(tmp_path, capsys):
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml('10**10**10')}")
    start = time.monotonic()
    run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("exact power",))
    assert time.monotonic() - start < 10


def test_message_quotes_a_long_expression_shortened(tmp_path, capsys):
    expression = "1/0 + " + " + ".join(["m1"] * 200)
    text = mutate(RIGID, "mass: m1", f"mass: {expr_yaml(expression)}")
    err = run_bad(tmp_path, capsys, text, line=MASS_LINE, field="links[0].mass", contains=("...",))
    assert len(err) < 300


# --- other commands -----------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["info", "check"])
def test_other_commands_on_bad_file(tmp_path, capsys, command):
    text = mutate(RIGID, "family: rigid", "familly: rigid")
    run_bad(tmp_path, capsys, text, command=command, line=line_of(text, "familly"), field="familly",
            contains=("Did you mean 'family'?",))


@pytest.mark.parametrize("command", ["info", "check"])
def test_other_commands_on_bad_expression(tmp_path, capsys, command):
    text = mutate(RIGID, "mass: m1", "mass: \"m1.__class__\"")
    run_bad(tmp_path, capsys, text, command=command, line=MASS_LINE, field="links[0].mass",
            contains=("attribute access",))


def test_missing_file(tmp_path, capsys):
    path = tmp_path / "nope.yaml"
    rc = main(["build", str(path), "-o", str(tmp_path / "out")])
    _, err = capsys.readouterr()
    assert rc == 2 and err.startswith(f"vsagen: error: {path}") and "Traceback" not in err
    assert not (tmp_path / "out").exists()


# --- the expression language on accepted input --------------------------------------------------

X, Y = sympy.Symbol("x", real=True), sympy.Symbol("y", real=True)
SYMBOLS = {"x": X, "y": Y}
ACCEPTED = {
    "1": sympy.Integer(1),
    "2.5": sympy.Float(2.5),
    "1e-3*x": sympy.Float(1e-3) * X,
    "pi": sympy.pi,
    "pi/2 - x": sympy.pi / 2 - X,
    "-x": -X,
    "+x": X,
    "--x": X,
    "-x**2": -(X ** 2),
    "(-x)**2": X ** 2,
    "x**2**3": X ** 8,
    "2**-1": sympy.Rational(1, 2),
    "2**1000 / 2**999": sympy.Integer(2),
    "x**0.5": X ** sympy.Float(0.5),
    "sqrt(x)": sympy.sqrt(X),
    "sin(cos(x)**2)": sympy.sin(sympy.cos(X) ** 2),
    "atan2(y, x) + tan(x)": sympy.atan2(Y, X) + sympy.tan(X),
    "-(x + y)**2/3": -(X + Y) ** 2 / 3,
    "exp(-x) * log(y + 2)": sympy.exp(-X) * sympy.log(Y + 2),
    "tanh(sinh(cosh(x)))": sympy.tanh(sympy.sinh(sympy.cosh(X))),
    "asin(x/2) + acos(y/2) + atan(x*y)": sympy.asin(X / 2) + sympy.acos(Y / 2) + sympy.atan(X * Y),
    "abs(x - 1)": sympy.Abs(X - 1),
    "x*y - y*x": sympy.Integer(0),
    " + ".join(["x"] * 300): 300 * X,  # a long flat sum is long, not deep
    "*".join(["x"] * 100): X ** 100,
}


@pytest.mark.parametrize("text", list(ACCEPTED), ids=range(len(ACCEPTED)))
def test_parse_accepted(text):
    assert parse(text, SYMBOLS) == ACCEPTED[text]


@pytest.mark.parametrize("text", list(ACCEPTED), ids=range(len(ACCEPTED)))
def test_to_casadi_matches_sympy(text):
    expr = parse(text, SYMBOLS)
    point = {X: 0.7, Y: -0.3}
    sx, sy = ca.SX.sym("x"), ca.SX.sym("y")
    function = ca.Function("f", [sx, sy], [ca.SX(to_casadi(expr, {X: sx, Y: sy}))])
    got = float(function(point[X], point[Y]))
    want = float(expr.xreplace({s: sympy.Float(v, 30) for s, v in point.items()}).evalf(30))
    assert abs(got - want) <= 1e-14 * max(1.0, abs(want)), (got, want)


def test_to_casadi_of_parameter_value():
    """Symbols may also be replaced by numbers: the result is then a plain number or constant SX."""
    expr = parse("x*sin(pi/6) + 1", SYMBOLS)
    value = float(ca.SX(to_casadi(expr, {X: 2.0})))
    assert abs(value - 2.0) <= 1e-14


@pytest.mark.parametrize("jobs", ["2", "1"], ids=["forked", "one process"])
def test_an_output_no_input_reaches_is_refused_before_the_structured_forms_fail(tmp_path, capsys, monkeypatch,
                                                                               jobs):
    """A constant output (the tip of link 1 at its own joint): the linearize stage refuses it, running
    apart while the elastic family derives its structured forms, which fail on it inside CasADi; the
    stage's message comes first, as it did when the stage ran before them (`common.LinearizedApart`)."""
    monkeypatch.setenv("VSAGEN_JOBS", jobs)
    tip = (ROOT / "models" / "planar2_elastic_tip.yaml").read_text(encoding="utf-8")
    constant = mutate(tip, "{name: tip, frame: link2, point: [l2, 0, 0], axes: [x, y]}",
                      "{name: tip, frame: link1, point: [0, 0, 0], axes: [x, y]}")
    run_bad(tmp_path, capsys, constant, contains=("output tip[0, 1] has no relative degree",))


@pytest.mark.parametrize("old, new, field, message", [
    ("q: [-3.14159, 3.14159]", "q: [-1.0e15, 1.0e15]", "ranges.q", "reaches beyond 1e+06"),
    ("gravity: [0, -9.81, 0]", "gravity: [0, -1.0e15, 0]", "gravity", "beyond 1000 (100 g)"),
])
def test_ranges_and_gravity_the_checks_cannot_judge_are_refused(tmp_path, capsys, old, new, field, message):
    """Issue 43 item 11: `build` accepted a range or gravity of 1e15 that `check` then failed."""
    text = mutate(RIGID, old, new)
    run_bad(tmp_path, capsys, text, line=line_of(text, new), field=field, contains=(message,))


def test_a_formula_singular_at_home_is_refused(tmp_path, capsys):
    """Issue 43 item 12: log(abs(q1)) passed build and check (no random sample hits q1 = 0) and the C
    returned status 2 at the home position. The door now also evaluates every function at the ranges'
    zero, centre and ends."""
    text = mutate(CLOSED, "+ d1*dq1", "+ d1*dq1 + 0.01*log(abs(q1))")
    run_bad(tmp_path, capsys, text, contains=("is not finite at the ranges' zero point", "x = [0.0, 0.0, 0.0, 0.0]"))


@pytest.mark.parametrize("expression, reason", [
    ("(2.5-m2)**(10**6)", "evaluates to inf at m2 = 0.75"),
    ("(m2-0.5)**(10**6)", "evaluates to inf at m2 = 2.25"),
    ("(m2-0.5)**1000", "at m2 = 2.25 (the checks sample each runtime parameter at its nominal value times [0.5, 1.5]) "
                       "is 1.09156e+243"),
    ("(m2-0.5)**30", "at m2 = 0.75 (the checks sample"),
])
def test_runtime_formula_held_to_the_door_over_the_checked_range(tmp_path, capsys, expression, reason):
    """The third outside re-run of issue 43: a formula of a runtime parameter (m2 = 1.5) that is 1 at the
    nominal value and overflows, underflows or exceeds 1e15 elsewhere in nominal x [0.5, 1.5] ended in a
    LinAlgError traceback, an empty max() or a 'vsagen bug' of the checks. It is refused at the field."""
    text = mutate(RIGID, "mass: m2", f"mass: {expr_yaml(expression)}")
    run_bad(tmp_path, capsys, text, line=line_of(text, 'mass: "('), field="links[1].mass", contains=(reason,))


ELASTIC_MODEL = (ROOT / "models" / "planar2_elastic.yaml").read_text(encoding="utf-8")


@pytest.mark.parametrize("base, old, new, needle, field, reason", [
    (RIGID, "mass: m2", "mass: 'm2 - 1.0'", "mass: 'm2", "links[1].mass", "mass must be positive, found -0.25 at m2 = 0.75"),
    (RIGID, "inertia: {ixx: 1.0e-4, iyy: I2, izz: I2}", "inertia: {ixx: 1.0e-4, iyy: '2*I2*(m2 - 1.0)', izz: '2*I2*(m2 - 1.0)'}",
     "iyy: '2*I2", "links[1].inertia", "the inertia tensor must stay positive semidefinite with a + b >= c"),
    (RIGID, "damping: d2}", "damping: 'd2*(m2 - 1.0)'}", "damping: 'd2", "links[1].joint.damping",
     "joint damping must not be negative, found -0.025 at m2 = 0.75"),
    (ELASTIC_MODEL, "stiffness: [800.0, 500.0]      # N m/rad", "stiffness: [800.0, '500*(m2 - 1.0)']",
     "stiffness: [800", "elastic.stiffness", "stiffness must be positive for every joint, found [800, -125] at m2 = 0.75"),
])
def test_runtime_formula_held_to_the_physical_rule_over_the_checked_range(tmp_path, capsys, base, old, new, needle,
                                                                          field, reason):
    """The fourth outside re-run of issue 43 (M2): a field's physical rule (a positive mass and stiffness, a
    positive semidefinite inertia, a non-negative damping) held at the nominal runtime parameters only, so
    `mass: m2 - 1.0` (0.5 at m2 = 1.5, -0.25 at 0.75) built. The rule now holds over the checked range."""
    text = mutate(base, old, new)
    run_bad(tmp_path, capsys, text, line=line_of(text, needle), field=field, contains=(reason,))


def test_runtime_formula_in_range_is_accepted(tmp_path):
    """A formula of a runtime parameter that stays sane over the range is a plain model: (m2 - 0.5)**2."""
    from generator.spec.schema import load_spec
    path = tmp_path / "model.yaml"
    path.write_text(mutate(RIGID, "mass: m2", "mass: '(m2-0.5)**2'"), encoding="utf-8")
    assert [value for _, value in load_spec(path).runtime_parameters] == [1.5]


def test_a_rounding_residue_is_the_zero_it_means(tmp_path):
    """Issue 43's fourth re-run (low): '0.1 + 0.2 - 0.3' is 5.6e-17 in double precision and was refused as a
    magnitude outside [1e-15, 1e15]; a residue within 16 ulps of the sum's largest term is 0, a tiny value that
    is not a cancellation (1e-10 - 1.0000001e-10 = -1e-17) is still refused."""
    from generator.spec.schema import load_spec
    path = tmp_path / "model.yaml"
    path.write_text(mutate(RIGID, "  d2: 0.1", '  d2: "0.1 + 0.2 - 0.3"'), encoding="utf-8")
    assert [float(link.joint.damping) for link in load_spec(path).robot.links][1] == 0.0
    path.write_text(mutate(RIGID, "  d2: 0.1", '  d2: "0.1 + m1 - m1 + 0.2 - 0.3 + 0.05"'), encoding="utf-8")
    assert abs(float(load_spec(path).robot.links[1].joint.damping) - 0.05) < 1e-15
    for exact, value in (("1e15 + 1 - 1e15", 1.0), ("0.1 + 0.2 - 0.3 + 1e-15", 0.1 + 0.2 - 0.3 + 1e-15)):
        path.write_text(mutate(RIGID, "  d2: 0.1", f'  d2: "{exact}"'), encoding="utf-8")  # exact in double: kept
        assert abs(float(load_spec(path).robot.links[1].joint.damping) - value) <= 1e-9 * value, exact


def test_tiny_difference_that_is_no_rounding_is_refused(tmp_path, capsys):
    text = mutate(RIGID, "  d2: 0.1", '  d2: "1e-10 - 1.0000001e-10"')
    run_bad(tmp_path, capsys, text, line=line_of(text, "d2: \"1e-10"), contains=("is -1e-17, outside the supported",))


def test_a_name_that_yaml_reads_as_a_boolean(tmp_path, capsys):
    """A parameter named on (yes, no, off) is the boolean true to YAML 1.1: the message says so and how to quote it."""
    text = mutate(RIGID, "  d2: 0.1", "  d2: 0.1\n  on: 0.3")
    run_bad(tmp_path, capsys, text, line=line_of(text, "  on: 0.3"),
            contains=("'on' reads as the boolean true in YAML", "Quote it ('on')"))


def test_an_unknown_key_is_shown_cut(tmp_path, capsys):
    """A 1,000-character unknown key is named by its first 40 characters, in the message and the field path."""
    text = mutate(RIGID, "gravity:", "x" * 1000 + ": 1\ngravity:")
    message = run_bad(tmp_path, capsys, text, contains=("unknown key '" + "x" * 40 + "…'",))
    assert "x" * 41 not in message
