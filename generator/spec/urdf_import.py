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
from .schema import RANGE_DEFAULTS
from .scope import MAX_IDENTIFIER, is_identifier_name
from .urdf import MOVING, Body, UrdfJoint, UrdfRobot, clean, read_urdf
from .urdf_families import ELASTIC_STIFFNESS, VSA_STIFFNESS, deflection, family_sections, stiffness_ranges

RANGE_KEYS = ("q", "dq", "ddq", "tau")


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


def _mixed_sections(kinds: list[str]) -> list:
    """A mixed arm's placeholders: its transmissions, the elastic and vsa joints' actuator data, gains."""
    sections = [(("Per joint its transmission (DESIGN 8.7), from --elastic and --vsa; the others are rigid.",),
                 {"mixed": {"transmissions": kinds}})]
    if "elastic" in kinds:
        sections.append((("PLACEHOLDER actuator data of the elastic joints (in joint order; a scalar applies to each):",
                          "stiffness (N m/rad), motor inertia reflected through the gear (kg m^2), motor damping."),
                         {"elastic": {"stiffness": 5000.0, "motor_inertia": 0.3, "motor_damping": 0.0}}))
    if "vsa" in kinds:
        sections.append((("PLACEHOLDER actuator data of the vsa joints (k = tau_k): motor inertia, motor damping.",),
                         {"vsa": {"stiffness_model": "direct", "motor_inertia": 0.3, "motor_damping": 0.0}}))
    control = {"tracking": {"poles": [-20, -20, -20, -20]}}
    if "vsa" in kinds:
        control["stiffness_tracking"] = {"poles": [-30, -30]}
    sections.append((("PLACEHOLDER closed-loop poles: e^(4) + P3 e^(3) + ... + P0 e = 0 for every q (the rigid",
                      "joints' torques are delayed twice), e'' + P1 e' + P0 e = 0 for the vsa joints' k."),
                     {"control": control}))
    return sections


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


def _sections(family: str, bodies, names, ranges, options: dict) -> tuple[list, dict]:
    """The family's placeholder sections and the ranges they imply (key -> (value, source))."""
    efforts = [r["tau"][0][1] for r in ranges]
    if family != "mixed":
        return family_sections(family, len(bodies), efforts, options.get("stiffness_model"),
                               options.get("transmission"))
    kinds = _kinds(bodies, names, options.get("elastic", ()), options.get("vsa", ()))
    per_joint = [deflection([e], VSA_STIFFNESS[0] if kind == "vsa" else ELASTIC_STIFFNESS)[0][0]
                 for e, kind in zip(efforts, kinds)]
    implied = {"deflection": (per_joint, "tau_max / K (the placeholder stiffness: 5000 N m/rad elastic, 50 vsa), "
                                         "at most 0.5 rad")}
    return _mixed_sections(kinds), implied | (stiffness_ranges() if "vsa" in kinds else {})


def _render(robot: UrdfRobot, source: Path, name: str, family: str, options: dict) -> str:
    """The model YAML: a document built as data and written by the YAML emitter (URDF text is only
    ever a YAML string, never part of a line of YAML we compose), read back to prove it."""
    link_names, joint_names = {"base"}, set()
    bodies = robot.bodies
    names = [(identifier(b.link, link_names), identifier(b.joint.name, joint_names)) for b in bodies]
    renamed = [{"urdf": raw, "name": new} for b, pair in zip(bodies, names)
               for raw, new in zip((b.link, b.joint.name), pair) if raw != new]
    ranges = [_range(b.joint) for b in bodies]
    family_part, implied = _sections(family, bodies, names, ranges, options)
    imported = {"from": source.name, "sha256": hashlib.sha256(robot.data).hexdigest(), "vsagen": __version__,
                "robot": robot.name, "merged_fixed_joints": list(robot.merged), "locked_joints": list(robot.locked),
                "renamed": renamed,
                "range_sources": {key: [r[key][1] for r in ranges] for key in RANGE_KEYS}
                | {key: [source_text] * len(bodies) for key, (_, source_text) in implied.items()}}
    sections = [((), {"name": name, "family": family,
                      "description": sanitized(f"{robot.name} from {source.name}, {len(bodies)} joints (URDF import)"),
                      "gravity": [0.0, 0.0, -9.81]}),
                ((), {"links": [_link(b, link, joint, names[b.parent][0] if b.parent >= 0 else "base")
                                for b, (link, joint) in zip(bodies, names)]}),
                ((), {"ranges": {key: [list(r[key][0]) for r in ranges] for key in RANGE_KEYS}
                      | {key: value for key, (value, _) in implied.items()}}),
                *family_part,
                ((), {"imported": imported})]
    text = "".join(f"# {line}\n" for line in HEADER).format(version=__version__)
    text += "".join(_dump(comments, section) for comments, section in sections)
    document = {key: value for _, section in sections for key, value in section.items()}
    if yaml.safe_load(text) != document:  # the emitter's output must read back as exactly the data
        raise AssertionError("import-urdf: the written YAML does not read back as the document")
    return text


def import_urdf(path: Path, family: str, name: str | None, lock: tuple[str, ...], elastic: tuple[str, ...] = (),
                vsa: tuple[str, ...] = (), stiffness_model: str | None = None, transmission: str | None = None) -> str:
    """The text of a complete model YAML for the URDF at `path`, `lock`ed joints fixed at zero; a
    mixed arm's `elastic` and `vsa` joints by name (the others rigid); a vsa arm's stiffness model
    (direct, second_order), an antagonistic arm's transmission preset."""
    if family not in FAMILIES:
        raise UserError(f"family '{family}' cannot be imported from a URDF; use one of {', '.join(FAMILIES)}",
                        Location(str(path)))
    if (elastic or vsa) and family != "mixed":
        raise UserError("--elastic and --vsa choose the joints of --family mixed")
    if name is not None and (not is_identifier_name(name) or len(name) > MAX_IDENTIFIER):
        raise UserError(f"--name {name}: not a valid C identifier (letters, digits, '_', not starting with a digit)")
    robot = read_urdf(path, lock)
    model = name or identifier(robot.name.lower(), set())
    return _render(robot, path, model, family, {"elastic": elastic, "vsa": vsa, "stiffness_model": stiffness_model,
                                                "transmission": transmission})
