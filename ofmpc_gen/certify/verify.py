"""verify: rebuild a generated folder and re-check it.

1. build the library in double and float with the strict flags (host cc);
2. re-run the certification on the certificate's seeded instances (its closed-loop run,
   region draws, stress cases, validation draws and the worst instances its search
   found) with the folder's own ``<name>_qp.c`` as it ships (the certified schedule is
   its header default):
   max |du0| and constraint violation against the exact reference, within the
   certificate's own tolerances (double 1e-6 / 1e-9, float 1e-3 / 1e-9 of the inputs'
   size: the largest |u_i| the limits allow);
3. closed loop on the nonlinear plant, the compiled controller against the
   Python reference controller (lift-up from 40 % of the clearance, noise and
   impacts): max input difference and max state difference.
"""
from __future__ import annotations

import os
import tempfile
from typing import Callable, Optional

import numpy as np

from ..codegen.abi import precision_macro
from ..codegen.manifest import folder_kind
from ..codegen.qp import PRECISIONS, get_method
from ..design.record import DesignRecord, load_record
from ..design.region import qp_input_scale, qp_unit_text
from ..design.reference import HARD_ROW_TOL, ReferenceController
from ..errors import DesignError
from ..toolchain.binding import CController, CompiledQp
from ..toolchain.build import build_controller, library_sources
from ..toolchain.compile import compile_library
from .certificate import read_certificate
from .cert_set import certification_set
from .exact_cert import check_samples
from .closed_loop import envelope_run
from .compare import compare
from .instances import exact_solutions, problem_from_design
from .targets import saturation_reference, saturation_run, target_problem, target_set


def closed_loop_agreement(design, out_dir: str, steps: int = 1200, seed: int = 4,
                          reference: Optional[Callable[[], object]] = None) -> dict:
    """Compiled vs Python reference (``reference()`` makes one; default
    :class:`ReferenceController`) on the nonlinear certification run (same noise, same
    impacts): two independent closed loops (``max_du``, ``max_dx``), and the measurements
    of the compiled loop replayed into the reference (``replay_max_du``); input
    differences in the QP's units (:func:`~ofmpc_gen.design.region.qp_input_scale`: the
    design's own for inputs of size 1/4 to 4), as the certificate's tolerances.  The replay
    compares the two controllers alone; the independent runs also let the plant amplify
    any difference, which a loop held at a limit in most periods does without bound
    (amb_cone with a reduced observer and du_max = 0.6 A: the rate limit active in 1,167
    of 1,200 periods, the runs 6.5e-5 A apart at the end, the replay 2.4e-13 A)."""
    make = reference or (lambda: ReferenceController(design))
    rc = envelope_run(design, CController(out_dir), steps, seed, strict=False)
    rp = envelope_run(design, make(), steps, seed, strict=False)
    replay = make()
    unit = qp_input_scale(design)       # differences in the QP's units, as its tolerances
    du_replay = max(float(np.max(np.abs(replay.step(y)[0] - u) / unit))
                    for y, u in zip(rc.y, rc.u))
    Gu, hu = design.limits.rows
    margin = float(np.max((rc.u - design.info.u0) @ Gu.T - hu))
    n = min(len(rc.u), len(rp.u))
    out = {"steps": steps, "max_du": float(np.max(np.abs(rc.u[:n] - rp.u[:n]) / unit)),
           "max_dx": float(np.max(np.abs(rc.x[:n] - rp.x[:n]))), "replay_max_du": du_replay,
           "max_abs_y": float(np.max(np.abs(rc.y))), "limit_margin": margin,
           "held_c": bool(np.isnan(rc.stopped_at)),
           "held_python": bool(np.isnan(rp.stopped_at)),
           "left_at_s": min((float(r.stopped_at) for r in (rc, rp)
                             if not np.isnan(r.stopped_at)), default=None)}
    out["held"] = out["held_c"] and out["held_python"]
    if design.coil is not None:
        coil = rc.coil_currents(design.coil)
        out.update({"coil_min_A": float(coil.min()), "coil_max_A": float(coil.max())})
    return out


def shipped_solver(out_dir: str, spec, precision: str, work: str, method=None,
                   owner: Optional[str] = None) -> CompiledQp:
    """The folder's own QP sources compiled as they ship (header defaults: the certified
    schedule and kernels), not a fresh rendering; ``owner``: the controller whose precision
    macro the solver takes (the target QP's, ``<name>_tq``)."""
    up = (owner or spec.name).upper()
    srcs = [p for p in library_sources(out_dir) if os.path.basename(p).startswith(f"{spec.name}_qp")]
    res = compile_library(srcs, os.path.join(work, precision), f"{spec.name}_qp_{precision}",
                          defines=[precision_macro(up, precision)])
    return CompiledQp(res.shared_lib, spec, precision, method)


