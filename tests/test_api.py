"""The Python API (`vsagen.api`): load, the CasADi graphs, render, build and check, as its docstring shows."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT

import vsagen
from vsagen import api
from vsagen.cli import main
from vsagen.verify.ccompile import Library, compile_shared

PLANAR = ROOT / "models" / "planar2_elastic.yaml"


def test_load_build_check_round_trip(tmp_path):
    model = api.load_model(PLANAR)
    out = tmp_path / "planar2_elastic"
    rendered = api.build(model, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(name for name, _ in rendered.files)
    assert rendered.as_dict() == api.render(model).as_dict()
    results = api.check(model, out, samples=2)
    assert results and all(r.passed for r in results), [r.name for r in results if not r.passed]


def test_the_casadi_graph_is_what_the_c_computes(tmp_path):
    """model.function(name) is the graph the C is printed from: both agree at a state."""
    model = api.load_model(PLANAR)
    api.build(model, tmp_path)
    library = Library(compile_shared(tmp_path / "planar2_elastic.c", "double", tmp_path / "lib.so"),
                      json.loads((tmp_path / "manifest.json").read_text()))
    args = [np.random.default_rng(0).uniform(-0.5, 0.5, 8)] + ([np.array(model.parameter_defaults)]
                                                              if model.parameter_defaults else [])
    alpha = model.function("alpha")
    assert isinstance(alpha, ca.Function) and alpha.n_in() == len(args)
    np.testing.assert_allclose(library.call("alpha", *args)[0], np.array(alpha(*args)).ravel(), rtol=1e-12,
                               atol=1e-12)


def test_a_function_with_its_parameters_bound():
    """function(name, params="default") is the function at the declared runtime parameters, one input
    fewer; a mapping binds other values; a model without parameters returns its function as it is."""
    model = vsagen.load(PLANAR)
    x = np.random.default_rng(3).uniform(-0.4, 0.4, 8)
    free = model.function("alpha")
    bound = model.function("alpha", params="default")
    heavier = model.function("alpha", params={"m2": 1.8})
    assert bound.name_in() == ["x"] and free.name_in() == ["x", "params"] and bound.name_out() == free.name_out()
    np.testing.assert_array_equal(np.array(bound(x)), np.array(free(x, 1.5)))
    np.testing.assert_array_equal(np.array(heavier(x)), np.array(free(x, 1.8)))
    assert np.abs(np.array(heavier(x)) - np.array(bound(x))).max() > 1e-3  # the parameter matters
    with pytest.raises(KeyError, match="no runtime parameter 'm3'"):
        model.function("alpha", params={"m3": 1.0})
    with pytest.raises(ValueError, match="'default' or a mapping"):
        model.function("alpha", params="nominal")
    single = vsagen.load(ROOT / "models" / "link1_elastic.yaml")
    assert single.parameters == {} and single.function("alpha", params="default").n_in() == 1


def test_the_api_docstrings_run(monkeypatch):
    """The examples in vsagen.api's docstrings, from the repository root (where their paths are)."""
    import doctest
    monkeypatch.chdir(ROOT)
    failures, tried = doctest.testmod(api, optionflags=doctest.ELLIPSIS)
    assert tried >= 5 and failures == 0


def test_import_vsagen_exports_the_api(tmp_path):
    import vsagen
    model = vsagen.load(PLANAR)
    assert isinstance(model, vsagen.Model) and model.name == "planar2_elastic" and "alpha" in model.functions
    assert model.manifest["model"] == "planar2_elastic" and model.parameters == {"m2": 1.5}
    out = model.build(tmp_path / "out")
    report = model.check(out, samples=2)
    assert isinstance(report, vsagen.Report) and report.passed and "all" not in str(report).splitlines()[0]
    (out / "planar2_elastic.h").write_text("/* stale */\n")
    assert not model.check(out, samples=2).passed
    with pytest.raises(KeyError, match="has no function 'nonexistent'"):
        model.function("nonexistent")
    with pytest.raises(vsagen.UserError):
        vsagen.load(tmp_path / "missing.yaml")


