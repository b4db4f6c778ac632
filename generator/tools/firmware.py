"""Cross builds of the generated C for Cortex-M and runs on qemu's emulated MCUs.

For one model and target this module renders the generated files in the target's precision,
renders `fw_data.h` (a recorded input sequence as exact hexadecimal literals and one call
wrapper per firmware function) for `firmware/main.c`, builds an image with
arm-none-eabi-gcc (strict flags, -O2 -Werror), runs it under qemu-system-arm with
`-icount shift=0` and a timeout, and parses what the image prints over semihosting:
the outputs as IEEE bit patterns, the SysTick ticks of the calls and the stack high-water
mark. `report` turns builds into the table `vsagen firmware-report` / `make firmware` print.

Instruction counts are deterministic: under `-icount shift=0` qemu's virtual clock advances
1 ns per executed instruction and SysTick counts that clock, so main.c measures ticks for a
calibration loop of exactly 2 000 000 instructions and for FW_STEPS * FW_REPS calls; the
ratio gives instructions per call (resolution: one tick, 40 instructions on these boards,
divided by the number of calls).
"""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..emit.codegen import _environment, banner, render
from ..emit.escape import FreeText
from ..families.model import BuiltModel
from ..progress import bar
from ..spec.sampling import Sampler
from ..verify.ccompile import strict_flags

FIRMWARE_FUNCTIONS = ("controller", "computed_torque")
CROSS = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"


@dataclass(frozen=True)
class Target:
    name: str
    precision: str
    cpu_flags: tuple[str, ...]
    machine: str
    clock_hz: float
    cpu: str


TARGETS = {
    "m4f": Target("Cortex-M4F", "float", ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
                  "mps2-an386", 168e6, "M4F @ 168 MHz"),
    "m7": Target("Cortex-M7", "double", ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"),
                 "mps2-an500", 600e6, "M7 @ 600 MHz"),
}
DOUBLE_MATH = ("sin", "cos", "sincos", "tan", "exp", "log", "sqrt", "pow", "fabs", "atan2", "sinh", "cosh", "tanh",
               "asin", "acos", "atan", "expm1", "log1p", "hypot", "fmin", "fmax")


class FirmwareError(RuntimeError):
    pass


def toolchain_missing() -> str | None:
    """Why the Cortex-M tests cannot run here, or None when they can."""
    for tool in (CROSS, QEMU, "arm-none-eabi-size", "arm-none-eabi-nm"):
        if not shutil.which(tool):
            return f"{tool} not found (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)"
    specs = subprocess.run([CROSS, "-print-file-name=rdimon.specs"], capture_output=True, text=True).stdout.strip()
    if not Path(specs).is_file():
        return "newlib's rdimon.specs not found (apt-get install libnewlib-arm-none-eabi)"
    return None


def default_firmware_dir() -> Path:
    """The harness: the installed package's data (vsagen/firmware/), else firmware/ of the source tree
    (next to generator/)."""
    installed = Path(__file__).resolve().parents[1] / "firmware"
    return installed if (installed / "main.c").is_file() else Path(__file__).resolve().parents[2] / "firmware"


def firmware_functions(model: BuiltModel) -> tuple[str, ...]:
    """The laws a firmware calls: the family's own (`controller` or `computed_torque`), then each of control.laws."""
    return tuple(name for name in FIRMWARE_FUNCTIONS if model.has(name)) + tuple(law.function for law in model.laws)


@dataclass(frozen=True)
class Sequence:
    """Recorded inputs: function -> list over steps of the input vectors (already rounded)."""

    inputs: dict[str, list[list[np.ndarray]]]
    steps: int


def input_sequence(model: BuiltModel, precision: str, steps: int = 8, seed: int = 11) -> Sequence:
    """Seeded states and references inside the declared ranges, rounded to `precision`."""
    dtype = np.float32 if precision == "float" else np.float64
    sampler = Sampler(model.spec, seed, model.extra_state)
    inputs = {}
    for name in firmware_functions(model):
        generated = next(g for g in model.functions if g.name == name)
        inputs[name] = [[sampler.value(n, r * c).astype(dtype).astype(float) for n, r, c in generated.inputs]
                        for _ in range(steps)]
    return Sequence(inputs, steps)


