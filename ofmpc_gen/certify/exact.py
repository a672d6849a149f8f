"""Exact complexity certification of the dual active-set (das) solver over the region.

The framework is Cimini and Bemporad's (IEEE TAC 2017) and Arnstrom and Axehill's (IEEE
TAC 2022, the one behind ASCertain.jl for DAQP), written for this project's method in its
own decision rules (``templates/qp_das.c``; :mod:`.das_run` runs that C itself).
Over the declared region the QP's linear term is g = Gt theta with theta in a box
(normalised here: theta = D t, |t| <= 1).  On a set of parameters that took the same
working-set changes so far (a *piece*), every quantity of the method is affine in t:

- the working rows' multipliers lams = S~_WW^-1 (A~_W zu - b~_W), zu = -H^-1 g;
- the dual iterate lam: after an addition the previous lams and 0, after an exchange
  lams - alpha v with alpha = lams_k / v_k (v constant), after a removal
  lam - (lam_k / p_k) p, where lam - lams = p phi(t) with p constant (the ratio test's
  denominator cancels; checked: the difference must be of rank one);
- the primal z = zu - H^-1 A~_W' lams and every candidate row's violation.

One iteration's decisions split a piece by hyperplanes: remove-mode pieces (slot k
leaves: the ratio test's slot, whose multiplier is then negative), the add-mode gate
(every multiplier >= -told), the most violated row j (or none beyond tolp: the piece
stops), and for j either an addition (gamma > tols S_jj and a free slot: a constant test)
or an exchange (the ratio test on lams / v).  An LP drops the empty pieces
(:mod:`.polytope`).  A piece's count of working-set changes when it stops is the C's
``info.polished`` on every parameter of it; the largest over the pieces is the proven
count.  The C's tolerances grow with the instance (tolp = TOLP0 + TOLP1 max|zu|): a
violation counts as one from tolp's smallest value on and as none up to its largest, so
both outcomes are followed in between.

Arithmetic: the affine maps are float64 (the method's decisions in exact arithmetic up
to a margin of :data:`MARGIN` double-precision ulps of each quantity's scale: a
parameter within it of a decision is followed both ways).  Row values share one margin;
a multiplier's is that over its own row's S_kk, the size that moves the row's value by
the row values' margin (one margin for all, over the smallest S_kk, let a slot whose
multiplier sat below it leave and re-enter without end).  That covers the double
build, whose rounding is of that size; the float build's rounding (float ulps, 2^29 times
more) is not bounded by the proof, and the sampled certificate is its check.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from ..codegen.qp.das.model import DasModel
from .polytope import MIN_RADIUS, nonempty, propagated_box, reduce

#: The margin of every decision, in double-precision ulps of the quantity's scale.
MARGIN = 64.0
#: A piece's rows are reduced to a minimal representation beyond this many.
MAX_ROWS = 400


@dataclass
class Piece:
    """Parameters t in {A t <= b} with one history: the working set ``W`` ((row, side)
    in slot order), the dual iterate ``lam`` and the multipliers ``lams`` as affine maps
    (|W|, n + 1) of [t; 1], the working-set changes ``work`` and their ``trail``
    ("a<row>" added, "r<row>" removed, "x<row>" exchanged in), a ``centre`` inside."""

    A: np.ndarray
    b: np.ndarray
    W: Tuple[Tuple[int, int], ...]
    lam: np.ndarray
    lams: np.ndarray
    work: int = 0
    trail: Tuple[str, ...] = ()
    centre: Optional[np.ndarray] = None
    radius: float = 1.0
    box: Optional[Tuple[np.ndarray, np.ndarray]] = None

    def bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        """A box holding the piece (interval propagation of its rows in [-1, 1]^n)."""
        if self.box is None:
            n = self.A.shape[1]
            self.box = propagated_box(self.A, self.b, -np.ones(n), np.ones(n))
        return self.box

    def cut(self, rows: List[Tuple[np.ndarray, float]]) -> Optional["Piece"]:
        """This piece with the rows a t <= c added (None where it is then empty).

        Without an LP where it can: a row that the whole box of the piece violates
        empties it; rows that the centre meets with a slack of more than MIN_RADIUS keep
        a ball of min(radius, slack) around it."""
        if not rows:
            return Piece(self.A, self.b, self.W, self.lam, self.lams, self.work, self.trail,
                         self.centre, self.radius, self.box)
        An = np.array([a for a, _ in rows])
        cn = np.array([c for _, c in rows])
        nrm = np.linalg.norm(An, axis=1)
        if np.any((nrm == 0.0) & (cn < 0.0)):
            return None
        nz = nrm > 0.0
        An, cn = An[nz] / nrm[nz, None], cn[nz] / nrm[nz]
        lo, hi = self.bounds()
        if np.any(np.minimum(An * lo, An * hi).sum(axis=1) > cn + 1e-12):
            return None
        A = np.vstack([self.A, An])
        b = np.concatenate([self.b, cn])
        box = propagated_box(An, cn, lo, hi, sweeps=1)
        if np.any(box[0] > box[1]):
            return None
        slack = float(np.min(cn - An @ self.centre)) if cn.size else np.inf
        if min(self.radius, slack) > MIN_RADIUS:
            centre, radius = self.centre, min(self.radius, slack)
        else:
            ok, centre = nonempty(A, b)
            if not ok:
                return None
            radius = float(np.min(b - A @ centre) / 1.0)
        if A.shape[0] > MAX_ROWS:
            A, b = reduce(A, b, box)
        return Piece(A, b, self.W, self.lam, self.lams, self.work, self.trail, centre,
                     min(radius, 1.0), box)


def _le(f: np.ndarray, c: float) -> Tuple[np.ndarray, float]:
    """The row of f(t) <= c for the affine f(t) = f[:-1] t + f[-1]."""
    return f[:-1].copy(), float(c - f[-1])


class DasCertifier:
    """The parametric iteration of one build's decisions over the normalised region.

    Parameters
    ----------
    model : DasModel
        The solver's rows, bounds, H^-1 and tolerances (constant bounds only).
    Gt : (nv, n) array
        g = Gt theta.
    half_widths : (n,) array
        The region |theta_i| <= half_widths_i.
    precision : {"double", "float"}
        Whose tolerances the decisions use.
    """

    def __init__(self, model: DasModel, Gt: np.ndarray, half_widths: np.ndarray,
                 precision: str = "double"):
        if model.n_shift or np.any(model.soft):
            raise ValueError("exact certification covers constant bounds (no rate or "
                             "output rows)")
        c = model.prec["double"]
        self.m, self.m2, self.nv = model.m, model.m2, model.nv
        self.A, self.up, self.lo, self.Hi = model.A, c.up, c.lo, model.Hi
        self.S = self.A @ self.Hi @ self.A.T
        half = np.asarray(half_widths, float)
        self.n = half.size
        zu = -self.Hi @ (np.asarray(Gt, float) * half[None, :])
        self.Zu = np.hstack([zu, np.zeros((self.nv, 1))])          # zu = Zu [t; 1]
        p = model.prec[precision]
        zs = float(np.max(np.abs(zu).sum(axis=1)))                  # max |zu|_inf, |t| <= 1
        self.tolp0, self.tolp = p.tolp0, p.tolp0 + p.tolp1 * zs
        self.told0, self.told = p.told0, p.told0 + p.told1 * zs
        self.tols = p.tols
        self.scale = max(float(np.max(np.abs(self.up))),
                         float(np.max(np.abs(self.A @ zu).sum(axis=1))))
        eps = float(np.finfo(np.float64).eps)
        self.dp = MARGIN * eps * self.scale                        # row values
        # a multiplier's margin: the row values' over its own row's S_kk (lams_k moves its
        # row's value by about S_kk lams_k).  One margin for every row (dp over the
        # smallest S_kk) let a slot whose multiplier is positive but below it leave and
        # re-enter without end, its row's violation (about S_kk times it) passing tolp0
        self.dd_row = self.dp / np.diag(self.S)
        self.nsl = model.nv

    def margins(self, W) -> np.ndarray:
        """The multipliers' margins of the slots of W, (|W|,)."""
        return self.dd_row[[r for r, _ in W]] if W else np.zeros(0)

    # -- affine quantities of a working set --------------------------------------------
    def _signed(self, W) -> Tuple[np.ndarray, np.ndarray]:
        rows = np.array([r for r, _ in W], int)
        sg = np.array([s for _, s in W], float)
        return self.A[rows] * sg[:, None], np.where(sg > 0, self.up[rows], -self.lo[rows])

    def multipliers(self, W) -> np.ndarray:
        """lams of W, an affine map (|W|, n + 1)."""
        if not W:
            return np.zeros((0, self.n + 1))
        At, bnd = self._signed(W)
        r = At @ self.Zu
        r[:, -1] -= bnd
        return np.linalg.solve(At @ self.Hi @ At.T, r)

    def violations(self, W, lams) -> Tuple[List[Tuple[int, int]], np.ndarray]:
        """The candidates (row, side) outside W and their violations, (k, n + 1)."""
        Z = self.Zu.copy()
        if W:
            At, _ = self._signed(W)
            Z = Z - self.Hi @ At.T @ lams
        Y = self.A @ Z
        inw = {r for r, _ in W}
        cands, vals = [], []
        for c in range(self.m):
            if c in inw:
                continue
            v = Y[c].copy()
            v[-1] -= self.up[c]
            cands.append((c, 1))
            vals.append(v)
            if c < self.m2:
                w = -Y[c]
                w[-1] += self.lo[c]
                cands.append((c, -1))
                vals.append(w)
        return cands, np.array(vals).reshape(len(vals), self.n + 1)

    # -- one iteration -----------------------------------------------------------------
    def step(self, pc: Piece) -> Tuple[List[Piece], Optional[Piece]]:
        """The pieces after one iteration of ``pc`` and the part of it that stops here (no
        violation beyond tolp, no multiplier below -told; None where there is none)."""
        W, lams = pc.W, pc.lams
        out = self._removals(pc) if W else []
        dd = self.margins(W)
        add = pc.cut([_le(-lams[i], self.told + dd[i]) for i in range(len(W))])
        if add is None:                     # remove-mode on the whole piece
            return out, None
        cands, V = self.violations(W, lams)
        stop = add.cut([_le(V[i], self.tolp + self.dp) for i in range(len(cands))])
        for i, j in enumerate(cands):
            rows = [_le(-V[i], -self.tolp0 + self.dp)]
            rows += [_le(V[k] - V[i], self.dp) for k in range(len(cands)) if k != i]
            child = add.cut(rows)
            if child is not None:
                out += self._add(child, j)
        return out, stop

    def _removals(self, pc: Piece) -> List[Piece]:
        """Remove-mode (some multiplier below -told, told >= TOLD0), split without overlap
        by the first slot i whose multiplier is below -TOLD0; then slot k leaves where it
        wins the ratio test lam_i / (lam_i - lams_i) over the slots with a positive
        denominator.  Its own multiplier is then negative (its ratio is below 1)."""
        W, lam, lams = pc.W, pc.lam, pc.lams
        p, phi = _rank_one(lam - lams, float(max(np.abs(lam).max(), np.abs(lams).max())))
        tiny = 1e-12 * max(1.0, float(np.max(np.abs(p), initial=0.0)))
        dd = self.margins(W)
        out = []
        for i in range(len(W)):
            first = [_le(lams[i], -self.told0 + dd[i])]
            first += [_le(-lams[h], self.told0) for h in range(i)]
            rem = pc.cut(first)
            if rem is None:
                continue
            for k in range(len(W)):
                if abs(p[k]) > tiny:
                    out += self._leave(rem, k, p, phi, tiny)
        return out

    def _leave(self, pc: Piece, k: int, p: np.ndarray, phi: np.ndarray, tiny: float
               ) -> List[Piece]:
        """The part of remove-mode piece ``pc`` where slot k wins the ratio test, with k
        removed (an empty list where there is none)."""
        W, lam = pc.W, pc.lam
        sk = np.sign(p[k])
        dd = self.margins(W)
        rows = [_le(-sk * phi, 0.0), _le(pc.lams[k], dd[k])]
        for i in range(len(W)):
            if i != k and abs(p[i]) > tiny and np.sign(p[i]) == sk:
                # lam_k / |p_k| <= lam_i / |p_i|: the common |phi| cancels
                rows.append(_le(abs(p[i]) * lam[k] - abs(p[k]) * lam[i],
                                dd[k] * abs(p[i]) + dd[i] * abs(p[k])))
        child = pc.cut(rows)
        if child is None:
            return []
        lam_new = lam - np.outer(p / p[k], lam[k])
        keep = [i for i in range(len(W)) if i != k]
        child.W = tuple(W[i] for i in keep)
        child.lam, child.lams = lam_new[keep], self.multipliers(child.W)
        child.work, child.trail = pc.work + 1, pc.trail + (f"r{W[k][0]}",)
        return [child]

    def _add(self, pc: Piece, j: Tuple[int, int]) -> List[Piece]:
        """Row j enters: into a free slot when independent of W, else by an exchange."""
        W = pc.W
        At, _ = self._signed(W + (j,))
        Sw = At @ self.Hi @ At.T
        x = Sw[:-1, -1]
        v = np.linalg.solve(Sw[:-1, :-1], x) if W else np.zeros(0)
        gam = float(Sw[-1, -1] - x @ v)
        if gam > self.tols * Sw[-1, -1] and len(W) < self.nsl:
            pc.lam = np.vstack([pc.lams, np.zeros((1, self.n + 1))])
            pc.W = W + (j,)
            pc.lams = self.multipliers(pc.W)
            pc.work, pc.trail = pc.work + 1, pc.trail + (f"a{j[0]}",)
            return [pc]
        return self._exchanges(pc, j, v)

    def _exchanges(self, pc: Piece, j: Tuple[int, int], v: np.ndarray) -> List[Piece]:
        """j dependent on W (or no free slot): slot k, the ratio test's minimum of
        lams_k / v_k over v_k > 0, leaves and j takes it with multiplier lams_k / v_k."""
        W, lams = pc.W, pc.lams
        tiny = 1e-12 * max(1.0, float(np.max(np.abs(v), initial=0.0)))
        cand = [i for i in range(len(W)) if v[i] > tiny]
        if not cand:
            raise ArithmeticError(f"row {j[0]} depends on the working set and no slot can "
                                  "leave: the QP is infeasible on part of the region")
        out = []
        dd = self.margins(W)
        for k in cand:
            rows = [_le(v[i] * lams[k] - v[k] * lams[i], dd[k] * v[i] + dd[i] * v[k])
                    for i in cand if i != k]
            child = pc.cut(rows)
            if child is None:
                continue
            alpha = lams[k] / v[k]
            lam = lams - np.outer(v, alpha)
            lam[k] = alpha
            child.W = tuple(j if i == k else W[i] for i in range(len(W)))
            child.lam, child.lams = lam, self.multipliers(child.W)
            child.work, child.trail = pc.work + 1, pc.trail + (f"x{j[0]}",)
            out.append(child)
        return out


