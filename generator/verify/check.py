"""check stage: is generated/<model>/ current, does it compile strictly, is it numerically right?

1. the committed files equal a fresh rendering byte for byte (nothing is compiled or loaded
   otherwise; the model file passed the spec's free-text rule before this stage runs);
2. the C compiles with ``-std=c99 -Wall -Wextra -Wpedantic -Werror`` (float: also
   ``-Wdouble-promotion -Wfloat-conversion``);
3. at seeded random points inside the declared ranges, every compiled function equals the
   CasADi graph it was printed from (double ≤ 1e-12 relative), also when loaded back through
   ``casadi.external``; the float build within a multiple of the rounding spread that
   Monte-Carlo arithmetic measures at each input (`rounding`);
4. family consistency checks (`consistency`) on the compiled code;
5. the flat API of every function returns 0 at in-domain samples, in both precisions.

Relative error here is max|a − b| / max(1, max|b|).
"""

from __future__ import annotations

import difflib
import json
import os
import stat
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..emit.codegen import RenderedOutput, render
from ..errors import printable
from ..families.model import BuiltModel
from ..laws.estimation import STEP
from ..laws.state_estimator import STEP as ESTIMATOR_STEP
from ..laws.sampled import CONTINUOUS
from ..families.samples import arguments, evaluate
from ..progress import bar
from ..spec.files import escaping_link
from ..spec.sampling import Sampler
from .ccompile import CompileError, Library, compile_all
from .compensation import compensation
from .consistency import CONSISTENCY, kinematics
from .observer import observer
from .plant import plant
from .regressors import regressors
from .results import CheckResult, measured, relative_error, worst
from .rounding import float_checks, stated_checks
from .estimation import estimation
from .laws import laws
from .sampled import sampled
from .state_estimator import state_estimator
from .zero_dynamics import zero_dynamics

DOUBLE_TOLERANCE = 1e-12


