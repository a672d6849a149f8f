"""Explicit MPC of a design's QP over its declared region: the peer that is exact where the
partition is small.

The QP min 1/2 z'Hz + g'z s.t. lo <= A z <= up (the das solver's rows and bounds) has a
piecewise-affine solution z*(g) over the region's linear terms g = Gt D t, |t| <= 1
(certificate.json's ``region``).  :func:`enumerate_law` finds its critical regions by
crossing facets (Bemporad, Morari, Dua and Pistikopoulos, Automatica 2002; Tondel,
Johansen and Bemporad, Automatica 2003): the region of an optimal active set W is where
its multipliers are >= 0 and the rows outside W hold, affine in g; each facet that is not
the region's boundary is stepped across and the exact QP there names the neighbour.
Every region is kept in the coordinates phi = U' g of the column space of Gt (rank r):
r values per row and per gain, so the law costs r multiply-adds per test.

:func:`law_error` checks the law against the exact QP (``design.exact_qp``) on points of
the region and on the closed loop's own g; :mod:`.explicit_tree` builds its search tree and
:mod:`.explicit_mcu` writes a copy of a generated folder whose ``<name>_qp_das_solve`` is
the law, so that the Cortex-M benchmark (:mod:`.mcu`) measures it on the same calls as
the generated solver.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

#: Step across a facet, in normalised region units (|t| <= 1).
CROSS_STEP = 1e-6
#: A facet holding no (r - 1)-ball of this radius is not crossed (a lower-dimensional face).
MIN_FACET = 1e-9
#: Regions after which the enumeration stops (the law is not small).
MAX_REGIONS = 2000
#: A row binding by less than this (normalised units) is dropped as redundant.
REDUNDANT = 1e-9
#: What :func:`_neighbour` returns for a crossing it cannot resolve.
DEGENERATE = ("degenerate",)
#: A multiplier or slack within this of zero counts as zero when naming an active set.
ACTIVE_TOL = 1e-9


@dataclass
class CriticalRegion:
    """Where the optimal active set is ``W`` ((row, side), side +1: up, -1: lo): the
    rows ``R phi <= r`` (phi = U' g), and z* = F phi + f there."""

    W: Tuple[Tuple[int, int], ...]
    R: np.ndarray
    r: np.ndarray
    F: np.ndarray
    f: np.ndarray
    centre: Optional[np.ndarray] = None
    centre_t: Optional[np.ndarray] = None
    radius: float = 0.0
    share: float = 0.0


@dataclass
class ExplicitLaw:
    """The critical regions of one QP over the region, phi = U' g, in search order."""

    name: str
    U: np.ndarray
    regions: List[CriticalRegion]
    seconds: float
    facets_crossed: int
    finished: bool
    why: str = ""
    #: crossings that met only degenerate active sets (no full-dimensional region): a
    #: neighbour may be missing there, which the check on points of the region shows
    unresolved: int = 0

    def locate(self, g: np.ndarray) -> Tuple[int, np.ndarray]:
        """(region index or -1, z) of one g: the first region whose rows hold within a
        relative 1e-9, else the least violated region's affine law (outside the region)."""
        phi = self.U.T @ g
        best, worst = 0, np.inf
        for i, cr in enumerate(self.regions):
            viol = float(np.max(cr.R @ phi - cr.r, initial=-np.inf))
            if viol <= 1e-9 * (1.0 + float(np.abs(cr.r).max(initial=0.0))):
                return i, cr.F @ phi + cr.f
            if viol < worst:
                best, worst = i, viol
        return -1, self.regions[best].F @ phi + self.regions[best].f


class _Qp:
    """The QP's affine maps of an active set, in g."""

    def __init__(self, model):
        self.A, self.up, self.lo = model.A, model.prec["double"].up, model.prec["double"].lo
        self.Hi = model.Hi
        self.H = np.linalg.inv(model.Hi)
        self.H = 0.5 * (self.H + self.H.T)
        self.m, self.m2 = model.m, model.m2
        self.G = np.vstack([self.A, -self.A[:self.m2]])
        self.h = np.concatenate([self.up, -self.lo[:self.m2]])
        self._regions: dict = {}

    def maps(self, W):
        """(rows C g <= d of the region in g, z = Fz g + fz)."""
        nv = self.Hi.shape[0]
        if W:
            rows = np.array([i for i, _ in W])
            sg = np.array([s for _, s in W], float)
            At = self.A[rows] * sg[:, None]
            bt = np.where(sg > 0, self.up[rows], -self.lo[rows])
            Sw = At @ self.Hi @ At.T
            Lg = -np.linalg.solve(Sw, At @ self.Hi)          # lam = Lg g + lf
            lf = -np.linalg.solve(Sw, bt)
            Fz = -self.Hi - self.Hi @ At.T @ Lg
            fz = -self.Hi @ At.T @ lf
            C, d = [-Lg], [lf]
        else:
            Fz, fz, C, d = -self.Hi, np.zeros(nv), [], []
        inw = {i for i, _ in W}
        out = [i for i in range(self.m) if i not in inw]
        if out:
            Ao = self.A[out]
            C.append(Ao @ Fz)
            d.append(self.up[out] - Ao @ fz)
            two = [i for i in out if i < self.m2]
            if two:
                C.append(-self.A[two] @ Fz)
                d.append(-self.lo[two] + self.A[two] @ fz)
        n = nv
        return (np.vstack(C) if C else np.zeros((0, n)),
                np.concatenate(d) if d else np.zeros(0), Fz, fz)

    def region(self, W, Gn: np.ndarray, box):
        """(C, d, Fz, fz, radius, centre) of W's region in the region box (t units), None
        where S_WW is singular; computed once per active set (the enumeration asks for a
        neighbour's before it visits it)."""
        from ..certify.polytope import chebyshev
        cache = self._regions
        if W not in cache:
            try:
                C, d, Fz, fz = self.maps(W)
            except np.linalg.LinAlgError:
                cache[W] = None
            else:
                rad, centre = chebyshev(np.vstack([C @ Gn, box[0]]),
                                        np.concatenate([d, box[1]]))
                cache[W] = (C, d, Fz, fz, rad, centre)
        return cache[W]

    def active(self, g) -> Tuple[Tuple[int, int], ...]:
        """The optimal active set at g (the exact QP's multipliers above ACTIVE_TOL)."""
        from ..design.exact_qp import solve_exact
        sol = solve_exact(self.H, g, self.G, self.h)
        lam = np.asarray(sol.lam, float)
        scale = 1.0 + float(np.abs(lam).max(initial=0.0))
        W = [(i, 1) for i in range(self.m) if lam[i] > ACTIVE_TOL * scale]
        W += [(i, -1) for i in range(self.m2) if lam[self.m + i] > ACTIVE_TOL * scale]
        return tuple(sorted(W))


def _facet_point(At: np.ndarray, bt: np.ndarray, i: int) -> Tuple[float, Optional[np.ndarray]]:
    """(radius, centre) of the largest ball of facet i of {t : At t <= bt, |t| <= 1}
    (unit-norm rows), inside the facet's hyperplane."""
    from scipy.optimize import linprog
    n = At.shape[1]
    others = np.delete(np.arange(At.shape[0]), i)
    a = At[i]
    Ao = At[others]
    # the ball's radius in the hyperplane: the row's norm projected onto it
    proj = np.sqrt(np.maximum(1.0 - (Ao @ a) ** 2, 0.0))
    box = np.vstack([np.eye(n), -np.eye(n)])
    pbox = np.sqrt(np.maximum(1.0 - (box @ a) ** 2, 0.0))
    A_ub = np.vstack([np.hstack([Ao, proj[:, None]]), np.hstack([box, pbox[:, None]])])
    b_ub = np.concatenate([bt[others], np.ones(2 * n)])
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=A_ub, b_ub=b_ub,
                  A_eq=np.r_[a, 0.0][None, :], b_eq=[bt[i]],
                  bounds=[(None, None)] * n + [(None, 1.0)], method="highs")
    if res.status != 0:
        return -np.inf, None
    return float(res.x[-1]), res.x[:-1]


