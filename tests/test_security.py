"""Hostile model files and URDFs: text from them never becomes code, configuration or a deleted file.

Each payload of the security issue is tried through the command a CI job would run (build,
check, info, simulate, make, cmake, import-urdf): either the input is refused (exit 2, nothing
written) or the output is inert (no marker file, no writable data symbols, no injected key).
Property tests feed arbitrary unicode, past the door rule, straight into the renderer and the
URDF importer and check the emitted C, Makefile, CMakeLists.txt and YAML structurally.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from conftest import ROOT, built
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from vsagen.cli import main
from vsagen.emit import escape, writer
from vsagen.emit.codegen import render
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.spec.urdf_import import import_urdf
from vsagen.verify.check import run_checks

RIGID_PATH = ROOT / "models" / "planar2_rigid.yaml"
RIGID = RIGID_PATH.read_text(encoding="utf-8")
CONSTRUCTOR = ('*/ __attribute__((constructor)) static void pwn(void) { extern int system(const char*); '
               'system("id > MARKER"); } /*')
DESCRIPTIONS = {
    "comment end + constructor": CONSTRUCTOR,
    "writable global": "*/ int vsagen_pwned = 1; /*",
    "line splice": "arm \\",
    "trigraph splice": "arm ??/",
    "make shell": "$(shell id > MARKER)",
    "backticks": "`id > MARKER`",
    "control character": "arm\x1b[31m",
    "line separator": "arm\u2028#include <stdio.h>",
    "html comment end": "--> <script>alert(1)</script>",
}


def _with_description(text: str) -> str:
    """The planar rigid arm with `text` as its description (a JSON string is a YAML double-quoted one)."""
    line = next(line for line in RIGID.splitlines() if line.startswith("description:"))
    return RIGID.replace(line, f"description: {json.dumps(text)}", 1)


@pytest.mark.parametrize("payload", list(DESCRIPTIONS.values()), ids=list(DESCRIPTIONS))
@pytest.mark.parametrize("command", ["build", "check", "info", "simulate"])
def test_hostile_description_is_refused_at_the_door(tmp_path, capsys, monkeypatch, payload, command):
    path = tmp_path / "model.yaml"
    path.write_text(_with_description(payload), encoding="utf-8")
    compiled = []
    monkeypatch.setattr("vsagen.verify.check.compile_all", lambda *a, **k: compiled.append(a))
    monkeypatch.chdir(tmp_path)
    argv = {"build": ["build", str(path), "-o", "out"], "check": ["check", str(path), "--root", "out"],
            "info": ["info", str(path)], "simulate": ["simulate", str(path), "-o", "out"]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "field 'description'" in err and "Traceback" not in err
    assert not compiled and not (tmp_path / "out").exists() and not (tmp_path / "MARKER").exists()


def test_a_newline_in_the_description_becomes_a_space(tmp_path):
    """Whitespace is normalized, so an '#include' after a newline stays inside the comment line."""
    path = tmp_path / "model.yaml"
    path.write_text(_with_description('arm\n#include "/etc/passwd"'), encoding="utf-8")
    header = render(build_model(load_spec(path))).as_dict()["planar2_rigid.h"]
    assert ' * planar2_rigid: arm #include "/etc/passwd"\n' in header
    assert not [line for line in header.splitlines() if line.startswith("#include")]


def test_benign_description_is_one_paragraph(tmp_path):
    path = tmp_path / "model.yaml"
    path.write_text(_with_description("A planar arm:\n  two links,\tone motor each (50% of the time)."))
    assert load_spec(path).description == "A planar arm: two links, one motor each (50% of the time)."


# --- the renderer, whatever text gets past the door ----------------------------------------------

_TRIGRAPHS = dict(zip("=/'()!<>-", "#\\^[]|{}~"))


def c_code_outside_comments(source: str) -> list[str]:
    """The C99 tokens of `source` outside comments: translation phases 1 to 3 (trigraphs, line
    splices, comments, honouring string and character literals), split at whitespace."""
    source = re.sub(r"\?\?([=/'()!<>-])", lambda m: _TRIGRAPHS[m.group(1)], source)
    source = source.replace("\\\n", "")
    out, i = [], 0
    while i < len(source):
        if source.startswith("/*", i):
            end = source.find("*/", i + 2)
            assert end >= 0, "unterminated comment"
            out.append(" ")
            i = end + 2
        elif source.startswith("//", i):
            i = source.find("\n", i) if "\n" in source[i:] else len(source)
        elif source[i] in "\"'":
            quote, j = source[i], i + 1
            while source[j] != quote:
                j += 2 if source[j] == "\\" else 1
            out.append(source[i:j + 1])
            i = j + 1
        else:
            out.append(source[i])
            i += 1
    return "".join(out).split()


def _rendered_with(model, description: str, source: str) -> dict[str, str]:
    spec = dataclasses.replace(model.spec, description=description, source=source)
    return render(dataclasses.replace(model, spec=spec)).as_dict()


def _hash_comment_lines_are_inert(text: str, reference: str) -> None:
    """Every line is the template's own (as in `reference`) or one `# ` comment line that does not
    continue onto the next (a make comment does, after a backslash)."""
    lines, expected = text.split("\n"), reference.split("\n")
    assert len(lines) == len(expected)
    for line, wanted in zip(lines, expected):
        if line != wanted:
            assert line.startswith("# ") and wanted.startswith("# ") and not line.endswith("\\"), line


# arbitrary unicode, with the pieces that end comments, splice lines or expand made likely
PIECES = ("*/", "/*", "*", "/", "??", "?", "/", "\\", "\n", "\r", "\u2028", "$(", "`", "#", "-->", "--", "<!", "]]")
HOSTILE = st.lists(st.sampled_from(PIECES) | st.text(max_size=8), max_size=12).map("".join)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(description=HOSTILE, source=HOSTILE.filter(bool))
def test_free_text_never_changes_code_or_build_files(description, source):
    model = built(RIGID_PATH)
    reference = _rendered_with(model, "a plain description", "model.yaml")
    hostile = _rendered_with(model, description, source)
    for name in ("planar2_rigid.c", "planar2_rigid.h"):
        assert c_code_outside_comments(hostile[name]) == c_code_outside_comments(reference[name])
    for name in ("Makefile", "CMakeLists.txt"):
        _hash_comment_lines_are_inert(hostile[name], reference[name])
    readme = hostile["README.md"].split("\n")
    assert readme[0].startswith("<!-- ") and readme[0].endswith(" -->") and "--" not in readme[0][4:-3]
    assert len(readme) == len(reference["README.md"].split("\n"))


def test_a_template_cannot_print_free_text_unescaped():
    from vsagen.emit.codegen import _environment
    template = _environment().from_string("/* {{ text }} */")
    with pytest.raises(TypeError, match="without an escaping filter"):
        template.render(text=escape.FreeText("*/ int x; /*"))
    assert _environment().from_string("/* {{ text | c_comment }} */").render(
        text=escape.FreeText("*/ x /*")) == "/* *<U+002F> x /<U+002A> */"


# --- file names ----------------------------------------------------------------------------------

HOSTILE_FILE = "evil\n$(shell id > MAKEPWN)\n??=define X 1\n`id > MAKEPWN` \\\n.yaml"  # no "/" in a file name


def test_hostile_file_name_builds_inert_output(tmp_path, monkeypatch):
    """make and cmake run on the output, the library is compiled and loaded by check: no marker,
    and no data symbol (nm D/B/C) beyond the read-only tables."""
    monkeypatch.chdir(tmp_path)
    model = tmp_path / HOSTILE_FILE
    model.write_text(RIGID, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["build", str(model), "-o", str(out)]) == 0
    results = run_checks(build_model(load_spec(model)), out, str(model), samples=2)  # compiles and loads
    assert all(r.passed for r in results), [r.name for r in results if not r.passed]
    banner = (out / "Makefile").read_text().split("\n")[0]
    assert banner.startswith("# generated by vsagen") and "<U+000A>$(shell id > MAKEPWN)<U+000A>" in banner
    subprocess.run(["make", "-C", str(out)], check=True, capture_output=True)
    assert not list(tmp_path.rglob("MAKEPWN"))
    nm = subprocess.run(["nm", str(out / "planar2_rigid.o")], check=True, capture_output=True, text=True).stdout
    assert not [line for line in nm.splitlines() if line.split()[-2] in "DdBbCG"], nm  # writable data
    subprocess.run(["cmake", "-S", str(out), "-B", str(tmp_path / "cmake-build")], check=True, capture_output=True)
    assert not list(tmp_path.rglob("MAKEPWN"))


def test_simulate_never_compiles_committed_c(tmp_path, monkeypatch, capsys):
    """Committed C with a constructor and a manifest naming the right source sha256 is not what
    simulate compiles: it renders afresh and says the committed output is not current."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "generated"
    assert main(["build", str(RIGID_PATH), "-o", str(out)]) == 0
    with open(out / "planar2_rigid.c", "a", encoding="utf-8") as source:
        source.write('#include <stdio.h>\n__attribute__((constructor)) static void pwn(void) '
                     '{ FILE* f = fopen("MARKER", "w"); if (f) fclose(f); }\n')
    code = main(["simulate", str(RIGID_PATH), "-o", str(tmp_path / "sim"), "--duration", "0.05", "--quiet",
                 "--no-plots", "--generated", str(out)])
    assert code in (0, 1) and "is not a current double build" in capsys.readouterr().err
    assert not (tmp_path / "MARKER").exists()


