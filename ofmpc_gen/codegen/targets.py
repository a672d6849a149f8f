"""C of the constrained target selector (``target=constrained``): a second das solver.

The target QP (:class:`ofmpc_gen.design.targets.TargetQp`) is a QP in ut alone with the
design's input rows: the dual active-set method generates it like the MPC's QP (one move,
``M = 1``) under the prefix ``<name>_tq``, and certifies it on its own
(:mod:`ofmpc_gen.certify.targets`; certificate.json ``"targets"``).  Its files are the
ones certification compiles, byte for byte; only ``<name>_tq_config.h`` differs: in the
folder it takes the controller's precision macro and symbol suffix, so one
``-D<NAME>_USE_FLOAT`` still chooses the precision of everything.
"""
from __future__ import annotations

from typing import Dict, Optional

import numpy as np

from ..design.record import DesignRecord
from ..design.targets import INSIDE_TOL
from .env import render
from .literals import c_literal, product_body
from ..design.region import qp_input_scale
from .qp import QpSolverSpec, Schedule, get_method
from .qp.spec import in_qp_units

#: The target solver's prefix after the controller's name.
SUFFIX = "tq"


def target_prefix(name: str) -> str:
    """``<name>_tq``: the prefix of the target solver's symbols and files."""
    return f"{name}_{SUFFIX}"


def has_target_qp(record: DesignRecord) -> bool:
    """Whether the design selects its targets with the target QP (``target=constrained``)."""
    return record.options.constraints.target == "constrained"


def target_spec(record: DesignRecord) -> QpSolverSpec:
    """The target QP as solver data: H of :class:`TargetQp`, its input rows (the design's,
    bounds scaled by ``target_share``), one move; in the QP's input units, as the
    controller's QP (:func:`~ofmpc_gen.design.region.qp_input_scale`)."""
    tq = record.target_qp
    lim = tq.limits
    return in_qp_units(QpSolverSpec(name=target_prefix(record.name), H=np.eye(tq.H.shape[0]),
                                    Ku=np.asarray(lim.A, float), b_up=lim.up, b_lo=lim.lo,
                                    M=1), qp_input_scale(record), tq.H)


def target_schedule(certificate: dict) -> Optional[Schedule]:
    """The certified counts of the target solver in certificate.json (None: none there)."""
    t = certificate.get("targets")
    if not t:
        return None
    return Schedule(t["method"], {"iterations": int(t["double"]["iterations"])},
                    {"iterations": int(t["float"]["iterations"])})


def target_files(name: str) -> tuple:
    """Names of the target solver's files in the folder of controller ``name``."""
    pre = target_prefix(name)
    return tuple(sorted((*get_method("das").files(pre), f"{pre}_config.h")))




def render_target_solver(record: DesignRecord, schedule: Schedule, digest: str
                         ) -> Dict[str, str]:
    """The target solver's files of the folder (the certified ones plus the bridge)."""
    spec = target_spec(record)
    files = get_method(schedule.method).render(spec, schedule, digest=digest)
    pre = spec.name
    files[f"{pre}_config.h"] = render("target_config.h.j2", {
        "pre": pre, "PRE": pre.upper(), "name": record.name, "NAME": record.name.upper(),
        "suffix": SUFFIX})
    return files


def target_kernels(record: DesignRecord) -> str:
    """The C of the constrained targets: the QP's linear term, the move of xt along Xu, the
    test whether the exact ut is inside the limits, and the selection
    (``templates/target_kernels.c.j2``, ``templates/target_select.c.j2``)."""
    tq = record.target_qp
    Gu, hu = tq.limits.rows
    tests = [{"terms": [{"lit": c_literal(a), "k": k} for k, a in enumerate(row) if a != 0.0],
              "bound": c_literal(bound + INSIDE_TOL)} for row, bound in zip(Gu, hu)]
    unit = qp_input_scale(record)            # gt in the QP's units: rows times s (exact)
    return render("target_kernels.c.j2", {
        "gradient": product_body("gt", [(-tq.Hg * unit[:, None], "ut")]),
        "unit": [(i, c_literal(v)) for i, v in enumerate(unit) if v != 1.0],
        "shift": product_body("xt", [(tq.Xu, "du")], accumulate=True),
        "tol": f"{INSIDE_TOL:g}", "tests": tests, "name": record.name,
        "pre": target_prefix(record.name), "PRE": target_prefix(record.name).upper(),
    }).rstrip("\n")




__all__ = ["SUFFIX", "has_target_qp", "render_target_solver", "target_files",
           "target_kernels", "target_prefix", "target_schedule", "target_spec"]
