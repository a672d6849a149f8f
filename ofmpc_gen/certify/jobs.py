"""One certification job: a QP method in one precision, over a :class:`~.cert_set.CertSet`.

1. search: an adversarial climb over the region for the method's own score
   (:mod:`.search`); the dual active set searches first (its score does not depend on K)
   and certifies on the instances plus the final population; the interior point
   certifies, searches at its certified counts, and if the search found an instance
   beyond tolerance certifies again with the population added;
2. certify the counts (:func:`.das_schedule.certify_das`,
   :func:`.schedules.certify_schedule`);
3. validate: run the certified counts on the validation draws, which chose nothing; the
   statistical statement is about them (:func:`.region.statement`);
4. cross-check (:func:`cross_check`): the counts of one precision must also hold on what
   the other precision's search found (its climb runs in that precision's arithmetic and
   can end elsewhere); if they do not, that precision certifies again with those
   instances added.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ..codegen.qp import PRECISIONS, get_method
from ..errors import DesignError
from ..toolchain.binding import CompiledQp, build_solver
from ..toolchain.compile import BuildError
from ..workers import parallel_map
from .cert_set import CertSet
from .compare import run_instances
from .das_schedule import FALSE_ALARM_SHARE, certify_das
from .instances import QpProblem, exact_of
from .region import statement
from .schedules import Certificate, certify_schedule
from .search import BUDGET, SearchResult, adversarial, method_score

#: The (iterations, polish steps) grid the interior point's certificate chooses from.
CERT_ITERATIONS = tuple(range(1, 21))
CERT_STEPS = tuple(range(1, 11))
#: Region draws the interior point's search starts from (its score needs exact solutions).
IPM_SEARCH_STARTS = 400


@dataclass(frozen=True)
class JobResult:
    """A certified job: its certificate, what the search found, the validation outcome."""

    cert: Certificate
    search: SearchResult
    validation: Dict[str, object]


def certify_counts(name: str, problem: QpProblem, gs, refs, precision: str,
                   solver: Optional[CompiledQp] = None,
                   cost_cap: Optional[float] = None) -> Certificate:
    """Certify QP method ``name``'s counts in ``precision`` on (gs, refs) with its tunable
    ``solver`` (built if not given); the interior point skips schedules whose cost exceeds
    ``cost_cap`` (a cheaper method is already certified)."""
    if name == "ipm":
        cap = None
        if cost_cap is not None:
            m, spec = get_method(name), problem.spec
            cap = lambda k, s: m.cost(spec, {"iterations": k, "polish_steps": s}) > cost_cap  # noqa: E731
        return certify_schedule(problem, gs=gs, refs=refs, precision=precision,
                                steps=CERT_STEPS, iterations=CERT_ITERATIONS, solver=solver,
                                max_cost=cap)
    if name == "das":
        return certify_das(problem, gs, refs, precision=precision, solver=solver)
    raise DesignError("qp_method", f"no certification for QP method {name!r}")


def counts_of(name: str, cert: Certificate) -> Dict[str, int]:
    """The run-time counts a certificate chose."""
    if name == "ipm":
        return {"iterations": int(cert.iterations), "polish_steps": int(cert.polish_steps)}
    return {"iterations": int(cert.iterations)}


def _with(problem: QpProblem, cs: CertSet, search: SearchResult,
          extra: Optional[np.ndarray] = None) -> Tuple[np.ndarray, list]:
    spec = problem.spec
    more = search.g if extra is None else np.vstack([search.g, extra])
    return (np.vstack([cs.gs, more]), list(cs.refs) + [exact_of(spec, p) for p in more])


def cross_check(job: Tuple[str, str], problem: QpProblem, cs: CertSet, first: JobResult,
                other_g: np.ndarray, cost_cap: Optional[float] = None
                ) -> Union[JobResult, str]:
    """Step 4 of the module docstring: ``first`` (this precision's result) kept when its
    counts meet the tolerances on ``other_g`` (the other precision's search population),
    else certified and validated again with them added."""
    name, precision = job
    refs = [exact_of(problem.spec, p) for p in other_g]
    try:
        with tempfile.TemporaryDirectory() as wd:
            solver = build_solver(problem.spec, wd, precision, method=get_method(name),
                                  tunable=True)
            solver.set_counts(counts_of(name, first.cert))
            e = run_instances(solver, problem, other_g, refs)
            if np.all(e.du0 <= first.cert.tol_du0) and \
                    np.all(e.viol <= first.cert.tol_violation):
                return first
            cert = certify_counts(name, problem, *_with(problem, cs, first.search, other_g),
                                  precision, solver, cost_cap)
            if cert.iterations is None:
                return _failure(cert, cs.unit, cost_cap)
            val = validate(solver, problem, cs, counts_of(name, cert), cert.tol_du0,
                           cert.tol_violation)
            search = first.search
            if name != "das":     # its score depends on the counts, which were raised
                score, _ = method_score(name, problem, solver, counts_of(name, cert),
                                        cert.tol_du0)
                search = search.rescored(score)
            return JobResult(cert=cert, search=search, validation=val)
    except DesignError as exc:
        return str(exc).splitlines()[0][:300]
    except BuildError as exc:
        return f"BuildError: {str(exc).splitlines()[0][:300]}"


def validate(solver: CompiledQp, problem: QpProblem, cs: CertSet, counts: Dict[str, int],
             tol: float, tol_violation: float) -> dict:
    """The certified counts on the validation draws: failures, flags, the statement."""
    solver.set_counts(counts)
    e = run_instances(solver, problem, cs.validation_g, cs.validation_refs)
    bad = (e.du0 > tol) | (e.viol > tol_violation)
    n = len(e.du0)
    return {"draws": n, "seed": cs.seed + 1, "failures": int(bad.sum()),
            "wrong_with_ok": int(np.sum(bad & ~e.not_ok)),
            "flagged": int(e.not_ok.sum()),
            "false_alarms": int(np.sum(e.not_ok & ~bad)),
            "max_du0": float(e.du0.max()) if n else 0.0,
            "statement": statement(n, int(bad.sum()))}


def run_job(job: Tuple[str, str], problem: QpProblem, cs: CertSet,
            cost_cap: Optional[float] = None) -> Union[JobResult, str]:
    """Search, certify and validate QP method ``job[0]`` in precision ``job[1]`` (module
    docstring); a method that fails to build or certify returns the reason."""
    name, precision = job
    try:
        with tempfile.TemporaryDirectory() as wd:
            solver = build_solver(problem.spec, wd, precision, method=get_method(name),
                                  tunable=True)
            return _run(name, precision, problem, cs, solver, cost_cap)
    except DesignError as exc:
        return str(exc).splitlines()[0][:300]
    except BuildError as exc:
        return f"BuildError: {str(exc).splitlines()[0][:300]}"


def _run(name: str, precision: str, problem: QpProblem, cs: CertSet, solver: CompiledQp,
         cost_cap: Optional[float]) -> JobResult:
    seed = cs.seed + (7 if precision == "float" else 3)
    if name == "das":
        score, what = method_score(name, problem, solver)
        search = adversarial(cs.Gt, cs.region, cs.region_theta, score, what, BUDGET[name],
                             seed, problem.spec)
        cert = certify_counts(name, problem, *_with(problem, cs, search), precision, solver)
    else:
        cert = certify_counts(name, problem, cs.gs, cs.refs, precision, solver, cost_cap)
        if cert.iterations is None:
            raise DesignError("certificate", _failure(cert, cs.unit, cost_cap))
        score, what = method_score(name, problem, solver, counts_of(name, cert), cert.tol_du0)
        search = adversarial(cs.Gt, cs.region, cs.region_theta[:IPM_SEARCH_STARTS], score,
                             what, BUDGET[name], seed, problem.spec)
        if search.worst_score > 1.0:
            cert = certify_counts(name, problem, *_with(problem, cs, search), precision,
                                  solver, cost_cap)
            if cert.iterations is not None:    # what the search found, at the raised counts
                score, _ = method_score(name, problem, solver, counts_of(name, cert),
                                        cert.tol_du0)
                search = search.rescored(score)
    if cert.iterations is None:
        raise DesignError("certificate", _failure(cert, cs.unit, cost_cap))
    val = validate(solver, problem, cs, counts_of(name, cert), cert.tol_du0,
                   cert.tol_violation)
    return JobResult(cert=cert, search=search, validation=val)


def _failure(cert: Certificate, unit: str, cost_cap: Optional[float] = None) -> str:
    if not cert.scan:
        return (f"no count is cheaper than the certified method's {cost_cap:.0f} "
                f"instructions ({cert.precision}); not tried further")
    last = cert.scan[-1].iterations
    best = min(s.max_du0 for s in cert.scan)
    if cert.max_work is not None and cert.max_work >= last:   # das: the count never settles
        return (f"an instance still changes its working set after {last} iterations "
                f"({cert.precision}): the fixed count cannot be chosen (largest |du0| there "
                f"{cert.scan[-1].max_du0:.3g} {unit}, tolerance {cert.tol_du0:g})")
    flags = min(s.n_not_ok for s in cert.scan)
    if best <= cert.tol_du0 and min(s.max_violation for s in cert.scan) <= cert.tol_violation \
            and cert.max_work is not None and flags > FALSE_ALARM_SHARE * cert.scan[-1].n:
        return (f"no count up to {last} iterations answers within tolerance without "
                f"flagging more than {100 * FALSE_ALARM_SHARE:g} % of the instances NOT_CONVERGED ({cert.precision}; "
                f"fewest {flags} of {cert.scan[-1].n}): the first move is right before the "
                "working set is done")
    if best <= cert.tol_du0:
        worst_v = min(s.max_violation for s in cert.scan)
        return (f"no count up to {last} iterations keeps the constraint violation within "
                f"{cert.tol_violation:g} {unit} ({cert.precision}); smallest {worst_v:.3g}")
    cheaper = (f" below the cost of the cheaper certified method ({cost_cap:.0f})"
               if cost_cap is not None else "")
    return (f"no count up to {last} iterations{cheaper} meets |du0| <= {cert.tol_du0:g} "
            f"{unit} ({cert.precision}) on the certification instances; best {best:.3g} "
            f"{unit}")


#: The counts whose cost decides between methods: the Cortex-M4F (float) build.
COST_PRECISION = "float"
def job_summary(res: JobResult) -> dict:
    """A certified method's entry of one precision (its counts first)."""
    cert = res.cert
    c = cert.certified
    out = {"iterations": c.iterations, "tol_du0": cert.tol_du0,
           "tol_violation": cert.tol_violation, "max_du0": c.max_du0, "max_dz": c.max_dz,
           "max_violation": c.max_violation, "n_not_ok_status": c.n_not_ok,
           "instances": cert.n, "search": res.search.to_dict(),
           "validation": res.validation,
           "scan": [{"iterations": s.iterations, "max_du0": s.max_du0,
                     "max_violation": s.max_violation} for s in cert.scan]}
    if cert.max_work is not None:
        out["max_work_iterations"] = cert.max_work
        if cert.unsettled:
            out["unsettled_at_cap"] = cert.unsettled
    else:
        out.update(polish_steps=cert.polish_steps, n_polished=c.n_polished)
    return out


def why_not(res) -> Optional[str]:
    """Why a job's result does not certify (None if it does)."""
    if isinstance(res, str):
        return res
    v = res.validation
    if v["failures"]:
        return (f"{res.cert.precision}: {v['failures']} of {v['draws']} validation draws beyond "
                f"tolerance at the certified counts (worst {v['max_du0']:.3g})")
    return None


#: Methods certified first: their cost caps the scan of the later ones.
CERT_ORDER = ("das", "ipm")


def cost_precision(precisions: Sequence[str]) -> str:
    """The precision whose counts price a method: the Cortex-M4F's float build, or double
    in a double-only certification."""
    return COST_PRECISION if COST_PRECISION in precisions else precisions[0]


def run_jobs(names: List[str], problem, cs, precisions: Sequence[str] = PRECISIONS) -> dict:
    """Every (method, precision) job: the methods of :data:`CERT_ORDER` one after the other
    (the precisions in parallel, each cross-checked on the other's search when both run),
    each later one capped at the cost of the cheapest method certified before it."""
    order = [n for n in CERT_ORDER if n in names] + [n for n in names if n not in CERT_ORDER]
    results: dict = {}
    cap: Optional[float] = None
    for name in order:
        jobs = [(name, p) for p in precisions]
        results.update(zip(jobs, parallel_map(run_job, jobs, problem, cs, cap, min_chunk=1)))
        if len(jobs) == 2 and all(isinstance(results[j], JobResult) for j in jobs):
            d, f = (results[(name, p)] for p in PRECISIONS)
            results[(name, "double")] = cross_check((name, "double"), problem, cs, d,
                                                    f.search.g, cap)
            results[(name, "float")] = cross_check((name, "float"), problem, cs, f,
                                                   d.search.g, cap)
        if all(why_not(results[j]) is None for j in jobs):
            m = get_method(name)
            cost = m.cost(problem.spec, counts_of(
                name, results[(name, cost_precision(precisions))].cert))
            cap = cost if cap is None else min(cap, cost)
    return results


__all__ = ["CERT_ITERATIONS", "CERT_ORDER", "CERT_STEPS", "COST_PRECISION", "JobResult",
           "certify_counts", "cost_precision", "counts_of", "cross_check", "job_summary", "run_job", "run_jobs",
           "validate", "why_not"]