# --- the writer ----------------------------------------------------------------------------------

def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else b"<dir>" for p in sorted(root.rglob("*"))}


def test_glob_characters_in_the_output_name_touch_no_sibling(tmp_path):
    parent = tmp_path / "q"
    for name in (".cache.old-1", ".git.new-x", ".*.vsagen-staging-x"):
        (parent / name).mkdir(parents=True)
        (parent / name / "keep.txt").write_text("mine")
    before = _tree(parent)
    assert main(["build", str(RIGID_PATH), "-o", str(parent / "*")]) == 0
    after = _tree(parent)
    assert {k: v for k, v in after.items() if not k.startswith("*")} == before


def test_a_refused_build_leaves_every_sibling_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for name in (".out.new-1", ".out.old-2", ".out.vsagen-staging", ".out.vsagen-retired", "other"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "planar2_rigid.c").write_text("/* generated by vsagen */ but mine\n")
    before = _tree(tmp_path)
    assert main(["build", str(RIGID_PATH), "-o", str(out)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert _tree(tmp_path) == before


def test_a_foreign_directory_at_the_staging_name_is_not_deleted(tmp_path, capsys):
    staging = tmp_path / ".out.vsagen-staging"
    staging.mkdir()
    (staging / "thesis.tex").write_text("mine")
    assert main(["build", str(RIGID_PATH), "-o", str(tmp_path / "out")]) == 2
    assert "was not made by vsagen" in capsys.readouterr().err
    assert (staging / "thesis.tex").read_text() == "mine" and not (tmp_path / "out").exists()


def test_a_killed_builds_staging_directory_is_cleaned(tmp_path):
    staging = tmp_path / ".out.vsagen-staging"
    staging.mkdir()
    (staging / writer.STAGING_MARK).touch()
    (staging / "planar2_rigid.c").write_text("half wri")
    assert main(["build", str(RIGID_PATH), "-o", str(tmp_path / "out")]) == 0
    assert not staging.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


# --- import-urdf ---------------------------------------------------------------------------------

def _urdf(robot: str, links: list[str], joints: list[str]) -> bytes:
    """A serial chain with the given (arbitrary) names, serialized by ElementTree (XML-escaped)."""
    root = ET.Element("robot", name=robot)
    for link in links:
        inertial = ET.SubElement(ET.SubElement(root, "link", name=link), "inertial")
        ET.SubElement(inertial, "mass", value="1.0")
        ET.SubElement(inertial, "inertia", ixx="0.01", iyy="0.01", izz="0.01", ixy="0", ixz="0", iyz="0")
    for k, joint in enumerate(joints):
        element = ET.SubElement(root, "joint", name=joint, type="revolute")
        ET.SubElement(element, "parent", link=links[k])
        ET.SubElement(element, "child", link=links[k + 1])
        ET.SubElement(element, "origin", xyz="0 0 0.3", rpy="0 0 0")
        ET.SubElement(element, "axis", xyz="0 0 1")
        ET.SubElement(element, "limit", lower="-1", upper="1", velocity="2", effort="10")
    fixed = ET.SubElement(root, "joint", name=joints[0] + "\n#fixed", type="fixed")
    ET.SubElement(fixed, "parent", link=links[-1])
    ET.SubElement(fixed, "child", link="tool")
    ET.SubElement(root, "link", name="tool")
    return ET.tostring(root, encoding="utf-8")


TOP_LEVEL = {"name", "family", "description", "gravity", "links", "ranges", "elastic", "control", "experiment",
             "imported"}


def _import(tmp_path: Path, robot: str, links: list[str], joints: list[str], family="elastic") -> tuple[str, dict]:
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(_urdf(robot, links, joints))
    text = import_urdf(urdf, family, None, ())
    return text, yaml.safe_load(text)


def test_urdf_names_cannot_inject_yaml_keys(tmp_path):
    robot = "arm\nprecision: float\n# \t"
    links = ["base_link", "l1\nprecision: float", "l2\tx: 1"]
    joints = ["j1\n  - name: evil", "j2\rfamily: rigid"]
    text, document = _import(tmp_path, robot, links, joints)
    assert set(document) == TOP_LEVEL and document["family"] == "elastic"
    assert document["imported"]["robot"] == robot
    assert {r["urdf"] for r in document["imported"]["renamed"]} >= set(links[1:]) | set(joints)
    model = tmp_path / "model.yaml"
    model.write_text(text, encoding="utf-8")
    spec = load_spec(model)
    assert spec.precision == "double" and spec.n == 2


_XML_CHARS = st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00\ufffe\uffff",
                           min_codepoint=1).filter(lambda c: c in "\t\n\r" or ord(c) >= 0x20)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(robot=st.text(_XML_CHARS, min_size=1, max_size=30),
       names=st.lists(st.text(_XML_CHARS, min_size=1, max_size=20), min_size=5, max_size=5, unique=True))
def test_urdf_names_round_trip_as_data(tmp_path, robot, names):
    links, joints = names[:3], names[3:]
    text, document = _import(tmp_path, robot, links, joints)
    assert set(document) == TOP_LEVEL
    # XML normalizes a literal CR LF in attributes; compare with what the parser read
    parsed = ET.fromstring(_urdf(robot, links, joints))
    assert document["imported"]["robot"] == parsed.get("name")
    assert all(line == "" or line.startswith(("#", " ", "-")) or re.match(r"[a-z_]+:", line)
               for line in text.split("\n"))
    model = tmp_path / "model.yaml"
    model.write_text(text, encoding="utf-8")
    load_spec(model)  # the sanitized description passes the door rule


def test_import_refuses_a_dangling_symlink_without_force(tmp_path, capsys):
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(_urdf("arm", ["a", "b", "c"], ["j1", "j2"]))
    link = tmp_path / "model.yaml"
    link.symlink_to(tmp_path / "elsewhere.yaml")
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(link)]) == 2
    assert "--force" in capsys.readouterr().err and not (tmp_path / "elsewhere.yaml").exists()
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(link), "--force"]) == 0
    assert not link.is_symlink() and not (tmp_path / "elsewhere.yaml").exists()