def enumerate_law(name: str, model, Gn: np.ndarray, seconds: float = 300.0) -> ExplicitLaw:
    """The critical regions of ``model``'s QP over g = Gn t, |t| <= 1, by facet crossing.

    Parameters
    ----------
    name : str
        The controller's name.
    model : DasModel
        The QP (rows, bounds, H^-1; constant bounds only).
    Gn : (nv, n) array
        g = Gn t on the normalised region.
    seconds : float
        Time budget.
    """
    t0 = time.monotonic()
    qp = _Qp(model)
    u, s, _ = np.linalg.svd(Gn, full_matrices=False)
    rank = int(np.sum(s > 1e-12 * s[0]))
    U = u[:, :rank]
    n = Gn.shape[1]
    box = np.vstack([np.eye(n), -np.eye(n)]), np.ones(2 * n)
    start = qp.active(np.zeros(Gn.shape[0]))
    queue, seen, regions, crossed, unresolved = [start], {start}, [], 0, 0
    while queue:
        if time.monotonic() - t0 > seconds or len(regions) >= MAX_REGIONS:
            why = f"stopped at {len(regions)} regions ({len(queue)} open)"
            return ExplicitLaw(name, U, regions, time.monotonic() - t0, crossed, False, why,
                               unresolved)
        W = queue.pop()
        reg = qp.region(W, Gn, box)
        if not _thick(qp, Gn, W, box):      # dependent or weakly active rows at a crossing
            why = (f"active set {_named(W)} met at a crossing has no full-dimensional "
                   "region (degenerate: not handled by this enumeration)")
            return ExplicitLaw(name, U, regions, time.monotonic() - t0, crossed, False, why,
                               unresolved)
        C, d, Fz, fz, rad, centre = reg
        At, bt = _irredundant(C @ Gn, d)                        # rows in t
        regions.append(CriticalRegion(W, *_rows_in_phi(At, bt, Gn, U), Fz @ U, fz,
                                      Gn @ centre, centre, rad))
        for i in range(At.shape[0]):
            r, c = _facet_point(At, bt, i)
            if c is None or r <= MIN_FACET:
                continue
            nb = _neighbour(qp, Gn, c, At[i], r, box)
            if nb is None:
                continue                                         # on the region's boundary
            crossed += 1
            if nb is DEGENERATE:
                unresolved += 1
                continue
            if nb not in seen:
                seen.add(nb)
                queue.append(nb)
    return ExplicitLaw(name, U, regions, time.monotonic() - t0, crossed, True, "", unresolved)


