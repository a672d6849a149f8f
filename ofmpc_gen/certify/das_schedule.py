"""Certify the iteration count K of the dual active-set method against an exact reference.

The compiled solver (one tunable build per precision, K set at run time) is measured as
in :mod:`.schedules` (``du0``, ``dz``, violation; default tolerances 1e-6 A / 1e-9 A in
double, 1e-3 A in float).  The method has a property the scan uses: once an iteration
finds the working set optimal it changes nothing, and neither does any later one, so an
instance whose solve at ``k_max`` changed the working set in ``w < k_max`` iterations
(``info.polished``) returns the same z for every K >= w.  Hence:

1. one run of every instance at ``k_max`` (more while some instance is still changing
   there) gives its result for all K >= w_i;
2. the scan goes down from K = max w: at each K only the instances with w_i > K are
   run again; the first K that fails ends it;
3. the certified K is the smallest with every count K' >= K passing (within tolerance, and
   at most :data:`FALSE_ALARM_SHARE` of the instances flagged: stronger than the
   interior point's "K and the next ``confirm`` counts"); K .. K + ``confirm`` are then
   run in full on every instance (not from the shortcut) and must pass.

An instance may still change its working set at the cap (float rounding on a vertex
with more active rows than variables, where two nearly dependent rows keep exchanging:
2 of ~10,000 instances of a rate-limited amb_cone before the float build's rate rows were
tightened, their first move within 5e-5 A of the exact one at every count).  Such an instance has no shortcut: it is run at every
count the scan visits, so the statement for it is "every count from K to the cap", and
certificate.json counts them (``unsettled_at_cap``).  It still fails the certificate if
its answer at the cap is beyond tolerance.
"""
from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..codegen.qp import get_method
from ..design.exact_qp import ExactSolution
from ..errors import DesignError
from ..toolchain.binding import CompiledQp, build_solver
from .compare import Comparison, InstanceErrors, run_instances
from .instances import QpProblem
from .schedules import Certificate, _tolerance, _violation_tolerance, _workdir


def _subset(errors: InstanceErrors, idx: np.ndarray, part: InstanceErrors) -> InstanceErrors:
    """``errors`` with the instances ``idx`` replaced by ``part``."""
    def put(a, b):
        a = a.copy()
        a[idx] = b
        return a
    return InstanceErrors(*(put(getattr(errors, f), getattr(part, f))
                            for f in ("du0", "dz", "viol", "not_ok", "step", "du0r")))


def _scan_down(run, summary, top: InstanceErrors, ok) -> Tuple[int, List[Comparison]]:
    """(K, failed): the smallest K with every count from K up to the most working-set
    changes passing ``ok``, each count from the shortcut (only the instances still changing
    above it run again), and the comparison of the count below K that failed (if any)."""
    work = top.step
    chosen = int(work.max())
    for k in range(chosen - 1, 0, -1):
        idx = np.nonzero(work > k)[0]
        c = summary(k, _subset(top, idx, run(k, idx)))
        if not ok(c):
            return chosen, [c]
        chosen = k
    return chosen, []


#: Most certification instances a certified count may flag NOT_CONVERGED, as a share (all
#: of them correct: every answer is within tolerance).  A flag sends the period to the
#: fallback plan, so a count whose first move is right but whose working set is not yet
#: optimal on many instances (output rows of far steps still being added) is not enough.
FALSE_ALARM_SHARE = 1e-3


def _passes(c: Comparison, tol_du0: float, tol_violation: float) -> bool:
    """Within the tolerances, and at most FALSE_ALARM_SHARE of the instances flagged."""
    return c.passes(tol_du0, tol_violation) and c.n_not_ok <= FALSE_ALARM_SHARE * c.n


def _caps(slots: int, k_max: Optional[int], k_cap: Optional[int]) -> Tuple[int, int]:
    """(first count, cap) of the scan: 2 NSL + 10 and 8 NSL + 40 unless given (NSL the
    working set's slots: soft output rows add one each)."""
    k_max = int(k_max) if k_max is not None else 2 * slots + 10
    return k_max, int(k_cap) if k_cap is not None else max(k_max, 8 * slots + 40)


def certify_das(problem: QpProblem, gs: np.ndarray, refs: Sequence[ExactSolution], *,
                precision: str = "double", tol_du0: Optional[float] = None,
                tol_violation: Optional[float] = None, confirm: int = 2,
                k_max: Optional[int] = None,
                k_cap: Optional[int] = None, workdir: Optional[str] = None,
                refs_rounded: Optional[Sequence[ExactSolution]] = None,
                solver: Optional[CompiledQp] = None) -> Certificate:
    """The smallest certified iteration count K of the das solver of ``problem``.

    The first run is at ``k_max`` (default 2 NSL + 10, NSL the slots: NV plus the output
    row pairs), doubled while an instance still changes its working set there, up to
    ``k_cap`` (default 8 NSL + 40); an instance still
    changing at ``k_cap`` is run at every count scanned (``unsettled``, module docstring),
    and the method is uncertified (``iterations`` None) if the cap itself fails.  The scan
    of the result holds the failing count below K (if any) and K .. K + confirm;
    ``max_work`` is the most working-set changes of an instance (beyond it every count
    passes, for the settled instances).
    """
    tol_du0 = _tolerance(precision, tol_du0, problem.scale)
    tol_violation = _violation_tolerance(tol_violation, problem.scale)
    spec = problem.spec
    k_max, k_cap = _caps(spec.nv + spec.n_out, k_max, k_cap)
    refs = list(refs)
    rr = list(refs_rounded) if refs_rounded is not None else None
    with _workdir(workdir) as wd:
        solver = solver or build_solver(spec, wd, precision, method=get_method("das"),
                                        tunable=True)

        def run(k: int, idx: Optional[np.ndarray] = None) -> InstanceErrors:
            solver.set_counts({"iterations": k})
            if idx is None:
                return run_instances(solver, problem, gs, refs, rr)
            return run_instances(solver, problem, gs[idx], [refs[i] for i in idx],
                                 None if rr is None else [rr[i] for i in idx])

        def summary(k: int, e: InstanceErrors) -> Comparison:
            return e.comparison(precision, k, False)

        top = run(k_max)
        while np.any(top.step >= k_max) and k_max < k_cap:
            k_max = min(2 * k_max, k_cap)
            top = run(k_max)
        work = top.step
        unsettled = int(np.sum(work >= k_max))
        scan: List[Comparison] = []
        if not _passes(summary(k_max, top), tol_du0, tol_violation):
            scan.append(summary(k_max, top))
            return Certificate(precision=precision, iterations=None, tol_du0=tol_du0,
                               tol_violation=tol_violation, n=len(gs), scan=tuple(scan),
                               max_work=int(work.max()), unsettled=unsettled)
        chosen, failed = _scan_down(run, summary, top,
                                    lambda c: _passes(c, tol_du0, tol_violation))
        scan += failed
        for k in range(chosen, chosen + confirm + 1):
            c = summary(k, run(k))
            if not _passes(c, tol_du0, tol_violation):
                raise DesignError("certificate", f"das, {precision}: K = {k} fails in a full "
                                                 "run although its scan passed (the solver "
                                                 "does not keep an optimal working set)")
            scan.append(c)
    return Certificate(precision=precision, iterations=chosen, tol_du0=tol_du0,
                       tol_violation=tol_violation, n=len(gs), scan=tuple(scan),
                       polish_steps=None, max_work=int(work.max()), unsettled=unsettled)


__all__ = ["certify_das"]
