"""The adversarial part of a certification: climb to the worst instance of the region.

Each QP method has a score whose growth means "harder" (:func:`method_score`), measured on a
tunable build of the method's own C (so the search sees what the shipped code does):

- dual active set: the iterations that changed the working set (``info.polished``) at a
  generous K: the certified K must be at least the worst found;
- interior point: the first-move error at the given counts over the tolerance, against
  the exact reference (one DAQP solve and a KKT check per evaluation).

:func:`adversarial` starts from the hardest instances of a sample, climbs inside the region
(:func:`ofmpc_gen.certify.region.worst_search`) and returns the final population (to be
added to the certification instances) and the worst it found.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Mapping, Optional

import numpy as np

from ..codegen.qp.spec import QpSolverSpec
from ..toolchain.binding import CompiledQp
from .instances import QpProblem, exact_of
from .region import Region, worst_search

#: Points the climb keeps (the population) and evaluations it may spend, per method.
POPULATION = 32
BUDGET = {"das": 8000, "ipm": 1500}
#: K of the das build the search runs: enough for any instance to finish (4 NV + 10).
def das_search_iterations(nv: int) -> int:
    """The das iteration count of the search build (every instance finishes well below)."""
    return 4 * nv + 10


@dataclass(frozen=True)
class SearchResult:
    """What the climb found: the final population (g rows) and the worst instance."""

    g: np.ndarray
    worst_g: np.ndarray
    worst_theta: np.ndarray
    worst_score: float
    evaluations: int
    score: str
    #: The population's theta rows (the rows of g).
    population_theta: Optional[np.ndarray] = None
    #: The worst score at the counts the climb ran at, when the counts were raised after it
    #: (the other fields then hold the population's worst at the raised counts).
    before_raise: Optional[float] = None

    def rescored(self, score: Callable[[np.ndarray], np.ndarray]) -> "SearchResult":
        """This result with its worst re-scored over the population at the final counts
        (``score`` measures them); the climb's own worst kept as ``before_raise``."""
        vals = np.asarray(score(self.g), float)
        i = int(np.argmax(vals))
        theta = self.population_theta[i] if self.population_theta is not None \
            else self.worst_theta
        return replace(self, worst_g=self.g[i], worst_theta=theta, worst_score=float(vals[i]),
                       before_raise=self.worst_score)

    def to_dict(self) -> dict:
        """certificate.json's ``search`` entry (the worst instance's g in full)."""
        out = {"score": self.score, "worst": self.worst_score,
               "evaluations": self.evaluations,
               "worst_theta": self.worst_theta.tolist(), "worst_g": self.worst_g.tolist()}
        if self.before_raise is not None:
            out["worst_before_raise"] = self.before_raise
        return out


def method_score(name: str, problem: QpProblem, solver: CompiledQp,
                 counts: Optional[Mapping[str, int]] = None, tol: float = 1e-6) -> tuple:
    """(score of g rows, what it measures) for QP method ``name`` on its tunable ``solver``
    (module docstring)."""
    spec = problem.spec
    if name == "das":
        k = das_search_iterations(spec.nv)

        def work(gs: np.ndarray) -> np.ndarray:
            solver.set_counts({"iterations": k})
            return np.array([solver.solve(g)[2]["polished"] for g in gs], float)
        return work, "das: iterations that changed the working set"
    nu = spec.nu

    def error(gs: np.ndarray) -> np.ndarray:
        solver.set_counts(dict(counts or {}))
        out = np.empty(len(gs))
        for i, g in enumerate(gs):
            z, _, _ = solver.solve(g)
            out[i] = float(np.max(np.abs(z[:nu] - exact_of(spec, g).z[:nu]))) / tol
        return out
    return error, f"{name}: first-move error / {tol:g}"


def adversarial(Gt: np.ndarray, region: Region, theta: np.ndarray, score: Callable,
                what: str, budget: int, seed: int,
                spec: Optional[QpSolverSpec] = None) -> SearchResult:
    """Climb from the :data:`POPULATION` hardest of ``theta`` (rows) on ``score`` (``spec``:
    keeps u_prev inside the input limits with rate rows)."""
    s0 = score(theta @ Gt.T)
    starts = theta[np.argsort(-s0, kind="stable")[:POPULATION]]
    w = worst_search(Gt, region, score, starts, budget, seed, spec)
    return SearchResult(g=w.population @ Gt.T, worst_g=w.g, worst_theta=w.theta,
                        worst_score=w.score, evaluations=w.evaluations + len(theta), score=what,
                        population_theta=w.population)


__all__ = ["BUDGET", "POPULATION", "SearchResult", "adversarial", "das_search_iterations",
           "method_score"]
