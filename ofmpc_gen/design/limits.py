"""Input limits of one move, in the QP's coordinates: lo <= A du <= up.

The QP works with deviations du = u - u0 from the operating point.  Two kinds of
limits come in, and they are stacked:

- coil currents i_min <= i0 + Ku u <= i_max (magnetic bearings; ``CoilMap``): rows Ku;
- per-input limits u_min <= u <= u_max (the plant's ``input_limits`` or the ``u_min``,
  ``u_max`` options): rows I.

``lo`` is None when no row has a lower bound (a coil that switches off instead, as on the
seed's single-axis rig); both kinds together must agree on that.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.optimize import linprog

from ..errors import DesignError
from ..validate import per_channel
from .plants.base import CoilMap


@dataclass(frozen=True, eq=False)
class InputLimits:
    """lo <= A du <= up for every move (deviation inputs du = u - u0).

    Attributes
    ----------
    A : (nrow, nu) array
        Row directions (Ku for coils, I for input limits).
    up : (nrow,) array
        Upper bounds [input units; A for coil rows].
    lo : (nrow,) array or None
        Lower bounds (as -A du <= lo), None: no lower rows.
    u_min, u_max : (nu,) arrays or None
        The per-input limits among the rows, absolute (None without them).
    """

    A: np.ndarray
    up: np.ndarray
    lo: Optional[np.ndarray]
    u_min: Optional[np.ndarray] = None
    u_max: Optional[np.ndarray] = None

    @property
    def rows(self):
        """(G_move, h_move): [A; -A] and [up; lo] (or A, up)."""
        if self.lo is None:
            return self.A.copy(), self.up.copy()
        return np.vstack([self.A, -self.A]), np.concatenate([self.up, self.lo])


def input_limits(u0: np.ndarray, coil: Optional[CoilMap], u_min=None,
                 u_max=None) -> Optional[InputLimits]:
    """The limits of one move from the coil map and/or per-input limits (absolute units).

    Raises
    ------
    DesignError
        When the operating point lies on or outside a limit (no room to move), or only one
        side of the per-input limits is given.
    """
    nu = u0.size
    parts = []
    if coil is not None:
        i_op = coil.i0 + coil.Ku @ u0
        up = coil.i_max - i_op
        lo = None if coil.i_min is None else i_op - coil.i_min
        if np.any(up <= 0) or (lo is not None and np.any(lo <= 0)):
            raise DesignError("i0", f"the operating point's coil currents {np.round(i_op, 6).tolist()} "
                                    f"are not inside ({coil.i_min}, {coil.i_max}) A: the bias "
                                    "current must lie strictly between the coil limits")
        parts.append((np.asarray(coil.Ku, float), up, lo))
    if (u_min is None) != (u_max is None):
        raise DesignError("u_min" if u_min is None else "u_max",
                          "give both u_min and u_max (per-input limits of the inputs)")
    if u_min is not None:
        lo_u = per_channel("u_min", u_min, nu)
        hi_u = per_channel("u_max", u_max, nu)
        if np.any(lo_u >= u0) or np.any(hi_u <= u0):
            raise DesignError("u_max" if np.any(hi_u <= u0) else "u_min",
                              f"the operating input u0 = {u0.tolist()} must lie strictly "
                              f"between u_min = {lo_u.tolist()} and u_max = {hi_u.tolist()}")
        parts.append((np.eye(nu), hi_u - u0, u0 - lo_u))
    if not parts:
        return None
    with_lower = all(p[2] is not None for p in parts)
    if not with_lower and any(p[2] is not None for p in parts):
        raise DesignError("u_min", "the coil map has no lower limit (i_min = None) but per-input "
                                   "limits do: give the coils an i_min, or drop u_min/u_max")
    return InputLimits(A=np.vstack([p[0] for p in parts]),
                       up=np.concatenate([p[1] for p in parts]),
                       lo=np.concatenate([p[2] for p in parts]) if with_lower else None,
                       u_min=None if u_min is None else lo_u, u_max=None if u_min is None else hi_u)


def shrink_move(A: np.ndarray, up: np.ndarray, lo: Optional[np.ndarray], u: np.ndarray,
                eps: float) -> np.ndarray:
    """``u`` scaled by the largest t in (0, 1] with A (t u) <= up and -A (t u) <= lo (u = 0
    strictly inside), each row counted with the rounding margin (NU + 2) eps |A| |u| of the
    generated C (``fb_shrink``), so that the result meets its rows in that precision."""
    u = np.asarray(u, float)
    gam = (u.size + 2) * eps
    a, aa = A @ u, np.abs(A) @ np.abs(u)
    t = 1.0
    for j in range(len(a)):
        hi, lw = a[j] + gam * aa[j], -a[j] + gam * aa[j]
        if hi * t > up[j]:
            t = up[j] / hi
        if lo is not None and lw * t > lo[j]:
            t = lo[j] / lw
    return t * u


def shrink_rate_move(A: np.ndarray, up: np.ndarray, lo: Optional[np.ndarray],
                     du_max: np.ndarray, base: np.ndarray, u: np.ndarray,
                     eps: float) -> np.ndarray:
    """``base + t (u - base)`` with the largest t in [0, 1] inside the rows of ``A`` and
    with |t (u - base)| <= du_max (``base``, the move before, meets the rows), each row
    counted with the margin (NU + 2) eps |A| (|u| + |base|) of the generated C
    (``fb_shrink_rate``)."""
    u, base = np.asarray(u, float), np.asarray(base, float)
    gam = (u.size + 2) * eps
    d = u - base
    a, ab, aa = A @ d, A @ base, np.abs(A) @ (np.abs(u) + np.abs(base))
    t = 1.0
    for j in range(len(a)):
        room = up[j] - ab[j] - gam * aa[j]
        if a[j] * t > room:
            t = room / a[j]
        if lo is not None:
            room = lo[j] + ab[j] - gam * aa[j]
            if -a[j] * t > room:
                t = room / -a[j]
    for i in range(u.size):
        if abs(d[i]) * t > du_max[i]:
            t = du_max[i] / abs(d[i])
    return base + max(t, 0.0) * d


def input_reach(A: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Per input, the largest |u_i| with A u <= up (two LPs each; inf where the rows do not
    bound it)."""
    nu = A.shape[1]
    out = np.zeros(nu)
    for i in range(nu):
        for sgn in (1.0, -1.0):
            c = np.zeros(nu)
            c[i] = -sgn
            lp = linprog(c, A_ub=A, b_ub=up, bounds=[(None, None)] * nu, method="highs")
            out[i] = max(out[i], abs(float(lp.x[i])) if lp.status == 0 else np.inf)
    return out