def _regular(path: Path) -> bool:
    """A regular file itself, not through a link (a committed link could point at secrets)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


DIFF_LINE = 200  # characters of a diff line shown (a .casadi file is one line of 20 kB)


def _shortened(line: str) -> str:
    return line if len(line) <= DIFF_LINE else f"{line[:DIFF_LINE]}… ({len(line) - DIFF_LINE} more characters)"


def stale_check(rendered: RenderedOutput, directory: Path, model_path: str) -> CheckResult:
    """Byte-for-byte comparison, with a diff and the command that fixes a difference. Only regular
    files are read, at most one byte past the expected length: a symbolic link, a device or a FIFO
    in the directory (or the directory as a link) is reported, never followed."""
    name = f"{directory} is current"
    fix = f"run: vsagen build {model_path}" + (f" -o {directory}" if directory.name else "")
    if directory.is_symlink():
        return CheckResult(name, False, detail=f"{directory} is a symbolic link; it is not read. {fix}")
    link = escaping_link(directory)
    if link is not None:
        return CheckResult(name, False, detail=f"{directory} is reached through the symbolic link {link}, whose "
                                               f"target is outside the working directory; it is not read. {fix}")
    if not directory.is_dir():
        return CheckResult(name, False, detail=f"{directory} does not exist; {fix}")
    expected = rendered.as_dict()
    entries = {p.name: p for p in directory.iterdir()}
    problems = [f"{f} is not a regular file (not read)" for f in sorted(entries) if not _regular(entries[f])]
    present = {f for f, p in entries.items() if _regular(p)}
    problems += [f"unexpected file {f}" for f in sorted(present - set(expected))]
    problems += [f"missing file {f}" for f in sorted(set(expected) - set(entries))]
    diffs = []
    for filename in sorted(set(expected) & present):
        wanted = expected[filename].encode("utf-8")
        descriptor = os.open(directory / filename, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        with os.fdopen(descriptor, "rb") as committed:  # bounded: a longer file differs anyway
            actual = committed.read(len(wanted) + 1)
        if actual != wanted:
            problems.append(f"{filename} differs")
            diff = difflib.unified_diff(
                actual.decode("utf-8", "replace").splitlines(), expected[filename].splitlines(),
                f"{directory / filename} (committed)", f"{filename} (regenerated)", lineterm="", n=1)
            diffs.extend(_shortened(printable(line)) for line in list(diff)[:40])  # committed text is untrusted
    if not problems:
        return CheckResult(name, True)
    return CheckResult(name, False, detail="; ".join(problems) + f". {fix}\n" + "\n".join(diffs))


def _compile(rendered: list[RenderedOutput], model: str, workdir: Path) -> list[tuple[CheckResult, Library | None]]:
    """Each rendering written to workdir/<precision>/ and compiled strictly, the compilers side by side."""
    jobs = []
    for output in rendered:
        target = workdir / output.precision
        target.mkdir(parents=True, exist_ok=True)
        for filename, text in output.files:
            (target / filename).write_text(text, encoding="utf-8")
        jobs.append((target / f"{model}.c", output.precision, target / f"lib{model}.so"))
    out = []
    for output, built in zip(rendered, compile_all(jobs)):
        name = f"strict compile ({output.precision})"
        if isinstance(built, CompileError):
            out.append((CheckResult(name, False, detail=str(built)), None))
            continue
        manifest = json.loads((workdir / output.precision / "manifest.json").read_text())
        out.append((CheckResult(name, True), Library(built, manifest)))
    return out


def numeric_checks(model: BuiltModel, library: Library, sampler: Sampler, samples: int,
                   tolerance: float) -> list[CheckResult]:
    results = []
    for generated in model.functions:
        largest = 0.0
        for _ in range(samples):
            # rounded to the library's precision first, so only its arithmetic is compared
            args = arguments(model, generated, sampler, library.dtype)
            expected = evaluate(generated.function, args)
            actual = library.call(generated.name, *args)
            largest = worst([largest] + [relative_error(a, e) for a, e in zip(actual, expected)])
        results.append(measured(f"C {generated.name} = CasADi graph", largest, tolerance))
    return results


def flat_status_checks(model: BuiltModel, library: Library, sampler: Sampler, samples: int,
                       label: str = "C") -> CheckResult:
    """What firmware sees: every function's flat API returns 0 at in-domain samples (a domain or
    convergence status there means the generated code fails on inputs the model declares valid)."""
    failing = []
    for generated in model.functions:
        statuses = []
        for _ in range(samples):
            args = arguments(model, generated, sampler, library.dtype)
            status, _ = library.call_flat(generated.name, *args)
            if status != 0:
                statuses.append((status, args))
        if statuses:
            status, args = statuses[0]
            point = ", ".join(f"{name} = {np.round(a, 6).tolist()}" for (name, _, _), a in zip(generated.inputs, args))
            failing.append(f"{generated.name}_flat returned {status} in {len(statuses)} of {samples} calls, e.g. "
                           f"at {point}")
    return CheckResult(f"{label} flat API returns 0 at in-domain samples", not failing,
                       detail="\n".join(failing) or None)


def external_checks(model: BuiltModel, library_path: Path, sampler: Sampler, samples: int) -> list[CheckResult]:
    """`casadi.external` loads the library and every function matches its original."""
    results = []
    for generated in model.functions:
        symbol = f"{model.spec.name}_{generated.name}"
        try:
            loaded = ca.external(symbol, str(library_path))
        except RuntimeError as exc:
            results.append(CheckResult(f"casadi.external {generated.name}", False, detail=str(exc).splitlines()[0]))
            continue
        largest = 0.0
        for _ in range(samples):
            args = arguments(model, generated, sampler)
            expected = evaluate(generated.function, args)
            largest = worst([largest] + [relative_error(a, e) for a, e in zip(evaluate(loaded, args), expected)])
        results.append(measured(f"casadi.external {generated.name} = CasADi graph", largest, DOUBLE_TOLERANCE))
    return results


def _double_stages(model: BuiltModel, workdir: Path, seed: int, samples: int) -> list:
    """The checks of the double build that apply to `model`, in order: (name, check of the library)."""
    spec, extra = model.spec, model.extra_state

    def sampler(offset: int) -> Sampler:
        return Sampler(spec, seed + offset, extra)
    stages = [("numeric", lambda lib: numeric_checks(model, lib, sampler(0), samples, DOUBLE_TOLERANCE)),
              ("casadi.external", lambda lib: external_checks(model, workdir / "double" / f"lib{spec.name}.so",
                                                              sampler(1), max(3, samples // 4))),
              ("consistency", lambda lib: CONSISTENCY[spec.family](lib, model, sampler(2), samples))]
    optional = [(model.has(CONTINUOUS), "sampled", lambda lib: sampled(lib, model, sampler(8), samples)),
                (model.zero_dynamics is not None, "zero dynamics", lambda lib: zero_dynamics(lib, model)),
                (model.has("observer_step"), "observer", lambda lib: observer(lib, model, sampler(9), samples)),
                (spec.compensate_load and model.has("psi"), "compensation",
                 lambda lib: compensation(lib, model, sampler(10), samples)),
                (model.has("plant_dynamics"), "plant", lambda lib: plant(lib, model, sampler(7), samples)),
                (model.has("jacobian"), "kinematics", lambda lib: kinematics(lib, model, sampler(6), samples)),
                (bool(model.laws), "laws", lambda lib: laws(lib, model, sampler(12), samples)),
                (model.has(STEP), "estimation", lambda lib: estimation(lib, model, sampler(13), samples)),
                (model.has(ESTIMATOR_STEP), "state estimator",
                 lambda lib: state_estimator(lib, model, sampler(14), samples))]
    stages += [(name, check) for applies, name, check in optional if applies]
    return stages + [("regressors", lambda lib: regressors(lib, model, sampler(11), samples)),
                     ("flat API", lambda lib: [flat_status_checks(model, lib, sampler(4), samples)])]


def _float_stages(model: BuiltModel, rendered: RenderedOutput, seed: int, samples: int) -> list:
    spec, extra = model.spec, model.extra_state
    stated = json.loads(rendered.as_dict()["manifest.json"])["float_accuracy"]
    return [("float", lambda lib: float_checks(model, lib, Sampler(spec, seed + 3, extra), samples, seed)),
            ("float accuracy as stated", lambda lib: stated_checks(model, lib, stated)),
            ("float flat API", lambda lib: [flat_status_checks(model, lib, Sampler(spec, seed + 5, extra), samples,
                                                               "C float")])]


def run_checks(model: BuiltModel, directory: Path, model_path: str, seed: int = 0, samples: int = 20) -> list[CheckResult]:
    """Every check of DESIGN.md section 5 that applies to `model`'s family (a progress bar on a terminal)."""
    spec = model.spec
    rendered = render(model, casadi=(directory / f"{spec.name}_casadi.py").is_file())  # built with --casadi
    results = [stale_check(rendered, directory, model_path)]
    if not results[0].passed:  # nothing is compiled or loaded unless the output is a fresh rendering
        return results + [CheckResult("compile, load and numeric checks", False,
                                      detail="not run: the output directory is not a fresh rendering of the model")]
    with tempfile.TemporaryDirectory(prefix="vsagen-check-") as tmp:
        workdir = Path(tmp)
        stages = {"double": _double_stages(model, workdir, seed, samples), "float": _float_stages(model, rendered, seed, samples)}
        with bar(2 + sum(len(s) for s in stages.values()), f"checking {spec.name}", "check") as shown:
            shown.note("compile double and float")
            both = {precision: render(model, precision) if precision != rendered.precision else rendered
                    for precision in ("double", "float")}
            builds = {}
            for precision, (result, library) in zip(both, _compile(list(both.values()), spec.name, workdir)):
                results.append(result)
                builds[precision] = library
                shown.advance()
            for precision, library in builds.items():
                for name, check in stages[precision]:
                    shown.note(name)
                    if library is not None:
                        results += check(library)
                    shown.advance()
    return results


def format_table(model_name: str, results: list[CheckResult]) -> str:
    width = max(len(r.name) for r in results)
    lines = [f"{model_name}:", f"  {'check'.ljust(width)}  {'error':>10}  {'tolerance':>10}  result"]
    for r in results:
        error = f"{r.error:10.2e}" if r.error is not None else " " * 10
        tol = f"{r.tolerance:10.1e}" if r.tolerance is not None else " " * 10
        lines.append(f"  {r.name.ljust(width)}  {error}  {tol}  {'ok' if r.passed else 'FAIL'}")
        if not r.passed and r.detail:
            lines.extend("      " + line for line in r.detail.splitlines())
    return "\n".join(lines)