def _neighbour(qp: "_Qp", Gn: np.ndarray, c: np.ndarray, a: np.ndarray, r: float, box):
    """The optimal active set just across the facet with centre c and outward normal a
    (None where that is outside the region box): CROSS_STEP beyond it, or further (up to
    the facet's radius) where the set met there is degenerate (no full-dimensional region:
    a weakly active row named active)."""
    nb = None
    for step in (CROSS_STEP, 10 * CROSS_STEP, 100 * CROSS_STEP):
        x = c + min(step, 0.5 * r) * a
        if np.max(np.abs(x)) > 1.0:
            return nb
        nb = qp.active(Gn @ x)
        if _thick(qp, Gn, nb, box):
            return nb
        for drop in range(len(nb)):            # primal degenerate: a basis among its rows
            sub = nb[:drop] + nb[drop + 1:]
            if _thick(qp, Gn, sub, box):
                return sub
        rng = np.random.default_rng(len(nb))     # or a point beside it (seeded: the same
        for _ in range(4):                       # enumeration on every run)
            y = x + min(step, 0.5 * r) * rng.uniform(-1.0, 1.0, x.size)
            if np.max(np.abs(y)) <= 1.0:
                beside = qp.active(Gn @ y)
                if _thick(qp, Gn, beside, box):
                    return beside
    return DEGENERATE


def _thick(qp: "_Qp", Gn: np.ndarray, W, box) -> bool:
    """Whether active set W's region holds a ball (radius > 1e-12) in the region box."""
    reg = qp.region(W, Gn, box)
    return reg is not None and bool(reg[4] > 1e-12)


def _named(W) -> str:
    """An active set as text: "3+ 5-" (row and side)."""
    return " ".join(f"{i}{'+' if side > 0 else '-'}" for i, side in W) or "(none)"


def _irredundant(C: np.ndarray, d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """{t : C t <= d, |t| <= 1} by its unit-norm rows that bind (HiGHS): a row whose
    largest value over the others stays within REDUNDANT of its bound is dropped (it
    touches the set at most in a lower-dimensional face, or moves it by that much)."""
    from scipy.optimize import linprog
    from ..certify.polytope import normalise
    An, bn, _ = normalise(C, d)
    n = An.shape[1]
    alive = np.ones(bn.size, bool)
    for i in range(bn.size):
        alive[i] = False
        res = linprog(-An[i], A_ub=An[alive], b_ub=bn[alive], bounds=[(-1.0, 1.0)] * n,
                      method="highs")
        if res.status != 0 or -res.fun > bn[i] + REDUNDANT:
            alive[i] = True
    return An[alive], bn[alive]


def _rows_in_phi(At: np.ndarray, bt: np.ndarray, Gn: np.ndarray, U: np.ndarray):
    """Rows a't <= b (a in the row space of Gn = U S V') as rows of phi = U' g: a' t =
    w' phi with w = pinv(U' Gn)' a."""
    P = U.T @ Gn                                                # phi = P t
    W = np.linalg.lstsq(P.T, At.T, rcond=None)[0].T
    return W, bt


def order_by_share(law: ExplicitLaw, Gn: np.ndarray, samples: int = 20000, seed: int = 0):
    """Sort the regions by the share of uniform draws of the region they hold (the
    sequential search's mean cost is then smallest); ``share`` set on each."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(-1.0, 1.0, (samples, Gn.shape[1]))
    hits = np.zeros(len(law.regions))
    for g in t @ Gn.T:
        i, _ = law.locate(g)
        if i >= 0:
            hits[i] += 1
    for cr, h in zip(law.regions, hits):
        cr.share = float(h / samples)
    law.regions.sort(key=lambda cr: -cr.share)


def law_error(law: ExplicitLaw, model, gs: np.ndarray) -> dict:
    """The law against the exact QP at the points ``gs``: max |z - z*|_inf, how many fell
    in no region, the largest row violation of the law's z."""
    qp = _Qp(model)
    from ..design.exact_qp import solve_exact
    err, miss, viol = 0.0, 0, 0.0
    for g in gs:
        i, z = law.locate(g)
        miss += int(i < 0)
        ref = solve_exact(qp.H, g, qp.G, qp.h).z
        err = max(err, float(np.max(np.abs(z - ref))))
        viol = max(viol, float(np.max(qp.G @ z - qp.h, initial=0.0)))
    return {"points": int(len(gs)), "max_abs_error": err, "outside": miss,
            "max_row_violation": viol}


__all__ = ["CriticalRegion", "ExplicitLaw", "enumerate_law", "law_error", "order_by_share"]