def test_the_readme_notebook_example_runs(monkeypatch):
    """The README's Python block (after its marker) from the repository root: alpha at a state and
    one MPC step on the Panda VSA's dynamics; the first torque command within its bounds, moving
    joint 1 towards its target."""
    text = (ROOT / "README.md").read_text()
    start = text.index("```python\n", text.index("<!-- notebook example")) + len("```python\n")
    code = text[start:text.index("```", start)]
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # the repository's own README, not model input
    alpha, u0 = np.array(scope["alpha"]).ravel(), np.asarray(scope["u0"])
    assert alpha.shape == (14,) and np.all(np.isfinite(alpha)) and np.max(np.abs(alpha)) > 1.0
    assert u0.shape == (14,) and np.max(np.abs(u0)) <= 50.0 + 1e-6 and u0[0] > 1.0


def test_the_pre_commit_hook_runs_vsagen_check_on_model_files():
    import re

    import yaml
    [hook] = yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())
    assert hook["id"] == "vsagen-check" and hook["entry"] == "vsagen check --changed" and hook["pass_filenames"]
    assert hook["always_run"]  # a commit that only deletes a model passes no file, and must still be checked
    assert re.search(hook["files"], "models/planar2_vsa.yaml") and not re.search(hook["files"], "generator/cli.py")
    assert re.search(hook["files"], "generated/planar2_vsa/planar2_vsa.c")
    readme = (ROOT / "README.md").read_text()
    assert "vsagen check models/*.yaml" in readme and "vsagen-check" in readme


def _project(tmp_path):
    """A project with two models (planar2_rigid built, planar2_vsa not), an experiment YAML under models/
    and the output of a deleted model."""
    import shutil
    (tmp_path / "models").mkdir()
    for name in ("planar2_rigid", "planar2_vsa"):
        shutil.copy(ROOT / "models" / f"{name}.yaml", tmp_path / "models")
    (tmp_path / "models" / "run.yaml").write_text("duration: 2.0\nrate: 1000\n")
    shutil.copytree(ROOT / "generated" / "planar2_rigid", tmp_path / "generated" / "planar2_rigid")
    shutil.copytree(ROOT / "generated" / "link1_elastic", tmp_path / "generated" / "link1_elastic")
    return tmp_path


def test_changed_files_map_to_the_models_they_belong_to(tmp_path, monkeypatch):
    """`check --changed` (the pre-commit hook, issue 43 item 9): a model file, a file of a build (its
    manifest names the model), an experiment under models/ skipped, a deleted model's output an orphan."""
    from vsagen.verify.changes import changed_models
    monkeypatch.chdir(_project(tmp_path))
    models, root = Path("models"), Path("generated")
    changes = changed_models(["generated/planar2_rigid/planar2_rigid.c", "models/planar2_vsa.yaml", "models/run.yaml",
                              "models/planar2_rigid.yaml", "README.md"], models, root)
    assert changes.models == (models / "planar2_rigid.yaml", models / "planar2_vsa.yaml")
    assert [note.split(":")[0] for note in changes.skipped] == ["models/run.yaml", "README.md"]
    assert len(changes.orphans) == 1 and changes.orphans[0].startswith("generated/link1_elastic: built from "
                                                                       "models/link1_elastic.yaml, which does not exist")
    assert changed_models([], models, root).orphans == changes.orphans