#: Where a folder has no certificate (a PD read-off), the replay's tolerance: double's
#: certified first-move accuracy (schedules._tolerance) [input units].
REPLAY_TOL = 1e-6
#: How far outside its limits a compiled command may be (the hard rows' rounding, as the
#: reference's HARD_ROW_TOL) [input units].
LIMIT_TOL = HARD_ROW_TOL


def replay_tolerance(cert_data: Optional[dict]) -> float:
    """The closed-loop replay's tolerance: the certificate's double first-move tolerance
    (the compiled step and the reference differ by the QP's certified accuracy and the
    estimator's rounding), else float's for a float-only certificate, else REPLAY_TOL."""
    for prec in ("double", "float"):
        if cert_data and prec in cert_data and "tol_du0" in cert_data[prec]:
            return float(cert_data[prec]["tol_du0"])
    return REPLAY_TOL


def _closed_loop_ok(cl: dict, tol: float = REPLAY_TOL) -> bool:
    """The replayed controllers agree within ``tol`` (recorded as ``replay_tol``), the
    compiled loop stays inside its limits (``limit_tol``), and both
    loops hold the plant (inside twice the range: verify's run has another seed than the
    certificate's, so a design that held that one only fails here; one loop of the two
    dropping it means the design sits on the edge, where rounding decides); the independent
    runs are reported: they may drift apart where the loop amplifies rounding."""
    cl["replay_tol"], cl["limit_tol"] = float(tol), float(LIMIT_TOL)
    return bool(cl["replay_max_du"] <= tol and cl["limit_margin"] <= LIMIT_TOL and cl["held"])


def verify_pid(out_dir: str) -> dict:
    """A PID read-off folder: both builds, then the compiled controller against its Python
    statement (:class:`ofmpc_gen.design.pid.PidController`) in the certification run."""
    from ..design.pid import PidController
    design = load_record(out_dir)
    report = {"controller": design.name, "method": "none", "kind": "pid", "builds": {}}
    for prec in ("double", "float"):
        b = build_controller(out_dir, prec)
        report["builds"][prec] = {"imports": b.imports, "library": b.library.static_lib}
    cl = closed_loop_agreement(design, out_dir, reference=lambda: PidController(design))
    cl["ok"] = _closed_loop_ok(cl)
    report["closed_loop"] = cl
    report["ok"] = cl["ok"]
    return report


def verify_targets(design: DesignRecord, out_dir: str, entry: dict) -> dict:
    """``verify`` of the target QP: the folder's own ``<name>_tq_qp.c`` on the certificate's
    draws and searched worst instances against the exact reference, both precisions; then
    the compiled controller against the Python one in :func:`saturation_run`."""
    problem = target_problem(design)
    cs = target_set(design, int(entry["seed"]))
    precs = [p for p in PRECISIONS if p in entry]
    found = [np.asarray(entry[p]["search"]["worst_g"], float) for p in precs]
    gs = np.vstack([cs.gs, cs.validation_g, np.array(found)])
    refs = exact_solutions(problem, gs)
    out: dict = {"instances": len(gs)}
    with tempfile.TemporaryDirectory() as wd:
        for prec in precs:
            k = int(entry[prec]["iterations"])
            c = compare(shipped_solver(out_dir, problem.spec, prec, wd, get_method("das"),
                                       owner=design.name), problem, gs, refs, iterations=k)
            tol = float(entry[prec]["tol_du0"])
            out[prec] = {"iterations": k, "max_du0": c.max_du0, "tol_du0": tol,
                         "max_violation": c.max_violation,
                         "ok": bool(c.max_du0 <= tol and c.max_violation <= LIMIT_TOL)}
    out["saturation_run"] = saturation_agreement(design, out_dir)
    sr = out["saturation_run"]
    out["ok"] = bool(all(out[p]["ok"] for p in precs) and sr["ok"])
    return out