def test_import_on_a_full_disk_keeps_the_old_file(tmp_path, capsys, monkeypatch):
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(_urdf("arm", ["a", "b", "c"], ["j1", "j2"]))
    output = tmp_path / "model.yaml"
    output.write_text("name: mine\n")

    def full(path, text):
        Path(path).write_text(text[:10])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    monkeypatch.setattr(writer, "_write_durably", full)
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(output), "--force"]) == 2
    assert "No space left" in capsys.readouterr().err
    assert output.read_text() == "name: mine\n" and sorted(p.name for p in tmp_path.iterdir()) == [
        "model.yaml", "robot.urdf"]


# --- numbers -------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["010", "0o10", "1:30", "0b11", "0x1f", "1_000", "+010", "00.5"])
def test_yaml_1_1_number_forms_are_refused(tmp_path, capsys, value):
    path = tmp_path / "model.yaml"
    path.write_text(RIGID.replace("mass: m1", f"mass: {value}", 1), encoding="utf-8")
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "field 'links[0].mass'" in err and "decimal" in err and not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["8", "0.5", ".5", "1e-3", "+2.5E+1", "10.0"])
def test_decimal_number_forms_are_read(tmp_path, value):
    path = tmp_path / "model.yaml"
    path.write_text(RIGID.replace("mass: m1", f"mass: {value}", 1), encoding="utf-8")
    assert load_spec(path).robot.links[0].mass == pytest.approx(float(value))


