"""Held-out check of a generated folder over its declared region (``verify DIR --held-out N``).

N fresh draws over the region of the design (:func:`ofmpc_gen.certify.region.region_instances`
with a seed the certificate never used), solved by the folder's own ``<name>_qp.c`` as it
ships, in both precisions, against two independent exact references: the project's
(Clarabel, then the equality QP on its active set, KKT-checked) and DAQP's dual active set
(when the ``daqp`` package is installed), each instance taking the reference with the
smaller KKT residual when they differ.  Per precision it counts:

- ``beyond_tol``: instances whose first move is off by more than the certificate's tolerance
  (whatever the status);
- ``wrong_ok``: of those, the ones returned with status OK (must be 0: a silent error);
- ``false_alarm``: correct answers flagged NOT_CONVERGED (share of the correct ones);
- ``max_violation``: the worst constraint violation of a returned z [input units].
"""
from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..design.exact_qp import ExactSolution, daqp_solution, solution_on, solve_exact
from ..design.record import DesignRecord, load_record
from ..errors import DesignError
from ..workers import parallel_map
from ..codegen.qp import QpSolverSpec, spec_from_record
from .instances import exact_data, problem_from_design, violations
from .region import region_instances

#: Seed of the held-out draws (the certificate uses CERT_SEED; this one it never sees).
HELD_OUT_SEED = 77_001
#: Constraint violation a returned z may show, relative to max |h| (rounding of G z).
VIOLATION_REL = {"double": 1e-12, "float": 1e-6}


@dataclass(frozen=True)
class HeldOutRow:
    """One precision's outcome over the held-out draws."""

    precision: str
    instances: int
    tol: float
    beyond_tol: int
    wrong_ok: int
    flagged: int
    false_alarm: int
    false_alarm_share: float
    max_du0: float
    max_du0_ok: float
    max_violation: float
    violation_ok: bool

    @property
    def ok(self) -> bool:
        """No instance beyond tolerance, none wrong with OK, false alarms <= 0.1 %."""
        return (self.beyond_tol == 0 and self.wrong_ok == 0 and self.violation_ok
                and self.false_alarm_share <= 1e-3)


def _reference(p: np.ndarray, spec: QpSolverSpec, G: np.ndarray) -> tuple:
    """(z*, disagreement between the references [input units], source) of instance p."""
    H, g, G, h = exact_data(spec, p, G)      # the soft QP in [z; t] with output rows
    nv = spec.nv
    sol: ExactSolution = solve_exact(H, g, G, h)
    zd, _ = daqp_solution(H, g, G, h, primal_tol=None)   # DAQP as users run it
    if zd is None:
        return sol.z[:nv], float("nan"), "exact_qp"
    diff = float(np.max(np.abs(zd[:nv] - sol.z[:nv])))
    if diff <= 1e-10 * max(1.0, float(np.max(np.abs(sol.z)))):
        return sol.z[:nv], diff, "both"
    # DAQP's active set, solved exactly: keep it if its KKT residual is the smaller
    scale = max(1.0, float(np.max(np.abs(h))))
    other = solution_on(H, g, G, h, G @ zd - h > -1e-9 * scale)
    if other is not None and other.residuals.worst < sol.residuals.worst:
        return other.z[:nv], diff, "daqp"
    return sol.z[:nv], diff, "exact_qp"


def references(record: DesignRecord, gs: np.ndarray) -> List[tuple]:
    """Reference solutions of every instance row of ``gs`` (process pool)."""
    spec = spec_from_record(record)
    return parallel_map(_reference, list(gs), spec, spec.G(), min_chunk=100)


