"""The rows of the dual active-set method: input rows paired into two-sided rows, the rate
rows, the output rows, in the order and scaling :class:`~.model.DasModel` holds them."""
from __future__ import annotations

from typing import Tuple

import numpy as np

from .... import fixedla
from ....design.limits import input_reach
from ..spec import QpSolverSpec

#: Stands for an absent lower bound (finite, so that float arithmetic stays finite).
BIG = 1.0e20
#: Relative tightening step of the float build's rate rows (:func:`rate_tightening`).
RATE_TIGHTEN = 1.0e-5


def move_rows(spec: QpSolverSpec) -> Tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(rows, up, lo, n2) of one move: the first n2 rows two-sided, the rest one-sided."""
    Ku = spec.Ku
    if spec.has_lower:
        return Ku.copy(), spec.b_up.copy(), -spec.b_lo, Ku.shape[0]
    used = np.zeros(Ku.shape[0], bool)
    two, one = [], []
    for j in range(Ku.shape[0]):
        if used[j]:
            continue
        used[j] = True
        partner = next((k for k in range(j + 1, Ku.shape[0])
                        if not used[k] and np.array_equal(Ku[k], -Ku[j])), None)
        if partner is None:
            one.append((Ku[j], spec.b_up[j], -BIG))
        else:
            used[partner] = True
            two.append((Ku[j], spec.b_up[j], -spec.b_up[partner]))
    rows = two + one
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]), len(two))


def _rate_part(spec: QpSolverSpec) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, half widths, shift) of the rate rows: D_k of every move (two-sided)."""
    if not spec.has_rate:
        return np.zeros((0, spec.nv)), np.zeros(0), np.zeros(0, int)
    R, nu = spec.rate_rows(), spec.nu          # [D_0; -D_0; D_1; ...]: the + rows
    D = np.vstack([R[2 * k * nu:2 * k * nu + nu] for k in range(spec.M)])
    shift = np.full(D.shape[0], spec.nu)
    shift[:spec.nu] = np.arange(spec.nu)
    return D, np.tile(spec.du_max, spec.M), shift


def shift_range(spec: QpSolverSpec) -> float:
    """Largest |u_prev_i| the input rows allow (what a shift can add to a bound)."""
    if not spec.has_rate:
        return 0.0
    h = spec.h()[:spec.rows_per_move]
    reach = input_reach(spec.G_move(), h)
    return float(np.max(np.where(np.isfinite(reach), reach, np.max(h))))


def rate_tightening(spec: QpSolverSpec, rate: np.ndarray) -> np.ndarray:
    """Per row, the factor the float build multiplies its bounds by: 1, except on the rate
    rows of input i, 1 - (i + 1) RATE_TIGHTEN.  A coil row a with entries of both signs
    makes {a'u_k, a'u_{k+1}, the rate rows of a's inputs} exactly dependent whenever
    those inputs share one du_max (a'(u_{k+1} - u_k) = sum a_i (+-du) = 0): a vertex with
    more active rows than variables on a set of g of positive measure, which float
    arithmetic cannot resolve (its working set lost all accuracy on amb_cone).  Distinct
    tightenings break the dependency by about RATE_TIGHTEN du, far above float rounding;
    the float answer moves by at most nu RATE_TIGHTEN du (well inside its accuracy) and
    stays feasible (the bounds only tighten).  The double build resolves the dependency
    exactly and keeps the bounds."""
    out = np.ones(rate.size)
    if spec.has_rate:
        rows = np.nonzero(rate)[0]          # move by move, input by input
        out[rows] = 1.0 - (np.arange(rows.size) % spec.nu + 1) * RATE_TIGHTEN
    return out


def all_rows(spec: QpSolverSpec):
    """(A, up, lo, m2, rate, shift, scale, soft): every row (input rows two-sided first,
    move by move, then the rate rows, the output rows, the one-sided input rows), scaled to
    unit norm when the norms differ; ``rate`` marks the rate rows, ``shift`` and ``soft``
    as :attr:`DasModel.shift`, :attr:`DasModel.soft`."""
    rows, rup, rlo, n2 = move_rows(spec)
    eye = np.eye(spec.M)
    D, du, dshift = _rate_part(spec)
    Gy = spec.Gy if spec.has_outputs else np.zeros((0, spec.nv))
    yu = spec.y_up if spec.has_outputs else np.zeros(0)
    yl = spec.y_lo if spec.has_outputs else np.zeros(0)
    A = np.vstack([np.kron(eye, rows[:n2]), D, Gy, np.kron(eye, rows[n2:])])
    up = np.concatenate([np.tile(rup[:n2], spec.M), du, yu, np.tile(rup[n2:], spec.M)])
    lo = np.concatenate([np.tile(rlo[:n2], spec.M), -du, yl, np.tile(rlo[n2:], spec.M)])
    m = A.shape[0]
    r_rate, r_out = n2 * spec.M, n2 * spec.M + D.shape[0]
    m2 = r_out + spec.n_out
    rate = (np.arange(m) >= r_rate) & (np.arange(m) < r_out)
    shift = np.full(m, spec.n_shift)
    shift[rate] = np.where(dshift < spec.nu, dshift, spec.n_shift)
    shift[r_out:m2] = spec.n_uprev + np.arange(spec.n_out)
    soft = np.zeros(m)
    soft[r_out:m2] = spec.y_soft if spec.has_outputs else 0.0
    nrm = fixedla.row_norms(A)
    scale = np.ones(m)
    if np.ptp(nrm) > 1e-12 * nrm.max():
        scale = 1.0 / nrm
        A = A * scale[:, None]
        up = up * scale
        lo = np.where(lo <= -BIG, -BIG, lo * scale)
    return A, up, lo, m2, rate, shift, scale, soft * scale * scale


__all__ = ["BIG", "RATE_TIGHTEN", "all_rows", "move_rows", "rate_tightening", "shift_range"]
