"""The Panda against its strongest peers, timed in one process per set of compiler flags.

Peers, each computing vsagen's quantity (checked numerically before timing):
- the cpin route: Pinocchio's algorithms on casadi::SX, C by CasADi's code generator (`cpin_peer`);
- Pinocchio's numeric C++ (the pin wheel's library and headers), as a release build;
- SymForce's M(q) (its C++ code generator) where symforce imports (`symforce_peer`).

Every C and C++ source is compiled with the same flags, once with FLAG_SETS[0] = -O3 -DNDEBUG and
once with -march=native added; one harness binary per flag set calls all peers on the same seeded
inputs, REPEATS rounds that each time a batch of CALLS calls of every function in turn
(interleaved, so a noisy neighbour hits all peers alike), and reports the median batch.
The time of one of these straight-line functions depends on where the linker puts it (measured:
the same objects linked in another order moved vsagen's bias from 0.20 to 0.28 µs and cpin's RNEA
from 0.28 to 0.32 µs), so the harness is linked LAYOUTS times, each with the objects in a rotated
order behind padding of a different size, and every time is the median over the layouts.
Ratios are vsagen's time over the peer's, both from the same binaries.
"""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

import casadi as ca
import cpin_peer
import numpy as np
import pinocchio_peer
import symforce_peer
from vsagen.emit.codegen import render
from vsagen.emit.writer import write_output
from vsagen.families import build_model
from vsagen.spec.schema import load_spec

ROOT = Path(__file__).resolve().parent.parent
FLAG_SETS = (("-O3", "-DNDEBUG"), ("-O3", "-DNDEBUG", "-march=native"))
RIGID = ("forward_dynamics", "mass_matrix", "inverse_dynamics", "bias")
ELASTIC = ("dynamics", "alpha", "alpha_and_decoupling", "alpha_decoupling")
TWO_CALLS = {"alpha_and_decoupling": ("alpha", "decoupling")}  # a row timed as the sum of two calls
LAYOUTS = 5
PAD = "__attribute__((used)) void vsagen_bench_pad(void) {{ __asm__(\".skip {size}\"); }}\n"
PIN = {"forward_dynamics": "pin_aba", "mass_matrix": "pin_crba", "inverse_dynamics": "pin_rnea", "bias": "pin_nle"}

MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef int (*fn_t)(const double**, double**, void*, double*, int);
%(declarations)s
int pin_load(const char*);
static double w[1 << 20];
static long long iw[1 << 14];
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}
typedef struct {
  const char* name; fn_t f; int n_in; int in_sizes[4]; double in[4][64]; double out[4][64]; double t[64];
} entry;
static entry table[] = {
%(table)s
};
int main(int argc, char** argv) {
  const int count = sizeof table / sizeof table[0];
  int e, i, j, r, k;
  double sink = 0;
  if (argc != 2 || pin_load(argv[1]) <= 0) { fprintf(stderr, "usage: %%s model.bin\n", argv[0]); return 2; }
  for (e = 0; e < count; ++e) {
    srand(1);
    for (i = 0; i < table[e].n_in; ++i)
      for (j = 0; j < table[e].in_sizes[i]; ++j) table[e].in[i][j] = (double)rand() / RAND_MAX - 0.5;
  }
  for (r = 0; r < REPEATS; ++r)
    for (e = 0; e < count; ++e) {
      const double* arg[4] = {table[e].in[0], table[e].in[1], table[e].in[2], table[e].in[3]};
      double* res[4] = {table[e].out[0], table[e].out[1], table[e].out[2], table[e].out[3]};
      double t0;
      if (r == 0) for (k = 0; k < CALLS / 10; ++k) table[e].f(arg, res, iw, w, 0);
      t0 = now();
      for (k = 0; k < CALLS; ++k) { table[e].in[0][0] += 1e-9; table[e].f(arg, res, iw, w, 0); sink += res[0][0]; }
      table[e].t[r] = (now() - t0) / CALLS * 1e6;
    }
  for (e = 0; e < count; ++e) {
    qsort(table[e].t, REPEATS, sizeof(double), cmp);
    printf("%%s %%.5f %%g\n", table[e].name, table[e].t[REPEATS / 2], sink * 0.0);
  }
  return 0;
}
"""


def _vsagen(name: str, build: Path):
    model = build_model(load_spec(ROOT / "models" / f"{name}.yaml"))
    directory = build / "peers" / "vsagen" / name
    write_output(render(model), directory)
    return model, directory / f"{name}.c"


def _largest_difference(f: ca.Function, reference, rng, samples: int = 5) -> float:
    """max |f − reference| / (1 + |reference|) over seeded inputs in [−0.5, 0.5] (the harness's range);
    `reference` is any callable on f's inputs (a CasADi Function, Pinocchio, SymForce's Python)."""
    worst = 0.0
    for _ in range(samples):
        args = [rng.uniform(-0.5, 0.5, f.nnz_in(i)) for i in range(f.n_in())]
        a = np.array(f(*args)).reshape(-1, order="F")
        b = np.asarray(reference(*args), dtype=float).reshape(-1, order="F")
        worst = max(worst, float(np.max(np.abs(a - b) / (1 + np.abs(b)))))
    return worst


def _object(source: Path, command: list[str], build: Path, depends: bytes = b"", note: str = "") -> Path:
    """`source` compiled by `command` (compiler and flags), cached by the source, the command and
    `depends` (the text of a header it includes); `note` is printed when it has to compile."""
    key = hashlib.sha256(source.read_bytes() + depends + " ".join(command).encode()).hexdigest()[:12]
    obj = build / "peers" / "obj" / f"{source.stem}-{key}.o"
    if not obj.exists():
        if note:
            print(note, flush=True)
        obj.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([*command, "-w", "-c", str(source), "-o", str(obj) + ".tmp"], check=True)
        Path(str(obj) + ".tmp").rename(obj)
    return obj


def pinocchio_object(flags, build: Path) -> Path:
    """bench/pinocchio_kernels.cpp compiled with `flags` (about 3 minutes the first time)."""
    source = Path(__file__).resolve().parent / "pinocchio_kernels.cpp"
    command = ["g++", *flags, *pinocchio_peer.DEFINES, f"-I{pinocchio_peer.prefix() / 'include'}",
               "-I/usr/include/eigen3"]
    return _object(source, command, build,
                   note=f"compiling Pinocchio's kernels with {' '.join(flags)} (about 3 minutes, then cached) ...")


def _harness(entries: list[tuple[str, str, list[int]]], objects: list[Path], flags, build: Path, model_bin: Path,
             calls: int, repeats: int) -> dict:
    """{label: µs} for entries = [(label, C symbol, input sizes)], all timed in one process."""
    symbols = sorted({symbol for _, symbol, _ in entries})
    declarations = "\n".join(f"int {s}(const double**, double**, void*, double*, int);" for s in symbols)
    table = ",\n".join(f'  {{"{label}", {symbol}, {len(sizes)}, {{{", ".join(map(str, sizes))}}}}}'
                       for label, symbol, sizes in entries)
    directory = build / "peers" / ("harness-native" if "-march=native" in flags else "harness")
    directory.mkdir(parents=True, exist_ok=True)
    main = directory / "main.c"
    main.write_text(MAIN % {"declarations": declarations, "table": table})
    main_obj = _object(main, ["gcc", *flags, f"-DCALLS={calls}", f"-DREPEATS={repeats}"], build)
    p = pinocchio_peer.prefix()
    runs: dict[str, list[float]] = {}
    for layout in range(LAYOUTS):
        pad = directory / f"pad{layout}.c"
        pad.write_text(PAD.format(size=layout * 1344 % 4096 + 64 * layout))
        order = objects[layout % len(objects):] + objects[:layout % len(objects)]
        exe = directory / f"harness{layout}"
        subprocess.run(["g++", *flags, str(main_obj), str(_object(pad, ["gcc", "-O0"], build)), *map(str, order),
                        "-o", str(exe), f"-L{p / 'lib'}", f"-Wl,-rpath,{p / 'lib'}", "-lpinocchio_default",
                        "-lboost_serialization", "-lm"], check=True)
        out = subprocess.run([str(exe), str(model_bin)], check=True, capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.strip():
                runs.setdefault(line.split()[0], []).append(float(line.split()[1]))
    return {label: float(np.median(values)) for label, values in runs.items()}


def run(build: Path, calls: int, repeats: int) -> dict:
    """Operation counts, agreement and per-flag-set times of every peer on the Panda."""
    rng = np.random.default_rng(24)
    rigid, rigid_c = _vsagen("panda_rigid", build)
    elastic, elastic_c = _vsagen("panda_elastic", build)
    model_bin = build / "peers" / "panda.bin"
    model_bin.parent.mkdir(parents=True, exist_ok=True)
    pin_model = pinocchio_peer.model_from_spec(rigid.spec)
    pin_model.saveToBinary(str(model_bin))
    pin = cpin_peer.exported(model_bin, build)
    cpin = {**cpin_peer.rigid_functions(rigid.spec, pin), **cpin_peer.elastic_functions(elastic.spec, pin)}
    cpin_c = cpin_peer.emit(cpin, build / "peers" / "cpin_panda.c")
    ours = {g.name: g for g in rigid.functions if g.name in RIGID}
    ours |= {g.name: g for g in elastic.functions
             if g.name in ("dynamics", "alpha", "decoupling", "alpha_decoupling")}
    x = ca.SX.sym("x", 4 * elastic.spec.n)

    def stacked(alpha, q) -> ca.Function:  # [α; vec(Q)] of x, the form cpin's fused function has
        return ca.Function("stacked", [x], [ca.vertcat(alpha, ca.vec(q))])

    mine = {name: ours[name].function for name in RIGID + ("dynamics", "alpha")}
    mine |= {"alpha_decoupling": stacked(*ours["alpha_decoupling"].function(x)),
             "alpha_and_decoupling": stacked(ours["alpha"].function(x), ours["decoupling"].function(x))}
    theirs = cpin | {"alpha_and_decoupling": stacked(cpin["alpha"](x), cpin["decoupling"](x))}
    agreement = {name: _largest_difference(mine[name], theirs[name], rng) for name in RIGID + ELASTIC}
    agreement_pin = {name: _largest_difference(mine[name], reference, rng)
                     for name, reference in pinocchio_peer.numeric_references(pin_model).items()}
    symforce = symforce_peer.mass_matrix(rigid.spec, build / "peers" / "symforce")
    if "function" in symforce:
        agreement["symforce.mass_matrix"] = _largest_difference(mine["mass_matrix"], symforce["function"], rng)
    ops = {"vsagen": {name: ours[name].function.n_instructions() for name in ours},
           "cpin": {name: cpin[name].n_instructions() for name in cpin}}
    for side in ops.values():
        side["alpha_and_decoupling"] = side["alpha"] + side["decoupling"]
    n = rigid.spec.n
    sizes = {"forward_dynamics": [n, n, n], "mass_matrix": [n], "inverse_dynamics": [n, n, n], "bias": [n, n],
             "dynamics": [4 * n, n], "alpha": [4 * n], "decoupling": [4 * n], "alpha_decoupling": [4 * n]}
    entries = [(f"vsagen.{name}", f"panda_rigid_{name}", sizes[name]) for name in RIGID]
    entries += [(f"vsagen.{name}", f"panda_elastic_{name}", sizes[name])
                for name in ("dynamics", "alpha", "decoupling", "alpha_decoupling")]
    entries += [(f"cpin.{name}", f"cpin_{name}", sizes[name])
                for name in RIGID + ("dynamics", "alpha", "decoupling", "alpha_decoupling")]
    entries += [(f"pinocchio.{name}", PIN[name], sizes[name]) for name in RIGID]
    entries += [("pinocchio.aba_derivatives", "pin_aba_derivatives", sizes["forward_dynamics"])]
    sources = [rigid_c, elastic_c, cpin_c]
    if "source" in symforce:
        entries += [("symforce.mass_matrix", symforce["symbol"], sizes["mass_matrix"])]
    times = {}
    for flags in FLAG_SETS:
        objects = [_object(source, ["gcc", *flags], build) for source in sources] + [pinocchio_object(flags, build)]
        if "source" in symforce:
            objects.append(_object(symforce["source"], ["g++", *flags, "-std=c++17", "-I/usr/include/eigen3"], build,
                                   depends=symforce["header"].read_bytes()))
        times[" ".join(flags)] = _harness(entries, objects, flags, build, model_bin, calls, repeats)
    for t in times.values():
        for side in ("vsagen", "cpin"):
            for name, calls in TWO_CALLS.items():
                t[f"{side}.{name}"] = sum(t[f"{side}.{call}"] for call in calls)
    return {"ops": ops, "agreement": agreement, "agreement_pinocchio": agreement_pin, "times": times,
            "conventions": {name: pin[f"{name}_convention"] for name in ("aba", "crba")},
            "symforce": symforce["note"]}


LABELS = {"forward_dynamics": "forward dynamics q̈", "mass_matrix": "mass matrix M(q)",
          "inverse_dynamics": "inverse dynamics τ", "bias": "bias N(q, q̇)", "dynamics": "elastic dynamics ẋ",
          "alpha": "α(x)", "alpha_and_decoupling": "α(x) and Q(x), two calls each",
          "alpha_decoupling": "α(x) and Q(x) in one function each (vsagen's alpha_decoupling; cpin's, cse "
                              "across both)"}
TARGETS = {"forward_dynamics": 1.0, "mass_matrix": 1.0, "inverse_dynamics": 1.0, "bias": 1.0, "dynamics": 1.0,
           "alpha": 0.5, "alpha_and_decoupling": 0.5, "alpha_decoupling": 0.5}


def _fmt(v, digits=3) -> str:
    return f"{v:,}" if isinstance(v, int) else f"{v:.{digits}f}"


def tables(result: dict) -> list[str]:
    """Markdown: one table per family, then the acceptance targets of issue 24."""
    out = ["## The Panda against its strongest peers (one process per flag set)", "",
           f"µs per call, median over {LAYOUTS} link layouts of the median of the interleaved rounds "
           "(bench/peers.py); ops = `n_instructions` with cse. "
           "cpin: Pinocchio's algorithms on casadi::SX through CasADi's code generator (aba in Pinocchio's "
           f"{result['conventions']['aba']} convention, crba in its {result['conventions']['crba']} convention, "
           "the cheaper of each); pinocchio: its numeric C++ (release build). Every source is compiled with "
           "the flags of its column. agreement = max |vsagen − peer| / (1 + |peer|) on 5 seeded inputs.", ""]
    flag_sets = list(result["times"])
    for family, names in (("rigid", RIGID), ("elastic", ELASTIC)):
        head = ["quantity", "ops vsagen", "ops cpin", "agreement cpin"]
        if family == "rigid":
            head.append("agreement pinocchio")
        for flags in flag_sets:
            head += [f"µs vsagen ({flags})", "µs cpin", "vsagen / cpin"]
            if family == "rigid":
                head += ["µs pinocchio", "vsagen / pinocchio"]
        out += [f"### {family} family", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for name in names:
            cells = [LABELS[name], _fmt(result["ops"]["vsagen"][name]), _fmt(result["ops"]["cpin"][name]),
                     f"{result['agreement'][name]:.1e}"]
            if family == "rigid":
                cells.append(f"{result['agreement_pinocchio'][name]:.1e}")
            for flags in flag_sets:
                t = result["times"][flags]
                cells += [_fmt(t[f"vsagen.{name}"]), _fmt(t[f"cpin.{name}"]),
                          f"{t[f'vsagen.{name}'] / t[f'cpin.{name}']:.2f}×"]
                if family == "rigid":
                    cells += [_fmt(t[f"pinocchio.{name}"]), f"{t[f'vsagen.{name}'] / t[f'pinocchio.{name}']:.2f}×"]
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    if "symforce.mass_matrix" in result["times"][flag_sets[0]]:
        agreement = result["agreement"]["symforce.mass_matrix"]
        out += ["### SymForce M(q)", "", f"{result['symforce']}, C++ (Eigen) code generation, the Jacobian form of the "
                f"kinetic energy (bench/symforce_peer.py); agreement {agreement:.1e}.",
                "", "| flags | µs vsagen | µs SymForce | vsagen / SymForce |", "|---|---|---|---|"]
        for flags in flag_sets:
            t = result["times"][flags]
            out.append(f"| {flags} | {_fmt(t['vsagen.mass_matrix'])} | {_fmt(t['symforce.mass_matrix'])} | "
                       f"{t['vsagen.mass_matrix'] / t['symforce.mass_matrix']:.2f}× |")
        out.append("")
    else:
        out += [f"SymForce M(q): not measured ({result['symforce']}).", ""]
    out += ["### Targets (issue 24)", "", "| target | goal | " + " | ".join(flag_sets) + " | met |",
            "|---|---|" + "---|" * len(flag_sets) + "---|"]
    for name, goal in TARGETS.items():
        ratios = [result["times"][f][f"vsagen.{name}"] / result["times"][f][f"cpin.{name}"] for f in flag_sets]
        out.append(f"| {LABELS[name]} vs cpin | ≤ {goal:.1f}× | " + " | ".join(f"{r:.2f}×" for r in ratios)
                   + f" | {'yes' if max(ratios) <= goal else 'no'} |")
    ratios = [result["times"][f]["vsagen.alpha_decoupling"] / result["times"][f]["pinocchio.aba_derivatives"]
              for f in flag_sets]
    out.append("| α(x) and Q(x) vs Pinocchio's computeABADerivatives | ≤ 0.4× | "
               + " | ".join(f"{r:.2f}×" for r in ratios) + f" | {'yes' if max(ratios) <= 0.4 else 'no'} |")
    return out + [""]
