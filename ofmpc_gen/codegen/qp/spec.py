"""The QP a generated solver solves every period, as constant data.

    minimise 1/2 z'Hz + g'z   subject to   G z <= h,

with z = [du_0; ...; du_{M-1}] (inputs as deviations from the operating point),
G = kron(I_M, [Ku; -Ku]) (lower rows only when every row has a lower bound) and
h = [b_up; b_lo] per move.  The rows are the design's input limits: coil currents
(Ku, b_up = i_max - i0, b_lo = i0 - i_min) and/or per-input limits (rows I).

With a rate limit ``du_max`` (eq. 2.23) the rows |u_k - u_{k-1}| <= du_max follow, move by
move (``+D_k`` then ``-D_k``), with u_{-1} = u_prev, the previous period's input: their
right-hand side moves with it, h(s) = h + E_s s with s = u_prev.  An *instance* of the QP is
then p = [g; u_prev] (:attr:`QpSolverSpec.n_param` entries; g alone without rate rows), and
holding u_prev, z = [u_prev; ...; u_prev], is always feasible.  :class:`QpSolverSpec`
validates this data once; every QP method reads it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...errors import DesignError
from ...validate import int_in, matrix, psd


@dataclass(frozen=True, eq=False)
class QpSolverSpec:
    """The constant data of the QP, validated.

    Parameters
    ----------
    name : str
        Controller name, a C identifier; every exported symbol starts with it.
    H : (nv, nv) array
        QP Hessian, symmetric positive definite [cost units / input units^2].
    Ku : (n_coil, nu) array
        Rows of one move (the coil map, or I for per-input limits).
    b_up : (n_coil,) array
        Upper bounds Ku du <= b_up, all positive (the operating point is inside).
    b_lo : (n_coil,) array or None
        Lower bounds -Ku du <= b_lo, all positive; None: no lower rows.
    M : int
        Number of moves (z has M * nu entries).
    du_max : (nu,) array or None
        Rate limit per input, |u_k - u_{k-1}| <= du_max [input units per period], all
        positive; None: no rate rows.
    """

    name: str
    H: np.ndarray
    Ku: np.ndarray
    b_up: np.ndarray
    b_lo: Optional[np.ndarray]
    M: int
    du_max: Optional[np.ndarray] = None

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier() and self.name.isascii()):
            raise DesignError("name", f"must be a C identifier, got {self.name!r}")
        Ku = matrix("Ku", self.Ku, (None, None))
        n_coil, nu = Ku.shape
        M = int_in("M", self.M, 1)
        H = psd("H", matrix("H", self.H, (nu * M, nu * M)), strict=True)
        up = matrix("b_up", np.broadcast_to(np.asarray(self.b_up, float), (n_coil,)), (n_coil,))
        if not np.all(up > 0):
            raise DesignError("i0", "the operating point must lie strictly inside the upper "
                                    f"limits (bounds {up.tolist()})")
        lo = None
        if self.b_lo is not None:
            lo = matrix("b_lo", np.broadcast_to(np.asarray(self.b_lo, float), (n_coil,)),
                        (n_coil,))
            if not np.all(lo > 0):
                raise DesignError("i0", "the operating point must lie strictly inside the "
                                        f"lower limits (bounds {lo.tolist()})")
        if np.any(np.all(Ku == 0.0, axis=1)):
            raise DesignError("Ku", "has an all-zero row (a coil no input drives)")
        object.__setattr__(self, "Ku", Ku)
        object.__setattr__(self, "H", 0.5 * (H + H.T))
        object.__setattr__(self, "b_up", up.copy())
        object.__setattr__(self, "b_lo", None if lo is None else lo.copy())
        object.__setattr__(self, "M", M)
        if self.du_max is not None:
            du = matrix("du_max", np.broadcast_to(np.asarray(self.du_max, float), (nu,)), (nu,))
            if not np.all(du > 0):
                raise DesignError("du_max", f"must be positive on every input, got {du.tolist()}")
            object.__setattr__(self, "du_max", du.copy())

    @property
    def nu(self) -> int:
        """Inputs per move."""
        return self.Ku.shape[1]

    @property
    def n_coil(self) -> int:
        """Coil rows of Ku."""
        return self.Ku.shape[0]

    @property
    def nv(self) -> int:
        """Decision variables, nu * M."""
        return self.nu * self.M

    @property
    def has_lower(self) -> bool:
        """Whether the QP has the lower rows -Ku du <= b_lo."""
        return self.b_lo is not None

    @property
    def rows_per_move(self) -> int:
        """Constraint rows of one move."""
        return self.n_coil * (2 if self.has_lower else 1)

    @property
    def has_rate(self) -> bool:
        """Whether the QP has rate rows (their bounds move with u_prev)."""
        return self.du_max is not None

    @property
    def n_rate(self) -> int:
        """Rate rows, 2 nu M (0 without du_max)."""
        return 2 * self.nu * self.M if self.has_rate else 0

    @property
    def nc(self) -> int:
        """Constraint rows, rows_per_move * M input rows, then the rate rows."""
        return self.rows_per_move * self.M + self.n_rate

    @property
    def n_shift(self) -> int:
        """Run-time entries of the right-hand side: nu (u_prev) with rate rows, else 0."""
        return self.nu if self.has_rate else 0

    @property
    def n_param(self) -> int:
        """Entries of an instance p = [g; u_prev] (nv without rate rows)."""
        return self.nv + self.n_shift

    def split(self, p) -> tuple:
        """(g, u_prev) of instance ``p`` (u_prev empty without rate rows)."""
        p = np.asarray(p, float).reshape(-1)
        if p.size != self.n_param:
            raise DesignError("instance", f"has {p.size} entries; this QP's have {self.n_param} "
                                          "([g; u_prev] with rate rows, g otherwise)")
        return p[:self.nv], p[self.nv:]

    def G_move(self) -> np.ndarray:
        """Rows of one move: [Ku; -Ku] (or Ku)."""
        return np.vstack([self.Ku, -self.Ku]) if self.has_lower else self.Ku.copy()

    def rate_rows(self) -> np.ndarray:
        """The rate rows, [D_0; -D_0; D_1; -D_1; ...] with D_k z = u_k - u_{k-1} (u_{-1}
        taken to the right-hand side); (0, nv) without du_max."""
        nu, M = self.nu, self.M
        out = []
        for k in range(M if self.has_rate else 0):
            D = np.zeros((nu, nu * M))
            D[:, k * nu:(k + 1) * nu] = np.eye(nu)
            if k > 0:
                D[:, (k - 1) * nu:k * nu] = -np.eye(nu)
            out += [D, -D]
        return np.vstack(out) if out else np.zeros((0, nu * M))

    def G(self) -> np.ndarray:
        """Dense G = [kron(I_M, [Ku; -Ku]); rate rows]."""
        return np.vstack([np.kron(np.eye(self.M), self.G_move()), self.rate_rows()])

    def E_shift(self) -> np.ndarray:
        """(nc, n_shift): h(s) = h() + E_shift s, s = u_prev (+I, -I on move 0's rate rows)."""
        E = np.zeros((self.nc, self.n_shift))
        if self.has_rate:
            r0 = self.rows_per_move * self.M
            E[r0:r0 + self.nu] = np.eye(self.nu)
            E[r0 + self.nu:r0 + 2 * self.nu] = -np.eye(self.nu)
        return E

    def h(self, u_prev=None) -> np.ndarray:
        """Dense h, [b_up; b_lo] per move, then du_max per rate row, plus E_shift u_prev
        when given [input units]."""
        hm = np.concatenate([self.b_up, self.b_lo]) if self.has_lower else self.b_up
        out = np.concatenate([np.tile(hm, self.M), np.tile(self.du_max, 2 * self.M)
                              if self.has_rate else np.zeros(0)])
        if u_prev is not None and self.has_rate:
            out = out + self.E_shift() @ np.asarray(u_prev, float).reshape(-1)
        return out

    def rhs(self, p) -> np.ndarray:
        """h of instance ``p`` = [g; u_prev]."""
        return self.h(self.split(p)[1])

    def hold(self, u_prev) -> np.ndarray:
        """z holding u_prev over every move (feasible when u_prev meets the input rows)."""
        return np.tile(np.asarray(u_prev, float).reshape(-1), self.M)


def spec_from_record(record, *, name: Optional[str] = None) -> QpSolverSpec:
    """The solver data of a :class:`~ofmpc_gen.design.DesignRecord`.

    Raises
    ------
    DesignError
        When the design's QP is not the per-move input rows the solvers implement
        (state-dependent bounds, or no input limits at all).
    """
    lim = record.limits
    if lim is None:
        raise DesignError("u_max", "the generated QP solver needs input limits: a coil map, "
                                   "or u_min and u_max")
    du = record.options.du_max
    spec = QpSolverSpec(name=name or record.name, H=np.asarray(record.qp.H, float),
                        Ku=np.asarray(lim.A, float), b_up=lim.up, b_lo=lim.lo,
                        M=int(record.M),
                        du_max=None if du is None else np.broadcast_to(
                            np.asarray(du, float), (lim.A.shape[1],)))
    E = np.asarray(record.qp.E)
    if E.size and np.any(E != 0.0):
        # theta = [xhat; dhat; u_t; u_prev]: only u_prev may move the bounds
        if E.shape != (spec.nc, E.shape[1]) or np.any(E[:, :E.shape[1] - spec.n_shift]) \
                or not np.array_equal(E[:, E.shape[1] - spec.n_shift:], spec.E_shift()):
            raise DesignError("qp", "the generated solver's bounds may move with the last "
                                    "input only (du_max); this design's depend on the state "
                                    "estimate (y_min / y_max)")
    G, h = np.asarray(record.qp.G, float), np.asarray(record.qp.h, float).reshape(-1)
    if G.shape != (spec.nc, spec.nv) or not np.array_equal(G, spec.G()) \
            or not np.array_equal(h, spec.h()):
        raise DesignError("qp", "the design's G, h are not the per-move input rows "
                                "kron(I_M, [Ku; -Ku]), [b_up; b_lo] (and rate rows) the "
                                "generated solver implements")
    return spec


__all__ = ["QpSolverSpec", "spec_from_record"]
