"""Steady-state target selector (seed eq. 2.11 / 4.21) and its constrained variant.

[[A - I, B], [H C, 0]] [xt; ut] = [-Bd d; r - H Cd d]

so [xt; ut] = T [d; r] with the constant matrix ``T`` (the ``target`` key of
design.json).  The constrained variant (:class:`TargetQp`) solves a small QP in u_t that keeps it
inside the input limits and, when the reference is out of the actuator's reach,
minimises the steady-state tracking error instead (the approach of the seed's
reference [53]).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .augment import AugmentedModel
from .. import fixedla
from ..errors import DesignError
from .exact_qp import solve_exact
from .linear import DiscreteModel
from .limits import InputLimits


@dataclass(frozen=True)
class TargetSelector:
    """The target map [xt; ut] = T [d; r] of eq. (2.11) for the controlled variables Hsel y;
    calling it gives (xt, ut)."""
    T: np.ndarray      # (nx + nu) x (nd + nr): [xt; ut] = T [d; r]
    Hsel: np.ndarray   # controlled variables z = Hsel y
    nx: int
    nu: int

    def __call__(self, d: np.ndarray, r: np.ndarray):
        s = self.T @ np.concatenate([d, r])
        return s[:self.nx], s[self.nx:]


def selection(output_names, controlled, nu: int, default=None) -> np.ndarray:
    """Hsel: the rows of the controlled outputs (names or indices; default ``default`` or all).

    Raises
    ------
    DesignError
        Naming ``controlled`` when an output is unknown, repeated, or there are more
        controlled outputs than inputs.
    """
    names = list(output_names)
    chosen = controlled if controlled is not None else default
    if chosen is None:
        idx = list(range(len(names)))
    else:
        idx = []
        for c in chosen:
            if isinstance(c, str) and c in names:
                idx.append(names.index(c))
            elif isinstance(c, (int, float)) and not isinstance(c, bool) \
                    and float(c).is_integer() and 0 <= int(c) < len(names):
                idx.append(int(c))
            else:
                raise DesignError("controlled", f"{c!r} is not an output; outputs: "
                                                f"{', '.join(names)} (or their indices)")
        if len(set(idx)) != len(idx) or not idx:
            raise DesignError("controlled", f"give distinct outputs, got {list(chosen)!r}")
    if len(idx) > nu:
        raise DesignError("controlled", f"{len(idx)} controlled outputs "
                                        f"({', '.join(names[i] for i in idx)}) but {nu} inputs: "
                                        "control at most as many outputs as there are inputs "
                                        "(--set controlled=[...]); the others are measured only")
    return np.eye(len(names))[idx]


def target_selector(model: DiscreteModel, aug: AugmentedModel,
                    Hsel: Optional[np.ndarray] = None, R: Optional[np.ndarray] = None
                    ) -> TargetSelector:
    """The constant target map of [[A - I, B], [Hsel C, 0]] [xt; ut] = [-Bd d; r - Hsel Cd d].

    Square (as many controlled outputs as inputs): the unique solution.  Fewer controlled
    outputs: the solution of least input effort ut' R ut (a tiny weight on xt keeps it
    unique; solved through its KKT system).  Raises DesignError when the references cannot
    be held.
    """
    nx, nu = model.nx, model.nu
    Hsel = np.eye(model.ny) if Hsel is None else np.asarray(Hsel, dtype=float)
    nr = Hsel.shape[0]
    Mt = np.block([[model.A - np.eye(nx), model.B], [Hsel @ model.C, np.zeros((nr, nu))]])
    rhs = np.block([[-aug.Bd, np.zeros((nx, nr))], [-Hsel @ aug.Cd, np.eye(nr)]])
    if nr == nu:
        cond = np.linalg.cond(Mt)
        if not np.isfinite(cond) or cond > 1e12:
            raise DesignError("controlled", f"target matrix [[A-I, B], [HC, 0]] is singular "
                                            f"(cond {cond:.3g}): these outputs cannot be held "
                                            "at arbitrary references; control other outputs")
        return TargetSelector(T=np.linalg.solve(Mt, rhs), Hsel=Hsel, nx=nx, nu=nu)
    sv = np.linalg.svd(Mt, compute_uv=False)
    if sv[-1] <= 1e-12 * sv[0]:
        raise DesignError("controlled", "the targets of these controlled outputs are not "
                                        "reachable (the target equations lose rank); control "
                                        "other outputs")
    Ru = np.eye(nu) if R is None else np.asarray(R, float)
    # KKT of min 1/2 (eps |xt|^2 + ut' R ut) s.t. Mt [xt; ut] = rhs (eps: a tie-break only)
    eps = 1e-9 * float(np.trace(Ru)) / nu
    W = np.block([[eps * np.eye(nx), np.zeros((nx, nu))], [np.zeros((nu, nx)), Ru]])
    m = Mt.shape[0]
    kkt = np.block([[W, Mt.T], [Mt, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, np.vstack([np.zeros((nx + nu, rhs.shape[1])), rhs]))
    T = sol[:nx + nu]
    return TargetSelector(T=T, Hsel=Hsel, nx=nx, nu=nu)


#: Weight of the input effort in the constrained target QP, relative to the tracking term
#: (largest eigenvalues): a tie-break that keeps the QP strictly convex when fewer outputs
#: are controlled than there are inputs, far below anything a target would feel.
TARGET_REG = 1e-6
#: A - I with a condition number above this has a pole at z = 1 (an integrator).
INTEGRATOR_COND = 1e10
#: The exact target counts as inside the limits up to this [input units].
INSIDE_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class TargetQp:
    """The constrained target selector (``target=constrained``) as a QP in ut alone.

    The steady state (A - I) xt + B ut = -Bd d gives xt = xt_e + Xu (ut - ut_e) around the
    exact targets (xt_e, ut_e) of :class:`TargetSelector` (A - I is invertible), so the
    tracking error Hsel (C xt + Cd d) - r of eq. (2.11) is Gm (ut - ut_e), Gm = Hsel C Xu,
    and the selector is

        min 1/2 ut' H ut + g' ut   s.t.  the input limits on ut,
        H = Gm' W^2 Gm + rho R,    g = -Gm' W^2 Gm ut_e,   W = 1 / y_scale (controlled),

    rho = TARGET_REG lambda_max(Gm' W^2 Gm) / lambda_max(R).  When ut_e is inside the limits
    it is the answer (exact, offset-free); otherwise the QP's minimiser, with xt moved
    along Xu.  The C solves the same QP every period with its own certified das solver.

    Attributes
    ----------
    H : (nu, nu) array
        Hessian of the target QP.
    Hg : (nu, nu) array
        g = -Hg ut_e (the tracking part of H).
    Xu : (nx, nu) array
        xt per unit ut at fixed d: -(A - I)^-1 B.
    limits : InputLimits
        The rows the targets keep: the design's input rows (the MPC's, per move), their
        bounds scaled by ``target_share``.
    """

    H: np.ndarray
    Hg: np.ndarray
    Xu: np.ndarray
    limits: InputLimits

    def gradient(self, ut_exact: np.ndarray) -> np.ndarray:
        """The QP's linear term for the exact target input ``ut_exact``."""
        return -self.Hg @ np.asarray(ut_exact, float)

    def inside(self, ut: np.ndarray) -> bool:
        """Whether ``ut`` meets every input limit (up to :data:`INSIDE_TOL`)."""
        Gu, hu = self.limits.rows
        return bool(np.all(Gu @ ut <= hu + INSIDE_TOL))

    def select(self, xt: np.ndarray, ut: np.ndarray, solve) -> tuple:
        """(xt, ut) from the exact targets: themselves when inside the limits, else the QP's
        minimiser ``solve(g)`` with xt moved along Xu."""
        if self.inside(ut):
            return xt, ut
        uc = np.asarray(solve(self.gradient(ut)), float)
        return xt + self.Xu @ (uc - ut), uc


