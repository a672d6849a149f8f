"""Polytopes {t : A t <= b} of the exact certification: emptiness and redundant rows.

Emptiness is the Chebyshev-ball LP, solved with DAQP (its proximal-point LP mode, a
fraction of a millisecond at these sizes) and, where DAQP does not answer or its answer
does not check, with HiGHS.  Neither answer is taken on trust: a piece is kept on a
centre whose own smallest slack over the unit-norm rows (evaluated here) is at least
the radius, and dropped on a weak-duality bound from DAQP's active rows, so a solver's
tolerance cannot make a thin piece look thick nor a thick one empty.  Boxes holding a
piece come from interval propagation of its rows (no LP).  A piece counts as empty when it holds no
ball of radius :data:`MIN_RADIUS` (in the normalised parameter box [-1, 1]^n):
lower-dimensional pieces (ties of two affine functions) are covered by their
full-dimensional neighbours.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

#: Smallest Chebyshev radius of a piece that is kept (normalised parameter units).
MIN_RADIUS = 1e-9
#: HiGHS's radius and its centre's checked slack agree to within this, or the piece is kept.
AGREE = 1e-10
#: DAQP's proximal weights tried in turn on the Chebyshev LP (the first one, for speed and
#: fewer cycling exits; its answer is checked either way: the centre's slack, the dual bound).
DAQP_PROX = (1e-3, 1e-2)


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
    for eps_prox in DAQP_PROX:
        c, bound = _daqp_centre(An, bn, eps_prox)
        if c is None:
            continue
        r = min(1.0, float(np.min(bn - An @ c)))
        if r > MIN_RADIUS:
            return r, c                     # a ball that checks
        if bound <= MIN_RADIUS:
            return bound, None              # no ball: the dual bound proves it
        break
    c, r_lp = _highs_centre(An, bn)
    if c is None:
        return -np.inf, None
    r = min(1.0, float(np.min(bn - An @ c)))
    if r > MIN_RADIUS or abs(r - r_lp) < AGREE:
        return r, c
    return max(r, r_lp), c                  # the solvers disagree: kept (never dropped)


def _daqp_centre(An: np.ndarray, bn: np.ndarray, eps_prox: float
                 ) -> Tuple[Optional[np.ndarray], float]:
    """(centre, an upper bound of the largest radius) from DAQP's Chebyshev LP.

    The bound is weak duality on DAQP's active rows: their multipliers y >= 0 re-solved
    from the stationarity conditions A_act' y = 0, 1' y = 1 (the proximal iterations
    leave them approximate), then r <= b' y + |A' y|_1 + |1 - 1' y| for every t in the
    parameter box [-1, 1]^n and every radius in [0, 1], whatever rounding left in y."""
    import daqp
    m, n = An.shape
    Ac = np.vstack([np.hstack([An, np.ones((m, 1))]), np.eye(n + 1)[-1:]])
    bc = np.append(bn, 1.0)
    f = np.zeros(n + 1)
    f[-1] = -1.0
    try:
        x, _, flag, info = daqp.solve(np.zeros((n + 1, n + 1)), f, Ac, bc,
                                      np.full(m + 1, -1e30), np.zeros(m + 1, dtype=np.int32),
                                      eps_prox=eps_prox, primal_tol=1e-12)
    except Exception:                      # noqa: BLE001 - HiGHS answers instead
        return None, np.inf
    if flag != 1:
        return None, np.inf
    act = np.flatnonzero(np.asarray(info["lam"]) != 0.0)
    rhs = np.zeros(n + 1)
    rhs[-1] = 1.0
    y = np.zeros(m + 1)
    if act.size:
        y[act] = np.maximum(np.linalg.lstsq(Ac[act].T, rhs, rcond=None)[0], 0.0)
    bound = float(y @ bc + np.abs(An.T @ y[:-1]).sum() + abs(1.0 - y.sum())) \
        if y.sum() > 0.0 else np.inf
    return np.asarray(x, float)[:-1], bound


def nonempty(A: np.ndarray, b: np.ndarray) -> Tuple[bool, Optional[np.ndarray]]:
    """(whether the polytope holds a ball of radius MIN_RADIUS, a centre of such a ball)."""
    r, c = chebyshev(A, b)
    return r > MIN_RADIUS, c


def propagated_box(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   sweeps: int = 2, margin: float = 1e-9) -> Tuple[np.ndarray, np.ndarray]:
    """A box holding {t : A t <= b} inside the box (lo, hi), without an LP: each row's
    bound on each coordinate given the others' intervals (interval propagation, a few
    sweeps), widened by ``margin`` so that rounding cannot cut the set."""
    lo, hi = lo.copy(), hi.copy()
    A = np.asarray(A, float)
    pos, neg = A > 0.0, A < 0.0
    for _ in range(sweeps):
        low = np.minimum(A * lo, A * hi)                  # each term's smallest value
        rest = b[:, None] - (low.sum(axis=1)[:, None] - low)
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = rest / A
        up = np.where(pos, bound, np.inf).min(axis=0)
        dn = np.where(neg, bound, -np.inf).max(axis=0)
        lo = np.maximum(lo, dn - margin)
        hi = np.minimum(hi, up + margin)
        if np.any(lo > hi):
            break
    return lo, hi


def _highs_centre(An: np.ndarray, bn: np.ndarray) -> Tuple[Optional[np.ndarray], float]:
    from scipy.optimize import linprog
    m, n = An.shape
    f = np.zeros(n + 1)
    f[-1] = -1.0
    res = linprog(f, A_ub=np.hstack([An, np.ones((m, 1))]), b_ub=bn,
                  bounds=[(None, None)] * n + [(None, 1.0)], method="highs")
    return (res.x[:-1], float(res.x[-1])) if res.status == 0 else (None, 0.0)


def reduce(A: np.ndarray, b: np.ndarray, box: Optional[Tuple[np.ndarray, np.ndarray]] = None
           ) -> Tuple[np.ndarray, np.ndarray]:
    """{t : A t <= b} with fewer rows, the same set: rows scaled to unit norm, duplicates
    merged (the tightest kept), rows that hold on the whole ``box`` (a box holding the
    set) dropped, then each remaining row dropped where an LP over the others shows it
    cannot bind (DAQP)."""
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
        top = _lp_max(An[alive], bn[alive], An[i])
        if top is None or top > bn[i] - 1e-12:
            alive[i] = True                           # it binds somewhere (or unsure): keep
    return An[alive], bn[alive]


def _lp_max(An: np.ndarray, bn: np.ndarray, f: np.ndarray) -> Optional[float]:
    """max f't over {t : An t <= bn, |t| <= 1} by DAQP (None where it does not answer).

    Used only to drop redundant rows, where an inexact answer is safe either way: a row
    kept that cannot bind changes nothing, a row dropped that binds makes the piece
    larger, and a larger piece is followed with the same affine maps (extra parameters,
    never a missed one)."""
    import daqp
    n = f.size
    m = bn.size
    try:
        x, _, flag, _ = daqp.solve(np.zeros((n, n)), -f, An, np.concatenate([np.ones(n), bn]),
                                   np.concatenate([-np.ones(n), np.full(m, -1e30)]),
                                   np.zeros(n + m, dtype=np.int32), eps_prox=DAQP_PROX[0],
                                   primal_tol=1e-12)
    except Exception:                      # noqa: BLE001 - the row is kept
        return None
    return float(f @ np.asarray(x, float)) if flag == 1 else None


__all__ = ["AGREE", "DAQP_PROX", "MIN_RADIUS", "chebyshev", "nonempty", "normalise",
           "propagated_box", "reduce"]
