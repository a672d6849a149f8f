"""Check the instruction count against assembly loops whose count is known.

The kernels of ``templates/firmware/meas.S`` (an ALU loop, a load loop, an IT block,
FPU multiply / square root / divide, a straight block of 1003 instructions, longer
than a QEMU translation block) run between the same two SysTick reads as a controller
call, for many iteration counts, plus one case of 6.0 M instructions that makes
SysTick wrap at ``shift = 7``.  The overhead of the measurement (the ``blx`` and the
second read) is the count of the empty function minus its one instruction.
"""
from __future__ import annotations

import os
from typing import Optional, Sequence

import numpy as np

from ..codegen.env import render
from .emulate import (DEFAULT_SHIFT, EMPTY_COUNT, OVERHEAD, call_insns, elapsed_ticks,
                      parse_records, run_qemu, ticks_per_insn, work_dir)
from .firmware import firmware_dir, link_image
from .mcu import TARGETS, check_target

#: Kernels of meas.S: index -> (symbol, instructions = a n + b for n iterations).
CAL_KERNELS = {0: ("meas_empty", 0, 1), 1: ("cal_k2", 2, 1), 2: ("cal_k5", 5, 1),
               3: ("cal_it", 6, 1), 4: ("cal_fp", 5, 3), 5: ("cal_long", 1003, 1)}
CAL_ITERS = (1, 2, 3, 7, 10, 39, 40, 41, 100, 777, 1000, 4095, 12345, 100000)
LONG_CASE = 6000               #: cal_long iterations: 6.0 M instructions, SysTick wraps


def calibration_cases(iters: Sequence[int] = CAL_ITERS):
    """The (kernel, iterations) pairs of a calibration run.

    Parameters
    ----------
    iters : sequence of int
        Iteration counts (>= 1) of every kernel (cal_long only up to 2000).

    Returns
    -------
    list of (int, int)
        Eight empty calls first, the 6.0 M instruction case last.
    """
    cases = [(0, 0)] * 8 + [(kid, n) for kid in range(1, len(CAL_KERNELS)) for n in iters
                            if not (kid == 5 and n > 2000)]
    return cases + [(5, LONG_CASE)]


def _cal_image(work: str, target: str, cases, vernier: bool) -> str:
    """Write ``cal_cases.h`` and link the calibration image."""
    with open(os.path.join(work, "cal_cases.h"), "w", encoding="utf-8") as fh:
        fh.write(render("firmware/cal_cases.h.j2", {"kernels": [c[0] for c in cases],
                                                    "iters": [c[1] for c in cases]}))
    return link_image(work, target, [os.path.join(firmware_dir(), "cal_main.c")],
                      defines=["-DBENCH_VERNIER"] if vernier else [], stem="calibrate")


def calibrate(target: str = "cortex-m4f", shift: int = DEFAULT_SHIFT,
              iters: Sequence[int] = CAL_ITERS, work: Optional[str] = None,
              vernier: bool = False) -> dict:
    """Measure the calibration kernels on the target's board.

    Parameters
    ----------
    target : {"cortex-m4f", "cortex-m7"}
        The board (mps2-an386 or mps2-an500).
    shift : int
        icount shift (>= 7 exact).
    iters : sequence of int
        Iteration counts per kernel.
    work : str, optional
        Build folder, kept (default: a temporary one).
    vernier : bool
        Vernier mode (``shift`` must be 0): exact at ``shift = 0`` too.

    Returns
    -------
    dict
        ``target``, ``machine``, ``shift``, ``vernier``, ``cases``, ``overhead``
        (instructions), ``exact`` (every case equal to its known count),
        ``max_abs_error``, ``max_error_bound``, ``ticks_per_insn``, ``ticks_fit``
        (least-squares ticks per instruction), ``max_instructions`` and ``rows``
        (kernel, iterations, expected, measured, ticks).
    """
    check_target(target, "float")
    cases = calibration_cases(iters)
    with work_dir(work, "ofmpc_cal_") as wd:
        head, _ = parse_records(run_qemu(_cal_image(wd, target, cases, vernier), target,
                                         shift), "C")
    insns, bound, first = call_insns(head, shift, vernier)
    ticks = elapsed_ticks(head)[first]
    expected = np.array([CAL_KERNELS[k][1] * n + CAL_KERNELS[k][2] for k, n in cases])
    empty = np.array([k == 0 for k, _ in cases])
    overhead = int(np.median(insns[empty])) - EMPTY_COUNT if bound == 0 else OVERHEAD
    measured = insns - overhead
    rows = [{"kernel": CAL_KERNELS[k][0], "iterations": n, "expected": int(e),
             "measured": int(m), "ticks": int(t)}
            for (k, n), e, m, t in zip(cases, expected, measured, ticks)]
    tot = expected + overhead
    return {"target": target, "machine": TARGETS[target]["machine"], "shift": shift,
            "vernier": vernier, "cases": len(cases), "overhead": overhead,
            "exact": bool(np.all(measured == expected)),
            "max_abs_error": int(np.max(np.abs(measured - expected))),
            "max_error_bound": bound, "ticks_per_insn": ticks_per_insn(shift),
            "ticks_fit": float(np.dot(tot, ticks) / np.dot(tot, tot)),
            "max_instructions": int(expected.max()), "rows": rows}


__all__ = ["CAL_ITERS", "CAL_KERNELS", "LONG_CASE", "calibrate", "calibration_cases"]
