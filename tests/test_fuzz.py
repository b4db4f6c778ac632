"""Property-based fuzzing of the loader and the expression parser (hypothesis, seeded).

Structure-aware: every shipped model is mutated (fields dropped, renamed, retyped, re-valued;
expressions spliced; random unicode; huge numbers; NaN; deep nesting). Every input must end
in success or in a `UserError` (exit 2) whose message names the file, never in another
exception, and within the time limit. VSAGEN_FUZZ_EXAMPLES scales the number of examples.
"""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import time

import pytest
import yaml
from conftest import MODELS, ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from vsagen.errors import UserError
from vsagen.laws import build_model
from vsagen.spec.expressions import ExpressionError, parse
from vsagen.spec.schema import load_spec

EXAMPLES = int(os.environ.get("VSAGEN_FUZZ_EXAMPLES", "1000"))
TIME_LIMIT = 10.0  # seconds for one input
SMALL = [p for p in MODELS if not p.stem.startswith("panda")]  # cheap enough to build per example
SOURCES = {p.stem: yaml.safe_load(p.read_text()) for p in MODELS}
SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=40),
    st.sampled_from(["1e308*10", "nan", "-inf", "x" * 5000, "(" * 100 + "1" + ")" * 100, "__import__('os')",
                     "sin(", "m1**m1**m1**m1", "sqrt(-1)", "1/0", "q1", "dq2", "theta1", "phi", "s", "pi",
                     "exp(1000)", "cosh(800*phi)", "l1 + ", "1.0e-320", "\u00e9\u00e8", "\x00"]))
# magnitudes at the edges of a double: the largest, the smallest normal, denormals, and just past the
# supported range (every number of a model is 0 or within 1e-15..1e15)
EXTREMES = (1e308, -1e308, 1.7976931348623157e308, 1e-308, 2.2250738585072014e-308, 5e-324, -1e-310, 1e16, 1e-16)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, prefix + (index,))


def _parent(tree, path):
    for key in path[:-1]:
        tree = tree[key]
    return tree


@st.composite
def mutated_models(draw, names):
    """A shipped model with 1–3 mutations at random places."""
    name = draw(st.sampled_from(names))
    tree = copy.deepcopy(SOURCES[name])
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(tree) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _parent(tree, path), path[-1]
        action = draw(st.sampled_from(["drop", "rename", "replace", "nest", "revalue", "splice"]))
        if action == "drop":
            del parent[key]
        elif action == "rename" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=12))] = parent.pop(key)
        elif action == "nest":
            value = parent[key]
            for _ in range(draw(st.integers(1, 60))):
                value = [value]
            parent[key] = value
        elif action == "revalue" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = draw(st.sampled_from([0, -1, 1e300, -1e300, math.nan, math.inf, 1e-300, 10**40, *EXTREMES]))
        elif action == "splice" and isinstance(parent[key], str):
            other = draw(st.sampled_from(["*", "+", "-", "/", "**", "(", ")", "sin", "q1", "1e309", "lambda"]))
            at = draw(st.integers(0, len(parent[key])))
            parent[key] = parent[key][:at] + other + parent[key][at:]
        else:
            parent[key] = draw(values)
    return name, yaml.safe_dump(tree, allow_unicode=True, sort_keys=False)


def _written(tmp_path_factory, case):
    name, text = case
    path = tmp_path_factory.mktemp("fuzz") / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _outcome(path, build: bool) -> str:
    start = time.monotonic()
    try:
        spec = load_spec(path)
        if build:
            build_model(spec)
        outcome = "ok"
    except UserError as exc:
        assert str(exc).startswith(str(path)), f"message does not name the file: {exc}"
        assert "\n" not in str(exc), f"message is not one paragraph: {exc!r}"
        outcome = "rejected"
    elapsed = time.monotonic() - start
    assert elapsed < TIME_LIMIT, f"{elapsed:.1f} s for one input"
    return outcome


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(mutated_models([p.stem for p in MODELS]))
def test_loader_survives_mutated_models(tmp_path_factory, case):
    _outcome(_written(tmp_path_factory, case), build=False)


