"""`make bench`: vsagen against the computer-algebra route, the straightforward CasADi script and
Pinocchio, for serial chains n = 1..7 (planar and spatial) and the Panda, rigid and elastic.

Prints the tables and writes bench/results.md (machine CPU and compilers included). Timings
come from C harnesses (median of REPEATS batches of CALLS calls); operation counts are
CasADi's `n_instructions` (sympy: `count_ops` after `cse`). Everything is seeded.

    python bench/run.py [--sizes 1-7] [--sympy-limit 60] [--calls 10000] [--repeats 7] [--quick] [--peers-only]

The last section (bench/peers.py) times the Panda against Pinocchio's algorithms generated
through CasADi (the cpin route) and Pinocchio's release build, all in one process per flag set.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import casadi  # noqa: E402
import casadi_script  # noqa: E402
import chains  # noqa: E402
import harness  # noqa: E402
import peers  # noqa: E402
import pinocchio_peer  # noqa: E402
import sympy  # noqa: E402
from vsagen import __version__  # noqa: E402
from vsagen.emit.codegen import render  # noqa: E402
from vsagen.emit.writer import write_output  # noqa: E402
from vsagen.families import build_model  # noqa: E402
from vsagen.spec.schema import load_spec  # noqa: E402

BUILD = HERE / "build"
TIMED = {"elastic": ("psi", "alpha", "decoupling", "feedforward", "controller"),
         "rigid": ("forward_dynamics", "inverse_dynamics", "mass_matrix", "computed_torque")}
OPS = {"elastic": ("alpha", "decoupling", "psi", "feedforward", "controller"),
       "rigid": ("forward_dynamics", "inverse_dynamics", "mass_matrix", "computed_torque")}


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    first = lambda cmd: subprocess.run(cmd, capture_output=True, text=True).stdout.splitlines()[0]  # noqa: E731
    import pinocchio
    return {"cpu": cpu, "cores": str(__import__("os").cpu_count()), "gcc": first(["gcc", "--version"]),
            "g++": first(["g++", "--version"]), "python": platform.python_version(), "vsagen": __version__,
            "casadi": casadi.__version__, "sympy": sympy.__version__, "pinocchio": pinocchio.__version__,
            "load average at the start (1 min)": f"{__import__('os').getloadavg()[0]:.2f}"}


def bench_vsagen(family, key, path, calls, repeats) -> dict:
    start = time.perf_counter()
    model = build_model(load_spec(path))
    symbolic = time.perf_counter() - start
    rendered = render(model)
    directory = BUILD / "gen" / key
    write_output(rendered, directory)
    build = time.perf_counter() - start
    source = directory / f"{model.spec.name}.c"
    obj = BUILD / "obj" / f"{key}.o"
    obj.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    subprocess.run(["gcc", "-O2", "-march=native", "-w", "-c", str(source), "-o", str(obj)], check=True)
    compile_s = time.perf_counter() - t0
    ops = {g.name: g.function.n_instructions() for g in model.functions}
    timed = []
    for name in TIMED[family]:
        g = next(g for g in model.functions if g.name == name)
        timed.append((f"{model.spec.name}_{name}", [r * c for _, r, c in g.inputs], [r * c for _, r, c in g.outputs]))
    times = harness.run([obj], timed, BUILD / "harness" / key, calls, repeats)
    return {"symbolic": symbolic, "build": build, "compile": compile_s, "c_kb": source.stat().st_size / 1024,
            "ops": ops, "us": {name: times[f"{model.spec.name}_{name}"] for name in TIMED[family]}}


def bench_casadi(spec, key, calls, repeats, limit) -> dict:
    result = casadi_script.build(spec, BUILD / "casadi" / key)
    obj = result["source"].with_suffix(".o")
    t0 = time.perf_counter()
    try:
        subprocess.run(["gcc", "-O2", "-march=native", "-w", "-c", str(result["source"]), "-o", str(obj)],
                       check=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return {"symbolic": result["symbolic"], "build": result["build"], "compile": f"> {limit:g} s",
                "c_kb": result["source"].stat().st_size / 1024, "ops": result["ops"], "us": {}}
    compile_s = time.perf_counter() - t0
    functions = [(sym, ins, outs) for sym, ins, outs in result["functions"].values()]
    times = harness.run([obj], functions, BUILD / "casadi" / key / "harness", calls, repeats)
    return {"symbolic": result["symbolic"], "build": result["build"], "compile": compile_s,
            "c_kb": result["source"].stat().st_size / 1024, "ops": result["ops"],
            "us": {name: times[sym] for name, (sym, _, _) in result["functions"].items()}}


def bench_sympy(path, key, limit, calls, repeats) -> dict:
    out = BUILD / "sympy" / f"{key}.c"
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        proc = subprocess.run([sys.executable, str(HERE / "sympy_route.py"), str(path), str(out)],
                              capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return {"gave_up": f"> {limit:g} s"}
    if proc.returncode != 0:
        return {"gave_up": f"error: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}"}
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    obj = out.with_suffix(".o")
    t0 = time.perf_counter()
    subprocess.run(["gcc", "-O2", "-march=native", "-w", "-c", str(out), "-o", str(obj)], check=True)
    compile_s = time.perf_counter() - t0
    times = harness.run([obj], [(info["fn"], info["inputs"], [info["outputs"]])], BUILD / "sympy" / f"{key}_h",
                        calls, repeats)
    return {"build": info["seconds"], "compile": compile_s, "c_kb": info["c_bytes"] / 1024, "ops": info["ops"],
            "us": times[info["fn"]]}


def exponent(points) -> float | None:
    """Least-squares slope of log y against log n (the scaling exponent), n ≥ 3."""
    pts = [(math.log(n), math.log(y)) for n, y in points if n >= 3 and y and y > 0]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    return sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)


def fmt(v, digits=2):
    if v is None:
        return "–"
    if isinstance(v, str):
        return v
    if isinstance(v, int):
        return f"{v:,}"
    return f"{v:.{digits}f}"


def tables(rows, info, wall) -> str:
    out = ["# vsagen benchmark results", "",
           "Generated by `make bench` (bench/run.py); do not edit by hand.", "",
           "## Machine", ""]
    out += [f"- {k}: {v}" for k, v in info.items()]
    out += [f"- bench wall time: {wall:.0f} s", "",
            "vsagen and the CasADi script: gcc -O2 -march=native; Pinocchio: g++ -O3 -DNDEBUG -march=native "
            "(its release build; the same flags for every peer: the last section); "
            "times are µs per call (median of repeats of 10,000 calls), build in s (symbolic + emission), "
            "compile = gcc -O2 of the whole C file in s, ops = `n_instructions` (sympy: `count_ops` after `cse`).", ""]
    for family in ("elastic", "rigid"):
        fam_rows = [r for r in rows if r["family"] == family]
        out += [f"## {family} family", ""]
        if family == "elastic":
            head = ["model", "n", "build", "compile", "C kB", "ops α", "ops Q", "ops ψ", "ops ff", "ops ctrl",
                    "µs ψ", "µs α+Q", "µs ff", "µs ctrl",
                    "CasADi ops α+Q", "CasADi µs ψ", "CasADi µs α+Q", "CasADi build", "CasADi compile",
                    "sympy ops α+Q", "sympy µs α+Q", "sympy build",
                    "pin aba µs", "pin ∂aba µs", "α+Q / ∂aba", "ψ / ∂aba"]
        else:
            head = ["model", "n", "build", "compile", "C kB", "ops fd", "ops id", "ops M", "ops ct",
                    "µs fd", "µs id", "µs M", "µs ct", "CasADi ops fd", "CasADi µs fd", "sympy ops fd",
                    "sympy µs fd", "sympy build", "pin aba µs", "fd / aba"]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in fam_rows:
            v, c, s, p = r["vsagen"], r.get("casadi") or {}, r.get("sympy") or {}, r.get("pin")
            sym_done = "ops" in s
            if family == "elastic":
                aq = v["us"]["alpha"] + v["us"]["decoupling"]
                cells = [r["geometry"], r["n"], v["build"], v["compile"], v["c_kb"], v["ops"]["alpha"],
                         v["ops"]["decoupling"], v["ops"]["psi"], v["ops"]["feedforward"], v["ops"]["controller"],
                         v["us"]["psi"], aq, v["us"]["feedforward"], v["us"]["controller"],
                         c.get("ops", {}).get("alpha_decoupling"), c.get("us", {}).get("psi"),
                         c.get("us", {}).get("alpha_decoupling"), c.get("build"), c.get("compile"),
                         s["ops"] if sym_done else s.get("gave_up"), s.get("us"), s.get("build"),
                         p[0] if p else None, p[1] if p else None,
                         aq / p[1] if p else None, v["us"]["psi"] / p[1] if p else None]
            else:
                cells = [r["geometry"], r["n"], v["build"], v["compile"], v["c_kb"]] + \
                        [v["ops"][k] for k in OPS["rigid"]] + [v["us"][k] for k in TIMED["rigid"]] + \
                        [c.get("ops", {}).get("forward_dynamics"), c.get("us", {}).get("forward_dynamics"),
                         s["ops"] if sym_done else s.get("gave_up"), s.get("us"), s.get("build"),
                         p[0] if p else None, v["us"]["forward_dynamics"] / p[0] if p else None]
            out.append("| " + " | ".join(fmt(x) for x in cells) + " |")
        out.append("")
        key_op = "alpha" if family == "elastic" else "forward_dynamics"
        key_peer = "alpha_decoupling" if family == "elastic" else "forward_dynamics"
        for geometry in ("planar", "spatial"):
            g_rows = [r for r in fam_rows if r["geometry"] == geometry]
            e_v = exponent([(r["n"], r["vsagen"]["ops"][key_op]) for r in g_rows])
            e_c = exponent([(r["n"], (r.get("casadi") or {}).get("ops", {}).get(key_peer)) for r in g_rows])
            e_s = exponent([(r["n"], (r.get("sympy") or {}).get("ops")) for r in g_rows])
            gave = [r["n"] for r in g_rows if "gave_up" in (r.get("sympy") or {})]
            out.append(f"- {geometry}: scaling exponent of ops({key_op}) in n (n ≥ 3): vsagen {fmt(e_v)}, "
                       f"CasADi script {fmt(e_c)}, sympy {fmt(e_s)}"
                       + (f"; sympy gave up from n = {min(gave)} ({g_rows[[r['n'] for r in g_rows].index(min(gave))]['sympy']['gave_up']})"
                          if gave else ""))
        out.append("")
    panda = next((r for r in rows if r["family"] == "elastic" and r["geometry"] == "panda"), None)
    if panda:
        v, c, p = panda["vsagen"], panda.get("casadi") or {}, panda["pin"]
        aq_ops = v["ops"]["alpha"] + v["ops"]["decoupling"]
        aq_us = v["us"]["alpha"] + v["us"]["decoupling"]
        total_compile = v["compile"]
        out += ["## Targets (Panda, elastic family)", "",
                "| target | goal | measured | met |", "|---|---|---|---|",
                f"| ops alpha + decoupling | ≤ 15,000 | {aq_ops:,} | {'yes' if aq_ops <= 15000 else 'no'} |",
                f"| µs alpha + decoupling vs Pinocchio computeABADerivatives | < 1× | {aq_us:.2f} / {p[1]:.2f} = "
                f"{aq_us / p[1]:.2f}× | {'yes' if aq_us < p[1] else 'no'} |",
                f"| µs psi vs computeABADerivatives | ≤ 0.3× | {v['us']['psi']:.2f} / {p[1]:.2f} = "
                f"{v['us']['psi'] / p[1]:.2f}× | {'yes' if v['us']['psi'] <= 0.3 * p[1] else 'no'} |",
                f"| full build (symbolic + emission) | ≤ 5 s | {v['build']:.2f} s | {'yes' if v['build'] <= 5 else 'no'} |",
                f"| gcc -O2 compile, all Panda elastic functions | ≤ 15 s | {total_compile:.2f} s | "
                f"{'yes' if total_compile <= 15 else 'no'} |", ""]
        if c and c.get("us"):
            out += [f"Ratios at the Panda: vsagen α+Q is {c['ops']['alpha_decoupling'] / aq_ops:.1f}× fewer operations "
                    f"and {c['us']['alpha_decoupling'] / aq_us:.1f}× faster than the straightforward CasADi script; "
                    f"ψ {c['us']['psi'] / v['us']['psi']:.1f}× faster; build {c['build'] / v['build']:.2f}× and compile "
                    f"{c['compile'] / v['compile']:.1f}× the script's time ratio (script / vsagen).", ""]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1-7")
    ap.add_argument("--sympy-limit", type=float, default=60.0)
    ap.add_argument("--compile-limit", type=float, default=60.0,
                    help="gcc time limit for the CasADi script's C (larger n of that group: symbolic figures only)")
    ap.add_argument("--calls", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="n = 1, 2, 3 and the Panda, short timings, sympy limit 20 s")
    ap.add_argument("--output", default=str(HERE / "results.md"))
    ap.add_argument("--peers-only", action="store_true",
                    help="only the Panda against its peers (bench/peers.py), printed, results.md left alone")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.sympy_limit, args.calls, args.repeats = "1-3", 20.0, 2000, 3
    lo, hi = (int(s) for s in args.sizes.split("-"))
    wall = time.perf_counter()
    info = machine()
    BUILD.mkdir(parents=True, exist_ok=True)
    if args.peers_only:
        print("\n".join(peers.tables(peers.run(BUILD, args.calls, args.repeats))))
        return 0
    shutil.rmtree(BUILD / "gen", ignore_errors=True)  # vsagen's writer owns these directories
    models = chains.write_models(BUILD / "models", range(lo, hi + 1))
    rows, pin_models = [], {}
    sympy_stopped, casadi_slow = set(), set()
    for family, geometry, n, path in models:
        key = f"{geometry}{n}_{family}"
        spec = load_spec(path)
        print(f"[{time.perf_counter() - wall:6.0f} s] {key}: vsagen", end="", flush=True)
        row = {"family": family, "geometry": geometry, "n": n, "key": key}
        row["vsagen"] = bench_vsagen(family, key, path, args.calls, args.repeats)
        print(", CasADi script", end="", flush=True)
        group = (family, "spatial" if geometry == "panda" else geometry)
        if group in casadi_slow:
            # the compile limit was hit at a smaller n: the symbolic figures only
            result = casadi_script.build(spec, BUILD / "casadi" / key)
            row["casadi"] = {"symbolic": result["symbolic"], "build": result["build"], "ops": result["ops"],
                             "compile": "skipped", "c_kb": result["source"].stat().st_size / 1024, "us": {}}
        else:
            row["casadi"] = bench_casadi(spec, key, args.calls, args.repeats, args.compile_limit)
            if isinstance(row["casadi"]["compile"], str):
                casadi_slow.add(group)
        group = (family, "spatial" if geometry == "panda" else geometry)
        if group in sympy_stopped:
            row["sympy"] = {"gave_up": "skipped (smaller n gave up)"}
        else:
            print(", sympy", end="", flush=True)
            row["sympy"] = bench_sympy(path, key, args.sympy_limit, args.calls, args.repeats)
            if "gave_up" in row["sympy"]:
                sympy_stopped.add(group)
        print(flush=True)
        pin_models[key] = pinocchio_peer.panda_model() if geometry == "panda" else pinocchio_peer.model_from_spec(spec)
        rows.append(row)
    print(f"[{time.perf_counter() - wall:6.0f} s] Pinocchio", flush=True)
    pin = pinocchio_peer.run(pin_models, BUILD, args.calls, args.repeats)
    for row in rows:
        row["pin"] = pin[row["key"]]
    print(f"[{time.perf_counter() - wall:6.0f} s] the Panda against its peers", flush=True)
    peer = peers.run(BUILD, args.calls, args.repeats)
    (BUILD / "results.json").write_text(json.dumps({"chains": rows, "peers": peer}, indent=1, default=str))
    text = tables(rows, info, time.perf_counter() - wall) + "\n" + "\n".join(peers.tables(peer))
    Path(args.output).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