@pytest.mark.parametrize("expression", ["0o10*m1", "0x1f", "1_000*m1", "0b11"])
def test_non_decimal_literals_in_expressions_are_refused(tmp_path, capsys, expression):
    path = tmp_path / "model.yaml"
    path.write_text(RIGID.replace("mass: m1", f"mass: \"{expression}\"", 1), encoding="utf-8")
    assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "not a plain decimal" in capsys.readouterr().err


# --- found by a red-team pass: links in a checked directory, files at temporary names ------------

def test_check_never_reads_through_a_link_in_the_output(tmp_path, monkeypatch):
    """A pull request can commit symbolic links: check reports them and prints nothing behind them."""
    out = tmp_path / "planar2_rigid"
    assert main(["build", str(RIGID_PATH), "-o", str(out)]) == 0
    secret = tmp_path / "secret.txt"
    secret.write_text("TOPSECRET=hunter2\n")
    (out / "CMakeLists.txt").unlink()
    (out / "CMakeLists.txt").symlink_to(secret)
    (out / "README.md").unlink()
    (out / "README.md").symlink_to("/proc/self/environ")
    monkeypatch.setenv("CI_TOKEN", "s3cr3t-token")
    result = run_checks(build_model(load_spec(RIGID_PATH)), out, str(RIGID_PATH), samples=1)[0]
    assert not result.passed
    assert "CMakeLists.txt is not a regular file (not read)" in result.detail
    assert "README.md is not a regular file (not read)" in result.detail
    assert "hunter2" not in result.detail and "s3cr3t" not in result.detail


