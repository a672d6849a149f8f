"""Exact reference solution of the condensed QP (DESIGN.md section 2, "verify").

    minimise 1/2 z'Hz + g'z   subject to   G z <= h

First DAQP (a dual active-set solver, 1e-12 primal tolerance) proposes an active set; the
equality QP on it is solved and KKT-checked as below, and accepted if it passes (by
uniqueness of the minimiser, who proposed the set does not matter).  Otherwise
Clarabel is run at tight tolerances; its solution identifies an active set, on
which the equality-constrained QP is solved exactly (null-space method, then
multipliers by non-negative least squares, so that linearly dependent active
rows -- degenerate vertices of the coil polytope -- are handled).  The polished
point is accepted only if its active rows hold as equalities and it is primal feasible
(1e-12), and multipliers >= 0 make it stationary (NNLS residual 1e-11, relative).  Candidate
sets, in order: {lam > s} and three threshold variants; then primal-dual
active-set updates from Clarabel's set; then every subset of the rows Clarabel
cannot resolve (slack and multiplier both small, at most MAX_AMBIGUOUS rows).
Failing all, Clarabel's own point is returned with ``polished = False``.
Every result carries its KKT residuals, so a caller can see how exact "exact" is.

Because H is positive definite the minimiser is unique, and for any feasible z
and any multipliers lam >= 0 (weak duality, strong convexity with modulus
m = lambda_min(H))::

    |z - z*|_2^2 <= (2/m) (gap + |r_d|_2^2 / (2 m)),
    gap = lam'(h - G z),  r_d = H z + g + G' lam,

which :func:`error_bound` evaluates; it is the number that makes the reference
trustworthy at the 1e-6 A level.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import clarabel
import numpy as np
from scipy import sparse
from scipy.optimize import nnls

from ..errors import DesignError

#: Clarabel tolerances used for the reference (absolute and relative).
CLARABEL_TOL = 1e-12
#: Acceptance tolerances of the polish, relative to the data scale.
POLISH_FEAS_TOL, POLISH_DUAL_TOL = 1e-12, 1e-11
#: DAQP's primal tolerance: its active set then passes the polish's 1e-12 feasibility test.
DAQP_PRIMAL_TOL = 1e-12
#: Largest number of unresolved rows whose subsets are enumerated.
MAX_AMBIGUOUS = 12
#: Primal-dual active-set iterations tried before the enumeration.
PDAS_ITERATIONS = 30


@dataclass(frozen=True)
class KktResiduals:
    """Residuals of a primal-dual pair (z, lam) for the QP.

    Attributes
    ----------
    stationarity : float
        max |H z + g + G' lam| (units of g).
    primal_infeasibility : float
        max(G z - h, 0) (units of h, here A).
    dual_infeasibility : float
        max(-lam, 0).
    complementarity : float
        max |lam_i (h - G z)_i|.
    error_bound : float
        A posteriori bound on |z - z*|_2 (see module docstring); inf when z is
        not feasible.
    """

    stationarity: float
    primal_infeasibility: float
    dual_infeasibility: float
    complementarity: float
    error_bound: float

    @property
    def worst(self) -> float:
        """The largest of the four KKT residuals."""
        return max(self.stationarity, self.primal_infeasibility, self.dual_infeasibility,
                   self.complementarity)


@dataclass(frozen=True)
class ExactSolution:
    """Reference minimiser with multipliers, active set and residuals.

    ``clarabel_status`` is Clarabel's status word, or "Solved" when DAQP's active set gave
    the KKT-checked solution (Clarabel did not run)."""

    z: np.ndarray
    lam: np.ndarray
    active: np.ndarray
    polished: bool
    residuals: KktResiduals
    clarabel_status: str


def strong_convexity(H: np.ndarray) -> float:
    """Smallest eigenvalue of the (symmetrised) Hessian."""
    return float(np.linalg.eigvalsh(0.5 * (H + H.T))[0])


def error_bound(H, g, G, h, z, lam, m: Optional[float] = None) -> float:
    """A posteriori bound on |z - z*|_2 from weak duality (module docstring)."""
    m = strong_convexity(H) if m is None else m
    slack = h - G @ z
    if np.min(slack, initial=0.0) < -1e-12 * max(1.0, float(np.max(np.abs(h), initial=0.0))):
        return float("inf")  # not feasible: no bound
    slack = np.maximum(slack, 0.0)  # rounding-level violations count as active
    lp = np.maximum(lam, 0.0)
    rd = H @ z + g + G.T @ lp
    gap = float(lp @ slack)
    return float(np.sqrt(2.0 / m * (gap + float(rd @ rd) / (2.0 * m))))


def kkt_residuals(H, g, G, h, z, lam, m: Optional[float] = None) -> KktResiduals:
    """KKT residuals of (z, lam) for min 1/2 z'Hz + g'z s.t. G z <= h."""
    slack = h - G @ z
    return KktResiduals(
        stationarity=float(np.max(np.abs(H @ z + g + G.T @ lam), initial=0.0)),
        primal_infeasibility=float(max(0.0, -np.min(slack, initial=0.0))),
        dual_infeasibility=float(max(0.0, -np.min(lam, initial=0.0))),
        complementarity=float(np.max(np.abs(lam * slack), initial=0.0)),
        error_bound=error_bound(H, g, G, h, z, lam, m),
    )


def daqp_solution(H, g, G, h, primal_tol: Optional[float] = DAQP_PRIMAL_TOL):
    """(z, active rows) of DAQP on min 1/2 z'Hz + g'z, G z <= h, at ``primal_tol`` (None:
    DAQP's own default), or (None, None) when it fails or is not installed."""
    try:
        import daqp
    except ImportError:  # pragma: no cover - a dependency; Clarabel alone still works
        return None, None
    kw = {} if primal_tol is None else {"primal_tol": primal_tol}
    x, _, flag, info = daqp.solve(np.ascontiguousarray(H), np.ascontiguousarray(g),
                                  np.ascontiguousarray(G), np.ascontiguousarray(h),
                                  np.full(h.size, -1e30), np.zeros(h.size, dtype=np.intc),
                                  **kw)
    if flag < 1:
        return None, None
    return np.asarray(x, float), np.asarray(info["lam"]) != 0


def active_set(H, g, G, h) -> np.ndarray:
    """The optimal active set (bool per row): DAQP's, else that of :func:`solve_exact`.

    Cheap (no KKT check): for locating where the active set changes, not for reference
    values."""
    _, act = daqp_solution(H, np.asarray(g, float), G, h)
    return act if act is not None else solve_exact(H, g, G, h).active


def _clarabel(H, g, G, h):
    P = sparse.triu(sparse.csc_matrix(0.5 * (H + H.T)), format="csc")
    A = sparse.csc_matrix(G)
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = CLARABEL_TOL
    s.tol_gap_rel = CLARABEL_TOL
    s.tol_feas = CLARABEL_TOL
    s.tol_ktratio = 1e-10
    s.max_iter = 400
    solver = clarabel.DefaultSolver(P, np.asarray(g, float), A, np.asarray(h, float),
                                    [clarabel.NonnegativeConeT(G.shape[0])], s)
    sol = solver.solve()
    return np.array(sol.x), np.array(sol.z), str(sol.status)


def _equality_qp(H, g, GA, hA):
    """min 1/2 z'Hz + g'z s.t. GA z = hA, rows of GA possibly dependent.

    Returns z and multipliers lam >= 0 (NNLS on GA' lam = -(H z + g)) with
    the NNLS residual norm.
    """
    na = GA.shape[0]
    if na == 0:
        z = np.linalg.solve(H, -g)
        return z, np.zeros(0), 0.0
    # Null-space method on an orthonormal basis of range(GA'): exact for
    # dependent rows as long as the system is consistent (it is, at a vertex
    # of a feasible polytope).
    U, sv, Vt = np.linalg.svd(GA, full_matrices=True)
    rank = int(np.sum(sv > sv[0] * 1e-12)) if sv.size else 0
    Y = Vt[:rank].T            # range of GA'
    Zn = Vt[rank:].T           # null space of GA
    # GA Y y = hA in least squares (consistent), z = Y y + Zn w
    y = np.linalg.lstsq(GA @ Y, hA, rcond=None)[0]
    z0 = Y @ y
    if Zn.shape[1]:
        w = np.linalg.solve(Zn.T @ H @ Zn, -Zn.T @ (H @ z0 + g))
        z = z0 + Zn @ w
    else:
        z = z0
    try:
        lam, rnorm = nnls(GA.T, -(H @ z + g))
    except RuntimeError:        # NNLS did not converge: this candidate set is not accepted
        return z, np.zeros(na), float("inf")
    return z, lam, float(rnorm)


def solution_on(H, g, G, h, act, *, scale_g: Optional[float] = None,
                scale_h: Optional[float] = None, m: Optional[float] = None,
                status: str = "") -> Optional[ExactSolution]:
    """The exact solution if ``act`` (bool per row) is an optimal active set, else None.

    The equality QP on ``act`` is solved and accepted when its rows hold as equalities (not
    both sides of one box), it is primal feasible and multipliers >= 0 make it stationary."""
    if scale_g is None:
        scale_g = max(1.0, float(np.max(np.abs(g), initial=0.0)))
    if scale_h is None:
        scale_h = max(1.0, float(np.max(np.abs(h), initial=0.0)))
    act = np.asarray(act, bool)
    z, lamA, rnorm = _equality_qp(H, g, G[act], h[act])
    lam = np.zeros(G.shape[0])
    lam[act] = lamA
    feas = float(np.max(G @ z - h, initial=-np.inf))
    tight = max(feas, float(np.max(np.abs(G[act] @ z - h[act]), initial=0.0)))
    if tight <= POLISH_FEAS_TOL * scale_h and rnorm <= POLISH_DUAL_TOL * scale_g:
        return ExactSolution(z=z, lam=lam, active=np.array(act, bool), polished=True,
                             residuals=kkt_residuals(H, g, G, h, z, lam, m),
                             clarabel_status=status)
    return None


def _candidate_sets(slack: np.ndarray, lc: np.ndarray, scale_g: float, scale_h: float) -> list:
    """Active sets to try from Clarabel's point (slack, multipliers): {lam > s}, three
    threshold variants, then every subset of the rows it cannot resolve (slack and multiplier
    both small and comparable; at most 2^MAX_AMBIGUOUS), the largest first."""
    candidates: list = []
    for act in (lc > slack, slack < 1e-9 * scale_h, lc > 1e-9 * scale_g,
                (slack < 1e-7 * scale_h) & (lc > 1e-7 * scale_g)):
        if not any(np.array_equal(act, c) for c in candidates):
            candidates.append(act)
    amb = np.where((slack < 1e-4 * scale_h) & (lc < 1e-4 * scale_g)
                   & (lc < 1e4 * np.abs(slack)) & (np.abs(slack) < 1e4 * lc))[0]
    if 0 < amb.size <= MAX_AMBIGUOUS:
        base = (lc > slack) & ~np.isin(np.arange(slack.size), amb)
        for mask in sorted(range(1, 2 ** amb.size), key=lambda b: (-bin(b).count("1"), b)):
            act = base.copy()
            act[amb[[bool(mask >> k & 1) for k in range(amb.size)]]] = True
            candidates.append(act)
    return candidates


def _pdas(H, g, G, h, act, scale_g: float, scale_h: float, attempt):
    """Primal-dual active-set iterations from ``act`` (signed least-squares multipliers
    drive the update; ``attempt`` is the exact acceptance test): a solution or None."""
    seen = []
    for _ in range(PDAS_ITERATIONS):
        sol = attempt(act)
        if sol is not None:
            return sol
        z, _, _ = _equality_qp(H, g, G[act], h[act])
        lam = np.zeros(G.shape[0])
        if act.any():
            lam[act] = np.linalg.lstsq(G[act].T, -(H @ z + g), rcond=None)[0]
        c = scale_g / scale_h  # ties (tight row, zero multiplier) leave the set
        new = (lam + c * (G @ z - h)) > c * POLISH_FEAS_TOL * scale_h
        if any(np.array_equal(new, a) for a in seen):
            return None
        seen.append(new)
        act = new
    return None


def solve_exact(H, g, G, h) -> ExactSolution:
    """Exact minimiser of 1/2 z'Hz + g'z s.t. G z <= h, solved on the equilibrated QP.

    z = D y with D = diag(H)^-1/2, rows of G D scaled to a largest entry of 1: the tolerances
    then mean the same in amperes and in degrees (an aircraft's QP, |g| ~ 3e4, cond(H) ~ 3e5,
    left Clarabel "AlmostSolved" 6e-3 off unscaled).  Mapped back (z = D y, lam = R^-1 lam_y),
    residuals on the QP as given; unpolished, the unscaled QP is tried and the better kept.
    Arguments and result as :func:`solve_unscaled`."""
    H, G = np.asarray(H, float), np.asarray(G, float)
    g, h = np.asarray(g, float).reshape(-1), np.asarray(h, float).reshape(-1)
    if not all(np.all(np.isfinite(a)) for a in (H, g, G, h)):
        raise DesignError("g", "QP data must be finite")
    dH = np.diag(H).copy() if H.size else np.zeros(0)
    if not np.all(dH > 0):
        return solve_unscaled(H, g, G, h)
    D = 1.0 / np.sqrt(dH)
    GD = G * D
    rn = np.max(np.abs(GD), axis=1, initial=0.0) if G.size else np.zeros(G.shape[0])
    rn = np.where(rn > 0, rn, 1.0)
    sol = solve_unscaled(H * D[:, None] * D[None, :], D * g, GD / rn[:, None], h / rn)
    z, lam = D * sol.z, sol.lam / rn
    m = strong_convexity(H)
    scaled = ExactSolution(z=z, lam=lam, active=sol.active, polished=sol.polished,
                           residuals=kkt_residuals(H, g, G, h, z, lam, m),
                           clarabel_status=sol.clarabel_status)
    if scaled.polished:
        return scaled
    plain = solve_unscaled(H, g, G, h)
    better = plain.polished or plain.residuals.error_bound < scaled.residuals.error_bound
    return plain if better else scaled


def solve_unscaled(H, g, G, h) -> ExactSolution:
    """Exact minimiser of 1/2 z'Hz + g'z s.t. G z <= h (Clarabel + active-set polish) on the
    QP as given (:func:`solve_exact` equilibrates it first).

    Parameters
    ----------
    H : (nv, nv) array
        Symmetric positive definite Hessian.
    g : (nv,) array
        Linear term.
    G : (nc, nv) array
        Constraint matrix.
    h : (nc,) array
        Constraint right-hand side (a feasible polytope is assumed; the
        coil-current polytope contains z = 0 strictly).

    Returns
    -------
    ExactSolution
    """
    H, G = np.asarray(H, float), np.asarray(G, float)
    g, h = np.asarray(g, float).reshape(-1), np.asarray(h, float).reshape(-1)
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(H)) and np.all(np.isfinite(G))
            and np.all(np.isfinite(h))):
        raise DesignError("g", "QP data must be finite")
    m = strong_convexity(H)
    zd, act = daqp_solution(H, g, G, h)
    if act is not None:
        sol = solution_on(H, g, G, h, act, m=m, status="Solved",
                          scale_g=max(1.0, float(np.max(np.abs(g), initial=0.0)),
                                      float(np.max(np.abs(H @ zd)))))
        if sol is not None:
            return sol
    zc, lc, status = _clarabel(H, g, G, h)
    scale_g = max(1.0, float(np.max(np.abs(g), initial=0.0)), float(np.max(np.abs(H @ zc))))
    scale_h = max(1.0, float(np.max(np.abs(h), initial=0.0)))
    slack = h - G @ zc
    candidates = _candidate_sets(slack, lc, scale_g, scale_h)

    def attempt(act):
        return solution_on(H, g, G, h, act, scale_g=scale_g, scale_h=scale_h, m=m,
                           status=status)

    for act in candidates[:4]:
        sol = attempt(act)
        if sol is not None:
            return sol
    sol = _pdas(H, g, G, h, candidates[0].copy(), scale_g, scale_h, attempt)
    if sol is not None:
        return sol
    for act in candidates[4:]:
        sol = attempt(act)
        if sol is not None:
            return sol
    lam = np.maximum(lc, 0.0)
    return ExactSolution(z=zc, lam=lam, active=lc > slack, polished=False,
                         residuals=kkt_residuals(H, g, G, h, zc, lam, m),
                         clarabel_status=status)


