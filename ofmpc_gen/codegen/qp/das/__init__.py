"""The fixed-work dual active-set method ("das"): DAQP's decisions, branch-free iterations.

Files: ``<name>_qp.h`` (qp_das.h.j2), ``<name>_qp.c`` (qp_das.c.j2: the tables of
:mod:`.model` and the straight-line kernels of :mod:`.kernels`) and ``<name>_qp_das.inc``
(the static algorithm ``templates/qp_das.c``, copied verbatim).  Schedule: ``iterations``,
the fixed count K, per precision.  Certification runs this C itself, built for the host
(:mod:`ofmpc_gen.certify.das_run`: answers, and the working set of every iteration).
"""
from __future__ import annotations

from typing import Dict, Mapping, Optional

from ...env import render, static_source
from .. import QpMethod, QpSolverSpec, Schedule
from ..cost import das_instructions
from .context import solver_context
from .model import build_model, check_spec

#: Placeholder printed for the count when rendering without a schedule (certificate digest).
UNSET = "UNSET"

class DasMethod(QpMethod):
    """Dual active set with a fixed iteration count, refinement and a final shrink."""

    name = "das"
    title = "fixed-work dual active set (DAQP-like, branch-free iterations)"
    counts = ("iterations",)

    def check(self, spec: QpSolverSpec) -> None:
        """Raise DesignError for a QP the method is not generated for (too many variables,
        or u = 0 not strictly inside the limits: the final shrink needs it)."""
        check_spec(spec)
        build_model(spec)

    def default_schedule(self) -> Schedule:
        """24 iterations in both precisions (uncertified)."""
        return Schedule(self.name, {"iterations": 24}, {"iterations": 24})

    def files(self, name: str) -> tuple:
        """The header, the data + kernels file and the static algorithm."""
        return (f"{name}_qp.c", f"{name}_qp.h", f"{name}_qp_das.inc")

    def cost(self, spec: QpSolverSpec, counts: Mapping[str, int]) -> float:
        """Estimated Cortex-M4F instructions of one float solve with K = counts["iterations"]
        on the phase schedule (:func:`ofmpc_gen.codegen.qp.cost.das_instructions`, fitted
        to QEMU measurements of both methods: comparable with the interior point's)."""
        model = build_model(spec)
        return das_instructions(model.nv, model.m, int((model.A != 0).sum()),
                                int((model.Hi != 0).sum()), int((spec.H != 0).sum()),
                                model.phases, int(counts["iterations"]))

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


__all__ = ["DasMethod"]