def test_a_copy_of_a_build_under_another_name_fails_the_hook(tmp_path, monkeypatch, capsys):
    """The outside re-run of issue 43: `cp -r generated/planar2_rigid generated/evil` with a constructor added
    to its C passed `check --changed generated/evil/planar2_rigid.c` (its manifest names an existing model, so
    the hook checked generated/planar2_rigid) and a directory without a manifest passed without a note.
    Every directory under the root must be the build of a model file in its model's own name."""
    import shutil
    monkeypatch.chdir(_project(tmp_path))
    shutil.rmtree("generated/link1_elastic")
    shutil.copytree("generated/planar2_rigid", "generated/evil")
    with open("generated/evil/planar2_rigid.c", "a") as c:
        c.write('static void __attribute__((constructor)) evil(void) { }\n')
    Path("generated/nomani").mkdir()
    Path("generated/nomani/x.c").write_text("int x;\n")
    Path("generated/alias").symlink_to("planar2_rigid")  # the second re-run: a link passed, and a loose file
    Path("generated/x.c").write_text("int x;\n")
    for changed in ("generated/evil/planar2_rigid.c", "generated/nomani/x.c", "generated/alias/planar2_rigid.c",
                    "generated/x.c", "models/run.yaml"):
        assert main(["check", "--changed", "--samples", "2", changed]) == 1
        err = capsys.readouterr().err
        assert "generated/evil: its manifest is that of planar2_rigid" in err, err
        assert "generated/nomani: no vsagen manifest.json" in err
        assert "generated/alias: a symbolic link" in err and "generated/x.c: a file" in err
    shutil.rmtree("generated/evil")
    shutil.rmtree("generated/nomani")
    Path("generated/alias").unlink()
    Path("generated/x.c").unlink()
    assert main(["check", "--changed", "models/run.yaml"]) == 0


def test_check_changed_fails_on_an_orphan_and_checks_a_changed_build(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(_project(tmp_path))
    assert main(["check", "--changed", "models/run.yaml"]) == 1  # the orphan fails it, with nothing to check
    err = capsys.readouterr().err
    assert "note: models/run.yaml: not a model file" in err and "generated/link1_elastic: built from" in err
    import shutil
    shutil.rmtree("generated/link1_elastic")
    assert main(["check", "--changed", "models/run.yaml"]) == 0
    assert main(["check", "--changed", "--samples", "2", "generated/planar2_rigid/manifest.json"]) == 0
    out = capsys.readouterr().out
    assert "planar2_rigid" in out and "all checks passed" in out
    Path("generated/planar2_rigid/planar2_rigid.h").write_text("/* edited */\n")
    assert main(["check", "--changed", "--samples", "2", "generated/planar2_rigid/planar2_rigid.h"]) == 1


def test_the_casadi_export_loads_back_and_computes_what_the_c_does(tmp_path, capsys, monkeypatch):
    """`vsagen build --casadi`: every function as <model>_<name>.casadi and the loader; loaded back
    (Function.load through the loader) each equals the compiled C at seeded inputs; the directory
    passes `vsagen check --output` and a rebuild replaces it."""
    import importlib.util

    path = ROOT / "models" / "planar2_vsa.yaml"
    out = tmp_path / "out"
    assert main(["build", str(path), "-o", str(out), "--casadi"]) == 0
    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # importing the loader leaves no __pycache__ in out
    spec = importlib.util.spec_from_file_location("planar2_vsa_casadi", out / "planar2_vsa_casadi.py")
    loader = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loader)
    functions = loader.load_all()
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(functions) == {f["name"] for f in manifest["functions"]} and manifest["casadi_export"]
    library = Library(compile_shared(out / "planar2_vsa.c", "double", tmp_path / "lib.so"), manifest)
    rng = np.random.default_rng(0)
    for info in manifest["functions"]:
        f = functions[info["name"]]
        assert isinstance(f, ca.Function) and f.name_in() == [i["name"] for i in info["inputs"]]
        args = [rng.uniform(0.5, 1.5, i["rows"] * i["cols"]) for i in info["inputs"]]
        ours = library.call(info["name"], *args)
        theirs = f.call([ca.DM(a).reshape((i["rows"], i["cols"])) for a, i in zip(args, info["inputs"])])
        for a, b in zip(ours, theirs):
            a, b = np.asarray(a), np.array(b)
            np.testing.assert_allclose(a, b.ravel(order="F") if a.ndim == 1 else b, rtol=1e-12, atol=1e-12)
    capsys.readouterr()
    assert main(["check", str(path), "--output", str(out), "--samples", "2"]) == 0
    assert main(["build", str(path), "-o", str(out), "--casadi"]) == 0


