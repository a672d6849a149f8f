"""Instruction models of the QP methods: one unit (Cortex-M4F instructions) for all of them.

:meth:`~ofmpc_gen.codegen.qp.QpMethod.cost` must be comparable across methods, since the
generator picks the cheapest certified one.  Both models estimate the Thumb-2
instructions of one float solve on a Cortex-M4F; they were fitted to measurements of the
methods' own tunable builds (``-D<NAME>_QP_TUNABLE``, counts set at run time) under
``qemu-system-arm -M mps2-an386 -icount shift=0`` (SysTick read around the call, 40
instructions per tick; arm-none-eabi-gcc 12, ``-mcpu=cortex-m4 -mfpu=fpv4-sp-d16
-mfloat-abi=hard -O2 -fno-math-errno``), median over 12 sampled instances, for nine
designs: amb_cone M = 1..6 (NV 5..30) and amb_1dof M = 3, 6, 12 (NV 3..12); interior point
at k in {1, 2, 4, 8} x s in {0, 1, 2, 4, 8}, dual active set at K = 0..NV+2, 2 NV, 3 NV.
Fit: non-negative least squares on the relative error (``python -m
ofmpc_gen.bench.qp_cost`` measures and fits again; ``tests/test_qp_das.py`` checks the
models against QEMU on amb_cone).  Errors over the 180 interior-point
and 171 dual active-set points: max 1.7 % (rms 0.6 %) and max 3.8 % (rms 1.2 %, the
largest at K <= 2).  Outside NV 3..30 they are extrapolations.
"""
from __future__ import annotations

from typing import Sequence, Tuple

#: Interior point, instructions = C0 + k * IT + s * POL, each a dot product with the
#: features (unrolled Cholesky multiply-adds, block Cholesky multiply-adds, NV^2, NC, 1):
#: the Newton factorisation of either kernel variant, the dense products and solves, the
#: per-row work.  C0 has the features (NV^2, NC).
IPM_C0 = (31.357, 204.293)
IPM_ITERATION = (0.0, 2.347, 27.129, 189.496, 105.377)
IPM_POLISH_STEP = (0.0, 2.184, 45.816, 170.049, 174.351)

#: Dual active set: setup + final = S . (1, 2 nnz(A) + nnz(H^-1) + nnz(H), NROW, NV^2); one
#: iteration on ns slots = I . (1, 2 nnz(A) + nnz(H^-1), NROW, ns, ns^2) (the primal check
#: over the sparse products, the packed B x and rank-2 update, the vector updates).  The
#: row term of an iteration is the fit's 7.874 less 3.7: a row's |y - mid| became one vabs
#: (fabs) instead of a compare, a status move and a conditional negation (measured on
#: the M4F: amb_cone K = 20 and amb_1dof K = 12 took 1,362 and 749 instructions fewer).
DAS_SETUP = (367.941, 7.585, 106.576, 7.762)
DAS_ITERATION = (394.258, 3.375, 4.174, 18.215, 9.957)


def _dot(c: Sequence[float], f: Sequence[float]) -> float:
    return float(sum(a * b for a, b in zip(c, f)))


def ipm_instructions(nv: int, nc: int, factor_work: int, unrolled: bool, iterations: int,
                     polish_steps: int) -> float:
    """Estimated Cortex-M4F instructions of one float interior-point solve (rounded)."""
    f = (factor_work if unrolled else 0, 0 if unrolled else factor_work, nv * nv, nc, 1)
    total = (_dot(IPM_C0, (nv * nv, nc)) + iterations * _dot(IPM_ITERATION, f)
             + polish_steps * _dot(IPM_POLISH_STEP, f))
    return float(round(total))


def das_instructions(nv: int, nrow: int, nnz_a: int, nnz_hi: int, nnz_h: int,
                     phases: Sequence[Tuple[int, int]], iterations: int) -> float:
    """Estimated Cortex-M4F instructions of one float dual active-set solve with the phase
    schedule ``phases`` ((ns, end), the last end 0: open) and K = ``iterations`` (rounded)."""
    total = _dot(DAS_SETUP, (1, 2 * nnz_a + nnz_hi + nnz_h, nrow, nv * nv))
    start = 0
    for ns, end in phases:
        stop = iterations if end == 0 else min(iterations, end)
        total += max(0, stop - start) * _dot(DAS_ITERATION,
                                             (1, 2 * nnz_a + nnz_hi, nrow, ns, ns * ns))
        start = max(start, stop)
    return float(round(total))


__all__ = ["DAS_ITERATION", "DAS_SETUP", "IPM_C0", "IPM_ITERATION", "IPM_POLISH_STEP",
           "das_instructions", "ipm_instructions"]
