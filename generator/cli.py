"""cli stage: `vsagen build | check | info | simulate | retime | import-urdf | firmware-report`.

Exit codes: 0 ok, 1 a check failed, 2 bad input (one clear message, nothing written).
May import: errors, version, spec, dynamics, linearize, families, laws, emit, verify, tools, api.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import signal
import sys
from pathlib import Path

from .errors import Terminated, UserError, interruption, pending_interruption
from .version import __version__


def _load(path: str):
    from .api import load_model
    return load_model(path)


def cmd_build(args: argparse.Namespace) -> int:
    from .api import build, default_directory
    from .families.float_accuracy import float_warning
    from .families.modes import rate_warning
    model = _load(args.model)
    directory = Path(args.output) if args.output else default_directory(model)
    rendered = build(model, directory, args.precision, force=args.force, casadi=args.casadi)
    print(f"{model.spec.name}: wrote {len(rendered.files)} files to {directory} ({rendered.precision})")
    for note in model.notes:
        print(f"  note: {note}")
    warning = rate_warning(model.modes, model.spec.control_rate, "the control rate", model.has("controller_continuous"))
    if warning:
        print(f"  {warning}")
    if rendered.precision == "float":
        few = float_warning(json.loads(rendered.as_dict()["manifest.json"])["float_accuracy"])
        if few:
            print(f"{model.spec.name}: {few}", file=sys.stderr)
    return 0


@contextlib.contextmanager
def native_stdout_to_stderr():
    """Send what native code writes to standard output (LAPACK's "** On entry to ..." lines) to
    standard error, so that standard output holds only the JSON report."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def cmd_check(args: argparse.Namespace) -> int:
    from .api import check
    from .verify.check import format_table
    failed = False
    report = {}
    if args.output and (len(args.models) != 1 or args.changed):
        raise UserError(f"option --output: the directory of one build; {len(args.models)} models given",
                        hint="Check one model with --output DIR, or several under --root.")
    paths, orphans = args.models, ()
    if args.changed:
        from .verify.changes import changed_models
        changes = changed_models(args.models, Path(args.models_dir), Path(args.root))
        for note in changes.skipped:
            print(f"note: {note}", file=sys.stderr)
        for orphan in changes.orphans:
            print(f"vsagen: check failed: {orphan}", file=sys.stderr)
        paths, orphans = [str(m) for m in changes.models], changes.orphans
        failed = bool(orphans)
    elif not args.models:
        raise UserError("check: no model files given", hint="vsagen check models/*.yaml")
    with native_stdout_to_stderr() if args.json else contextlib.nullcontext():
        for path in paths:
            model = _load(path)
            directory = Path(args.output) if args.output else Path(args.root) / model.spec.name
            results = check(model, directory, seed=args.seed, samples=args.samples)
            failed |= not all(r.passed for r in results)
            if args.json:
                report[model.spec.name] = [r.__dict__ for r in results]
            else:
                print(format_table(model.spec.name, results))
    if args.json:
        print(json.dumps(dict(report, **({"orphaned_outputs": list(orphans)} if orphans else {})), indent=2))
    else:
        print("all checks passed" if not failed else "CHECKS FAILED")
    return 1 if failed else 0


def cmd_info(args: argparse.Namespace) -> int:
    from .laws import build_model
    from .spec.schema import load_spec
    from .spec.uncertainty import merge_uncertainty, parse_uncertainty_option
    from .tools.info import describe
    spec = load_spec(Path(args.model))
    if args.uncertainty is not None:  # validated before the build
        overrides = parse_uncertainty_option(args.uncertainty)
        spec = dataclasses.replace(spec, uncertainty=merge_uncertainty(spec, overrides))
    model = build_model(spec)
    print(describe(model))
    if args.margins:
        from .tools.margins import margin_lines
        print("\n".join(margin_lines(model)))
    return 0


def _joint_list(text: str | None) -> tuple[str, ...]:
    return tuple(name.strip() for name in text.split(",") if name.strip()) if text else ()


def cmd_import_urdf(args: argparse.Namespace) -> int:
    from .emit.writer import write_file
    from .spec.urdf_import import import_urdf
    output = Path(args.output)
    text = import_urdf(Path(args.urdf), args.family, args.name, tuple(args.lock), _joint_list(args.elastic),
                       _joint_list(args.vsa), args.stiffness_model, args.transmission, args.rate, args.mode_hz)
    write_file(text, output, force=args.force)
    print(f"wrote {output}")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from .tools.identification.command import identify_command
    if args.seed < 0:
        raise UserError("option --seed: must not be negative")
    return identify_command(_load(args.model), Path(args.data), Path(args.output) if args.output else None,
                            args.window, args.noise, args.seed, args.force)


def cmd_excite(args: argparse.Namespace) -> int:
    from .tools.identification.command import excite_command
    return excite_command(_load(args.model), Path(args.output) if args.output else None, args.harmonics, args.period,
                          args.periods, args.seed, args.force)


def cmd_firmware_report(args: argparse.Namespace) -> int:
    """Cross-build for Cortex-M, run under qemu, print flash, RAM, stack and instruction counts."""
    import tempfile

    from .tools.firmware import FirmwareError, default_firmware_dir, report, toolchain_missing
    missing = toolchain_missing()
    if missing:
        raise UserError(missing)
    models = [_load(path) for path in args.models]
    firmware_dir = Path(args.firmware_dir) if args.firmware_dir else default_firmware_dir()
    with tempfile.TemporaryDirectory(prefix="vsagen-fw-") as tmp:
        try:
            print(report(models, tuple(args.targets.split(",")), Path(args.workdir or tmp), firmware_dir,
                         all_functions=not args.controller_only))
        except FirmwareError as exc:
            print(f"vsagen: firmware build or run failed:\n{exc}", file=sys.stderr)
            return 1
    return 0


def cmd_retime(args: argparse.Namespace) -> int:
    from .tools.retime import retime_command
    return retime_command(_load(args.model), Path(args.jets) if args.jets else None, Path(args.output), args.margin,
                          args.check, args.force)


def cmd_simulate(args: argparse.Namespace) -> int:
    from .tools.simulate import simulate_command
    return simulate_command(args)


def cmd_robustness(args: argparse.Namespace) -> int:
    from .tools.robustness.command import robustness_command
    return robustness_command(args)


MAX_CHECK_SAMPLES = 1000  # points per check: 50 times the default; each costs every function's evaluation


def _sample_count(text: str) -> int:
    value = int(text)
    if not 1 <= value <= MAX_CHECK_SAMPLES:
        raise argparse.ArgumentTypeError(f"must be in [1, {MAX_CHECK_SAMPLES}], got {value}")
    return value


def _check_arguments(check: argparse.ArgumentParser) -> None:
    """The options of `vsagen check`."""
    check.add_argument("models", nargs="*", help="model files (with --changed: any changed files)")
    check.add_argument("--changed", action="store_true", help="the arguments are changed files (the pre-commit "
                       "hook): check the models they belong to (a model file, or a file of its build under --root) "
                       "and fail on a build whose model file no longer exists")
    check.add_argument("--models-dir", default="models", help="with --changed: where the model files are "
                       "(default models)")
    check.add_argument("--root", default="generated", help="the directory holding one build per model, "
                       "<root>/<model>/, as `vsagen build` writes without -o (default generated)")
    check.add_argument("-o", "--output", metavar="DIR", help="the directory `vsagen build MODEL -o DIR` wrote (one "
                       "model)")
    check.add_argument("--json", action="store_true", help="machine-readable report")
    from .tools.identification.arguments import seed
    check.add_argument("--seed", type=seed, default=0)
    check.add_argument("--samples", type=_sample_count, default=20,
                       help=f"random points per check (1 to {MAX_CHECK_SAMPLES})")
    check.set_defaults(run=cmd_check)


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="vsagen", description=(
        "Symbolic-to-C code generation of control laws for robots with elastic joints and variable stiffness "
        "actuators. Exit codes: 0 ok, 1 a check failed, 2 bad input."))
    top.add_argument("--version", action="version", version=f"vsagen {__version__}")
    sub = top.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="generate C code for a model")
    build.add_argument("model")
    build.add_argument("-o", "--output", help="output directory (default generated/<model>/)")
    build.add_argument("--precision", choices=("double", "float"), help="override the model's precision")
    build.add_argument("--casadi", action="store_true", help="also write each function serialized "
                       "(<model>_<function>.casadi, casadi.Function.load reads it) and the loader <model>_casadi.py")
    build.add_argument("--force", action="store_true",
                       help="replace an output directory that holds files vsagen did not write")
    build.set_defaults(run=cmd_build)
    _check_arguments(sub.add_parser("check", help="regenerate, diff, compile strictly and verify numerically"))
    info = sub.add_parser("info", help="layout and operation counts of a model")
    info.add_argument("model")
    info.add_argument("--uncertainty", metavar="KEY=VALUE,...", help="override the model's uncertainty section, "
                      "e.g. mass=0.2,stiffness=0.1,params.m2=1.2:1.8 (relative half-widths; com in m; an interval "
                      "LO:HI per runtime parameter), and print the result")
    info.add_argument("--margins", action="store_true", help="also the law's stability margins: per uncertain "
                      "quantity the factor range keeping the linearized sampled loop stable at the experiment's rest "
                      "configurations (eigenvalues and bisection, no simulation; seconds: 12 s on panda_elastic)")
    info.set_defaults(run=cmd_info)
    from .tools.simulate.arguments import add_arguments
    simulate = sub.add_parser("simulate", help="closed loop: the generated C controller against an accurately "
                              "integrated plant; plots, CSV and a summary")
    add_arguments(simulate)
    simulate.set_defaults(run=cmd_simulate)
    from .tools.robustness.arguments import add_arguments as add_robustness_arguments
    add_robustness_arguments(sub.add_parser("robustness", help="Monte Carlo of the closed loop in C over the model's "
                             "uncertainty (corners first), on Dask: stable fraction, errors, saturation, the worst plant")
                             ).set_defaults(run=cmd_robustness)
    retime = sub.add_parser("retime", help="check a reference's feedforward against the model's limits and slow it "
                            "down uniformly until it fits; writes the retimed jets as CSV")
    retime.add_argument("model")
    retime.add_argument("--jets", metavar="CSV", help="the reference as jets (t, q_d1, dq_d1, ...; default: the "
                        "experiment's)")
    retime.add_argument("-o", "--output", default=".", help="directory for <model>_retimed.csv (default .)")
    retime.add_argument("--margin", type=float, default=0.0, help="keep the peak at (1 - margin) of the limits")
    retime.add_argument("--check", action="store_true", help="only report; exit 1 when a limit is violated")
    retime.add_argument("--force", action="store_true", help="replace a <model>_retimed.csv vsagen did not write")
    retime.set_defaults(run=cmd_retime)
    from .tools.identification.arguments import add_excite_arguments, add_identify_arguments
    add_identify_arguments(sub.add_parser("identify", help="least-squares estimates of the runtime parameters from "
                                          "a logged run; writes them as a runtime_parameters snippet")
                           ).set_defaults(run=cmd_identify)
    add_excite_arguments(sub.add_parser("excite", help="a Fourier-series excitation that minimizes the link "
                                        "regressor's condition number within the ranges; writes an experiment file")
                         ).set_defaults(run=cmd_excite)
    urdf = sub.add_parser("import-urdf", help="write a model YAML from a URDF")
    urdf.add_argument("urdf")
    urdf.add_argument("--family", required=True, choices=("rigid", "elastic", "vsa", "antagonistic", "mixed"))
    urdf.add_argument("--stiffness-model", choices=("direct", "second_order"),
                      help="vsa: k = tau_k (direct, default) or k'' = beta + gamma tau_k (second_order)")
    urdf.add_argument("--transmission", choices=("exponential", "quadratic", "cubic"),
                      help="antagonistic: the transmission preset (default exponential)")
    urdf.add_argument("--elastic", metavar="J1,J2", help="mixed: the elastic joints (URDF or model names)")
    urdf.add_argument("--vsa", metavar="J3", help="mixed: the variable-stiffness joints (k = tau_k)")
    urdf.add_argument("--rate", type=float, default=1000.0,
                      help="the control rate (Hz) written to control.rate; the placeholder stiffnesses put every "
                           "joint's mode where it serves it (default 1000)")
    urdf.add_argument("--mode-hz", type=float, help="the placeholder modes' frequency, Hz (default 0.5 x 0.3 x rate "
                                                    "in rad/s: 23.9 Hz at 1 kHz)")
    urdf.add_argument("-o", "--output", required=True)
    urdf.add_argument("--name", help="model name (default: the URDF robot name)")
    urdf.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="treat JOINT as fixed at zero (its link's inertia is kept); repeatable")
    urdf.add_argument("--force", action="store_true", help="overwrite an existing output file")
    urdf.set_defaults(run=cmd_import_urdf)
    fw = sub.add_parser("firmware-report", help="Cortex-M builds under qemu: flash, RAM, stack, instructions per call")
    fw.add_argument("models", nargs="+")
    fw.add_argument("--targets", default="m4f,m7", help="comma-separated: m4f (float, mps2-an386), m7 (double, mps2-an500)")
    fw.add_argument("--workdir", help="keep the builds here (default: a temporary directory)")
    fw.add_argument("--firmware-dir", help="directory with main.c, startup.c, mps2.ld (default: firmware/)")
    fw.add_argument("--controller-only", action="store_true",
                    help="compile only controller/computed_torque (faster; stack figures for those only)")
    fw.set_defaults(run=cmd_firmware_report)
    return top


