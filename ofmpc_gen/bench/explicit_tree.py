"""The binary search tree of an explicit law (Tondel, Johansen and Bemporad, Automatica
2003): at each node the region facet that splits the node's regions most evenly, a region
with points on both sides going down both; a leaf is one region.  Each path's work is
fixed, so a point inside every leaf measures the law's worst case over the region."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Tuple

import numpy as np

from .explicit import ExplicitLaw


@dataclass
class SearchTree:
    """A binary search tree over the regions (Tondel, Johansen and Bemporad 2003): node k
    tests h_k' phi <= c_k and goes to ``left[k]`` or ``right[k]``; an entry < 0 is the
    leaf of region -(entry + 1).  Every path's work is fixed, so measuring one point per
    leaf measures the worst case over the region."""

    h: np.ndarray
    c: np.ndarray
    left: np.ndarray
    right: np.ndarray
    depth: int
    leaves: List[int]
    paths: List[List[Tuple[int, bool]]] = field(default_factory=list)

    def locate(self, phi: np.ndarray) -> int:
        """The region the tree leads phi to."""
        k = 0
        while True:
            nxt = self.left[k] if self.h[k] @ phi <= self.c[k] else self.right[k]
            if nxt < 0:
                return int(-nxt - 1)
            k = int(nxt)


def _cell(law: ExplicitLaw, P: np.ndarray, tree_h, tree_c, reg: int, path) -> Tuple[
        np.ndarray, np.ndarray]:
    """{t : region ``reg``'s rows, the path's tests, |t| <= 1} as (A, b)."""
    n = P.shape[1]
    cr = law.regions[reg]
    rows = [cr.R @ P] + [np.atleast_2d((tree_h[k] @ P) * (-1.0 if right else 1.0))
                         for k, right in path]
    rhs = [cr.r] + [np.array([-tree_c[k] if right else tree_c[k]]) for k, right in path]
    return (np.vstack(rows + [np.eye(n), -np.eye(n)]),
            np.concatenate(rhs + [np.ones(2 * n)]))


def _extremes(A: np.ndarray, b: np.ndarray, HP: np.ndarray, thick: float = 1e-11):
    """(min, max) of every row of HP t over {t : A t <= b}: its vertices (qhull) where it
    holds a ball of radius ``thick`` and qhull resolves it, else one LP pair per row; None
    where it is empty or lower-dimensional."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection
    from ..certify.polytope import chebyshev
    r, c = chebyshev(A, b)
    if c is None or r <= 1e-12:
        return None
    if r >= thick:
        try:
            v = HalfspaceIntersection(np.hstack([A, -b[:, None]]), c).intersections
            vals = v @ HP.T
            return vals.min(axis=0), vals.max(axis=0)
        except Exception:                         # noqa: BLE001 - qhull refused: LPs answer
            pass
    n = A.shape[1]
    lo = np.array([linprog(h, A_ub=A, b_ub=b, bounds=[(None, None)] * n,
                           method="highs").fun for h in HP])
    hi = np.array([-linprog(-h, A_ub=A, b_ub=b, bounds=[(None, None)] * n,
                            method="highs").fun for h in HP])
    return lo, hi


def build_tree(law: ExplicitLaw, Gn: np.ndarray, tol: float = 1e-9, direct: int = 0
               ) -> SearchTree:
    """The tree over the regions after the first ``direct`` ones (which the law tests directly
    before it: the most frequent): at each node the region facet that splits the node's
    cells (each region cut by the tests on the way there) most evenly; a cell with points
    on both sides goes down both, an empty or lower-dimensional one is dropped."""
    P = law.U.T @ Gn
    cands = np.vstack([cr.R / np.linalg.norm(cr.R, axis=1)[:, None] for cr in law.regions])
    rhs = np.concatenate([cr.r / np.linalg.norm(cr.R, axis=1) for cr in law.regions])
    key = np.round(np.hstack([cands, rhs[:, None]]), 9)
    _, first = np.unique(key, axis=0, return_index=True)
    cands, rhs = cands[first], rhs[first]
    HP = cands @ P
    H: List[np.ndarray] = []
    C: List[float] = []
    L: List[int] = []
    R: List[int] = []
    leaves: List[int] = []
    paths: List[List[Tuple[int, bool]]] = []

    def node(regs: List[int], depth: int, path: List[Tuple[int, bool]]) -> Tuple[int, int]:
        ext = {r: _extremes(*_cell(law, P, H, C, r, path), HP) for r in regs}
        regs = [r for r in regs if ext[r] is not None] or regs[:1]
        if len(regs) == 1:
            leaves.append(regs[0])
            paths.append(path)
            return -(regs[0] + 1), depth
        lo = np.stack([ext[r][0] for r in regs], axis=1) - rhs[:, None]
        hi = np.stack([ext[r][1] for r in regs], axis=1) - rhs[:, None]
        left, right = lo < -tol, hi > tol             # some point strictly on that side
        nl, nr = left.sum(axis=1), right.sum(axis=1)
        useful = (nl < len(regs)) & (nr < len(regs))
        if not np.any(useful):
            raise ArithmeticError(f"no facet splits regions {regs[:5]}...")
        best = int(np.argmin(np.where(useful, np.maximum(nl, nr) + 1e-3 * (nl + nr), np.inf)))
        k = len(H)
        H.append(cands[best])
        C.append(float(rhs[best]))
        L.append(0)
        R.append(0)
        L[k], dl = node([r for r, s in zip(regs, left[best]) if s], depth + 1,
                        path + [(k, False)])
        R[k], dr = node([r for r, s in zip(regs, right[best]) if s], depth + 1,
                        path + [(k, True)])
        return k, max(dl, dr)

    _, depth = node(list(range(direct, len(law.regions))), 0, [])
    return SearchTree(np.array(H), np.array(C), np.array(L), np.array(R), depth, leaves,
                      paths)


def leaf_points(law: ExplicitLaw, tree: SearchTree, Gn: np.ndarray) -> Tuple[np.ndarray,
                                                                            List[int]]:
    """(a g inside each leaf's cell, the leaves without an interior point: reached only on
    the boundary of their region)."""
    from ..certify.polytope import chebyshev
    P = law.U.T @ Gn
    pts, thin = [], []
    for i, (reg, path) in enumerate(zip(tree.leaves, tree.paths)):
        r, c = chebyshev(*_cell(law, P, tree.h, tree.c, reg, path))
        if c is None or r <= 1e-12:
            thin.append(i)
            continue
        pts.append(Gn @ c)
    return np.array(pts), thin


__all__ = ["SearchTree", "build_tree", "leaf_points"]
