"""`vsagen import-urdf`: a URDF (read and merged by `urdf`) -> the text of a model YAML.

The document is built as data and written by the YAML emitter, one top-level section at a time
under comment lines of constant text: URDF text (robot, link and joint names, the file name) is
only ever a YAML string, in the `imported` section, and the output is read back to prove it.
Link and joint names become unique C identifiers; the q, dq, tau ranges come from `<limit>`;
what a URDF does not say (actuator data, gains) is written as marked placeholders.
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import yaml

from ..errors import Location, UserError, printable
from ..version import __version__
from .freetext import sanitized
from .experiment import STIFFNESS_KEY
from .schema import RANGE_DEFAULTS
from .schema import RANGE_KEYS as FAMILY_RANGES
from .scope import MAX_IDENTIFIER, is_identifier_name
from .urdf import MOVING, Body, UrdfJoint, UrdfRobot, clean, read_urdf
from .urdf_families import (Sizing, control_section, deflection, family_sections, significant,
                            stiffness_ranges)
from .urdf_inertia import mass_matrix

RANGE_KEYS = ("q", "dq", "ddq", "tau")
DEFAULT_RATE = 1000.0  # Hz, --rate
MAX_RATE = 1e6  # Hz, as control.rate


def identifier(raw: str, taken: set[str]) -> str:
    """`raw` as a C identifier not in `taken` (which it joins): other characters become '_', a keyword
    gets a trailing '_', a name already taken a suffix _2, _3, ...; at most MAX_IDENTIFIER characters."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", raw) or "_"
    name = ("_" + name if name[0].isdigit() else name)[:MAX_IDENTIFIER - 1]
    name = name if is_identifier_name(name) else name + "_"
    stem, k = name, 2
    while name in taken:
        suffix = f"_{k}"
        name, k = stem[:MAX_IDENTIFIER - len(suffix)] + suffix, k + 1
    taken.add(name)
    return name


def _range(joint: UrdfJoint) -> dict[str, tuple[tuple[float, float], str]]:
    """Per quantity: (lower, upper) and where it came from."""
    limit = joint.limit
    out = {}
    if joint.type == "continuous":
        out["q"] = ((-math.pi, math.pi), "continuous")
    elif limit.get("lower", 0.0) < limit.get("upper", 0.0):
        out["q"] = ((limit["lower"], limit["upper"]), "URDF limit")
    else:
        out["q"] = (RANGE_DEFAULTS["q"], "no URDF limit: default")
    for key, attribute in (("dq", "velocity"), ("tau", "effort")):
        value = limit.get(attribute, 0.0)
        out[key] = ((-value, value), "URDF limit") if value > 0 else (RANGE_DEFAULTS[key], "no URDF limit: default")
    out["ddq"] = (RANGE_DEFAULTS["ddq"], "default: URDF has no acceleration limit")
    return out


FAMILIES = ("rigid", "elastic", "vsa", "antagonistic", "mixed")
HEADER = ("Imported by vsagen import-urdf {version}: where from, the fixed joints merged, the joints locked",
          "and the names changed into C identifiers are under 'imported'.")


def _floats(values) -> list[float]:
    return [clean(v) + 0.0 for v in values]  # + 0.0: -0.0 is written 0.0


def _link(body: Body, link: str, joint: str, parent: str) -> dict:
    i = body.inertial.inertia
    return {"name": link, "parent": parent,
            "joint": {"name": joint, "type": MOVING[body.joint.type], "axis": _floats(body.joint.axis),
                      "origin": {"xyz": _floats(body.xyz), "rpy": _floats(body.rpy)},
                      "damping": clean(body.joint.damping) + 0.0},
            "mass": clean(body.inertial.mass) + 0.0, "com": _floats(body.inertial.com),
            "inertia": dict(zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"),
                                _floats((i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))))}


def _dump(comments: tuple[str, ...], section: dict) -> str:
    """One top-level section by the YAML emitter, below comment lines of constant text."""
    text = yaml.safe_dump(section, sort_keys=False, default_flow_style=None, allow_unicode=False, width=100)
    return "".join(f"# {line}\n" for line in comments) + text


