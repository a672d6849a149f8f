"""Certify the schedule of the interior-point method against an exact reference.

The compiled solver (:func:`ofmpc_gen.toolchain.binding.build_solver`) is run on many QP instances --
states from the operating envelope, disturbances up to the actuator reach, and
constructed constraint-active and degenerate cases -- and compared with
:func:`ofmpc_gen.design.exact_qp.solve_exact`:

- ``du0``: max |z_0 - z*_0| over the first nu entries (the applied move) [A];
- ``dz``: max |z - z*| over all entries [A];
- ``violation``: max(G z - h) of the returned z, evaluated in double [A].

The schedule is a pair (k interior-point iterations, s polish steps).  A count k is
certified at s when k and the next ``confirm`` counts all meet the tolerances on every
instance (default 1e-6 A and 1e-9 A in double, 1e-3 A in float); :func:`certify`
finds the smallest k at a given s, :func:`certify_schedule` the certified pair of
least work k + POLISH_STEP_COST s (``generate`` uses the latter, k <= 20, s <= 10).
Both compile the solver once with ``<NAME>_QP_TUNABLE`` and set the counts at run time;
the s dimension costs nothing extra, because the first s steps of a longer polish are
the same computation (:class:`ScheduleGrid`).

The certified schedules of the checked-in controllers, with their errors, are in
``generated/<name>/certificate.json`` (10,000 instances each, see :mod:`ofmpc_gen.pipeline`).
Without the polish the interior point alone stalls on the degenerate instances
(3.6e-5 A in double and 0.19 A in float after 50 iterations, cone rig).
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..codegen.qp import get_method
from ..codegen.qp.ipm import POLISH_STEP_COST
from ..codegen.qp.ipm.context import DEFAULT_POLISH_STEPS
from ..design.exact_qp import ExactSolution
from ..errors import DesignError
from ..toolchain.binding import CompiledQp, build_solver
from .compare import Comparison, InstanceErrors, run_instances
from .instances import QpProblem, exact_solutions, sample_instances

@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify` for one precision."""

    precision: str
    iterations: Optional[int]
    tol_du0: float
    tol_violation: float
    n: int
    scan: Tuple[Comparison, ...]
    #: equality-QP solves of the polish the scan was run with
    polish_steps: Optional[int] = None
    #: dual active set: most iterations that changed the working set of an instance
    max_work: Optional[int] = None
    #: dual active set: instances still changing it at the cap (run at every count scanned)
    unsettled: int = 0

    @property
    def certified(self) -> Optional[Comparison]:
        """The comparison at the certified count (None when none certified)."""
        for c in self.scan:
            if c.iterations == self.iterations:
                return c
        return None


class ScheduleGrid:
    """Errors of every (iterations k, polish steps s <= s_max) of one tunable build.

    Per k two runs: the full polish (s_max steps) and none; any s in between follows
    exactly from the step at which each instance's candidate was accepted
    (:meth:`InstanceErrors.merge`), so the whole grid costs 2 runs per k and one compile.
    """

    def __init__(self, problem: QpProblem, gs: np.ndarray, refs: Sequence[ExactSolution],
                 precision: str, workdir: str, s_max: int,
                 refs_rounded: Optional[Sequence[ExactSolution]] = None, polish: bool = True,
                 solver: Optional[CompiledQp] = None):
        self.problem, self.gs, self.refs, self.refs_r = problem, gs, refs, refs_rounded
        self.precision, self.s_max, self.polish = precision, int(s_max), polish
        self.solver = solver or build_solver(problem.spec, workdir, precision,
                                             method=get_method("ipm"), tunable=True)
        self._runs: Dict[Tuple[int, int], InstanceErrors] = {}

    def _run(self, k: int, s: int) -> InstanceErrors:
        if (k, s) not in self._runs:
            self.solver.set_schedule(k, s)
            self._runs[(k, s)] = run_instances(self.solver, self.problem, self.gs, self.refs,
                                               self.refs_r)
        return self._runs[(k, s)]

    def comparison(self, k: int, s: int) -> Comparison:
        """Errors with k iterations and s polish steps (from the two runs of k,
        :meth:`InstanceErrors.merge`)."""
        if not self.polish or s == 0:
            return self._run(k, 0).comparison(self.precision, k, False, 0)
        full = self._run(k, self.s_max)
        return full.merge(self._run(k, 0), s).comparison(self.precision, k, True, s)


