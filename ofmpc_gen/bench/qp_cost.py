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

from ..codegen.env import render, static_source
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
    files = {"main.c": render("harness/qemu_main.c.j2", {
                 "name": name, "NAME": up, "entry": m.entry(name),
                 "polish_steps": "polish_steps" in m.counts}),
             "start.c": static_source("harness/qemu_start.c"),
             "link.ld": static_source("harness/qemu_link.ld")}
    files["data.c"] = render("harness/qemu_data.c.j2", {
        "name": name, "NAME": up, "configs": [tuple(int(v) for v in c) for c in configs],
        "rows": [[repr(float(v)) + "f" for v in row] for row in np.asarray(gs, np.float32)]})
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