def _mixed_sections(kinds: list[str], sizing: Sizing) -> list:
    """A mixed arm's placeholders: its transmissions, the elastic and vsa joints' actuator data, gains."""
    sections = [(("Per joint its transmission (DESIGN 8.7), from --elastic and --vsa; the others are rigid.",),
                 {"mixed": {"transmissions": kinds}})]
    stiffness, inertia = sizing.stiffness, sizing.motor_inertia
    of = {kind: [i for i, k in enumerate(kinds) if k == kind] for kind in ("elastic", "vsa")}
    if of["elastic"]:
        sections.append((("PLACEHOLDER actuator data of the elastic joints, in joint order (imported.placeholders",
                          "gives the rules): stiffness (N m/rad), motor inertia reflected through the gear (kg m^2),",
                          "motor damping."),
                         {"elastic": {"stiffness": [stiffness[i] for i in of["elastic"]],
                                      "motor_inertia": [inertia[i] for i in of["elastic"]], "motor_damping": 0.0}}))
    if of["vsa"]:
        sections.append((("PLACEHOLDER actuator data of the vsa joints (k = tau_k): motor inertia, motor damping.",),
                         {"vsa": {"stiffness_model": "direct", "motor_inertia": [inertia[i] for i in of["vsa"]],
                                  "motor_damping": 0.0}}))
    comments, control = control_section("mixed", sizing.rate, bool(of["vsa"]))
    return sections + [(("PLACEHOLDER closed-loop poles: e^(4) + P3 e^(3) + ... + P0 e = 0 for every q (the rigid",
                         "joints' torques are delayed twice), e'' + P1 e' + P0 e = 0 for the vsa joints' k;",
                         comments[-1]), control)]


def _kinds(bodies, names, elastic: tuple[str, ...], vsa: tuple[str, ...]) -> list[str]:
    """Per joint its transmission from the --elastic and --vsa joint names (URDF or model names)."""
    known = {b.joint.name: i for i, b in enumerate(bodies)} | {joint: i for i, (_, joint) in enumerate(names)}
    kinds = ["rigid"] * len(bodies)
    for kind, joints in (("elastic", elastic), ("vsa", vsa)):
        for joint in joints:
            if joint not in known:
                raise UserError(f"--{kind} {printable(joint)}: no moving joint of that name (joints: "
                                f"{', '.join(joint for _, joint in names)})")
            if kinds[known[joint]] != "rigid":
                raise UserError(f"--{kind} {printable(joint)}: the joint is already {kinds[known[joint]]}")
            kinds[known[joint]] = kind
    if all(kind == "rigid" for kind in kinds):
        raise UserError("--family mixed needs --elastic or --vsa joints (the others are rigid)")
    return kinds


def _sections(family: str, bodies, names, ranges, options: dict) -> tuple[list, dict, Sizing, list[str]]:
    """The family's placeholder sections, the ranges they imply (key -> (value, source)), the sizing
    and each joint's transmission."""
    efforts = [r["tau"][0][1] for r in ranges]
    sizing = Sizing.of(mass_matrix(bodies, _middle(ranges)), efforts, options["rate"], options["mode_hz"],
                       Location(options["path"]))
    if family != "mixed":
        sections, implied = family_sections(family, sizing, options.get("stiffness_model"),
                                            options.get("transmission"))
        return sections, implied, sizing, [family] * len(bodies)
    kinds = _kinds(bodies, names, options.get("elastic", ()), options.get("vsa", ()))
    k = stiffness_ranges(sizing.stiffness)
    smallest = [lo if kind == "vsa" else top for (lo, _), top, kind in zip(k["k"][0], sizing.stiffness, kinds)]
    implied = {"deflection": deflection(efforts, smallest)}
    return _mixed_sections(kinds, sizing), implied | (k if "vsa" in kinds else {}), sizing, kinds


def _middle(ranges) -> list[float]:
    """The experiment's initial q: the middle of each q range (4 decimals)."""
    return [round((lo + hi) / 2, 4) + 0.0 for (lo, hi), _ in (r["q"] for r in ranges)]


def _experiment(family: str, ranges, implied: dict, kinds: list[str], rate: float) -> dict:
    """The default experiment: from the middle of the q ranges every joint moves rest-to-rest by
    min(0.2, a quarter of its range), at the declared rate; a stiffness output held at its range's middle."""
    start = _middle(ranges)
    to = [round(q + min(0.2, (hi - lo) / 4), 4) for q, ((lo, hi), _) in zip(start, (r["q"] for r in ranges))]
    reference: dict = {"q": {"initial": start, "moves": [{"to": to, "start": 0.1, "duration": 1.5}]}}
    key = STIFFNESS_KEY.get(family)
    if key is not None and key in implied:
        values = implied[key][0]
        pairs = values if isinstance(values[0], list) else [values] * len(ranges)
        if family == "mixed":  # the vsa joints' k only
            pairs = [pair for pair, kind in zip(pairs, kinds) if kind == "vsa"]
        reference[key] = {"initial": [significant((lo + hi) / 2) for lo, hi in pairs]}
    return {"duration": 2.0, "rate": rate, "transient": 0.5, "reference": reference}