def soften(H, g, G, h, soft):
    """The soft QP as a hard one in [z; t]: one slack per row with ``soft[r]`` > 0, the row's
    violation s_r = sqrt(soft_r) t_r, a_r'z - sqrt(soft_r) t_r <= h_r, cost |t_r|^2 / 2 =
    |s_r|^2 / (2 soft_r) (t_r free: the cost makes s_r = max(a_r'z - h_r, 0); a unit
    Hessian block keeps the augmented QP as well scaled as H).  Returns (H, g, G, h) of
    the augmented QP, its soft rows scaled to unit norm (an output row's entries can be
    1e-7 of an input row's: DAQP then reports the problem infeasible); always feasible in
    its soft rows, and its first nv entries are the soft QP's minimiser."""
    soft = np.asarray(soft, float).reshape(-1)
    rows = np.nonzero(soft > 0.0)[0]
    nv, ns = H.shape[0], rows.size
    Ha = np.zeros((nv + ns, nv + ns))
    Ha[:nv, :nv] = H
    Ha[nv:, nv:] = np.eye(ns)
    Ga = np.hstack([np.asarray(G, float), np.zeros((G.shape[0], ns))])
    Ga[rows, nv + np.arange(ns)] = -np.sqrt(soft[rows])
    ha = np.array(h, float).reshape(-1)
    nrm = np.linalg.norm(Ga[rows], axis=1)
    Ga[rows] /= nrm[:, None]
    ha[rows] /= nrm
    return Ha, np.concatenate([np.asarray(g, float).reshape(-1), np.zeros(ns)]), Ga, ha


def solve_soft(H, g, G, h, soft=None) -> ExactSolution:
    """:func:`solve_exact` of the QP whose rows with ``soft[r]`` > 0 are soft (:func:`soften`;
    None or all zero: the hard QP).  The result's z has the nv entries of the original
    variables; lam holds the multipliers of G's rows (a soft row's is its violation over soft_r)."""
    if soft is None or not np.any(np.asarray(soft) > 0.0):
        return solve_exact(H, g, G, h)
    nv = np.asarray(H).shape[0]
    Ha, ga, Ga, ha = soften(np.asarray(H, float), g, np.asarray(G, float), h, soft)
    sol = solve_exact(Ha, ga, Ga, ha)
    soft = np.asarray(soft, float).reshape(-1)
    # a soft row was divided by the norm of [a_r, -sqrt(soft_r)]: its multiplier by it too
    norm = np.sqrt(np.sum(np.asarray(G, float) ** 2, axis=1) + soft)
    lam = np.where(soft > 0.0, sol.lam / norm, sol.lam)
    return ExactSolution(z=sol.z[:nv], lam=lam, active=sol.active, polished=sol.polished,
                         residuals=sol.residuals, clarabel_status=sol.clarabel_status)
