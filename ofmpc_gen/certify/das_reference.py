"""The Python reference of the dual active-set solver: bit for bit the generated C.

:class:`DasReference` executes exactly the operations of ``templates/qp_das.c`` and the
kernels of :mod:`ofmpc_gen.codegen.qp.das.kernels`, in the same order and precision
(numpy float64 or float32, no fused multiply-add), vectorised over instances: every
instance runs the same fixed schedule, so each C statement becomes one numpy statement on
an (instances,) or (instances, slots) array.  Its decisions (mode and row or slot of
every iteration), its z and its status equal the C build's (tested on a few hundred
instances in both precisions), so it can stand in for the C where the iterates are
needed, e.g. an exact certification over parameter regions.

Iteration modes: 0 add, 1 remove, 2 exchange, 3 nothing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..codegen.qp.das.context import packed_index
from ..codegen.qp.das.model import HUGE, DasModel, build_model
from ..codegen.qp.spec import QpSolverSpec
from ..errors import DesignError
from .das_iteration import DasIteration, IterState, pk_index

#: Status values (those of ofmpc_gen.codegen.abi.QP_STATUS).
OK, NOT_CONVERGED, BAD_INPUT = 0, 1, 2


@dataclass(frozen=True)
class DasResult:
    """What :meth:`DasReference.solve` returns, one row per instance.

    Attributes
    ----------
    z : (n, nv) array
        The returned z (in the precision of the build, as float64).
    status : (n,) int array
        QP status.
    work : (n,) int array
        Iterations that changed the working set (the C's ``info.polished``).
    modes, rows : (n, K) int arrays
        Per iteration the mode (0 add, 1 remove, 2 exchange, 3 nothing) and the row
        added (add) or the slot chosen by the ratio test (otherwise).
    """

    z: np.ndarray
    status: np.ndarray
    work: np.ndarray
    modes: np.ndarray
    rows: np.ndarray


def _dot_add(p, s, a, b):
    """One term of the C's das_dot_add (float32): (p, s) += a b, error-free to p + s."""
    x = a * b
    c = np.float32(4097.0) * a
    ah = c - (c - a)
    c = np.float32(4097.0) * b
    bh = c - (c - b)
    al, bl = a - ah, b - bh
    e = ((ah * bh - x) + ah * bl + al * bh) + al * bl
    t = p + x
    bv = t - p
    q = (p - (t - bv)) + (x - bv)
    return t, s + (q + e)


class DasReference(DasIteration):
    """The solver of one QP in one precision with K iterations.

    Parameters
    ----------
    spec_or_model : QpSolverSpec or DasModel
        The QP (its model is built as the generator builds it).
    precision : {"double", "float"}
    iterations : int
        The fixed count K.
    """

    def __init__(self, spec_or_model, precision: str = "double", iterations: int = 24):
        if precision not in ("double", "float"):
            raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
        m = build_model(spec_or_model) if isinstance(spec_or_model, QpSolverSpec) \
            else spec_or_model
        if not isinstance(m, DasModel):
            raise DesignError("spec", "give a QpSolverSpec or a DasModel")
        if m.n_shift:
            raise DesignError("du_max", "the Python reference of the das solver covers "
                                        "constant bounds; a rate-limited QP's solver is "
                                        "checked against the exact reference only")
        self.model, self.precision, self.K = m, precision, int(iterations)
        self.dt = np.float32 if precision == "float" else np.float64
        self.it = np.int32 if precision == "float" else np.int64
        dt, c = self.dt, m.prec[precision]
        self.N, self.M, self.M2, self.NNZ = m.nv, m.m, m.m2, m.nnz
        self.hiw, self.atl, self.az = m.hiw_terms(), m.atl_terms(), m.az_terms()
        self.S = np.hstack([c.S, np.zeros((self.M, 1))]).astype(dt)
        self.Sd = c.Sd.astype(dt)
        self.up = np.append(c.up, 0.0).astype(dt)
        self.lo = np.append(c.lo, 0.0).astype(dt)
        self.mid = np.append(c.mid, 0.0).astype(dt)
        self.midc = [float(x) for x in c.mid]
        self.thr0 = np.append(c.thr, 0.0).astype(dt)
        self.acol, self.aval = m.acol.ravel(), c.aval.ravel().astype(dt)
        self.TOLP0, self.TOLP1, self.TOLD0, self.TOLD1 = (dt(v) for v in (c.tolp0, c.tolp1,
                                                                          c.told0, c.told1))
        self.TOLS, self.TOLV, self.EPS = dt(c.tols), dt(c.tolv), dt(c.eps)
        self.TOLPC, self.TOLDC = dt(c.tolpc), dt(c.toldc)
        self.wide = bool(m.wide_refine) and precision == "float"
        self.idx = packed_index(self.N)
        self.NPK = m.npk
        self.HUGE = dt(HUGE)

    # -- helpers mirroring C expressions -------------------------------------------
    def _key(self, x):
        return np.ascontiguousarray(x, dtype=self.dt).view(self.it)

    def _fval(self, k):
        return np.ascontiguousarray(k, dtype=self.it).view(self.dt)

    def _lin(self, terms, V, start=None):
        """A kernel expression: left to right, +-1 as addition / subtraction."""
        dt, acc = self.dt, start
        for cf, k in terms:
            v = V[:, k]
            if cf == 1.0:
                acc = v.copy() if acc is None else acc + v
            elif cf == -1.0:
                acc = -v if acc is None else acc - v
            else:
                p = dt(cf) * v
                acc = p if acc is None else acc + p
        return np.zeros(V.shape[0], dt) if acc is None else acc

    def _hiw(self, zu, w):
        return np.stack([self._lin(t, w, zu[:, i].copy()) for i, t in enumerate(self.hiw)], 1)

    def _az(self, z):
        return np.stack([self._lin(t, z) for t in self.az], 1)

    def _atl(self, lc):
        return np.stack([self._lin(t, lc) for t in self.atl], 1)

    def _primal(self, lc, zu, thr):
        dt, ni = self.dt, lc.shape[0]
        z = self._hiw(zu, self._atl(lc))
        kb = None
        j = np.zeros(ni, int)
        for r in range(self.M):
            y = self._lin(self.az[r], z)
            if r < self.M2:
                md = self.midc[r]
                d = y - dt(md) if md != 0.0 else y
                kc = self._key(np.abs(d) - thr[:, r])
            else:
                kc = self._key(y - thr[:, r])
            if r == 0:
                kb = kc
                continue
            bt = kc > kb
            kb = np.where(bt, kc, kb)
            j = np.where(bt, r, j)
        ar = np.arange(ni)
        yj = np.zeros(ni, dt)
        for q in range(self.NNZ):
            yj = yj + self.aval[j * self.NNZ + q] * z[ar, self.acol[j * self.NNZ + q]]
        return j, self._fval(kb), yj - self.mid[j], z

    def _symv(self, B, x, v, ns):
        for i in range(ns):
            acc = B[:, pk_index(i, i)] * x[:, i]
            for jj in range(i):
                acc = B[:, pk_index(i, jj)] * x[:, jj] + acc
            for jj in range(i + 1, ns):
                acc = B[:, pk_index(jj, i)] * x[:, jj] + acc
            v[:, i] = acc

    # -- the solver ---------------------------------------------------------------
    def solve(self, gs) -> DasResult:
        """Run the solver on every row of ``gs`` (converted to the build's precision)."""
        dt, N, M = self.dt, self.N, self.M
        G = np.atleast_2d(np.asarray(gs, float)).astype(dt)
        ni = G.shape[0]
        ar = np.arange(ni)
        zero = dt(0.0)
        with np.errstate(invalid="ignore", over="ignore"):
            gfin = np.all((G - G) == 0, axis=1)
            gg = np.where(gfin[:, None], G, zero)
            zu = self._hiw(np.zeros((ni, N), dt), gg)
            y = self._az(zu)
            zs = np.max(np.abs(zu), axis=1)
            fin = gfin & ((zs - zs) == 0)
            tolp = self.TOLP0 + self.TOLP1 * zs
            told = self.TOLD0 + self.TOLD1 * zs
            rup = y - self.up[:M]
            rlo = self.lo[:M] - y
        st = IterState.start(self, ar, zu, tolp, told, rup, rlo)
        it = 0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for ns, end in self.model.phases:
                stop = self.K if end == 0 else min(end, self.K)
                while it < stop:
                    self._iteration(st, ns, it)
                    it += 1
            z = self._finish(G, zu, st.lc, st.thr, st.B, st.sg, st.lams, st.x, st.v, st.cid, ar,
                             fin, tolp, told, st.infeas, gg)
        status = np.where(~gfin, BAD_INPUT, z[1])
        return DasResult(z=z[0].astype(float), status=status, work=st.nwork, modes=st.modes,
                         rows=st.rows)

    def _wide_refine(self, z, gg, lc):
        """das_wide_refine: z - H^-1 rd, rd = H z + g + A' lc in double-float (Dot2: the
        C's TwoProd and TwoSum, float32 operations in the C's order); a residual that is
        not finite is dropped."""
        dt = self.dt
        hi, lo = (v.astype(dt) for v in self.model.hw_pair())
        p, s = gg.astype(dt).copy(), np.zeros(z.shape, dt)
        for i in range(self.N):
            for j in range(self.N):
                p[:, i], s[:, i] = _dot_add(p[:, i], s[:, i], hi[i * self.N + j], z[:, j])
                s[:, i] = s[:, i] + lo[i * self.N + j] * z[:, j]
        for c in range(self.M):
            for k in range(self.NNZ):
                col = int(self.acol[c * self.NNZ + k])
                p[:, col], s[:, col] = _dot_add(p[:, col], s[:, col],
                                                self.aval[c * self.NNZ + k], lc[:, c])
        r = p + s
        return self._hiw(z.copy(), np.where(r - r == 0, r, dt(0.0)))

    def _finish(self, G, zu, lc, thr, B, sg, lams, x, v, cid, ar, fin, tolp, told, infeas,
                gg):
        """Refinement step, status and shrink (the end of QP_SOLVE and das_finish)."""
        dt, N, M = self.dt, self.N, self.M
        one, zero = dt(1.0), dt(0.0)
        ni = G.shape[0]
        _, _, _, z = self._primal(lc, zu, thr)
        if self.wide:
            z = self._wide_refine(z, gg, lc)
        y = np.hstack([self._az(z), np.zeros((ni, 1), dt)])
        for s in range(N):
            cs = cid[:, s]
            ru = y[ar, cs] - self.up[cs]
            rl = self.lo[cs] - y[ar, cs]
            sgs = sg[:, s]
            fp = (sgs > zero).astype(dt)
            x[:, s] = (sgs * sgs) * (fp * ru + (one - fp) * rl)
        self._symv(B, x, v, N)
        lmin = np.zeros(ni, dt)
        lc[:] = zero
        for s in range(N):
            lams[:, s] = lams[:, s] + v[:, s]
            lmin = np.where(lams[:, s] < lmin, lams[:, s], lmin)
            lc[ar, cid[:, s]] = sg[:, s] * v[:, s]
        lc[:, M] = zero
        z = self._hiw(z.copy(), self._atl(lc))
        y = self._az(z)
        az = np.abs(z)
        ya = np.stack([self._lin([(abs(cf), k) for cf, k in t], az) for t in self.az], 1)
        gamr = dt(4.0) * dt(self.NNZ + 2) * self.EPS
        viol = np.full(ni, -self.HUGE, dt)
        t = np.ones(ni, dt)
        for c in range(M):
            vu = y[:, c] - self.up[c]
            vl = self.lo[c] - y[:, c]
            hi = y[:, c] + gamr * ya[:, c]
            lo_ = -y[:, c] + gamr * ya[:, c]
            th = self.up[c] / np.where(hi > zero, hi, one)
            tl = -self.lo[c] / np.where(lo_ > zero, lo_, one)
            viol = np.where(vu > viol, vu, viol)
            viol = np.where(vl > viol, vl, viol)
            t = np.where(hi * t > self.up[c], th, t)
            t = np.where(lo_ * t > -self.lo[c], tl, t)
        tpc = np.where(tolp < self.TOLPC, tolp, self.TOLPC)
        tdc = np.full(ni, self.TOLDC, dt)
        ok = (viol <= dt(2.0) * tpc) & (lmin >= dt(-2.0) * tdc) & ~infeas
        status = np.where(ok, OK, NOT_CONVERGED)
        z = t[:, None] * z
        fin = fin & np.all((z - z) == 0, axis=1)
        z = np.where(fin[:, None], z, zero)
        return z, np.where(fin, status, NOT_CONVERGED)


__all__ = ["BAD_INPUT", "DasReference", "DasResult", "NOT_CONVERGED", "OK"]
