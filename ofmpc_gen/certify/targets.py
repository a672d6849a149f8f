"""Certify the constrained target selector's QP (``target=constrained``) like the MPC's.

The target QP (:class:`ofmpc_gen.design.targets.TargetQp`) has the linear term
g = -Hg ut_e, ut_e = Tu [dhat; r] the exact target input, so over the design's declared
region of dhat and r (:func:`ofmpc_gen.design.region.default_region`, the same boxes the
MPC's certificate covers) its instances are g = Gt theta, theta = [dhat; r],
Gt = -Hg Tu.  The certification draws them as for the MPC (uniform, vertices, faces,
critical-region boundaries; :func:`.region.draw_instances`), climbs to the worst one, scans
the das iteration count against the exact reference in both precisions, cross-checks each
precision on the other's search and validates on fresh draws (:mod:`.jobs`).  The result is
certificate.json's ``"targets"`` entry.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from ..codegen.qp import PRECISIONS, get_method
from ..codegen.targets import has_target_qp, target_spec
from ..design.record import DesignRecord
from ..design.region import Region, default_region, qp_unit_text
from ..errors import DesignError
from .cert_set import CertSet
from .instances import QpProblem, active_fraction, exact_solutions
from .jobs import job_summary, run_jobs, why_not
from .region import draw_instances

#: Region draws of the target QP's certification and of its validation.
N_TARGET = 3000
N_TARGET_VALIDATION = 2000


def target_problem(record: DesignRecord) -> QpProblem:
    """The target QP as a certification problem (no state box: g comes from Gt theta; the
    tolerances relative to the inputs' size, as the controller QP's)."""
    spec = target_spec(record)
    from ..design.region import input_box
    return QpProblem(spec=spec, F=np.zeros((0, spec.nv)), x_box=np.zeros(0),
                     scale=float(np.max(input_box(record) / spec.z_scale))
                     if record.limits is not None else 1.0)


def target_region(record: DesignRecord) -> tuple:
    """(Region of theta = [dhat; r], Gt): the MPC's region without the state part."""
    reg = default_region(record)
    nx = record.model.nx
    Gt = -(record.target_qp.Hg * target_spec(record).z_scale[:, None]) @ record.targets.T[nx:, :]
    return Region(x=np.zeros(0), d=reg.d, r=reg.r, source=dict(reg.source)), Gt


def target_set(record: DesignRecord, seed: int, n: int = N_TARGET,
               n_validation: int = N_TARGET_VALIDATION) -> CertSet:
    """Certification and validation draws of the target QP."""
    problem = target_problem(record)
    spec = problem.spec
    region, Gt = target_region(record)
    draws = draw_instances(Gt, region, spec, n, seed)
    val = draw_instances(Gt, region, spec, n_validation, seed + 1)
    refs = exact_solutions(problem, np.vstack([draws.g, val.g]))
    return CertSet(gs=draws.g, refs=refs[:n], n_closed_loop=0, n_region=n, n_stress=0,
                   region=region, Gt=Gt, region_theta=draws.theta, validation_g=val.g,
                   validation_refs=refs[n:], seed=seed, unit=qp_unit_text(record))


def certify_targets(record: DesignRecord, seed: int,
                    precisions: Sequence[str] = PRECISIONS) -> Optional[dict]:
    """certificate.json's ``"targets"`` entry (None without ``target=constrained``), in
    ``precisions`` (those of the MPC's certificate).

    Raises
    ------
    DesignError
        Naming ``target`` when the target QP does not certify (with the reason).
    """
    if not has_target_qp(record):
        return None
    problem = target_problem(record)
    cs = target_set(record, seed)
    results = run_jobs(["das"], problem, cs, precisions)
    bad = [w for w in (why_not(results[("das", p)]) for p in precisions) if w]
    if bad:
        raise DesignError("target", "the constrained target QP does not certify: "
                                    + "; ".join(bad) + " (use target=exact, or a smaller "
                                    "region_d / region_r)")
    active = active_fraction(problem, cs.refs)
    return {"method": "das", "solver_digest": get_method("das").digest(problem.spec),
            "seed": seed,
            "instances": len(cs.gs), "instance_kinds": cs.counts(),
            "region": {"dhat": cs.region.d.tolist(), "r": cs.region.r.tolist()},
            "active_fraction": active,
            **{p: job_summary(results[("das", p)]) for p in precisions}}


#: Periods of the target-saturation run of ``verify`` and its reference corners.
SATURATION_STEPS = 600


def saturation_reference(design: DesignRecord, steps: int = SATURATION_STEPS):
    """r(t) of :func:`saturation_run` as deviations from r0: every controlled output at its
    full reference range with alternating signs from a sixth of the run, flipped after a
    little more than half of it: references the inputs cannot hold all at once, so the
    constrained targets leave the exact ones."""
    from ..codegen.controller import y_limit
    rl = design.targets.Hsel @ y_limit(design)
    sign = np.where(np.arange(rl.size) % 2 == 0, 1.0, -1.0)

    def ref(t: float) -> np.ndarray:
        k = int(round(t / design.Ts))
        return (0.0 if k < steps // 6 else 1.0 if k < steps // 2 + steps // 12
                else -1.0) * sign * rl
    return ref


def saturation_run(design: DesignRecord, controller, steps: int = SATURATION_STEPS):
    """The closed loop on the nonlinear plant under :func:`saturation_reference`; it stops
    when an output leaves twice its range (an unstable plant without reserve may)."""
    from ..codegen.controller import y_limit
    from ..sim.simulate import simulate
    ref = saturation_reference(design, steps)
    r0 = design.targets.Hsel @ design.info.y0
    y0, span = design.info.y0, 2.0 * y_limit(design)
    return simulate(design.plant, controller, design.Ts, steps,
                    reference=lambda t: r0 + ref(t),
                    stop=lambda t, y, x: bool(np.any(np.abs(y - y0) > span)))


def targets_current(record: DesignRecord, data: dict) -> bool:
    """Whether certificate ``data`` has the target QP's entry exactly when the design needs
    one, certified for the solver it would render now."""
    entry = data.get("targets")
    if not has_target_qp(record):
        return entry is None
    return bool(entry) and entry.get("solver_digest") == get_method("das").digest(
        target_spec(record))


__all__ = ["N_TARGET", "N_TARGET_VALIDATION", "SATURATION_STEPS", "certify_targets",
           "saturation_reference", "saturation_run", "target_problem", "target_region",
           "target_set", "targets_current"]