def _first_certified(scan: Sequence[Comparison], tol_du0: float, tol_violation: float,
                     confirm: int) -> Optional[int]:
    passing = [c.passes(tol_du0, tol_violation) for c in scan]
    for j in range(len(scan) - confirm):
        if all(passing[j:j + confirm + 1]):
            return scan[j].iterations
    return None


#: The certificate's first-move tolerance per precision and its violation tolerance,
#: relative to the inputs' size (:attr:`~.instances.QpProblem.scale`: 1e-6 A of a bearing
#: whose coils reach 1 A).
TOL_REL = {"double": 1e-6, "float": 1e-3}
VIOLATION_REL = 1e-9


def _tolerance(precision: str, tol_du0: Optional[float], scale: float = 1.0) -> float:
    """``tol_du0`` if given, else :data:`TOL_REL` of the precision times ``scale``."""
    if precision not in ("double", "float"):
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    return tol_du0 if tol_du0 is not None else TOL_REL[precision] * float(scale)


def _violation_tolerance(tol_violation: Optional[float], scale: float = 1.0) -> float:
    """``tol_violation`` if given, else :data:`VIOLATION_REL` times ``scale``."""
    return tol_violation if tol_violation is not None else VIOLATION_REL * float(scale)


def certify(problem: QpProblem, *, n: int = 10000, seed: int = 0,
            iterations: Sequence[int] = tuple(range(1, 31)), precision: str = "double",
            polish: bool = True, tol_du0: Optional[float] = None,
            tol_violation: Optional[float] = None,
            workdir: Optional[str] = None, gs: Optional[np.ndarray] = None,
            refs: Optional[Sequence[ExactSolution]] = None, confirm: int = 2,
            stop: bool = True, polish_steps: Optional[int] = None,
            refs_rounded: Optional[Sequence[ExactSolution]] = None) -> Certificate:
    """Smallest fixed iteration count that meets the tolerances on ``n`` instances.

    The count k is certified when k and the next ``confirm`` counts all pass
    (the error is not monotone in k near convergence, so a lone pass is not
    trusted).  ``tol_du0`` defaults to :data:`TOL_REL` of the inputs' size (double 1e-6,
    float 1e-3), ``tol_violation`` to :data:`VIOLATION_REL` of it.
    ``polish_steps`` defaults to :data:`DEFAULT_POLISH_STEPS` of the precision;
    ``refs_rounded`` (float only, optional) are the references for the float-rounded g.
    """
    tol_du0 = _tolerance(precision, tol_du0, problem.scale)
    tol_violation = _violation_tolerance(tol_violation, problem.scale)
    if gs is None:
        gs = sample_instances(problem, n, seed)
    if refs is None:
        refs = exact_solutions(problem, gs)
    steps = polish_steps if polish_steps is not None else DEFAULT_POLISH_STEPS[precision]
    with _workdir(workdir) as wd:
        grid = ScheduleGrid(problem, gs, refs, precision, wd, steps, refs_rounded, polish)
        scan: List[Comparison] = []
        chosen = None
        for k in iterations:
            scan.append(grid.comparison(k, steps if polish else 0))
            chosen = _first_certified(scan, tol_du0, tol_violation, confirm)
            if chosen is not None and stop:
                break
    return Certificate(precision=precision, iterations=chosen, tol_du0=tol_du0,
                       tol_violation=tol_violation, n=len(gs), scan=tuple(scan),
                       polish_steps=steps if polish else 0)


