"""Inputs at the edges that once ended in a traceback or a silently wrong model."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT
from vsagen.cli import main
from vsagen.laws import build_model
from vsagen.spec.schema import load_spec
from vsagen.verify.results import relative_error, worst

QUADRATIC = ROOT / "models" / "planar2_antagonistic_quadratic.yaml"
PRESET = ("  transmission: quadratic        # f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2\n"
          "  preset_parameters: {a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}\n")


def _custom(tmp_path, f, g, h, name="custom"):
    source = QUADRATIC.read_text()
    assert PRESET in source
    text = source.replace(PRESET, f"  transmission: custom\n  f: {f}\n  g: {g}\n  h: {h}\n")
    path = tmp_path / f"{name}.yaml"
    path.write_text(text.replace("name: planar2_antagonistic_quadratic", f"name: {name}"))
    return path


def _fails(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    return err


def test_f_may_not_use_phi_nor_g_use_s(tmp_path, capsys):
    """f = f(s) and g = g(φ): the other symbol is unknown there (it used to be substituted silently)."""
    _fails(capsys, ["info", str(_custom(tmp_path, '"exp(phi) + s"', "phi", "s**2"))], "unknown symbol 'phi'")
    _fails(capsys, ["info", str(_custom(tmp_path, "20*s + 10", "phi + s", "s**2"))], "unknown symbol 's'")


def test_runtime_parameter_in_a_custom_transmission(tmp_path):
    """f may use the runtime parameter m2: validated at its nominal value, kept symbolic in the code."""
    path = _custom(tmp_path, '"20*s + 10*m2"', "phi", "s**2")
    model = build_model(load_spec(path))
    x = np.array([0.1, 0.2, 0.0, 0.0, 0.05, 0.1, 0.0, 0.0, 1.0, 1.5, 0.0, 0.0])
    sigma = [np.array(model.function("stiffness")(x, m2).full()).ravel() for m2 in (1.0, 2.0)]
    assert np.allclose(sigma[1] - sigma[0], 10.0)


def test_abs_in_g_is_handled(tmp_path):
    """abs() differentiates to sign(): g' of a custom g = φ + 0.1 |φ| φ."""
    model = build_model(load_spec(_custom(tmp_path, "20*s + 10", '"phi + 0.1*abs(phi)*phi"', "s**2")))
    x = np.array([0.1, 0.2, 0.0, 0.0, 0.05, 0.1, 0.0, 0.0, 1.0, 1.5, 0.0, 0.0])
    phi = x[:2] - x[4:6]
    sigma = np.array(model.function("stiffness")(x, 1.5).full()).ravel()
    assert relative_error(sigma, (20 * x[8:10] + 10) * (1 + 0.2 * np.abs(phi))) <= 1e-14


def test_symbolic_exponent(tmp_path):
    source = (ROOT / "models" / "planar2_closed_form.yaml").read_text()
    path = tmp_path / "power.yaml"
    path.write_text(source.replace('"I2 + m2*lc2**2"', '"I2 + m2*lc2**2 + 0*2**q1"'))
    assert main(["info", str(path)]) == 0


def test_huge_integer_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "huge.yaml"
    path.write_text((ROOT / "models" / "planar2_rigid.yaml").read_text().replace("m1: 2.0", "m1: 2.0\n  big: 1.5")
                    .replace("ddq: [-10, 10]", "ddq: [-10, " + "9" * 400 + "]"))
    _fails(capsys, ["info", str(path)], "number too large for a double")


def test_check_needs_at_least_one_sample(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["check", str(ROOT / "models" / "planar2_rigid.yaml"), "--samples", "0"])
    assert exit_info.value.code == 2
    assert "must be in [1, 1000]" in capsys.readouterr().err


def test_unwritable_output_is_exit_2(tmp_path, capsys):
    blocked = tmp_path / "blocked"
    blocked.write_text("a file, not a directory")
    _fails(capsys, ["import-urdf", str(ROOT / "models" / "planar2_rigid.yaml"), "--family", "rigid",
                    "-o", str(tmp_path / "missing" / "robot.yaml")], "vsagen: error:")
    _fails(capsys, ["build", str(ROOT / "models" / "planar2_rigid.yaml"), "-o", str(blocked / "out")],
           "vsagen: error:")


def test_worst_and_relative_error_do_not_hide_nan():
    assert relative_error([np.nan], [1.0]) == np.inf
    assert relative_error([1.0], [np.inf]) == np.inf
    assert worst([0.0, np.nan, 1e-3]) == np.inf
    assert worst([1e-16, 2e-16]) == 2e-16


def test_message_with_a_newline_in_a_key_is_one_paragraph(tmp_path, capsys):
    path = tmp_path / "key.yaml"
    path.write_text('name: a\nfamily: rigid\n"bad\\nkey": 1\n')
    err = _fails(capsys, ["info", str(path)], "unknown key")
    assert err.count("\n") == 1