def target_qp(model: DiscreteModel, sel: TargetSelector, limits: InputLimits,
              R: np.ndarray, y_scale: np.ndarray, share: float = 1.0) -> TargetQp:
    """The :class:`TargetQp` of a design; its limits are ``share`` (``target_share``) of
    the design's, so that the regulator keeps the rest.

    Raises
    ------
    DesignError
        Naming ``target`` when A - I is singular (an integrator: xt is not fixed by ut) or
        the limits are missing.
    """
    if limits is None:
        raise DesignError("target", "target=constrained needs input limits (a coil map, or "
                                    "u_min and u_max); use target=exact")
    nx = model.nx
    AmI = model.A - np.eye(nx)
    if not np.linalg.cond(AmI) < INTEGRATOR_COND:
        raise DesignError("target", "target=constrained needs A - I invertible, but the "
                                    "plant has a pole at z = 1 (an integrator: the steady "
                                    "state does not fix xt from ut); use target=exact")
    # rendered into the target solver's C: fixedla, the same bits on every CPU
    Xu = -fixedla.solve(AmI, model.B)
    Gm = fixedla.matmul(fixedla.matmul(sel.Hsel, model.C), Xu)
    w = 1.0 / (fixedla.matmul(sel.Hsel, np.asarray(y_scale, float)) * np.ones(model.ny))
    Hg = fixedla.matmul(Gm.T * w ** 2, Gm)
    Hg = 0.5 * (Hg + Hg.T)
    R = np.asarray(R, float)
    rho = TARGET_REG * float(fixedla.eigvalsh(Hg)[-1]) / float(fixedla.eigvalsh(R)[-1])
    H = Hg + rho * 0.5 * (R + R.T)
    lo = None if limits.lo is None else share * limits.lo
    return TargetQp(H=H, Hg=Hg, Xu=Xu, limits=InputLimits(A=limits.A, up=share * limits.up,
                                                           lo=lo))


def constrained_target(tq: TargetQp, sel: TargetSelector, d: np.ndarray, r: np.ndarray):
    """Targets whose inputs respect the limits (:class:`TargetQp`): the exact ones when
    they do, else the target QP's exact minimiser (the reference the C is verified on)."""
    xt, ut = sel(d, r)
    Gu, hu = tq.limits.rows
    return tq.select(xt, ut, lambda g: solve_exact(tq.H, g, Gu, hu).z)
