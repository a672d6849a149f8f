"""Cortex-M4F instruction counts of the QP methods under QEMU, and the fit of their cost models.

The cost models of :mod:`ofmpc_gen.codegen.qp.cost` (what ``generate`` compares between
methods) were fitted with this module::

    python -m ofmpc_gen.bench.qp_cost [WORKDIR]     # ~15 min: 9 designs x 2 methods

:func:`measure` builds a method's tunable solver (``-D<NAME>_QP_TUNABLE``) for the
Cortex-M4F with arm-none-eabi-gcc (the flags of :mod:`ofmpc_gen.toolchain.mcu`), runs it
under ``qemu-system-arm -M mps2-an386 -icount shift=0`` and reads SysTick around every
call (25 MHz against one instruction per ns: 40 instructions per tick, so a count is exact
to +-40); for every configuration of counts it returns the median, min and max over the
instances.  :func:`fit` solves the non-negative least squares of the models' features on
the relative error.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from typing import Dict, List, Sequence, Tuple

import numpy as np
from scipy.optimize import nnls

from ..codegen.qp import QpSolverSpec, get_method
from ..codegen.qp.das.model import build_model
from ..codegen.qp.ipm.context import UNROLL_LIMIT
from ..codegen.qp.ipm.kernels import factor_work
from ..codegen.render import render_solver
from ..codegen.writer import write_tree
from ..toolchain.mcu import MCU_OPT, TARGETS

#: Instructions per SysTick tick with -icount shift=0 on mps2-an386.
TICK = 40
#: The designs of the fit: (plant, M).
CASES = [("amb_cone", m) for m in (1, 2, 3, 4, 5, 6)] + [("amb_1dof", m) for m in (3, 6, 12)]

#: Bare-metal start-up (after toolchain.qemu's) with word-wise memcpy / memset, as a C
#: library has them (the interior point calls them, das does not), and the .data copy.
START = r"""
#include <stddef.h>
extern unsigned int __bss_start__, __bss_end__, __stack_top, __data_start__, __data_end__,
    __data_load__;
int main(void);
void *memcpy(void *d, const void *s, size_t n) {
    if ((((unsigned int)d | (unsigned int)s | n) & 3u) == 0) {
        volatile unsigned int *a = d; const unsigned int *b = s; n >>= 2; while (n--) *a++ = *b++;
    } else {
        volatile unsigned char *a = d; const unsigned char *b = s; while (n--) *a++ = *b++;
    }
    return d; }
void *memset(void *d, int c, size_t n) {
    if (((((unsigned int)d) | n) & 3u) == 0) {
        volatile unsigned int *a = d; unsigned int w = (unsigned char)c * 0x01010101u; n >>= 2;
        while (n--) *a++ = w;
    } else {
        volatile unsigned char *a = d; while (n--) *a++ = (unsigned char)c;
    }
    return d; }
