"""The fixed-iteration interior-point method (Mehrotra predictor-corrector + active-set polish).

Files: ``<name>_qp.h`` (qp_ipm.h.j2), ``<name>_qp.c`` (qp_ipm.c.j2: data and the
straight-line kernels of :mod:`.kernels`) and ``<name>_qp_ipm.inc`` (the static
algorithm ``templates/qp_ipm.c``, copied verbatim).  Schedule: ``iterations`` interior-point
iterations and ``polish_steps`` equality-QP solves of the polish, per precision.
"""
from __future__ import annotations

from typing import Dict, Mapping, Optional

from ....errors import DesignError
from ...env import render, static_source
from .. import QpMethod, QpSolverSpec, Schedule
from ..cost import ipm_instructions
from .context import DEFAULT_POLISH_STEPS, UNROLL_LIMIT, solver_context
from .kernels import factor_work

#: Work of one polish step relative to one interior-point iteration (callgrind, cone rig
#: M = 2, x86-64-v3 -O3, unrolled kernels: 2.3k vs 3.7k instructions): how the
#: certification ranks the method's own (iterations, polish steps) pairs.
POLISH_STEP_COST = 0.62
#: Placeholder printed for a count when rendering without a schedule (certificate digest).
UNSET = "UNSET"


class IpmMethod(QpMethod):
    """Mehrotra interior point with a final active-set polish, fixed counts."""

    name = "ipm"
    title = "fixed-iteration primal-dual interior point (Mehrotra) with an active-set polish"
    counts = ("iterations", "polish_steps")

    def check(self, spec: QpSolverSpec) -> None:
        """Raise DesignError for rate or output rows (its block kernels take the per-move
        input rows with constant bounds only)."""
        if spec.has_outputs:
            raise DesignError("y_max", "the interior point is generated for constant input "
                                       "rows only; a QP with output rows is solved by the "
                                       "dual active set (qp_method das)")
        if spec.has_rate:
            raise DesignError("du_max", "the interior point is generated for constant input "
                                        "rows only; a rate-limited QP is solved by the dual "
                                        "active set (qp_method das)")

    def default_schedule(self) -> Schedule:
        """12 iterations and the default polish steps in both precisions."""
        return Schedule(self.name, {"iterations": 12, "polish_steps": DEFAULT_POLISH_STEPS["double"]},
                        {"iterations": 12, "polish_steps": DEFAULT_POLISH_STEPS["float"]})

    def files(self, name: str) -> tuple:
        """The header, the data + kernels file and the static algorithm."""
        return (f"{name}_qp.c", f"{name}_qp.h", f"{name}_qp_ipm.inc")

    def cost(self, spec: QpSolverSpec, counts: Mapping[str, int]) -> float:
        """Estimated Cortex-M4F instructions of one float solve with these counts
        (:func:`ofmpc_gen.codegen.qp.cost.ipm_instructions`, fitted to QEMU measurements of
        both methods: comparable with the dual active set's), with the default kernels."""
        fw = factor_work(spec.nv)
        return ipm_instructions(spec.nv, spec.nc, fw, fw <= UNROLL_LIMIT,
                                int(counts["iterations"]), int(counts["polish_steps"]))

    def render(self, spec: QpSolverSpec, schedule: Optional[Schedule], *,
               digest: str = "") -> Dict[str, str]:
        """``<name>_qp.h``, ``<name>_qp.c`` and ``<name>_qp_ipm.inc``."""
        if schedule is None:
            unset = {"iterations": UNSET, "polish_steps": UNSET}
            counts = {"double": unset, "float": unset}
        else:
            counts = {"double": dict(schedule.double), "float": dict(schedule.float)}
        ctx = solver_context(spec, counts, digest)
        c, h, inc = self.files(spec.name)
        return {h: render("qp_ipm.h.j2", ctx), c: render("qp_ipm.c.j2", ctx),
                inc: static_source("qp_ipm.c")}


__all__ = ["IpmMethod", "POLISH_STEP_COST"]