def test_family_errors_name_the_model_file(tmp_path, capsys):
    """An error raised while building (here: Q singular everywhere) points at the model file."""
    source = (ROOT / "models" / "planar2_vsa_second_order.yaml").read_text()
    path = tmp_path / "gamma0.yaml"
    path.write_text(source.replace('gamma: ["wk**2*(1 - 0.2*sin(q1 - theta1)**2)", "wk**2*(1 - 0.2*sin(q2 - theta2)**2)"]',
                                   'gamma: ["0*wk", "0*wk"]'))
    err = _fails(capsys, ["info", str(path)], "output k[0, 1] has no relative degree")
    assert err.startswith(f"vsagen: error: {path}")


def test_runtime_parameters_of_the_command_line_pass_the_models_checks(tmp_path, capsys):
    """Issue 43 item 14: --plant-param / --controller-param skipped the door (m2 = -1 accepted); the model
    with its runtime parameters at those values must pass every check the file passes (here: a positive
    mass), exit 2, nothing written."""
    model = ROOT / "models" / "planar2_elastic.yaml"
    for option, value, who in (("--plant-param", "m2=-1", "plant"), ("--controller-param", "m2=0", "controller")):
        out = tmp_path / who
        assert main(["simulate", str(model), option, value, "-o", str(out), "--no-plots", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"the {who}'s runtime parameters" in err and "mass must be positive" in err, err
        assert "planar2_elastic.yaml:27" in err and not out.exists()


def test_a_legal_255_byte_output_directory_is_built_into(tmp_path, capsys):
    """Issue 43 item 14: a directory name of 255 bytes is legal, but its staging sibling
    '.<name>.vsagen-staging' is not: the sibling is then named by the name's sha256."""
    out = tmp_path / ("d" * 255)
    for _ in range(2):  # built, then rebuilt through the retired sibling
        assert main(["build", str(ROOT / "models" / "planar2_rigid.yaml"), "-o", str(out)]) == 0
    assert (out / "planar2_rigid.c").is_file() and sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_the_outside_rerun_of_issue_43(tmp_path, capsys):
    """What the hostile-input re-run from outside found, each a message (exit 2) now:
    - a committed manifest.json -> /dev/zero made `build -o out --casadi` read 2.2 GB (MemoryError); a FIFO
      hung it: the writer reads back only regular files, no link followed, within a size limit;
    - a FIFO as a model file hung `info`: inputs are opened without waiting and must be regular files;
    - --seed -1 made numpy tracebacks in `check` and `excite`;
    - a stiffness of 1e-15 (inside the door) made a broadcasting traceback in the cross-check;
    - 4000 parameters took minutes (the names were rebuilt for every expression): linear now, and at most 1000."""
    import os
    model = ROOT / "models" / "planar2_rigid.yaml"
    out = tmp_path / "out"
    assert main(["build", str(model), "-o", str(out), "--casadi"]) == 0
    (out / "manifest.json").unlink()
    (out / "manifest.json").symlink_to("/dev/zero")
    for extra in ([], ["--force"]):
        assert main(["build", str(model), "-o", str(out), "--casadi", *extra]) == 2
        assert "manifest.json" in capsys.readouterr().err
    fifo = tmp_path / "m.yaml"
    os.mkfifo(fifo)
    assert main(["info", str(fifo)]) == 2
    assert "is not a regular file" in capsys.readouterr().err
    for argv in (["check", str(model), "--seed", "-1"], ["excite", str(ROOT / "models" / "planar2_elastic.yaml"),
                                                          "-o", str(tmp_path / "x.yaml"), "--seed", "-1"]):
        with pytest.raises(SystemExit) as stopped:
            main(argv)
        assert stopped.value.code == 2 and "must be in [0, 2^63 - 1], got -1" in capsys.readouterr().err
    soft = tmp_path / "soft.yaml"
    soft.write_text((ROOT / "models" / "planar2_elastic.yaml").read_text().replace(
        "stiffness: [800.0, 500.0]", "stiffness: [1e-15, 1e-15]"))
    assert main(["build", str(soft), "-o", str(tmp_path / "soft")]) == 2
    assert "a coupling is negligible at the engine's rank tolerance" in capsys.readouterr().err
    many = tmp_path / "many.yaml"
    source = model.read_text()
    assert "parameters:\n" in source
    many.write_text(source.replace("parameters:\n", "parameters:\n" + "".join(f"  p{k}: 2.0*{k}\n"
                                                                               for k in range(1001)), 1))
    assert main(["info", str(many)]) == 2
    assert "more than 1000 parameters" in capsys.readouterr().err