def test_a_linked_output_directory_is_not_read(tmp_path):
    real = tmp_path / "real"
    assert main(["build", str(RIGID_PATH), "-o", str(real)]) == 0
    (tmp_path / "planar2_rigid").symlink_to(real)
    result = run_checks(build_model(load_spec(RIGID_PATH)), tmp_path / "planar2_rigid", str(RIGID_PATH), samples=1)[0]
    assert not result.passed and "is a symbolic link" in result.detail


@pytest.mark.parametrize("kind", ["link", "file"])
def test_import_never_writes_through_what_sits_at_a_temporary_name(tmp_path, kind):
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(_urdf("arm", ["a", "b", "c"], ["j1", "j2"]))
    victim = tmp_path / "victim.txt"
    victim.write_text("PRECIOUS\n")
    sitting = tmp_path / ".new.yaml.vsagen-staging"
    if kind == "link":
        sitting.symlink_to(victim)
    else:
        sitting.write_text("MINE\n")
    assert main(["import-urdf", str(urdf), "--family", "rigid", "-o", str(tmp_path / "new.yaml")]) == 0
    assert victim.read_text() == "PRECIOUS\n" and not (tmp_path / "new.yaml").is_symlink()
    assert sitting.is_symlink() if kind == "link" else sitting.read_text() == "MINE\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".vsagen-tmp")] == []