class _workdir:
    """A given folder, or a temporary one removed afterwards."""

    def __init__(self, path: Optional[str]):
        self.path, self.tmp = path, None

    def __enter__(self) -> str:
        if self.path is None:
            self.tmp = tempfile.TemporaryDirectory()
            return self.tmp.name
        return self.path

    def __exit__(self, *exc):
        if self.tmp is not None:
            self.tmp.cleanup()


def certify_schedule(problem: QpProblem, *, steps: Sequence[int] = tuple(range(1, 11)),
                     iterations: Sequence[int] = tuple(range(1, 21)),
                     precision: str = "double", gs: Optional[np.ndarray] = None,
                     refs: Optional[Sequence[ExactSolution]] = None, n: int = 10000,
                     seed: int = 0, tol_du0: Optional[float] = None,
                     tol_violation: Optional[float] = None, confirm: int = 2,
                     workdir: Optional[str] = None, step_cost: float = POLISH_STEP_COST,
                     refs_rounded: Optional[Sequence[ExactSolution]] = None,
                     solver: Optional[CompiledQp] = None,
                     max_cost: Optional[Callable[[int, int], bool]] = None) -> Certificate:
    """Certify (iterations k, polish steps s) jointly: the certified pair of least work.

    A pair is certified when (k, s), (k, s + 1) and the next ``confirm`` counts k'
    at both s and s + 1 meet the tolerances; among certified pairs the one with the
    least k + step_cost * s wins (ties: fewer steps).  The scan of the result is the
    k-scan at the chosen s.  One compile (or the tunable ``solver`` given); 2 runs per k
    (see :class:`ScheduleGrid`).  ``max_cost(k, s)`` true: the pair is too expensive to
    matter (another method is cheaper); the scan stops at the first k whose cheapest pair
    is, and pairs that are are not certified.
    """
    tol_du0 = _tolerance(precision, tol_du0, problem.scale)
    tol_violation = _violation_tolerance(tol_violation, problem.scale)
    if gs is None:
        gs = sample_instances(problem, n, seed)
    if refs is None:
        refs = exact_solutions(problem, gs)
    steps = sorted(int(s) for s in steps)
    cols = sorted(set(steps) | {s + 1 for s in steps})
    with _workdir(workdir) as wd:
        grid = ScheduleGrid(problem, gs, refs, precision, wd, cols[-1], refs_rounded,
                            solver=solver)
        scans: Dict[int, List[Comparison]] = {t: [] for t in cols}
        best = None
        for k in iterations:
            if max_cost is not None and max_cost(k, steps[0]):
                break
            for t in cols:
                scans[t].append(grid.comparison(k, t))
            for s in steps:
                k_s = _first_certified(scans[s], tol_du0, tol_violation, confirm)
                k_t = _first_certified(scans[s + 1], tol_du0, tol_violation, confirm)
                if k_s is None or k_t is None or k_t > k_s:
                    continue
                if max_cost is not None and max_cost(k_s, s):
                    continue
                key = (k_s + step_cost * s, s)
                if best is None or key < best[0]:
                    best = (key, s, k_s)
            # a pair certified later has k >= k - confirm: stop once that cannot win
            if best is not None and k - confirm > best[0][0]:
                break
    if best is None:
        s = steps[-1]
        return Certificate(precision=precision, iterations=None, tol_du0=tol_du0,
                           tol_violation=tol_violation, n=len(gs), scan=tuple(scans[s]),
                           polish_steps=s)
    _, s, k = best
    cut = [c for c in scans[s] if c.iterations <= k + confirm]
    return Certificate(precision=precision, iterations=k, tol_du0=tol_du0,
                       tol_violation=tol_violation, n=len(gs), scan=tuple(cut), polish_steps=s)


__all__ = ["Certificate", "ScheduleGrid", "certify", "certify_schedule"]
