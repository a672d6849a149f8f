"""Disturbance-augmented model (seed eq. 2.3) and its observability checks (eq. 2.4).

The disturbance states are the seed's constant disturbances d and, with unbalance
rejection, the rotating states s of :mod:`.synchronous` (disturbance dynamics
blkdiag(I, Rs) instead of I).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from ..errors import DesignError
from .linear import DiscreteModel
from ..validate import matrix


@dataclass(frozen=True)
class AugmentedModel:
    """[x; d]+ = Aaug [x; d] + Baug u,  y = Caug [x; d]; Aaug = [[A, Bd], [0, Ad]], Caug = [C, Cd].

    ``nd`` counts every disturbance state; the last ``ns`` of them rotate (Ad =
    blkdiag(I, Rs), :mod:`.synchronous`), the others are constant (Ad = I, the seed's).
    """

    Aaug: np.ndarray
    Baug: np.ndarray
    Caug: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    nx: int
    nd: int
    ns: int = 0

    @property
    def nd_const(self) -> int:
        """The constant disturbance states (the plant's channels)."""
        return self.nd - self.ns


#: Relative singular-value tolerance of the rank decisions, taken on equilibrated matrices.
RANK_TOL = 1e-9
#: Entries below this share of their row's largest are rounding (of the ZOH, of a
#: transform), set to zero before equilibrating so that scaling cannot blow them up.
NOISE = 1e-13


def equilibrated(M: np.ndarray, sweeps: int = 30) -> np.ndarray:
    """``M`` with its rows and columns scaled (Ruiz: by 1 / sqrt of their largest entry,
    repeated) until every nonzero row and column has its largest entry near 1, after
    entries below :data:`NOISE` of their row's largest are cleared.  The rank does not
    change; a change of units of the states, disturbances, outputs or inputs (a
    diagonal scaling of rows and columns) gives the same equilibrated matrix, so a rank
    decision taken on it does not depend on the units."""
    M = np.array(M, dtype=complex if np.iscomplexobj(M) else float)
    rowmax = np.max(np.abs(M), axis=1, keepdims=True)
    M[np.abs(M) <= NOISE * rowmax] = 0.0
    for _ in range(sweeps):
        r = np.max(np.abs(M), axis=1)
        c = np.max(np.abs(M), axis=0)
        r = 1.0 / np.sqrt(np.where(r > 0.0, r, 1.0))
        c = 1.0 / np.sqrt(np.where(c > 0.0, c, 1.0))
        M = M * r[:, None] * c[None, :]
        if np.all(np.abs(r - 1.0) < 1e-3) and np.all(np.abs(c - 1.0) < 1e-3):
            break
    return M


def numerical_rank(M: np.ndarray, tol: float = RANK_TOL) -> int:
    """Rank of ``M`` decided on its equilibrated form (independent of units)."""
    s = np.linalg.svd(equilibrated(M), compute_uv=False)
    return int(np.sum(s > tol * max(1.0, float(s[0]) if s.size else 0.0)))


def _unobservable_modes(A: np.ndarray, C: np.ndarray, *, only_unstable: bool,
                        tol: float = RANK_TOL) -> list:
    """Eigenvalues lambda of A with rank [A - lambda I; C] < n (PBH test, decided on the
    equilibrated matrix: the verdict is the same in any units)."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        if only_unstable and abs(lam) < 1.0 - 1e-12:
            continue
        M = np.vstack([A - lam * np.eye(n), C.astype(complex)])
        if numerical_rank(M, tol) < n:
            bad.append(complex(lam))
    return bad


def augmented_matrices(model: DiscreteModel, Bd: np.ndarray, Cd: np.ndarray,
                       Rs: Optional[np.ndarray] = None):
    """(Aaug, Baug, Caug) = ([[A, Bd], [0, Ad]], [B; 0], [C, Cd]) of eq. (2.3), Ad = I or
    blkdiag(I, Rs) when the last Rs.shape[0] disturbance states rotate."""
    nx, nd = model.nx, Bd.shape[1]
    Ad = np.eye(nd)
    if Rs is not None and Rs.size:
        ns = Rs.shape[0]
        Ad[nd - ns:, nd - ns:] = Rs
    Aaug = np.block([[model.A, Bd], [np.zeros((nd, nx)), Ad]])
    Baug = np.vstack([model.B, np.zeros((nd, model.nu))])
    Caug = np.hstack([model.C, Cd])
    return Aaug, Baug, Caug


def output_disturbances(model: DiscreteModel, controlled: Sequence[int]
                        ) -> Tuple[np.ndarray, np.ndarray, Tuple[int, ...]]:
    """(Bd, Cd, outputs) of the default disturbance model when the plant has fewer
    disturbance channels than measurements: its own Bd, plus a constant output disturbance
    on each ``controlled`` output (in order, skipping any that would fail the rank test of
    eq. 2.4) until nd = ny.

    With nd < ny the estimator cannot explain every steady-state mismatch of the
    measurements, so the controlled outputs keep an offset under a disturbance the plant's
    own channels do not describe exactly, or under its nonlinearity; with nd = ny and the
    rank condition they do not (Maeder, Borrelli and Morari, Automatica 2009).  Only
    controlled outputs take one (the output-disturbance model of DMC): a bias state on a
    measured-only output is a modelling choice that can cost robustness (on
    tests/plants/cartpole.py the pendulum angle's loses the pendulum), so it is left to
    the user's Bd / Cd.  Where the controlled outputs do not reach nd = ny the plant's
    model stays short, and the design says so."""
    nx, ny = model.nx, model.ny
    Bd, Cd, added = np.array(model.Bd, float), np.zeros((ny, model.nd)), []
    for i in controlled:
        if Bd.shape[1] >= ny:
            break
        Bt = np.hstack([Bd, np.zeros((nx, 1))])
        Ct = np.hstack([Cd, np.eye(ny)[:, [int(i)]]])
        if numerical_rank(np.block([[model.A - np.eye(nx), Bt], [model.C, Ct]])) \
                == nx + Bt.shape[1]:
            Bd, Cd = Bt, Ct
            added.append(int(i))
    return Bd, Cd, tuple(added)


def augment(model: DiscreteModel, Bd: Optional[np.ndarray] = None,
            Cd: Optional[np.ndarray] = None, Bs: Optional[np.ndarray] = None,
            Rs: Optional[np.ndarray] = None) -> AugmentedModel:
    """Build the augmented model and check it can be estimated.

    Defaults: the model's own disturbance input (the input/force disturbance
    model of the seed) and Cd = 0; ``Bs``, ``Rs`` add rotating disturbance states
    (:mod:`.synchronous`) after the constant ones.  Raises DesignError naming the condition
    that fails: detectability of (C, A), the rank condition (2.4), or
    detectability of the augmented pair.
    """
    nx, ny = model.nx, model.ny
    Bd = model.Bd if Bd is None else matrix("Bd", Bd, (nx, None))
    nd = Bd.shape[1]
    Cd = np.zeros((ny, nd)) if Cd is None else matrix("Cd", Cd, (ny, nd))
    bad = _unobservable_modes(model.A, model.C, only_unstable=True)
    if bad:
        raise DesignError("C", f"(C, A) is not detectable: modes {bad} on or outside the unit "
                               "circle are not seen by the measurements; measure more outputs")
    if nd > ny:
        raise DesignError("Bd", f"{nd} disturbances but only {ny} measurements: the augmented "
                                "model cannot be detectable (need nd <= ny)")
    rank_mat = np.block([[model.A - np.eye(nx), Bd], [model.C, Cd]])
    r = numerical_rank(rank_mat)
    if r < nx + nd:
        raise DesignError("Bd", f"rank test of eq. (2.4) fails: rank [[A-I, Bd], [C, Cd]] = {r} "
                                f"< nx + nd = {nx + nd}; choose Bd/Cd so that every disturbance "
                                "moves the steady-state output differently")
    ns = 0
    if Bs is not None:
        ns = Bs.shape[1]
        Bd = np.hstack([Bd, Bs])
        Cd = np.hstack([Cd, np.zeros((ny, ns))])
    Aaug, Baug, Caug = augmented_matrices(model, Bd, Cd, Rs)
    bad = _unobservable_modes(Aaug, Caug, only_unstable=True)
    if bad:
        raise DesignError("unbalance" if ns else "Bd",
                          f"augmented pair (Caug, Aaug) is not detectable (modes {bad}); "
                          + ("the measurements cannot tell the rotating disturbance apart"
                             if ns else "change the disturbance model Bd/Cd"))
    return AugmentedModel(Aaug=Aaug, Baug=Baug, Caug=Caug, Bd=Bd, Cd=Cd, nx=nx, nd=nd + ns,
                          ns=ns)