def _render(robot: UrdfRobot, source: Path, name: str, family: str, options: dict) -> str:
    """The model YAML: a document built as data and written by the YAML emitter (URDF text is only
    ever a YAML string, never part of a line of YAML we compose), read back to prove it."""
    link_names, joint_names = {"base"}, set()
    bodies = robot.bodies
    names = [(identifier(b.link, link_names), identifier(b.joint.name, joint_names)) for b in bodies]
    renamed = [{"urdf": raw, "name": new} for b, pair in zip(bodies, names)
               for raw, new in zip((b.link, b.joint.name), pair) if raw != new]
    ranges = [_range(b.joint) for b in bodies]
    family_part, implied, sizing, kinds = _sections(family, bodies, names, ranges, options)
    written = {key: ([list(r[key][0]) for r in ranges], [r[key][1] for r in ranges]) for key in RANGE_KEYS}
    written |= {key: (value, [text] * len(bodies)) for key, (value, text) in implied.items()}
    written |= {key: ([list(RANGE_DEFAULTS[key])] * len(bodies), ["default: vsagen's range"] * len(bodies))
                for key in FAMILY_RANGES[family] if key not in written}
    imported = {"from": source.name, "sha256": hashlib.sha256(robot.data).hexdigest(), "vsagen": __version__,
                "robot": robot.name, "merged_fixed_joints": list(robot.merged), "locked_joints": list(robot.locked),
                "renamed": renamed, "range_sources": {key: sources for key, (_, sources) in written.items()},
                "placeholders": sizing.rules() if family != "rigid" else
                {key: text for key, text in sizing.rules().items() if key in ("control.rate", "experiment")}}
    sections = [((), {"name": name, "family": family,
                      "description": sanitized(f"{robot.name} from {source.name}, {len(bodies)} joints (URDF import)"),
                      "gravity": [0.0, 0.0, -9.81]}),
                ((), {"links": [_link(b, link, joint, names[b.parent][0] if b.parent >= 0 else "base")
                                for b, (link, joint) in zip(bodies, names)]}),
                ((), {"ranges": {key: value for key, (value, _) in written.items()}}),
                *family_part,
                (("`vsagen simulate` default (imported.placeholders.experiment).",),
                 {"experiment": _experiment(family, ranges, implied, kinds, sizing.rate)}),
                ((), {"imported": imported})]
    text = "".join(f"# {line}\n" for line in HEADER).format(version=__version__)
    text += "".join(_dump(comments, section) for comments, section in sections)
    document = {key: value for _, section in sections for key, value in section.items()}
    if yaml.safe_load(text) != document:  # the emitter's output must read back as exactly the data
        raise AssertionError("import-urdf: the written YAML does not read back as the document")
    return text


def import_urdf(path: Path, family: str, name: str | None, lock: tuple[str, ...], elastic: tuple[str, ...] = (),
                vsa: tuple[str, ...] = (), stiffness_model: str | None = None, transmission: str | None = None,
                rate: float = DEFAULT_RATE, mode_hz: float | None = None) -> str:
    """The text of a complete model YAML for the URDF at `path`, `lock`ed joints fixed at zero; a
    mixed arm's `elastic` and `vsa` joints by name (the others rigid); a vsa arm's stiffness model
    (direct, second_order), an antagonistic arm's transmission preset; the control `rate` (Hz) the
    placeholder modes are sized for, or their frequency `mode_hz` (see `urdf_families`)."""
    if family not in FAMILIES:
        raise UserError(f"family '{family}' cannot be imported from a URDF; use one of {', '.join(FAMILIES)}",
                        Location(str(path)))
    if (elastic or vsa) and family != "mixed":
        raise UserError("--elastic and --vsa choose the joints of --family mixed")
    if name is not None and (not is_identifier_name(name) or len(name) > MAX_IDENTIFIER):
        raise UserError(f"--name {name}: not a valid C identifier (letters, digits, '_', not starting with a digit)")
    if not (math.isfinite(rate) and 0 < rate <= MAX_RATE):
        raise UserError(f"--rate {rate:g}: the control rate must be in (0, {MAX_RATE:g}] Hz")
    if mode_hz is not None and not (math.isfinite(mode_hz) and 0 < mode_hz <= rate / 2):
        raise UserError(f"--mode-hz {mode_hz:g}: the placeholder mode must be in (0, rate / 2 = {rate / 2:g}] Hz")
    robot = read_urdf(path, lock)
    model = name or identifier(robot.name.lower(), set())
    return _render(robot, path, model, family, {"elastic": elastic, "vsa": vsa, "stiffness_model": stiffness_model,
                                                "transmission": transmission, "rate": rate, "mode_hz": mode_hz,
                                                "path": str(path)})