def _hex_literal(value: float, precision: str) -> str:
    text = float(value).hex()
    return text + ("f" if precision == "float" else "")


def render_data(model: BuiltModel, precision: str, sequence: Sequence, reps: int) -> str:
    name = model.spec.name
    functions = []
    for fname, steps in sequence.inputs.items():
        generated = next(g for g in model.functions if g.name == fname)
        inputs = [{"name": n, "size": r * c,
                   "rows": [", ".join(_hex_literal(v, precision) for v in step[k]) for step in steps]}
                  for k, (n, r, c) in enumerate(generated.inputs)]
        outputs, offset = [], 0
        for n, r, c in generated.outputs:
            outputs.append({"name": n, "offset": offset})
            offset += r * c
        functions.append({"name": fname, "flat_symbol": f"{name}_{fname}_flat", "inputs": inputs,
                          "outputs": outputs, "n_out": offset})
    context = {"banner": FreeText(banner(model.spec.source)), "model": name, "MODEL": name.upper(), "precision": precision,
               "steps": sequence.steps, "reps": reps, "functions": functions,
               "max_out": max(f["n_out"] for f in functions), "real_bytes": 4 if precision == "float" else 8}
    return _environment().get_template("firmware_data.h.j2").render(context)


@dataclass
class FirmwareBuild:
    model: str
    target: str
    precision: str
    elf: Path
    model_object: Path
    functions: tuple[str, ...]
    model_flash: int                     # text + rodata of the generated code that is linked
    image_flash: int                     # the whole image: vectors, code, rodata, .data init
    image_ram: int                       # .data + .bss (the work buffer, outputs); stack separate
    stack: dict[str, int]                # -fstack-usage per compiled generated function
    manifest: dict
    outputs: dict[str, np.ndarray] = field(default_factory=dict)   # function -> steps x n_out
    status: dict[str, list[int]] = field(default_factory=dict)
    instructions: dict[str, float] = field(default_factory=dict)    # per call
    runtime_stack: dict[str, int] = field(default_factory=dict)     # high-water mark, incl. libm
    log: str = ""


def _run(command: list[str], cwd: Path | None = None, timeout: float = 900) -> str:
    result = subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=timeout)
    if result.returncode != 0:
        raise FirmwareError(f"{' '.join(command)}\n{result.stdout}{result.stderr}")
    return result.stdout + result.stderr


def _sections(path: Path) -> dict[str, int]:
    out = _run(["arm-none-eabi-size", "-A", str(path)])
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = sizes.get(parts[0], 0) + int(parts[1])
    return sizes


def _stack_usage(su: Path) -> dict[str, int]:
    """-fstack-usage per function, GCC's clones (`f.isra`, `f.constprop`) under the function's name."""
    usage: dict[str, int] = {}
    for line in su.read_text().splitlines():
        location, size, _kind = line.split("\t")
        name = location.rsplit(":", 1)[-1].split(".")[0]
        usage[name] = max(usage.get(name, 0), int(size))
    return usage


def call_stack(stack: dict[str, int], symbol: str, calls: tuple[str, ...] | list[str] = ()) -> int:
    """The stack of one flat call of `symbol`, libm excluded: the flat wrapper's frame, and below it
    either the domain check's or the ABI function's with its body's (they run one after the other),
    and below a composed body the deepest of the bodies it `calls` (the manifest's list)."""
    body = stack.get(symbol + "_body", 0) + max((stack.get(c, 0) for c in calls), default=0)
    return stack.get(symbol + "_flat", 0) + max(stack.get(symbol + "_domain", 0), stack.get(symbol, 0) + body)