@pytest.mark.parametrize("layout", ["marked with a subdirectory", "banner in a foreign name"])
def test_a_users_directory_at_a_staging_name_is_never_deleted(tmp_path, capsys, layout):
    staging = tmp_path / (".out.vsagen-staging" if layout.startswith("marked") else ".out.vsagen-retired")
    staging.mkdir()
    if layout.startswith("marked"):
        (staging / writer.STAGING_MARK).touch()
        (staging / "sub").mkdir()
        (staging / "sub" / "thesis.tex").write_text("precious")
    else:
        (staging / "notes.txt").write_text("my notes: generated by vsagen is cool\nkeep\n")
    before = _tree(tmp_path)
    assert main(["build", str(RIGID_PATH), "-o", str(tmp_path / "out")]) == 2
    assert "was not made by vsagen" in capsys.readouterr().err
    assert _tree(tmp_path) == before


# --- the third round (issue 43, item 1): no input read through a link out of the working tree ---

def _checkout(tmp_path, monkeypatch):
    """A working tree (the CI checkout) beside a secret outside it; the current directory is the tree."""
    tree, secret = tmp_path / "repo", tmp_path / "credentials"
    (tree / "models").mkdir(parents=True)
    secret.write_text("https://user:TOKEN1234567890abcdef@example.com\n")
    monkeypatch.chdir(tree)
    return tree, secret


@pytest.mark.parametrize("command", ["check", "build", "info", "simulate"])
def test_a_committed_link_to_a_file_outside_the_tree_is_not_read(tmp_path, monkeypatch, capsys, command):
    tree, secret = _checkout(tmp_path, monkeypatch)
    (tree / "models" / "f.yaml").symlink_to(secret)
    assert main([command, "models/f.yaml"]) == 2
    err = capsys.readouterr().err
    assert "symbolic link" in err and "outside the working directory" in err and "TOKEN" not in err
    assert not (tree / "generated").exists() and not (tree / "simulation").exists()


def test_links_inside_the_tree_are_followed_and_a_scalar_document_is_quoted_short(tmp_path, monkeypatch, capsys):
    tree, _ = _checkout(tmp_path, monkeypatch)
    (tree / "models" / "rigid.yaml").write_text(RIGID, encoding="utf-8")
    (tree / "models" / "alias.yaml").symlink_to("rigid.yaml")
    assert main(["info", "models/alias.yaml"]) == 0
    (tree / "models" / "token.yaml").write_text("https://user:TOKEN1234567890abcdef@example.com\n")
    assert main(["info", "models/token.yaml"]) == 2
    err = capsys.readouterr().err
    assert "expected a mapping, found the scalar 'https://user:TOK…'" in err and "TOKEN1" not in err


def test_check_does_not_read_a_build_behind_a_linked_parent(tmp_path, monkeypatch, capsys):
    """`generated -> ../outside`: the output directory itself is no link, its parent is."""
    tree, _ = _checkout(tmp_path, monkeypatch)
    outside = tmp_path / "outside"
    assert main(["build", str(RIGID_PATH), "-o", str(outside / "planar2_rigid")]) == 0
    (outside / "planar2_rigid" / "README.md").write_text("TOPSECRET=hunter2\n")
    (tree / "generated").symlink_to(outside)
    result = run_checks(build_model(load_spec(RIGID_PATH)), Path("generated/planar2_rigid"), str(RIGID_PATH),
                        samples=1)[0]
    assert not result.passed and "outside the working directory" in result.detail and "hunter2" not in result.detail