def saturation_agreement(design: DesignRecord, out_dir: str) -> dict:
    """The compiled controller against the Python one in :func:`saturation_run`: the
    measurements of the compiled loop replayed into the reference (``replay_max_du``, the
    verdict, as in :func:`closed_loop_agreement`), and the two independent loops (``max_du``,
    ``max_dx`` relative to each state's size over the run, where they stop).  ``held``
    says whether the design kept its outputs inside twice their range: a design that
    leaves it under references its inputs cannot hold does so in Python too (amb_cone
    with target_share 0.5 and du_max = 0.6 A: after 91 saturated periods, both loops
    within 9e-13 A); that is reported, not a mismatch of the C."""
    rc = saturation_run(design, CController(out_dir))
    rp = saturation_run(design, ReferenceController(design))
    n = min(len(rc.u), len(rp.u))
    ref, tq = saturation_reference(design), design.target_qp
    r0 = design.targets.Hsel @ design.info.y0
    replay = ReferenceController(design)
    du_replay = max(float(np.max(np.abs(replay.step(y, r0 + ref(t))[0] - u)))
                    for y, u, t in zip(rc.y, rc.u, rc.t))
    saturated = int(sum(not tq.inside(design.targets(dh, ref(t))[1])
                        for dh, t in zip(rp.dhat[:n], rp.t[:n])))
    size = np.maximum(1.0, np.max(np.abs(rp.x[:n]), axis=0))
    out = {"steps": n, "stopped": bool(np.isfinite(rp.stopped_at)),
           "stopped_c": bool(np.isfinite(rc.stopped_at)),
           "held": not bool(np.isfinite(rp.stopped_at)), "replay_max_du": du_replay,
           "max_du": float(np.max(np.abs(rc.u[:n] - rp.u[:n]))),
           "max_dx": float(np.max(np.abs(rc.x[:n] - rp.x[:n]) / size)),
           "periods_saturated": saturated}
    Gu, hu = design.limits.rows
    out["limit_margin"] = float(np.max((rc.u - design.info.u0) @ Gu.T - hu))
    out["replay_tol"], out["limit_tol"] = replay_tolerance(None), float(LIMIT_TOL)
    out["ok"] = bool(du_replay <= out["replay_tol"] and out["limit_margin"] <= LIMIT_TOL)
    return out


def verify(out_dir: str, *, n: Optional[int] = None) -> dict:
    """Rebuild and re-check ``out_dir``; returns the report (``report["ok"]``)."""
    if folder_kind(out_dir) == "pid":
        return verify_pid(out_dir)
    design = load_record(out_dir)
    cert = read_certificate(out_dir)
    precs = cert.precisions
    report = {"controller": design.name, "method": cert.method.name, "builds": {},
              "unit": qp_unit_text(design), "precisions": list(precs)}
    for prec in precs:
        b = build_controller(out_dir, prec)
        report["builds"][prec] = {"imports": b.imports, "library": b.library.static_lib}
    problem = problem_from_design(design)
    n = int(cert.data["instances"]) if n is None else n
    cs = certification_set(design, problem, n, int(cert.data["seed"]))
    found = [np.asarray(cert.data[p]["search"]["worst_g"], float) for p in precs
             if "search" in cert.data[p]]
    gs = np.vstack([cs.gs[:n], cs.validation_g] + ([np.array(found)] if found else []))
    refs = exact_solutions(problem, gs)
    with tempfile.TemporaryDirectory() as wd:
        for prec in precs:
            cp = cert.data[prec]
            k = int(cp["iterations"])
            c = compare(shipped_solver(out_dir, problem.spec, prec, wd, cert.method), problem,
                        gs, refs, iterations=k)
            tol = float(cp["tol_du0"])
            report[prec] = {"iterations": k, "polish_steps": cp.get("polish_steps"),
                            "instances": len(gs), "max_du0": c.max_du0,
                            "max_violation": c.max_violation, "tol_du0": tol,
                            "ok": bool(c.max_du0 <= tol and c.max_violation <= LIMIT_TOL)}
    report["closed_loop"] = closed_loop_agreement(design, out_dir)
    cl = report["closed_loop"]
    cl["ok"] = _closed_loop_ok(cl, replay_tolerance(cert.data))
    report["ok"] = all(report[p]["ok"] for p in precs) and cl["ok"]
    if "targets" in cert.data:
        report["targets"] = verify_targets(design, out_dir, cert.data["targets"])
        report["ok"] = report["ok"] and report["targets"]["ok"]
    exact = check_samples(design, cert.data)
    if exact:                       # the exact certificate's pieces, re-run at sample points
        report["exact"] = exact
        report["ok"] = report["ok"] and all(e["ok"] for e in exact.values())
    return report
