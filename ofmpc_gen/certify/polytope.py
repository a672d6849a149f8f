"""Polytopes {t : A t <= b} of the exact certification: emptiness and redundant rows.

Emptiness is the Chebyshev-ball LP, solved with DAQP (its proximal-point LP mode, a
fraction of a millisecond at these sizes) and, where DAQP does not answer or its answer
does not check, with HiGHS.  The radius returned is not the solver's: it is the smallest
slack of the returned centre over the unit-norm rows, evaluated here, so a solver's
tolerance cannot make a thin piece look thick.  A piece counts as empty when it holds no
ball of radius :data:`MIN_RADIUS` (in the normalised parameter box [-1, 1]^n):
lower-dimensional pieces (ties of two affine functions) are covered by their
full-dimensional neighbours.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

#: Smallest Chebyshev radius of a piece that is kept (normalised parameter units).
MIN_RADIUS = 1e-9
#: An LP's radius and its centre's checked slack that differ by more than this get a
#: second opinion (HiGHS).
AGREE = 1e-10


def normalise(A: np.ndarray, b: np.ndarray) -> Tuple[np.ndarray, np.ndarray, bool]:
    """(rows scaled to unit norm, their bounds, whether a zero row 0 <= b < 0 makes the
    set empty); zero rows are dropped."""
    A, b = np.asarray(A, float), np.asarray(b, float)
    nrm = np.linalg.norm(A, axis=1)
    keep = nrm > 1e-14 * max(1.0, float(nrm.max(initial=0.0)))
    return A[keep] / nrm[keep, None], b[keep] / nrm[keep], bool(np.any(b[~keep] < 0.0))


def chebyshev(A: np.ndarray, b: np.ndarray) -> Tuple[float, Optional[np.ndarray]]:
    """(radius, centre) of a large ball (radius at most 1) in {t : A t <= b}: the radius is
    the centre's smallest slack (checked here); -inf and None when empty."""
    An, bn, empty = normalise(A, b)
    if empty:
        return -np.inf, None
    n = An.shape[1]
    if An.shape[0] == 0:
        return 1.0, np.zeros(n)
    best: Tuple[float, Optional[np.ndarray]] = (-np.inf, None)
    for solve in (_daqp_centre, _highs_centre):
        c, r_lp = solve(An, bn)
        if c is None:
            continue
        r = min(1.0, float(np.min(bn - An @ c)))
        if r > best[0]:
            best = (r, c)
        # settled: a ball that checks, or an optimum without one on which the centre's
        # own slack agrees with the LP's radius (DAQP's optimum is an exact active set)
        if best[0] > MIN_RADIUS or (r_lp <= MIN_RADIUS and abs(r - r_lp) < AGREE):
            break
    return best


def _daqp_centre(An: np.ndarray, bn: np.ndarray) -> Tuple[Optional[np.ndarray], float]:
    import daqp
    m, n = An.shape
    Ac = np.vstack([np.hstack([An, np.ones((m, 1))]), np.eye(n + 1)[-1:]])
    f = np.zeros(n + 1)
    f[-1] = -1.0
    try:
        x, _, flag, _ = daqp.solve(np.zeros((n + 1, n + 1)), f, Ac, np.append(bn, 1.0),
                                   np.full(m + 1, -1e30), np.zeros(m + 1, dtype=np.int32),
                                   eps_prox=1e-6, primal_tol=1e-12)
    except Exception:                      # noqa: BLE001 - HiGHS answers instead
        return None, 0.0
    if flag != 1:
        return None, 0.0
    x = np.asarray(x, float)
    return x[:-1], float(x[-1])


def _highs_centre(An: np.ndarray, bn: np.ndarray) -> Tuple[Optional[np.ndarray], float]:
    from scipy.optimize import linprog
    m, n = An.shape
    f = np.zeros(n + 1)
    f[-1] = -1.0
    res = linprog(f, A_ub=np.hstack([An, np.ones((m, 1))]), b_ub=bn,
                  bounds=[(None, None)] * n + [(None, 1.0)], method="highs")
    return (res.x[:-1], float(res.x[-1])) if res.status == 0 else (None, 0.0)


def nonempty(A: np.ndarray, b: np.ndarray) -> Tuple[bool, Optional[np.ndarray]]:
    """(whether the polytope holds a ball of radius MIN_RADIUS, a centre of such a ball)."""
    r, c = chebyshev(A, b)
    return r > MIN_RADIUS, c


def bounding_box(A: np.ndarray, b: np.ndarray, margin: float = 1e-6
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of every coordinate over the nonempty {t : A t <= b} (LPs), widened by
    ``margin``: a box that holds the polytope, for cheap interval bounds."""
    An, bn, _ = normalise(A, b)
    n = An.shape[1]
    lo, hi = -np.ones(n), np.ones(n)
    for i in range(n):
        for sign, out in ((1.0, lo), (-1.0, hi)):
            f = np.zeros(n)
            f[i] = sign
            v = _lp_min(An, bn, f)
            if v is not None:
                out[i] = sign * v
    return lo - margin, hi + margin


def _lp_min(An: np.ndarray, bn: np.ndarray, f: np.ndarray) -> Optional[float]:
    """min f't over {t : An t <= bn} (None when no solver answers)."""
    from scipy.optimize import linprog
    try:
        import daqp
        x, fval, flag, _ = daqp.solve(np.zeros((f.size, f.size)), f, An, bn,
                                      np.full(bn.size, -1e30), np.zeros(bn.size, np.int32),
                                      eps_prox=1e-6, primal_tol=1e-12)
        if flag == 1:
            return float(f @ np.asarray(x, float))
    except Exception:                      # noqa: BLE001 - HiGHS answers instead
        pass
    res = linprog(f, A_ub=An, b_ub=bn, bounds=[(None, None)] * f.size, method="highs")
    return float(res.fun) if res.status == 0 else None


def reduce(A: np.ndarray, b: np.ndarray, box: Optional[Tuple[np.ndarray, np.ndarray]] = None
           ) -> Tuple[np.ndarray, np.ndarray]:
    """{t : A t <= b} with fewer rows, the same set: rows scaled to unit norm, duplicates
    merged (the tightest kept), rows that hold on the whole ``box`` (a box holding the
    set) dropped, then each remaining row dropped where an LP over the others shows it
    cannot bind (HiGHS)."""
    from scipy.optimize import linprog
    An, bn, _ = normalise(A, b)
    key = np.round(An, 12)
    order = np.lexsort((bn,) + tuple(key.T[::-1]))
    keep, last = [], None
    for i in order:                                   # duplicates: the smallest bound
        k = key[i].tobytes()
        if k != last:
            keep.append(i)
            last = k
    An, bn = An[keep], bn[keep]
    if box is not None:
        lo, hi = box
        top = np.maximum(An * lo, An * hi).sum(axis=1)
        tight = top > bn - 1e-12
        if np.any(tight):
            An, bn = An[tight], bn[tight]
    alive = np.ones(bn.size, bool)
    for i in range(bn.size):
        alive[i] = False
        res = linprog(-An[i], A_ub=An[alive], b_ub=bn[alive] + 0.0,
                      bounds=[(-1.0, 1.0)] * An.shape[1], method="highs")
        if res.status != 0 or -res.fun > bn[i] - 1e-12:
            alive[i] = True                           # it binds somewhere (or unsure): keep
    return An[alive], bn[alive]


__all__ = ["AGREE", "MIN_RADIUS", "bounding_box", "chebyshev", "nonempty", "normalise",
           "reduce"]