static int semi(int op, const void *arg) {
    register int r0 __asm__("r0") = op; register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
void emit(const char *s) { semi(0x04, s); }
static void stop(int code) {
    static unsigned int blk[2]; blk[0] = 0x20026u; blk[1] = (unsigned int)code;
    semi(0x20, blk); for (;;) {} }
void reset_handler(void) {
    volatile unsigned int *p; unsigned int *s;
    *(volatile unsigned int *)0xE000ED88u |= (0xFu << 20);   /* enable the FPU */
    __asm__ volatile("dsb\n isb");
    for (p = &__data_start__, s = &__data_load__; p < &__data_end__; p++, s++) *p = *s;
    for (p = &__bss_start__; p < &__bss_end__; p++) *p = 0;
    stop(main());
}
static void fault(void) { emit("fault\n"); stop(99); }
__attribute__((section(".vectors"), used)) static const void *vectors[16] = {
    &__stack_top, (void *)reset_handler, (void *)fault, (void *)fault, (void *)fault,
    (void *)fault, (void *)fault};
"""
LINK = """MEMORY { ROM (rx) : ORIGIN = 0x00000000, LENGTH = 4M
         RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M }
SECTIONS {
  .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(4); } > ROM
  .data : { __data_start__ = .; *(.data*) . = ALIGN(4); __data_end__ = .; } > RAM AT > ROM
  __data_load__ = LOADADDR(.data);
  .bss (NOLOAD) : { __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(4); __bss_end__ = .; } > RAM
  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
"""

MAIN = r"""
#include "@name@_qp.h"
void emit(const char *s);
#define SYST_CSR (*(volatile unsigned int *)0xE000E010u)
#define SYST_RVR (*(volatile unsigned int *)0xE000E014u)
#define SYST_CVR (*(volatile unsigned int *)0xE000E018u)
extern const @name@_real bench_g[][@NAME@_QP_NV];
extern const int bench_n, bench_nc, bench_cfg[][2];
static char *putu(char *b, unsigned int v) { char t[12]; int k = 0;
  do { t[k++] = (char)('0' + v % 10u); v /= 10u; } while (v); while (k) *b++ = t[--k]; return b; }
static @name@_qp_work ws; static @name@_qp_info info; static @name@_real z[@NAME@_QP_NV];
int main(void) {
  static char line[64]; int c, k;
  SYST_RVR = 0xFFFFFFu; SYST_CVR = 0; SYST_CSR = 5u;
  for (c = 0; c < bench_nc; c++) {
    @name@_qp_tune_iterations = bench_cfg[c][0];
    @tune2@
    for (k = 0; k < bench_n; k++) {
      unsigned int t0, t1; char *p = line;
      t0 = SYST_CVR;
      (void)@entry@(&ws, bench_g[k], z, &info);
      t1 = SYST_CVR;
      p = putu(p, (unsigned int)c); *p++ = ' '; p = putu(p, (unsigned int)k); *p++ = ' ';
      p = putu(p, (t0 - t1) & 0xFFFFFFu); *p++ = '\n'; *p = 0;
      emit(line);
    }
  }
  return 0;
}
"""


def measure(spec: QpSolverSpec, method: str, configs: Sequence[Tuple[int, int]],
            gs: np.ndarray, work: str) -> Dict[Tuple[int, int], Tuple[int, int, int]]:
    """Instructions of one float solve per configuration (iterations, polish steps; the
    second ignored for das): {config: (median, min, max)} over the rows of ``gs``."""
    for tool in ("arm-none-eabi-gcc", "qemu-system-arm"):
        if shutil.which(tool) is None:
            raise RuntimeError(f"{tool} not found")
    m = get_method(method)
    name, up = spec.name, spec.name.upper()
    os.makedirs(work, exist_ok=True)
    paths = write_tree(os.path.join(work, "src"), render_solver(spec, m))
    tune2 = f"{name}_qp_tune_polish_steps = bench_cfg[c][1];" if "polish_steps" in m.counts else ""
    files = {"main.c": MAIN.replace("@name@", name).replace("@NAME@", up)
             .replace("@entry@", m.entry(name)).replace("@tune2@", tune2),
             "start.c": START, "link.ld": LINK}
    rows = ",\n".join("{" + ", ".join(repr(float(v)) + "f" for v in row) + "}"
                      for row in np.asarray(gs, np.float32))
    files["data.c"] = (f'#include "{name}_qp.h"\nconst {name}_real bench_g[][{up}_QP_NV] = {{\n'
                       f"{rows}}};\nconst int bench_n = {len(gs)};\n"
                       f"const int bench_nc = {len(configs)};\nconst int bench_cfg[][2] = {{"
                       + ", ".join("{%d, %d}" % tuple(c) for c in configs) + "};\n")
    for f, text in files.items():
        with open(os.path.join(work, f), "w", encoding="utf-8") as fh:
            fh.write(text)
    elf = os.path.join(work, "bench.elf")
    subprocess.run(["arm-none-eabi-gcc", *TARGETS["cortex-m4f"]["flags"], *MCU_OPT,
                    f"-D{up}_USE_FLOAT", f"-D{up}_QP_TUNABLE", f"-I{work}/src", "-nostdlib",
                    "-T", os.path.join(work, "link.ld"), "-o", elf,
                    *[os.path.join(work, f) for f in ("start.c", "main.c", "data.c")],
                    *[p for p in paths if p.endswith(".c")], "-lgcc"],
                   check=True, capture_output=True)
    q = subprocess.run(["qemu-system-arm", "-M", "mps2-an386", "-nographic", "-icount",
                        "shift=0", "-semihosting-config", "enable=on,target=native",
                        "-kernel", elf], capture_output=True, text=True, timeout=3600)
    ticks: Dict[int, List[int]] = {}
    for ln in (q.stdout + q.stderr).splitlines():
        p = ln.split()
        if len(p) == 3 and all(x.isdigit() for x in p):
            ticks.setdefault(int(p[0]), []).append(int(p[2]) * TICK)
    return {tuple(configs[c]): (int(np.median(v)), min(v), max(v)) for c, v in ticks.items()}


def das_features(spec: QpSolverSpec, K: int) -> np.ndarray:
    """Features of the das model: (1, F, NROW, NV^2) of the setup, then the iterations'
    (1, P, NROW, ns, ns^2) summed over the phase schedule (F, P as in the cost module)."""
    mod = build_model(spec)
    nnz_a, nnz_hi = int((mod.A != 0).sum()), int((mod.Hi != 0).sum())
    setup = [1, 2 * nnz_a + nnz_hi + int((spec.H != 0).sum()), mod.m, mod.nv ** 2]
    it, start = np.zeros(5), 0
    for ns, end in mod.phases:
        stop = K if end == 0 else min(K, end)
        it += max(0, stop - start) * np.array([1, 2 * nnz_a + nnz_hi, mod.m, ns, ns * ns])
        start = max(start, stop)
    return np.concatenate([setup, it])


def ipm_features(spec: QpSolverSpec, k: int, s: int) -> np.ndarray:
    """Features of the interior-point model: (NV^2, NC), then k and s times
    (unrolled multiply-adds, block multiply-adds, NV^2, NC, 1)."""
    fw = factor_work(spec.nv)
    un = fw <= UNROLL_LIMIT
    f = np.array([fw if un else 0, 0 if un else fw, spec.nv ** 2, spec.nc, 1], float)
    return np.concatenate([[spec.nv ** 2, spec.nc], k * f, s * f])


def fit(X: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, float, float]:
    """Non-negative least squares on the relative error: (coefficients, max, rms error)."""
    w = 1.0 / y
    c, _ = nnls(X * w[:, None], y * w)
    rel = (X @ c - y) / y
    return c, float(np.abs(rel).max()), float(np.sqrt(np.mean(rel ** 2)))


def main(work: str) -> None:
    """Measure :data:`CASES` with both methods and print the fitted coefficients."""
    from ..certify.instances import reference_problem, sample_instances
    rows = {"das": ([], []), "ipm": ([], [])}
    for plant, M in CASES:
        p = reference_problem(plant, M=M, name=f"{plant}_m{M}")
        gs = sample_instances(p, 12, seed=1)
        nv = p.spec.nv
        cfg = {"das": [(k, 0) for k in sorted(set(range(nv + 3)) | {2 * nv, 3 * nv})],
               "ipm": [(k, s) for k in (1, 2, 4, 8) for s in (0, 1, 2, 4, 8)]}
        for method, (X, y) in rows.items():
            res = measure(p.spec, method, cfg[method], gs, os.path.join(work, p.spec.name, method))
            for (k, s), (med, _, _) in sorted(res.items()):
                X.append(das_features(p.spec, k) if method == "das" else ipm_features(p.spec, k, s))
                y.append(med)
            print(f"{p.spec.name} {method}: {len(res)} configurations", flush=True)
    for method, (X, y) in rows.items():
        c, emax, erms = fit(np.array(X, float), np.array(y, float))
        print(f"{method}: {len(y)} points, coefficients {np.round(c, 3).tolist()}, "
              f"max error {100 * emax:.1f} %, rms {100 * erms:.1f} %")


__all__ = ["CASES", "TICK", "das_features", "fit", "ipm_features", "main", "measure"]

if __name__ == "__main__":  # pragma: no cover - a measurement run
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.getcwd(), "qp_cost_work"))
