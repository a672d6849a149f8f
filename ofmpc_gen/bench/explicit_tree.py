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


def region_extremes(law: ExplicitLaw, Gn: np.ndarray, H: np.ndarray) -> Tuple[np.ndarray,
                                                                              np.ndarray]:
    """(min, max) of every h' phi (rows of H) over every region (its rows and the region
    box |t| <= 1): from the region's vertices (qhull, in t) where it resolves them, else
    by LP."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection
    n = Gn.shape[1]
    P = law.U.T @ Gn
    box = np.vstack([np.eye(n), -np.eye(n)])
    lo = np.empty((H.shape[0], len(law.regions)))
    hi = np.empty_like(lo)
    for j, cr in enumerate(law.regions):
        A = np.vstack([cr.R @ P, box])
        b = np.concatenate([cr.r, np.ones(2 * n)])
        try:
            if cr.radius < 1e-6:
                raise ValueError("thin")
            v = HalfspaceIntersection(np.hstack([A, -b[:, None]]), cr.centre_t).intersections
            vals = v @ P.T @ H.T
            lo[:, j], hi[:, j] = vals.min(axis=0), vals.max(axis=0)
        except Exception:                         # noqa: BLE001 - thin: LPs answer
            for i, h in enumerate(H @ P):
                lo[i, j] = linprog(h, A_ub=A, b_ub=b, bounds=[(None, None)] * n,
                                   method="highs").fun
                hi[i, j] = -linprog(-h, A_ub=A, b_ub=b, bounds=[(None, None)] * n,
                                    method="highs").fun
    return lo, hi


def build_tree(law: ExplicitLaw, Gn: np.ndarray, tol: float = 1e-9) -> SearchTree:
    """The tree: at each node the region facet that splits its regions most evenly
    (by their vertices: a region with vertices on both sides goes down both)."""
    cands = np.vstack([cr.R / np.linalg.norm(cr.R, axis=1)[:, None] for cr in law.regions])
    rhs = np.concatenate([cr.r / np.linalg.norm(cr.R, axis=1) for cr in law.regions])
    key = np.round(np.hstack([cands, rhs[:, None]]), 9)
    _, first = np.unique(key, axis=0, return_index=True)
    cands, rhs = cands[first], rhs[first]
    lo, hi = region_extremes(law, Gn, cands)
    lo, hi = lo - rhs[:, None], hi - rhs[:, None]
    H, C, L, R = [], [], [], []
    leaves: List[int] = []

    paths: List[List[Tuple[int, bool]]] = []

    def node(regs: List[int], depth: int, path: List[Tuple[int, bool]]) -> Tuple[int, int]:
        if len(regs) == 1:
            leaves.append(regs[0])
            paths.append(path)
            return -(regs[0] + 1), depth
        idx = np.array(regs)
        left = lo[:, idx] < -tol                      # some vertex strictly on the left
        right = hi[:, idx] > tol
        score = np.maximum(left.sum(axis=1), right.sum(axis=1))
        useful = (left.sum(axis=1) < len(regs)) & (right.sum(axis=1) < len(regs))
        if not np.any(useful):
            raise ArithmeticError(f"no facet splits regions {regs[:5]}...")
        best = int(np.argmin(np.where(useful, score, np.inf)))
        k = len(H)
        H.append(cands[best])
        C.append(rhs[best])
        L.append(0)
        R.append(0)
        L[k], dl = node([r for r, s in zip(regs, left[best]) if s], depth + 1,
                        path + [(k, False)])
        R[k], dr = node([r for r, s in zip(regs, right[best]) if s], depth + 1,
                        path + [(k, True)])
        return k, max(dl, dr)

    _, depth = node(list(range(len(law.regions))), 0, [])
    return SearchTree(np.array(H), np.array(C), np.array(L), np.array(R), depth, leaves,
                      paths)


def leaf_points(law: ExplicitLaw, tree: SearchTree, Gn: np.ndarray) -> Tuple[np.ndarray,
                                                                            List[int]]:
    """(a g inside each leaf's cell, the leaves without an interior point: reached only on
    the boundary of their region)."""
    from ..certify.polytope import chebyshev
    n = Gn.shape[1]
    P = law.U.T @ Gn
    box = np.vstack([np.eye(n), -np.eye(n)])
    pts, thin = [], []
    for i, (reg, path) in enumerate(zip(tree.leaves, tree.paths)):
        cr = law.regions[reg]
        rows = [cr.R @ P] + [(tree.h[k] @ P) * (-1.0 if right else 1.0) for k, right in path]
        rhs = [cr.r] + [np.array([-tree.c[k] if right else tree.c[k]]) for k, right in path]
        A = np.vstack([np.atleast_2d(r) for r in rows] + [box])
        b = np.concatenate([np.atleast_1d(r) for r in rhs] + [np.ones(2 * n)])
        r, c = chebyshev(A, b)
        if c is None or r <= 1e-12:
            thin.append(i)
            continue
        pts.append(Gn @ c)
    return np.array(pts), thin


__all__ = ["SearchTree", "build_tree", "leaf_points", "region_extremes"]