#: An input whose size is within this factor of 1 keeps its own unit in the QP; another is
#: measured there in a power-of-two unit near its size (:func:`qp_units`).
QP_UNIT_BAND = 4.0


def qp_units(size: np.ndarray) -> np.ndarray:
    """Per input of ``size`` (the largest |u_i| its limits allow), the power of two s_i in
    which the QP measures it: 1 within :data:`QP_UNIT_BAND` of 1 (or unbounded), else the
    size rounded to a power of two, so that every input is of size 1/4 to 4 there."""
    size = np.asarray(size, float)
    s = np.ones(size.size)
    out = np.isfinite(size) & (size > 0) & (
        (size > QP_UNIT_BAND) | (size * QP_UNIT_BAND < 1.0))
    s[out] = 2.0 ** np.round(np.log2(size[out]))
    return s


def shrink_plan(A: np.ndarray, up: np.ndarray, lo: Optional[np.ndarray], z: np.ndarray,
                eps: float, du_max: Optional[np.ndarray] = None,
                u_prev: Optional[np.ndarray] = None) -> np.ndarray:
    """Every move of plan ``z`` (nu = A's columns per move) shrunk into the rows of ``A``
    (:func:`shrink_move`, toward 0); with a rate limit ``du_max`` each move toward the one
    before, ``u_prev`` before move 0 (:func:`shrink_rate_move`)."""
    nu = A.shape[1]
    out = np.array(z, float)
    for k in range(out.size // nu):
        mv = slice(k * nu, (k + 1) * nu)
        if du_max is None:
            out[mv] = shrink_move(A, up, lo, out[mv], eps)
        else:
            base = np.asarray(u_prev, float) if k == 0 else out[(k - 1) * nu:k * nu]
            out[mv] = shrink_rate_move(A, up, lo, du_max, base, out[mv], eps)
    return out


__all__ = ["shrink_plan", "InputLimits", "input_limits", "input_reach", "shrink_move", "shrink_rate_move"]
