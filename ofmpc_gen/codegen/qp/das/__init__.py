"""The fixed-work dual active-set method ("das"): DAQP's decisions, branch-free iterations.

Files: ``<name>_qp.h`` (qp_das.h.j2), ``<name>_qp.c`` (qp_das.c.j2: the tables of
:mod:`.model` and the straight-line kernels of :mod:`.kernels`) and ``<name>_qp_das.inc``
(the static algorithm ``templates/qp_das.c``, copied verbatim).  Schedule: ``iterations``,
the fixed count K, per precision.  Its Python reference, bit for bit the C, is
:mod:`ofmpc_gen.certify.das_reference`.
"""
from __future__ import annotations

from typing import Dict, Mapping, Optional

from ...env import render, static_source
from .. import QpMethod, QpSolverSpec, Schedule
from .context import solver_context
from .model import build_model, check_spec

#: Placeholder printed for the count when rendering without a schedule (certificate digest).
UNSET = "UNSET"

#: Cortex-M4F instruction model of one float solve (:meth:`DasMethod.cost`), fitted to
#: qemu-system-arm (mps2-an386, -icount shift=0, SysTick around the call, arm-none-eabi-gcc
#: 12 -O2) of the three checked-in controllers at K = 0..30 in their tunable builds:
#: setup + final = S0 + S1 (2 nnz(A) + nnz(H^-1) + nnz(H)) + S2 NROW + S3 NV^2;
#: one iteration on ns slots = I0 + I1 (2 nnz(A) + nnz(H^-1)) + I2 NROW + I3 ns + I4 ns^2.
SETUP_COST = (600.0, 4.0, 30.0, 3.9)
ITERATION_COST = (300.0, 3.0, 14.0, 60.0, 10.5)


class DasMethod(QpMethod):
    """Dual active set with a fixed iteration count, refinement and a final shrink."""

    name = "das"
    title = "fixed-work dual active set (DAQP-like, branch-free iterations)"
    counts = ("iterations",)

    def check(self, spec: QpSolverSpec) -> None:
        """Raise DesignError for a QP the method is not generated for (too many variables)."""
        check_spec(spec)

    def default_schedule(self) -> Schedule:
        """24 iterations in both precisions (uncertified)."""
        return Schedule(self.name, {"iterations": 24}, {"iterations": 24})

    def files(self, name: str) -> tuple:
        """The header, the data + kernels file and the static algorithm."""
        return (f"{name}_qp.c", f"{name}_qp.h", f"{name}_qp_das.inc")

    def cost(self, spec: QpSolverSpec, counts: Mapping[str, int]) -> float:
        """Estimated Cortex-M4F instructions of one float solve with K = counts["iterations"]:
        the fitted model :data:`SETUP_COST` + the iterations of the phase schedule at
        :data:`ITERATION_COST` each (see there for the measurement)."""
        model = build_model(spec)
        nnz_a = int((model.A != 0).sum())
        nnz_hi = int((model.Hi != 0).sum())
        nnz_h = int((spec.H != 0).sum())
        s0, s1, s2, s3 = SETUP_COST
        i0, i1, i2, i3, i4 = ITERATION_COST
        total = s0 + s1 * (2 * nnz_a + nnz_hi + nnz_h) + s2 * model.m + s3 * model.nv ** 2
        k, start = int(counts["iterations"]), 0
        for ns, end in model.phases:
            stop = k if end == 0 else min(k, end)
            n = max(0, stop - start)
            total += n * (i0 + i1 * (2 * nnz_a + nnz_hi) + i2 * model.m + i3 * ns + i4 * ns * ns)
            start = max(start, stop)
        return float(total)

    def render(self, spec: QpSolverSpec, schedule: Optional[Schedule], *,
               digest: str = "") -> Dict[str, str]:
        """``<name>_qp.h``, ``<name>_qp.c`` and ``<name>_qp_das.inc``."""
        if schedule is None:
            counts = {"double": {"iterations": UNSET}, "float": {"iterations": UNSET}}
        else:
            counts = {"double": dict(schedule.double), "float": dict(schedule.float)}
        ctx = solver_context(build_model(spec), counts, digest)
        c, h, inc = self.files(spec.name)
        return {h: render("qp_das.h.j2", ctx), c: render("qp_das.c.j2", ctx),
                inc: static_source("qp_das.c")}


__all__ = ["DasMethod", "ITERATION_COST", "SETUP_COST"]
