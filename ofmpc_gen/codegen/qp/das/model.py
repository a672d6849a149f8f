"""The constant data of the dual active-set method, computed once from a :class:`QpSolverSpec`.

The QP ``min 1/2 z'Hz + g'z  s.t.  G z <= h`` of the spec is solved in two-sided form
``lo <= A z <= up``: the rows of a move are ``[Ku; -Ku]``, so row j of ``Ku`` and its
negation pair by construction (``up = b_up``, ``lo = -b_lo``).  Without lower rows, a row
of ``Ku`` pairs with a later row that is its exact negation (amb_1dof: ``Ku = [1; -1]``,
one two-sided row per move), and a row without a partner is one-sided (``lo = -BIG``).
Rate rows (``du_max``) are two-sided, ``-du <= u_k - u_{k-1} <= du``, and follow the
input rows; those of move 0 are centred on u_prev at run time (their *shift*: the bounds
of row r are up_r + scale_r u_prev_i, likewise lo and mid).  Output rows (``y_min`` /
``y_max``) are two-sided too, ``y_lo - f <= Gy_r z <= y_up - f``, shifted by their free
response f (bounds up_r - scale_r f_r), and soft: their softness delta, scaled with the
row, is added to S's diagonal (the dual of the soft QP; no other change to the
iterations).  Two-sided rows come first (input rows move by move, then the rate rows,
then the output rows), then the one-sided ones.  Rows of unequal
norm are scaled to unit norm.  Everything the C and the exact certifier
(:mod:`ofmpc_gen.certify.exact`) use is here, in double precision, with the float build's values rounded to float32 here
too, so that both read the same numbers.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Dict, List, Tuple

import numpy as np

from .... import fixedla
from ....errors import DesignError
from ..spec import QpSolverSpec
from .rows import BIG, all_rows, rate_tightening, shift_range

#: Marks a row in the working set (its threshold) and the ratio test's "no candidate".
HUGE = 1.0e30
#: Tolerance factors per precision: tolp = kp eps (max|bound| + max|a|_1 zs), told likewise
#: divided by min S_jj, singularity test gamma <= ks S_jj (relative), ratio-test
#: eligibility den > kv eps (zs = max|zu| of the instance).  Measured in the prototype:
#: exact on 3 x 4000 instances in both precisions; float kp = 10 needs one more iteration.
TOL = {
    "double": {"eps": float(np.finfo(np.float64).eps), "kp": 1.0e4, "kd": 1.0e4, "ks": 1.0e-9,
               "kv": 1.0e3, "acc": 1.0e-6},
    "float": {"eps": float(np.finfo(np.float32).eps), "kp": 2.0e1, "kd": 2.0e1, "ks": 1.0e-4,
              "kv": 1.0e2, "acc": 1.0e-3},
}
#: ``acc`` is the first-move accuracy a status OK stands for (the certificate's tolerance,
#: input units).  The tolerances tolp, told of the iterations grow with the instance (no
#: false alarms on large but harmless g); the status caps tolp where a violation of that
#: size could move z by ACC_SHARE * acc (so that on huge g, far outside any region, a
#: wrong answer is flagged instead of returned as OK) and tests the multipliers against
#: that cap alone (TOLDC: a negative multiplier matters by the move of z it stands for;
#: the instance's told, far smaller, flagged 0.175 % of a float cell's correct answers).
ACC_SHARE = 0.25
#: A float build refines in double-float (the stationarity residual H z + g + A' l to
#: twice float's precision, error-free transformations) when cond(H) eps_float max|b|
#: exceeds this share of the float accuracy: the explicit H^-1 then loses more than a
#: tenth of the tolerance.
WIDE_REFINE_SHARE = 0.1
#: Largest number of variables the method is generated for: every kernel is unrolled per
#: phase (amb_cone M = 5, NV = 25: 107 KB of Cortex-M4 flash), so beyond this the code
#: outgrows a small MCU and the interior point (block kernels) is the method.
NV_MAX = 40
#: Most phases of the iteration schedule (the static C instantiates at most four).
MAX_PHASES = 4
#: Cortex-M4F instructions of one iteration on ns slots (prototype, amb_cone M = 2):
#: a + b ns + c ns^2; only used to place the phase boundaries.
PHASE_COST = (800.0, 73.0, 6.3)


def _f32_down(v: np.ndarray) -> np.ndarray:
    """Largest float32 not above each value (as float64)."""
    f = np.asarray(v, float).astype(np.float32)
    f = np.where(f.astype(float) > v, np.nextafter(f, np.float32(-np.inf)), f)
    return f.astype(float)


def _f32_up(v: np.ndarray) -> np.ndarray:
    """Smallest float32 not below each value (as float64)."""
    f = np.asarray(v, float).astype(np.float32)
    f = np.where(f.astype(float) < v, np.nextafter(f, np.float32(np.inf)), f)
    return f.astype(float)


def _f32(v) -> np.ndarray:
    return np.asarray(v, float).astype(np.float32).astype(float)


def phase_schedule(nv: int, max_phases: int = MAX_PHASES) -> Tuple[Tuple[int, int], ...]:
    """Phases ((ns, end), ...): iterations [end_{p-1}, end_p) run on ns_p slots, the last
    phase on all nv slots up to any iteration count.  Iteration ``it`` can use only slots
    0..it (an addition takes the top of the LIFO free-slot stack, initially 0, 1, 2, ...),
    so iteration ``it < end`` needs at most ``end`` slots.  The boundaries minimise
    :data:`PHASE_COST` for a schedule of at least nv iterations (independent of the count,
    so that the rendered solver, and its certificate digest, do not depend on it)."""
    a, b, c = PHASE_COST
    cost = lambda ns: a + b * ns + c * ns * ns  # noqa: E731
    best = None
    for n in range(1, max_phases + 1):
        for ends in itertools.combinations(range(1, nv), n - 1):
            tot, prev = 0.0, 0
            for e in ends:
                tot += (e - prev) * cost(e)
                prev = e
            tot += (nv - prev) * cost(nv)
            if best is None or tot < best[0] - 1e-9:
                best = (tot, ends)
    ends = best[1]
    return tuple((e, e) for e in ends) + ((nv, 0),)


@dataclass(frozen=True, eq=False)
class Precision:
    """The constants of one build, as float64 values exactly representable in it."""

    name: str
    up: np.ndarray     # (m,) upper bounds (float: rounded down)
    lo: np.ndarray     # (m,) lower bounds (float: rounded up); -BIG for one-sided rows
    mid: np.ndarray    # (m,) (up + lo) / 2 of two-sided rows, -HUGE for one-sided rows
    thr: np.ndarray    # (m,) (up - lo) / 2 of two-sided rows, up for one-sided rows
    S: np.ndarray      # (m, m) A H^-1 A' + diag(soft)
    soft: np.ndarray   # (m,) softness of every row (0: hard)
    Sd: np.ndarray     # (m,) diag(S)
    aval: np.ndarray   # (m, nnz) nonzeros of A's rows
    tolp0: float
    tolp1: float
    told0: float
    told1: float
    tols: float
    tolv: float
    eps: float
    tolpc: float       # status cap of tolp: row violation worth ACC_SHARE * acc
    toldc: float       # status threshold of the multipliers: worth ACC_SHARE * acc


@dataclass(frozen=True, eq=False)
class DasModel:
    """Everything the dual active-set solver of one QP is generated from.

    Attributes
    ----------
    spec : QpSolverSpec
        The QP.
    A : (m, nv) array
        The rows (:func:`move_rows` of every move, the two-sided ones first; scaled to unit
        norm if their norms differ).
    scale : (m,) array
        The factor each row was multiplied by (1 without scaling).
    m, m2, nv, nnz : int
        Rows, two-sided rows (the first m2; the rest one-sided ``a'z <= up``), variables,
        most nonzeros in a row.
    Hi : (nv, nv) array
        H^-1 with the zeros H's block structure forces made exact.
    acol : (m, nnz) int array
        Column of every row nonzero (padding: column 0, value 0).
    phases : tuple of (ns, end)
        The iteration schedule (:func:`phase_schedule`).
    m_h : float
        Smallest eigenvalue of H (the a-posteriori error bound).
    prec : dict
        :class:`Precision` of "double" and "float".
    shift : (m,) int array
        The entry of the run-time vector s = [u_prev; f] that moves the row's bounds
        (u_prev_i: rate rows of move 0, added; f_i: output rows, subtracted), n_shift for
        rows with constant bounds.
    soft : (m,) array
        Softness of every row as scaled (0: hard), added to S's diagonal.
    """

    spec: QpSolverSpec
    A: np.ndarray
    scale: np.ndarray
    m: int
    m2: int
    nv: int
    nnz: int
    Hi: np.ndarray
    acol: np.ndarray
    phases: Tuple[Tuple[int, int], ...]
    m_h: float
    prec: Dict[str, Precision]
    shift: np.ndarray
    soft: np.ndarray
    wide_refine: bool = False   # float build: the refinement's residual in double-float

    @property
    def n_shift(self) -> int:
        """Run-time bound entries (u_prev and f): the spec's n_shift."""
        return self.spec.n_shift

    @property
    def shifted(self) -> np.ndarray:
        """(m,) bool: the rows whose bounds move at run time."""
        return self.shift < self.n_shift

    @property
    def n_soft(self) -> int:
        """Soft rows (the output rows)."""
        return int(np.count_nonzero(self.soft))

    def hw_pair(self) -> Tuple[np.ndarray, np.ndarray]:
        """H as float pairs hi + lo (row-major; each part a float32 value, as float64): the
        float build's wide refinement reads H to about 48 bits."""
        H = np.asarray(self.spec.H, float).reshape(-1)
        hi = H.astype(np.float32).astype(float)
        return hi, (H - hi).astype(np.float32).astype(float)

    @property
    def nsl(self) -> int:
        """Working-set slots: nv, plus one per output row pair (a soft row's slack is a
        variable of the soft QP, so its working set can hold nv + n_out rows)."""
        return self.nv + self.spec.n_out

    @property
    def npk(self) -> int:
        """Entries of the packed (nsl + 1) x (nsl + 1) lower triangle (slot nsl: a dummy)."""
        return (self.nsl + 1) * (self.nsl + 2) // 2

    def hiw_terms(self) -> List[List[Tuple[float, int]]]:
        """Row i of z = zu - H^-1 w: [(-Hi[i, k], k)] over the nonzeros."""
        return [[(float(-self.Hi[i, k]), k) for k in range(self.nv) if self.Hi[i, k] != 0.0]
                for i in range(self.nv)]

    def az_terms(self) -> List[List[Tuple[float, int]]]:
        """Row r of y = A z: [(A[r, k], k)] over the nonzeros."""
        return [[(float(self.A[r, k]), k) for k in range(self.nv) if self.A[r, k] != 0.0]
                for r in range(self.m)]

    def atl_terms(self) -> List[List[Tuple[float, int]]]:
        """Entry k of w = A' l: [(A[r, k], r)] over the nonzeros."""
        return [[(float(self.A[r, k]), r) for r in range(self.m) if self.A[r, k] != 0.0]
                for k in range(self.nv)]

    def hz_terms(self) -> List[List[Tuple[float, int]]]:
        """Row i of H z: [(H[i, k], k)] over the nonzeros."""
        H = self.spec.H
        return [[(float(H[i, k]), k) for k in range(self.nv) if H[i, k] != 0.0]
                for i in range(self.nv)]


def check_spec(spec: QpSolverSpec) -> None:
    """Raise DesignError when the method does not apply to ``spec``."""
    if spec.nv > NV_MAX:
        raise DesignError("M", f"the dual active-set solver is generated for at most {NV_MAX} "
                               f"variables (fully unrolled kernels); this QP has {spec.nv}")
    if spec.nv + spec.n_out > NV_MAX:
        steps = max(0, (NV_MAX - spec.nv) // max(1, spec.y_step))
        raise DesignError("y_horizon", f"the dual active-set solver is generated for at most "
                                       f"{NV_MAX} working-set slots (fully unrolled kernels); "
                                       f"{spec.nv} variables and {spec.n_out} output row pairs "
                                       f"need {spec.nv + spec.n_out}: constrain fewer "
                                       f"predictions, y_horizon <= {steps}"
                                       + ("" if steps else ", or fewer moves M"))


def _nonzeros(A: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(acol, aval): the columns and values of every row's nonzeros, padded with 0."""
    m = A.shape[0]
    nnz = int(max(1, (A != 0).sum(1).max()))
    acol = np.zeros((m, nnz), int)
    aval = np.zeros((m, nnz))
    for r in range(m):
        nz = np.nonzero(A[r])[0]
        acol[r, :len(nz)] = nz
        aval[r, :len(nz)] = A[r, nz]
    return acol, aval


def build_model(spec: QpSolverSpec) -> DasModel:
    """The :class:`DasModel` of ``spec`` (pairing, scaling, H^-1, S, bounds, tolerances)."""
    check_spec(spec)
    A, up, lo, m2, rate, shift, scale, soft = all_rows(spec)
    m, nv = A.shape
    Hi = fixedla.spd_inverse(spec.H)          # fixedla: the same bits on every CPU
    Hi[np.abs(Hi) < 1e-14 * np.abs(Hi).max()] = 0.0
    HiA = fixedla.matmul(Hi, A.T)
    S = fixedla.matmul(A, HiA)
    S = 0.5 * (S + S.T) + np.diag(soft)
    acol, aval = _nonzeros(A)
    nnz = acol.shape[1]
    hard = soft == 0.0
    if not (np.all(up[hard] > 0) and np.all(lo[hard] < 0)):
        raise DesignError("i0", "the dual active-set solver needs u = 0 strictly inside the "
                                "limits (its final shrink)")
    tighten = rate_tightening(spec, rate)
    # the bound scale of the hard rows (a soft row's rounding only moves its soft give)
    bs = float(max(np.abs(up[hard]).max(), np.abs(lo[:m2][hard[:m2]]).max(initial=0.0)))
    bs += shift_range(spec) * float(scale[hard].max()) if spec.has_rate else 0.0
    as1 = float(np.abs(A).sum(1).max())
    sdmin = float(S.diagonal().min())
    hia = float(np.abs(HiA).max())                 # |dz| per unit multiplier, worst row
    prec = {}
    for p in ("double", "float"):
        t = TOL[p]
        e = t["eps"]
        rd = (lambda v: np.asarray(v, float)) if p == "double" else _f32
        upp = up if p == "double" else _f32_down(up * tighten)
        lop = lo if p == "double" else np.where(lo <= -BIG, _f32(lo), _f32_up(lo * tighten))
        mid = np.concatenate([rd(0.5 * (upp[:m2] + lop[:m2])), np.full(m - m2, -HUGE)])
        thr = np.concatenate([rd(0.5 * (upp[:m2] - lop[:m2])), upp[m2:]])
        prec[p] = Precision(
            name=p, up=upp, lo=lop, mid=rd(mid), thr=rd(thr), S=rd(S), Sd=rd(S.diagonal()),
            soft=rd(soft),
            aval=rd(aval), tolp0=float(rd(t["kp"] * e * bs)), tolp1=float(rd(t["kp"] * e * as1)),
            told0=float(rd(t["kd"] * e * bs / sdmin)), told1=float(rd(t["kd"] * e * as1 / sdmin)),
            tols=float(rd(t["ks"])), tolv=float(rd(t["kv"] * e)), eps=float(rd(e)),
            tolpc=float(rd(ACC_SHARE * t["acc"] * float(scale.min()))),
            toldc=float(rd(ACC_SHARE * t["acc"] / max(hia, 1e-300))))
    bmax = float(max(np.max(spec.b_up), np.max(spec.b_lo) if spec.b_lo is not None else 0.0))
    wide = (fixedla.spd_condition(spec.H) * TOL["float"]["eps"] * bmax
            > WIDE_REFINE_SHARE * TOL["float"]["acc"])
    return DasModel(spec=spec, A=A, scale=scale, m=m, m2=m2, nv=nv, nnz=nnz, Hi=Hi, acol=acol,
                    phases=phase_schedule(nv + spec.n_out), m_h=float(fixedla.eigvalsh(spec.H)[0]),
                    prec=prec, shift=shift, soft=soft, wide_refine=bool(wide))


__all__ = ["ACC_SHARE", "BIG", "WIDE_REFINE_SHARE", "DasModel", "HUGE", "MAX_PHASES", "NV_MAX", "PHASE_COST", "Precision",
           "TOL", "build_model", "check_spec", "phase_schedule"]