def build(model: BuiltModel, target_key: str, workdir: Path, firmware_dir: Path | None = None,
          sequence: Sequence | None = None, reps: int = 2, all_functions: bool = False) -> FirmwareBuild:
    """Render, cross-compile (strict, -O2 -Werror) and link the firmware image for one target.

    Only the firmware functions are compiled unless `all_functions` (the report measures the
    stack of every function; compiling Panda's whole file takes about a minute per target)."""
    target = TARGETS[target_key]
    firmware_dir = firmware_dir or default_firmware_dir()
    precision = target.precision
    name = model.spec.name
    workdir.mkdir(parents=True, exist_ok=True)
    for filename, text in render(model, precision).files:
        (workdir / filename).write_text(text, encoding="utf-8")
    sequence = sequence or input_sequence(model, precision)
    (workdir / "fw_data.h").write_text(render_data(model, precision, sequence, reps), encoding="utf-8")
    functions = firmware_functions(model)
    strict = [*strict_flags(precision), "-O2", *target.cpu_flags, "-ffunction-sections", "-fdata-sections"]
    select = [] if all_functions else [f"-D{name.upper()}_SELECT"] + [f"-D{name.upper()}_WITH_{f.upper()}"
                                                                        for f in functions]
    model_object = workdir / f"{name}.o"
    _run([CROSS, *strict, *select, "-fstack-usage", "-c", f"{name}.c", "-o", model_object.name], cwd=workdir)
    _run([CROSS, *strict, "-I.", "-c", str(firmware_dir.resolve() / "main.c"), "-o", "main.o"], cwd=workdir)
    _run([CROSS, "-std=gnu99", "-Wall", "-Wextra", "-Werror", "-O2", *target.cpu_flags, "-c",
          str(firmware_dir.resolve() / "startup.c"), "-o", "startup.o"], cwd=workdir)
    elf = workdir / "fw.elf"
    _run([CROSS, *target.cpu_flags, "--specs=rdimon.specs", "-nostartfiles", "-T",
          str(firmware_dir.resolve() / "mps2.ld"), "-Wl,--gc-sections", "startup.o", "main.o", model_object.name,
          "-lm", "-o", elf.name], cwd=workdir)
    linked = _linked_model_bytes(elf, model_object)
    image = _sections(elf)
    return FirmwareBuild(
        model=name, target=target_key, precision=precision, elf=elf, model_object=model_object,
        functions=functions, model_flash=linked,
        image_flash=sum(image.get(s, 0) for s in (".text", ".ARM.exidx", ".ARM.extab", ".data")),
        image_ram=image.get(".data", 0) + image.get(".bss", 0),
        stack=_stack_usage(workdir / f"{name}.su"),
        manifest=json.loads((workdir / "manifest.json").read_text()))


def _linked_model_bytes(elf: Path, model_object: Path) -> int:
    """Bytes of the image's symbols that come from the generated object (code and rodata)."""
    defined = set()
    for line in _run(["arm-none-eabi-nm", "--defined-only", str(model_object)]).splitlines():
        parts = line.split()
        if len(parts) == 3:
            defined.add(parts[2])
    total = 0
    for line in _run(["arm-none-eabi-nm", "-S", "--defined-only", str(elf)]).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3] in defined and parts[2].lower() in "trd":
            total += int(parts[1], 16)
    return total


_LINE = re.compile(r"^(calib|func|out|done)\b(.*)$")


def run(build_result: FirmwareBuild, timeout: float = 300) -> FirmwareBuild:
    """Run the image under qemu (-icount shift=0) and fill outputs, counts and stack."""
    target = TARGETS[build_result.target]
    command = [QEMU, "-M", target.machine, "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-icount", "shift=0,align=off,sleep=off",
               "-kernel", str(build_result.elf)]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise FirmwareError(f"{' '.join(command)}: no exit after {timeout} s") from exc
    build_result.log = result.stdout + result.stderr
    if result.returncode != 0 or "done" not in result.stdout.split():
        raise FirmwareError(f"{' '.join(command)} exited {result.returncode}\n{build_result.log[-2000:]}")
    real = build_result.precision
    width, unpack = (16, ">d") if real == "double" else (8, ">f")
    ticks_per_instruction = None
    rows: dict[str, dict[int, list[float]]] = {}
    for line in result.stdout.splitlines():
        match = _LINE.match(line.strip())
        if not match:
            continue
        kind, fields = match.group(1), match.group(2).split()
        if kind == "calib":
            ticks_per_instruction = int(fields[0]) / int(fields[1])
        elif kind == "func":
            fname, steps, reps, ticks, stack = fields[0], int(fields[1]), int(fields[2]), int(fields[3]), int(fields[4])
            if not ticks_per_instruction:
                raise FirmwareError("no calibration line before the measurements")
            build_result.instructions[fname] = ticks / ticks_per_instruction / (steps * reps)
            build_result.runtime_stack[fname] = stack
        elif kind == "out":
            fname, step, status = fields[0], int(fields[1]), int(fields[2])
            values = [struct.unpack(unpack, bytes.fromhex(h.rjust(width, "0")))[0] for h in fields[3:]]
            rows.setdefault(fname, {})[step] = values
            build_result.status.setdefault(fname, []).append(status)
    for fname, by_step in rows.items():
        build_result.outputs[fname] = np.array([by_step[k] for k in sorted(by_step)])
    return build_result


