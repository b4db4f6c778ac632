"""C timing harness: median per-call time of CasADi-ABI functions, compiled gcc -O2 -march=native.

Every function is declared `int f(const double**, double**, void*, double*, int)` (pointer types
are ABI-compatible whatever casadi_int is), inputs are seeded uniform values in [−0.5, 0.5], and
each function is timed as REPEATS batches of CALLS calls; the median batch gives µs per call.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

TEMPLATE = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
%(declarations)s
static double w[1 << 20];
static long long iw[1 << 14];
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static int cmp(const void* a, const void* b) { double x = *(const double*)a, y = *(const double*)b; return (x > y) - (x < y); }
typedef int (*fn_t)(const double**, double**, void*, double*, int);
static void bench(const char* name, fn_t f, int n_in, const int* in_sizes, int n_out, const int* out_sizes) {
  static double in_buf[16][4096], out_buf[16][4096];
  const double* arg[16]; double* res[16]; double times[64]; double sink = 0;
  int i, j, r, k;
  srand(1);
  for (i = 0; i < n_in; ++i) { for (j = 0; j < in_sizes[i]; ++j) in_buf[i][j] = (double)rand() / RAND_MAX - 0.5; arg[i] = in_buf[i]; }
  for (i = 0; i < n_out; ++i) { (void)out_sizes; res[i] = out_buf[i]; }
  for (k = 0; k < CALLS / 10; ++k) f(arg, res, iw, w, 0);
  for (r = 0; r < REPEATS; ++r) {
    double t0 = now();
    for (k = 0; k < CALLS; ++k) { in_buf[0][0] += 1e-9; f(arg, res, iw, w, 0); sink += res[0][0]; }
    times[r] = (now() - t0) / CALLS * 1e6;
  }
  qsort(times, REPEATS, sizeof(double), cmp);
  printf("%%s %%.4f %%g\n", name, times[REPEATS / 2], sink * 0.0);
}
int main(void) {
%(calls)s
  return 0;
}
"""


def run(sources: list[Path], functions: list[tuple[str, list[int], list[int]]], directory: Path,
        calls: int = 10000, repeats: int = 7) -> dict:
    """{symbol: µs per call} for `functions` = [(symbol, input sizes, output sizes)] defined in `sources`."""
    declarations = "\n".join(f"int {s}(const double**, double**, void*, double*, int);" for s, _, _ in functions)
    body = []
    for s, ins, outs in functions:
        body.append(f"  {{ static const int in_s[] = {{{', '.join(map(str, ins)) or '0'}}}; "
                    f"static const int out_s[] = {{{', '.join(map(str, outs)) or '0'}}}; "
                    f"bench(\"{s}\", {s}, {len(ins)}, in_s, {len(outs)}, out_s); }}")
    directory.mkdir(parents=True, exist_ok=True)
    main = directory / "harness_main.c"
    main.write_text(TEMPLATE % {"declarations": declarations, "calls": "\n".join(body)})
    exe = directory / "harness"
    command = ["gcc", "-O2", "-march=native", f"-DCALLS={calls}", f"-DREPEATS={repeats}", "-w",
               str(main), *map(str, sources), "-o", str(exe), "-lm"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {line.split()[0]: float(line.split()[1]) for line in out.splitlines() if line.strip()}


def compile_time(source: Path, flags=("-O2", "-march=native")) -> float:
    """Wall time of gcc -c (object file discarded)."""
    start = time.perf_counter()
    subprocess.run(["gcc", *flags, "-w", "-c", str(source), "-o", "/dev/null"], check=True, capture_output=True)
    return time.perf_counter() - start
