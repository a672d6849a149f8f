"""Run a compiled QP solver on instances and measure it against the exact reference.

- ``du0``: max |z_0 - z*_0| over the first nu entries (the applied move) [A];
- ``dz``: max |z - z*| over all entries [A];
- ``violation``: max(G z - h) of the returned z, evaluated in double [A].
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ..design.exact_qp import ExactSolution
from ..toolchain.binding import CompiledQp
from .instances import QpProblem, violations

@dataclass(frozen=True)
class Comparison:
    """Compiled solver vs exact reference on a set of instances."""

    precision: str
    iterations: int
    polish: bool
    n: int
    max_du0: float
    max_dz: float
    max_violation: float
    n_not_ok: int
    n_polished: int
    worst_index: int
    #: max error against the exact solution of the QP with the float-rounded g
    #: (float build with ``refs_rounded`` only; else equals max_du0)
    max_du0_rounded_g: float = float("nan")
    #: polish steps the comparison was made with (None: the build's own count)
    polish_steps: Optional[int] = None

    def passes(self, tol_du0: float, tol_violation: float) -> bool:
        """Whether the worst first-move error and violation are within the tolerances [A]."""
        return self.max_du0 <= tol_du0 and self.max_violation <= tol_violation


@dataclass(frozen=True)
class InstanceErrors:
    """Per-instance outcome of one run: errors, violation, status, accepted polish step."""

    du0: np.ndarray
    dz: np.ndarray
    viol: np.ndarray
    not_ok: np.ndarray
    step: np.ndarray      # 1-based polish step taken, 0: none
    du0r: np.ndarray      # against refs_rounded (NaN without)

    def merge(self, fallback: "InstanceErrors", s: int) -> "InstanceErrors":
        """Outcome with only the first ``s`` polish steps: instances accepted by step s keep
        this run's result, the others get the unpolished ``fallback`` (exact: the first s
        steps of a longer polish compute the same numbers)."""
        use = (self.step >= 1) & (self.step <= s)
        pick = lambda a, b: np.where(use, a, b)  # noqa: E731
        return InstanceErrors(pick(self.du0, fallback.du0), pick(self.dz, fallback.dz),
                              pick(self.viol, fallback.viol), pick(self.not_ok, fallback.not_ok),
                              np.where(use, self.step, 0), pick(self.du0r, fallback.du0r))

    def comparison(self, precision: str, iterations: int, polish: bool,
                   polish_steps: Optional[int] = None) -> Comparison:
        """The summary of these per-instance errors."""
        has_r = bool(np.any(np.isfinite(self.du0r)))
        return Comparison(precision=precision, iterations=iterations, polish=polish,
                          n=len(self.du0), max_du0=float(self.du0.max()),
                          max_dz=float(self.dz.max()), max_violation=float(self.viol.max()),
                          n_not_ok=int(self.not_ok.sum()), n_polished=int((self.step > 0).sum()),
                          worst_index=int(np.argmax(self.du0)),
                          max_du0_rounded_g=float(np.nanmax(self.du0r)) if has_r
                          else float(self.du0.max()), polish_steps=polish_steps)


def run_instances(solver: CompiledQp, problem: QpProblem, gs: np.ndarray,
                  refs: Sequence[ExactSolution],
                  refs_rounded: Optional[Sequence[ExactSolution]] = None) -> InstanceErrors:
    """Run ``solver`` on every instance of ``gs`` and measure it against ``refs``
    (solutions of the same instances)."""
    spec = problem.spec
    nu = spec.nu
    n = len(gs)
    ps = np.asarray(gs, float).reshape(n, spec.n_param)
    zs, status, step = solver.solve_many(ps)
    not_ok = status != 0
    zr = np.array([r.z for r in refs])
    du0r = np.full(n, np.nan)
    if refs_rounded is not None:
        du0r = np.max(np.abs(zs[:, :nu] - np.array([r.z[:nu] for r in refs_rounded])), axis=1)
    return InstanceErrors(du0=np.max(np.abs(zs[:, :nu] - zr[:, :nu]), axis=1),
                          dz=np.max(np.abs(zs - zr), axis=1),
                          viol=violations(spec, zs, ps),
                          not_ok=not_ok, step=step, du0r=du0r)


def compare(solver: CompiledQp, problem: QpProblem, gs: np.ndarray,
            refs: Sequence[ExactSolution], refs_rounded: Optional[Sequence[ExactSolution]] = None,
            *, iterations: int = -1, polish: bool = True) -> Comparison:
    """Run ``solver`` on every g and summarise it against ``refs``."""
    return run_instances(solver, problem, gs, refs, refs_rounded).comparison(
        solver.precision, iterations, polish)


__all__ = ["Comparison", "InstanceErrors", "compare", "run_instances"]