def undefined_symbols(obj: Path) -> set[str]:
    out = _run(["arm-none-eabi-nm", "-u", str(obj)])
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


# ---- the report -------------------------------------------------------------------------------

def report_rows(build_result: FirmwareBuild) -> list[str]:
    target = TARGETS[build_result.target]
    lines = [f"{build_result.model} on {target.name} ({build_result.precision}, qemu {target.machine}):",
             f"  flash: generated code {build_result.model_flash} B, image {build_result.image_flash} B;"
             f" RAM: {build_result.image_ram} B static (.data + .bss, holds the work buffer)"]
    functions = {f["name"]: f for f in build_result.manifest["functions"]}
    lines.append(f"  {'function':22s} {'body':>6s} {'domain':>6s} {'ABI':>4s} {'flat':>5s} {'call':>6s} {'bound':>6s} "
                 f"{'work B':>7s}")
    real_bytes = 4 if build_result.precision == "float" else 8
    for fname, info in functions.items():
        symbol, stack = info["symbol"], build_result.stack
        if symbol not in stack:
            continue
        frames = [stack.get(symbol + suffix, 0) for suffix in ("_body", "_domain", "", "_flat")]
        lines.append(f"  {fname:22s} {frames[0]:6d} {frames[1]:6d} {frames[2]:4d} {frames[3]:5d} "
                     f"{call_stack(stack, symbol, info.get('calls', ())):6d} {info.get('stack_bound', 0):6d} "
                     f"{info.get('sz_work', 0) * real_bytes:7d}")
    for fname, count in build_result.instructions.items():
        rate = target.clock_hz / count
        lines.append(f"  {fname}: {count:.0f} instructions per call, runtime stack high-water "
                     f"{build_result.runtime_stack[fname]} B (incl. libm); at one instruction per cycle on "
                     f"{target.cpu}: {count / target.clock_hz * 1e6:.1f} us, max rate {rate / 1e3:.1f} kHz")
    return lines


REPORT_NOTE = (
    "Instruction counts: qemu -icount shift=0 (1 ns of virtual time per instruction), SysTick ticks over "
    "all calls of the recorded sequence, calibrated against a loop of exactly 2e6 instructions; they "
    "include the flat wrapper and libm. The rate assumes one instruction per cycle: an estimate, not "
    "a guarantee (M4F: loads, divisions and square roots take more cycles, so the real rate is lower; "
    "M7: dual issue can do better, the caches and flash wait states worse). Stack: -fstack-usage of the "
    "-O2 objects; a flat call uses 'call' = flat + max(domain, ABI + body) bytes plus libm's frames.")


def report(models: list[BuiltModel], targets: tuple[str, ...], workdir: Path, firmware_dir: Path | None = None,
           all_functions: bool = True) -> str:
    lines = []
    built = [model for model in models if firmware_functions(model)]
    with bar(len(built) * len(targets), "firmware builds under qemu", "build") as shown:
        for model in built:
            for key in targets:
                shown.note(f"{model.spec.name} on {key}")
                result = run(build(model, key, workdir / model.spec.name / key, firmware_dir,
                                   all_functions=all_functions))
                lines.extend(report_rows(result))
                shown.advance()
    lines.append("")
    lines.append(REPORT_NOTE)
    return "\n".join(lines)