@settings(max_examples=max(EXAMPLES // 5, 50), **SETTINGS)
@given(mutated_models([p.stem for p in SMALL]))
def test_build_survives_mutated_small_models(tmp_path_factory, case):
    _outcome(_written(tmp_path_factory, case), build=True)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(st.one_of(st.text(max_size=200), st.from_regex(r"[a-z0-9_+\-*/(). ,]{0,120}", fullmatch=True)))
def test_parser_accepts_or_rejects_any_text(text):
    symbols = {name: __import__("sympy").Symbol(name) for name in ("q1", "dq1", "m1", "s", "phi")}
    start = time.monotonic()
    try:
        parse(text, symbols)
    except ExpressionError as exc:
        assert str(exc)
    assert time.monotonic() - start < TIME_LIMIT


@settings(max_examples=max(EXAMPLES // 10, 30), **SETTINGS)
@given(st.binary(max_size=400))
def test_loader_survives_arbitrary_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("bytes") / "model.yaml"
    path.write_bytes(data)
    _outcome(path, build=False)


def test_memory_of_hostile_inputs_stays_below_one_gib(tmp_path):
    """The hostile inputs most likely to blow up (nesting, huge powers, long expressions, alias
    bombs), loaded in a fresh process: its peak resident memory stays below 1 GiB."""
    cases = {
        "nest.yaml": "name: a\nfamily: rigid\ngravity: " + "[" * 5000 + "]" * 5000 + "\n",
        "power.yaml": (ROOT / "models" / "planar2_rigid.yaml").read_text().replace("I2: 0.02", "I2: 9**9**9**9"),
        "long.yaml": (ROOT / "models" / "planar2_rigid.yaml").read_text().replace("I2: 0.02", "I2: " + "+".join(["l1"] * 3000)),
        "bomb.yaml": "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
            f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, "
            f"*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]\n" for i in range(8)),
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
    script = ("import sys, resource\nfrom pathlib import Path\nfrom vsagen.cli import main\n"
              "for f in sys.argv[1:]:\n    main(['info', f])\n"
              "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n")
    result = subprocess.run([sys.executable, "-c", script, *map(str, (tmp_path / n for n in cases))],
                            capture_output=True, text=True, timeout=120)
    assert "Traceback" not in result.stderr, result.stderr
    peak_kib = int(result.stdout.strip().splitlines()[-1])
    assert peak_kib < 1024 * 1024, f"peak memory {peak_kib / 1024:.0f} MiB"
    assert result.stderr.count("vsagen: error:") == len(cases), result.stderr


def _numeric_leaves(node, prefix=()):
    for path in _paths(node, prefix):
        value = _parent(node, path)[path[-1]] if path else node
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            yield path


@pytest.mark.parametrize("name", ["planar2_vsa", "planar2_antagonistic_cubic", "link1_elastic"])
def test_every_numeric_field_at_extreme_magnitudes(tmp_path, name):
    """Each number of a shipped model set in turn to every extreme: loaded (and built when accepted)
    it ends in success or a message naming the file."""
    tree = SOURCES[name]
    outcomes = []
    for path in _numeric_leaves(tree):
        for value in EXTREMES:
            mutated = copy.deepcopy(tree)
            _parent(mutated, path)[path[-1]] = value
            model = tmp_path / f"{name}.yaml"
            model.write_text(yaml.safe_dump(mutated, sort_keys=False), encoding="utf-8")
            outcomes.append(_outcome(model, build=True))
    assert outcomes and "rejected" in outcomes


URDF_NUMBERS = {"origin": ("xyz", "rpy"), "axis": ("xyz",), "mass": ("value",),
                "inertia": ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), "limit": ("lower", "upper", "effort", "velocity"),
                "dynamics": ("damping",)}


def test_every_urdf_number_at_extreme_magnitudes(tmp_path):
    """Every numeric attribute of a two-joint URDF set to each extreme: import-urdf ends in a model
    that loads (or is refused with a message) or in a message naming the URDF; never a traceback."""
    import xml.etree.ElementTree as ET

    from vsagen.spec.urdf_import import import_urdf
    inertial = '<inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    joint = ('<joint name="j{k}" type="revolute"><parent link="{a}"/><child link="{b}"/><origin xyz="0.3 0 0" '
             'rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/>'
             '<dynamics damping="0.1"/></joint>')
    base = ET.fromstring(f'<robot name="r"><link name="base"/><link name="l1">{inertial}</link>'
                         f'<link name="l2">{inertial}</link>{joint.format(k=1, a="base", b="l1")}'
                         f'{joint.format(k=2, a="l1", b="l2")}</robot>')
    positions = [(i, attribute) for i, element in enumerate(base.iter()) for attribute in
                 URDF_NUMBERS.get(element.tag, ()) if attribute in element.attrib]
    assert len(positions) > 20
    for index, attribute in positions:
        for value in EXTREMES:
            root = copy.deepcopy(base)
            element = list(root.iter())[index]
            count = len(element.get(attribute).split())
            element.set(attribute, " ".join([repr(value)] + element.get(attribute).split()[1:count]))
            urdf = tmp_path / "robot.urdf"
            urdf.write_bytes(ET.tostring(root))
            try:
                text = import_urdf(urdf, "elastic", "fuzzed", ())
            except UserError as exc:
                assert str(exc).startswith(str(urdf)), exc
                continue
            model = tmp_path / "fuzzed.yaml"
            model.write_text(text, encoding="utf-8")
            _outcome(model, build=True)