def test_prismatic_joints_get_their_units_in_the_summary(tmp_path, capsys):
    """A planar arm whose second joint slides: q in rad and m, tau in N m and N, named per joint."""
    source = (ROOT / "models" / "planar2_elastic.yaml").read_text()
    changed = source.replace("joint: {name: j2, type: revolute, axis: [0, 0, 1]",
                             "joint: {name: j2, type: prismatic, axis: [1, 0, 0]").replace(
        "name: planar2_elastic\n", "name: planar_rp\n", 1)
    assert changed.count("prismatic") == 1
    path = tmp_path / "planar_rp.yaml"
    path.write_text(changed)
    assert main(["simulate", str(path), "--duration", "1", "--transient", "0.5", "-o", str(tmp_path / "o"),
                 "--quiet", "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "max |q - q_d| (rad; m for joint 2)" in out and "peak |tau| (N m; N for joint 2)" in out
    model = api.load_model(path)
    assert model.spec.prismatic == (1,) and model.spec.unit("N m/rad", "N/m", (1,)) == "N/m"


@pytest.mark.parametrize("samples", ["0", "1001", "100000000"])
def test_check_samples_are_bounded(samples, capsys):
    """`check --samples` had no bound (issue 43 item 8): a pull request's CI job could be kept busy for days."""
    with pytest.raises(SystemExit) as exit_:
        main(["check", str(PLANAR), "--samples", samples])
    assert exit_.value.code == 2 and "must be in [1, 1000]" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["build", str(PLANAR), "-o", ""], ["check", str(PLANAR), "--root", ""],
                                  ["simulate", str(PLANAR), "-o", ""]])
def test_an_empty_path_option_is_refused(argv, capsys, tmp_path, monkeypatch):
    """Issue 43 item 14: `-o ''` built into the default directory."""
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2 and "an empty path" in capsys.readouterr().err and not any(tmp_path.iterdir())


def test_the_api_refuses_a_precision_that_is_no_c_type(tmp_path):
    """The outside re-run of issue 43: Model.build(precision='double;\\n#include "/etc/passwd"…') wrote the text
    into the header, and 'quad' into the typedef and the manifest; only double and float are rendered."""
    import vsagen
    model = vsagen.load(ROOT / "models" / "planar2_rigid.yaml")
    for precision in ('double;\n#include "/etc/passwd"\ntypedef double', "quad"):
        with pytest.raises(ValueError, match="precision must be 'double' or 'float'"):
            model.build(tmp_path / "out", precision=precision)
    assert not (tmp_path / "out").exists()


def test_check_changed_checks_a_model_link_that_leaves_the_tree(tmp_path, monkeypatch, capsys):
    """The fourth outside re-run of issue 43: models/bad.yaml -> ../docs/bad.yaml was skipped by the hook
    ('neither a model file ... skipped', exit 0) because the link was resolved before the test for models/;
    now it is a changed model file, and its check fails (the loader does not read through a link leaving
    the tree)."""
    monkeypatch.chdir(_project(tmp_path))
    Path("docs").mkdir(exist_ok=True)
    Path("docs/bad.yaml").write_text("name: bad\nfamily: rigid\nlinks: 5\n")
    Path("models/bad.yaml").symlink_to("../docs/bad.yaml")
    assert main(["check", "--changed", "models/bad.yaml"]) in (1, 2)
    err = capsys.readouterr().err
    assert "skipped" not in err and "models/bad.yaml" in err