def held_out(out_dir: str, n: int = 20000, seed: int = HELD_OUT_SEED,
             precisions: Optional[Sequence[str]] = None) -> Dict[str, object]:
    """Run the folder's shipped QP solver on ``n`` held-out region draws (module docstring),
    in ``precisions`` (default: those its certificate covers)."""
    from ..codegen.manifest import folder_kind
    from .certificate import read_certificate
    from .verify import shipped_solver
    if folder_kind(out_dir) == "pid":
        raise DesignError("--held-out", f"{out_dir!r} is a PID read-off: it has no QP to check")
    record = load_record(out_dir)
    cert = read_certificate(out_dir)
    precisions = cert.precisions if precisions is None else tuple(precisions)
    problem = problem_from_design(record)
    draws = region_instances(record, n, seed)
    refs = references(record, draws.g)
    zr = np.array([r[0] for r in refs])
    disagree = np.array([r[1] for r in refs])
    spec, nu = problem.spec, problem.spec.nu
    rows = []
    with tempfile.TemporaryDirectory() as wd:
        for prec in precisions:
            solver = shipped_solver(out_dir, problem.spec, prec, wd, cert.method)
            tol = float(cert.data[prec].get("tol_du0", 1e-6 if prec == "double" else 1e-3))
            zs = np.empty_like(zr)
            st = np.empty(len(zr), int)
            for i, g in enumerate(draws.g):
                zs[i], st[i], _ = solver.solve(g)
            rows.append(_row(prec, tol, zs, st, zr, spec, draws.g, nu))
    return {"controller": record.name, "method": cert.method.name, "seed": seed,
            "instances": n, "region": draws.region.to_dict(),
            "active_share": float(np.mean([np.max(spec.G() @ z - spec.rhs(p)) > -1e-9
                                           for z, p in zip(zr, draws.g)])),   # soft too
            "reference_disagreement_max": float(np.nanmax(disagree)) if np.any(
                np.isfinite(disagree)) else None,
            "rows": [asdict(r) | {"ok": r.ok} for r in rows],
            "ok": all(r.ok for r in rows)}


def _row(prec: str, tol: float, zs, st, zr, spec: QpSolverSpec, ps, nu) -> HeldOutRow:
    du0 = np.max(np.abs(zs[:, :nu] - zr[:, :nu]), axis=1)
    bad, flagged = du0 > tol, st != 0
    viol = float(np.max(violations(spec, zs, ps)))
    hmax = float(np.max(np.abs(spec.h()))) + (float(np.max(np.abs(ps[:, spec.nv:])))
                                               if spec.n_shift else 0.0)
    correct = ~bad
    fa = int(np.sum(flagged & correct))
    return HeldOutRow(precision=prec, instances=len(zs), tol=tol, beyond_tol=int(bad.sum()),
                      wrong_ok=int(np.sum(bad & ~flagged)), flagged=int(flagged.sum()),
                      false_alarm=fa, false_alarm_share=fa / max(1, int(correct.sum())),
                      max_du0=float(du0.max()),
                      max_du0_ok=float(du0[~flagged].max()) if np.any(~flagged) else 0.0,
                      max_violation=viol,
                      violation_ok=viol <= VIOLATION_REL[prec] * hmax)


def format_held_out(rep: Dict[str, object]) -> str:
    """The table ``verify --held-out`` prints."""
    lines = [f"{rep['controller']} ({rep['method']}): {rep['instances']} held-out region draws "
             f"(seed {rep['seed']}), {100 * rep['active_share']:.1f} % constraint-active",
             f"{'precision':9} {'tol':>7} {'beyond':>6} {'wrong OK':>8} {'flagged':>7} "
             f"{'false alarm':>11} {'max|du0|':>9} {'max viol':>9}"]
    for r in rep["rows"]:
        lines.append(f"{r['precision']:9} {r['tol']:7.0e} {r['beyond_tol']:6d} {r['wrong_ok']:8d} "
                     f"{r['flagged']:7d} {100 * r['false_alarm_share']:10.3f}% "
                     f"{r['max_du0']:9.2e} {r['max_violation']:9.1e}")
    return "\n".join(lines)


__all__ = ["HELD_OUT_SEED", "HeldOutRow", "format_held_out", "held_out", "references"]