def _rank_one(dl: np.ndarray, size: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """(p, phi) with dl = p phi' (lam - lams is of rank one in exact arithmetic); zero
    where dl is rounding next to ``size`` (the multipliers' magnitude)."""
    if dl.shape[0] == 0 or not np.any(dl):
        return np.zeros(dl.shape[0]), np.zeros(dl.shape[1])
    u, s, vt = np.linalg.svd(dl, full_matrices=False)
    if s[0] <= 1e-12 * max(1.0, size):         # lam = lams up to rounding: nothing to step
        return np.zeros(dl.shape[0]), np.zeros(dl.shape[1])
    if s.size > 1 and s[1] > 1e-7 * s[0]:
        raise ArithmeticError(f"lam - lams is not of rank one (singular values {s[0]:.3g}, "
                              f"{s[1]:.3g})")
    return u[:, 0], s[0] * vt[0]


@dataclass
class ExactResult:
    """The certification's outcome: the largest count of working-set changes over the
    pieces it followed to the end, their number, the time, whether every piece was
    followed to the end (else ``why``), sample leaves and the worst leaf's trail."""

    iterations: int
    pieces: int
    seconds: float
    finished: bool
    why: str = ""
    samples: List[dict] = field(default_factory=list)
    worst_trail: Tuple[str, ...] = ()
    worst_t: Optional[np.ndarray] = None
    open: List[Piece] = field(default_factory=list)


def root_piece(n: int) -> Piece:
    """The whole normalised region with the empty working set (the cold start)."""
    return Piece(A=np.vstack([np.eye(n), -np.eye(n)]), b=np.ones(2 * n), W=(),
                 lam=np.zeros((0, n + 1)), lams=np.zeros((0, n + 1)), centre=np.zeros(n))


def explore(cert: DasCertifier, pieces: List[Piece], seconds: float, max_work: int,
            max_samples: int = 200, until_open: int = 0) -> ExactResult:
    """Follow ``pieces`` depth first until every part stops, the time runs out or a piece
    passes ``max_work`` working-set changes; ``until_open`` > 0: or until that many pieces
    are open (returned in ``open``: independent subtrees for workers)."""
    t0 = time.monotonic()
    stack = list(pieces)
    worst, worst_trail, worst_t, leaves = 0, (), None, 0
    samples: List[dict] = []

    def result(finished: bool, why: str = "") -> ExactResult:
        return ExactResult(worst, leaves, time.monotonic() - t0, finished, why, samples,
                           worst_trail, worst_t)
    while stack:
        if 0 < until_open <= len(stack):
            res = result(False, "split")
            res.open = stack
            return res
        if time.monotonic() - t0 > seconds:
            res = result(False, f"time budget of {seconds:.0f} s spent, {len(stack)} pieces "
                                "still open")
            res.open = stack
            return res
        pc = stack.pop()
        try:
            children, stop = cert.step(pc)
        except ArithmeticError as exc:
            return result(False, str(exc))
        if stop is not None:
            leaves += 1
            if stop.work > worst or worst_t is None:
                worst, worst_trail, worst_t = max(worst, stop.work), stop.trail, stop.centre
            entry = {"t": stop.centre.tolist(), "work": stop.work, "trail": list(stop.trail)}
            if len(samples) < max_samples:
                samples.append(entry)
            elif leaves % 7 == 0:
                samples[(leaves // 7) % max_samples] = entry
        for ch in children:
            if ch.work > max_work:
                worst_trail = ch.trail
                return result(False, f"a piece passed {max_work} working-set changes "
                                     f"(trail {' '.join(ch.trail[-8:])})")
        stack.extend(children)
    return result(True)


__all__ = ["DasCertifier", "ExactResult", "MARGIN", "Piece", "explore", "root_piece"]