SIGPIPE_STATUS = 141  # 128 + SIGPIPE: the status of a shell command whose reader closed the pipe


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so that the interpreter's final flush of what is still
    buffered for the closed pipe raises nothing."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


PATH_OPTIONS = ("output", "root", "models_dir", "workdir", "firmware_dir", "jets", "urdf", "experiment")


def _no_empty_paths(args: argparse.Namespace) -> None:
    """An empty path option (`-o ''`) is refused: it silently meant the default directory."""
    for name in PATH_OPTIONS:
        if getattr(args, name, None) == "":
            raise UserError(f"option --{name.replace('_', '-')}: an empty path", hint="Give a directory or file name.")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        _no_empty_paths(args)
        return args.run(args)
    except UserError as exc:
        print(f"vsagen: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`vsagen info m.yaml | head -3`): stop quietly, as cat does
        _silence_stdout()
        return SIGPIPE_STATUS
    except OSError as exc:  # a file or directory the user named cannot be read or written
        print(f"vsagen: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2


TERMINATED_STATUS, INTERRUPTED_STATUS = 143, 130  # 128 + SIGTERM, 128 + SIGINT


def _terminated(signum, frame) -> None:
    """SIGTERM (a CI job cancelled, a timeout) unwinds like Ctrl-C: every `with` block closes, so the
    temporary directories of a check or a simulation (18 MB for a large model) are removed. Recorded
    (`errors.interruption`), as Ctrl-C's is: the plant's integrator swallows what is raised inside it."""
    error = interruption(Terminated)
    if error is not None:  # (None: inside `errors.deferred_interruptions`, which raises it at its end)
        raise error


def _interrupted(signum, frame) -> None:
    """SIGINT (Ctrl-C): Python's KeyboardInterrupt, recorded (and deferred) as SIGTERM's is."""
    error = interruption(KeyboardInterrupt)
    if error is not None:
        raise error


def run() -> None:
    """The console entry point (`vsagen`, `python -m vsagen`): `main`'s status as the exit status.
    After a build the interpreter's teardown is skipped, once stdout and stderr are flushed: its files
    are written and closed and its children reaped by then, and freeing the derivation's SX graphs
    would take 40 ms of the Panda elastic's 0.9 s."""
    signal.signal(signal.SIGTERM, _terminated)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # (not where the shell ignores it: `cmd &`)
        signal.signal(signal.SIGINT, _interrupted)
    try:
        status = main()
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM through `_terminated`: temporary directories are gone
        sys.exit(TERMINATED_STATUS if isinstance(exc, Terminated) else INTERRUPTED_STATUS)
    except Exception:  # noqa: BLE001 - an interruption raised inside native code comes back as its failure
        kind = pending_interruption()  # (CasADi's DM.__array__: "SystemError: ... returned a result with an
        if kind is None:               # exception set"): the signal's exit status, not a traceback
            raise
        sys.exit(TERMINATED_STATUS if issubclass(kind, Terminated) else INTERRUPTED_STATUS)
    if sys.argv[1:2] == ["build"]:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError):  # a reader that went away (`vsagen build m.yaml | head -0`)
                stream.flush()
        os._exit(status)
    sys.exit(status)