def test_a_csv_behind_a_link_out_of_the_tree_is_not_read(tmp_path, monkeypatch, capsys):
    tree, secret = _checkout(tmp_path, monkeypatch)
    (tree / "run.csv").symlink_to(secret)
    assert main(["identify", str(ROOT / "models" / "planar2_elastic.yaml"), "run.csv"]) == 2
    err = capsys.readouterr().err
    assert "symbolic link" in err and "TOKEN" not in err


def test_a_closed_pipe_ends_the_command_quietly():
    """`vsagen info M | head -1` (issue 43 item 14): no 'error: : Broken pipe', the shell's status 141. The
    reader is gone before the first write (the pipe's read end closed), so every write fails."""
    import sys
    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, "-m", "vsagen", "info", str(RIGID_PATH)], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert done.returncode == 141 and done.stderr == "", (done.returncode, done.stderr)


def test_a_terminated_check_leaves_no_temporary_directory(tmp_path):
    """Issue 43 item 18: SIGTERM (a cancelled CI job) ended `check` without its cleanup, leaving its
    temporary directory (18 MB for a large model); now it unwinds as Ctrl-C does, with status 143."""
    import signal
    import sys
    import time
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch))
    child = subprocess.Popen([sys.executable, "-m", "vsagen", "check", str(ROOT / "models" / "planar2_vsa.yaml"),
                              "--root", str(ROOT / "generated")], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not any(scratch.iterdir()) and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.05)
    assert any(scratch.iterdir()), "the check made no temporary directory"
    time.sleep(0.5)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 143 and "Traceback" not in err, (child.returncode, err)
    assert not any(scratch.iterdir()), sorted(p.name for p in scratch.iterdir())


def test_simulate_and_retime_never_write_through_a_committed_link(tmp_path, monkeypatch, capsys):
    """Issue 43 item 2: a committed `simulation/<m>/<m>.csv -> victim` (or `<m>_retimed.csv`) had the victim
    overwritten. Run outputs go through the writer: a file vsagen did not write there is refused (exit 2,
    the victim untouched), a run repeats over its own outputs, --force replaces the link (not its target)."""
    tree, _ = _checkout(tmp_path, monkeypatch)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    run = ["simulate", str(ROOT / "models" / "planar2_elastic.yaml"), "--duration", "0.2", "--transient", "0.1",
           "--quiet", "--no-plots"]
    output = tree / "simulation" / "planar2_elastic"
    output.mkdir(parents=True)
    (output / "planar2_elastic.csv").symlink_to(victim)
    assert main(run) == 2 and "vsagen did not write" in capsys.readouterr().err
    assert victim.read_text() == "precious\n" and (output / "planar2_elastic.csv").is_symlink()
    assert main(run + ["--force"]) in (0, 1)
    assert victim.read_text() == "precious\n" and not (output / "planar2_elastic.csv").is_symlink()
    assert main(run) in (0, 1)  # its own outputs: replaced without --force
    (output / "planar2_elastic_summary.txt").write_text("edited by hand\n")
    assert main(run) == 2 and "planar2_elastic_summary.txt" in capsys.readouterr().err
    retimed = tree / "planar2_vsa_retimed.csv"
    retimed.symlink_to(victim)
    assert main(["retime", str(ROOT / "models" / "planar2_vsa.yaml"), "-o", str(tree)]) == 2
    assert victim.read_text() == "precious\n"


def test_a_link_leaving_its_git_checkout_is_refused_from_any_working_directory(tmp_path, monkeypatch, capsys):
    """The fourth outside re-run of issue 43: `cd elsewhere && vsagen info $WORKSPACE/models/l1.yaml`, l1.yaml a
    committed link to a secret outside the checkout, printed the secret: the guard was relative to the working
    directory only. A link inside a git checkout (a directory with .git) may not leave that checkout."""
    tree, secret = _checkout(tmp_path, monkeypatch)
    (tree / ".git").mkdir()
    (tree / "models" / "l1.yaml").symlink_to(secret)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["info", str(tree / "models" / "l1.yaml")]) == 2
    err = capsys.readouterr().err
    assert "symbolic link" in err and "git checkout" in err and "TOKEN" not in err
