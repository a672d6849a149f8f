"""The iterations of :class:`ofmpc_gen.certify.das_reference.DasReference`, every instance
at once: the state between iterations (:class:`IterState`, the C's QP_WORK with one row per
instance) and one iteration on ``ns`` slots (:class:`DasIteration`, the C's das_iter_<ns>),
the same operations in the same order and precision as the C.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np


def pk_index(i, j):
    """Packed index of entry (i, j), j <= i, of a lower triangle stored by rows."""
    return i * (i + 1) // 2 + j


@dataclass(eq=False)
class IterState:
    """The iterate of every instance between iterations (the C's QP_WORK, one row each)."""

    ar: np.ndarray
    zu: np.ndarray
    tolp: np.ndarray
    told: np.ndarray
    rup: np.ndarray
    rlo: np.ndarray
    B: np.ndarray
    sg: np.ndarray
    lam: np.ndarray
    lams: np.ndarray
    dl: np.ndarray
    x: np.ndarray
    v: np.ndarray
    col: np.ndarray
    nu2: np.ndarray
    lc: np.ndarray
    thr: np.ndarray
    cid: np.ndarray
    fs: np.ndarray
    nfree: np.ndarray
    lmin: np.ndarray
    kmin: np.ndarray
    infeas: np.ndarray
    nwork: np.ndarray
    modes: np.ndarray
    rows: np.ndarray
    khuge: int
    ktol: int

    @classmethod
    def start(cls, ref, ar, zu, tolp, told, rup, rlo) -> "IterState":
        """The cold start: empty working set, every slot free."""
        dt, N, M, ni = ref.dt, ref.N, ref.M, ar.size
        vec = [np.zeros((ni, N + 1), dt) for _ in range(8)]
        return cls(ar=ar, zu=zu, tolp=tolp, told=told, rup=rup, rlo=rlo,
                   B=np.zeros((ni, ref.NPK), dt), sg=vec[0], lam=vec[1], lams=vec[2],
                   dl=vec[3], x=vec[4], v=vec[5], col=vec[6], nu2=vec[7],
                   lc=np.zeros((ni, M + 1), dt), thr=np.tile(ref.thr0, (ni, 1)),
                   cid=np.full((ni, N + 1), M, int),
                   fs=np.tile(np.arange(N - 1, -2, -1), (ni, 1)), nfree=np.full(ni, N, int),
                   lmin=np.zeros(ni, dt), kmin=np.full(ni, N, int),
                   infeas=np.zeros(ni, bool),
                   nwork=np.zeros(ni, int), modes=np.zeros((ni, ref.K), int),
                   rows=np.zeros((ni, ref.K), int),
                   khuge=ref._key(np.array([ref.HUGE]))[0],
                   ktol=ref._key(np.array([ref.TOLV]))[0])


class DasIteration:
    """The iteration of the das solver; mixed into DasReference, whose constants (dt, N, M,
    S, Sd, idx, TOLS, HUGE, thr0) and kernels (_primal, _symv, _key, _fval) it uses."""

    def _iteration(self, st: "IterState", ns: int, it: int) -> None:
        """One iteration on ``ns`` slots (das_iter_<ns> of the C), every instance at once:
        the decision (:meth:`_decide`), the step's scalars (:meth:`_scalars`), the working
        set's bookkeeping (:meth:`_bookkeep`), then its vectors and factor (:meth:`_vectors`)."""
        d = self._decide(st, ns)
        c = self._scalars(st, d, ns)
        self._bookkeep(st, d, c)
        self._vectors(st, d, c, ns)
        st.modes[:, it] = np.where(d.isadd, 0, np.where(d.isrem, 1, np.where(d.isexc, 2, 3)))
        st.rows[:, it] = np.where(d.isadd, d.j, d.k)

    def _scalars(self, st: "IterState", d: SimpleNamespace, ns: int) -> SimpleNamespace:
        """Steps (4)-(5): the leaving slot's column and the step's scalars, branch-free with
        0/1 masks (the C's order of operations)."""
        dt, N = self.dt, self.N
        ar = st.ar
        one, zero = dt(1.0), dt(0.0)
        kk = d.kk
        ix = self.idx[kk]
        for s in range(ns):
            st.col[:, s] = st.B[ar, ix[:, s]]
        bkk = st.B[ar, pk_index(kk, kk)]
        vk = st.v[ar, kk]
        lk = st.lams[ar, kk]
        fch, fex, fin_, frem = (a.astype(dt) for a in (d.ischg, d.isexc, d.isin, d.isrem))
        fsp = (d.sj > zero).astype(dt)
        bsafe = fch * bkk + (one - fch)
        c1 = -fch / bsafe
        om = fex * vk / bsafe
        gam2 = d.gam + vk * om
        xl2 = d.xl - lk * om
        gsafe = fin_ * gam2 + (one - fin_)
        c2 = fin_ / gsafe
        rj = fsp * st.rup[ar, d.j] + (one - fsp) * st.rlo[ar, d.j]
        top = st.fs[ar, st.nfree - (st.nfree > 0)]
        return SimpleNamespace(
            ix=ix, c1=c1, c2=c2, om=om, tau1=c1 * lk, tau2=c2 * (xl2 - rj),
            a1=fin_ + frem * d.alpha, a2=fex * d.alpha, lrs=fex * d.alpha,
            rs=np.where(d.isadd, top, np.where(d.isexc, kk, N)), rz=np.where(d.isrem, kk, N))

    def _bookkeep(self, st: "IterState", d: SimpleNamespace, c: SimpleNamespace) -> None:
        """Step (6): thresholds, signs, row ids and the free-slot stack."""
        ar, M, N = st.ar, self.M, self.N
        zero = self.dt(0.0)
        rs, rz = c.rs, c.rz
        oldc = st.cid[ar, d.kk]
        st.lc[ar, oldc] = zero
        st.thr[ar, oldc] = self.thr0[oldc]
        st.thr[ar, np.where(d.isin, d.j, M)] = self.HUGE
        st.sg[ar, rs] = d.sj
        st.cid[ar, rs] = np.where(rs < N, d.j, M)
        st.sg[ar, rz] = zero
        st.cid[ar, rz] = M
        st.fs[ar, st.nfree] = rz
        st.nfree = st.nfree + d.isrem.astype(int) - d.isadd.astype(int)
        st.nwork += (d.ischg | d.isin).astype(int)

    def _vectors(self, st: "IterState", d: SimpleNamespace, c: SimpleNamespace,
                 ns: int) -> None:
        """Step (7): the multipliers, their minimum, and the rank-2 update of the factor."""
        dt, N, M = self.dt, self.N, self.M
        ar, ni = st.ar, st.ar.size
        one, zero = dt(1.0), dt(0.0)
        rs, rz = c.rs, c.rz
        st.lmin = np.zeros(ni, dt)
        st.kmin = np.full(ni, N, int)
        for s in range(ns):
            vs, cs, ls, l0 = st.v[:, s].copy(), st.col[:, s].copy(), st.lams[:, s].copy(), \
                st.lam[:, s].copy()
            n2 = vs - c.om * cs
            l1 = l0 + c.a1 * (ls - l0) - c.a2 * vs
            ls1 = c.tau2 * n2 + (c.tau1 * cs + ls)
            st.nu2[:, s] = n2
            st.lam[:, s] = l1
            st.lams[:, s] = ls1
            st.dl[:, s] = l1 - ls1
            st.lc[ar, st.cid[:, s]] = st.sg[:, s] * ls1
            neg = (ls1 < st.lmin) & (d.kk != s)     # not the leaving slot's residue
            st.kmin = np.where(neg, s, st.kmin)
            st.lmin = np.where(neg, ls1, st.lmin)
        ls1 = st.lams[ar, rs] - c.tau2
        st.lams[ar, rs] = ls1
        st.lc[ar, st.cid[ar, rs]] = st.sg[ar, rs] * ls1
        st.kmin = np.where(ls1 < st.lmin, rs, st.kmin)
        st.lmin = np.where(ls1 < st.lmin, ls1, st.lmin)
        st.lc[:, M] = zero
        st.lam[ar, rs] = c.lrs
        st.lam[ar, rz] = zero
        st.lams[ar, rz] = zero
        st.dl[ar, rs] = c.lrs - st.lams[ar, rs]
        st.dl[ar, rz] = zero
        st.nu2[ar, rs] = -one
        for i in range(ns):
            ai = c.c1 * st.col[:, i]
            ci = c.c2 * st.nu2[:, i]
            for jj in range(i + 1):
                pk = pk_index(i, jj)
                st.B[:, pk] = ai * st.col[:, jj] + (ci * st.nu2[:, jj] + st.B[:, pk])
        qq = -c.c2 * d.isexc.astype(dt)
        for s in range(ns):
            st.B[ar, c.ix[:, s]] = qq * st.nu2[:, s]

    def _decide(self, st: "IterState", ns: int) -> SimpleNamespace:
        """Steps (1)-(3) of an iteration: the most violated row or the negative multiplier,
        the ratio test, and which change (add, remove, exchange, none) each instance makes."""
        dt, N = self.dt, self.N
        ar, ni = st.ar, st.ar.size
        one, zero = dt(1.0), dt(0.0)
        # (1) primal, selection
        j, best, side, z = self._primal(st.lc, st.zu, st.thr)
        sj = np.where(side >= zero, one, -one)
        remm = st.lmin < -st.told
        addm = (~remm) & (best > st.tolp)
        # (2) x, v = B x
        xs = addm.astype(dt) * sj
        Srow = self.S[j]
        for s in range(ns):
            st.x[:, s] = (xs * st.sg[:, s]) * Srow[ar, st.cid[:, s]]
        self._symv(st.B, st.x, st.v, ns)
        # (3) ratio test
        num = np.where(remm[:, None], st.lam, st.lams)
        den = np.where(remm[:, None], st.dl, st.v)
        xv = np.zeros(ni, dt)
        xl = np.zeros(ni, dt)
        q = np.zeros((ni, ns), dt)
        for s in range(ns):
            q[:, s] = num[:, s] / den[:, s]
            xv = st.x[:, s] * st.v[:, s] + xv
            xl = st.x[:, s] * st.lams[:, s] + xl
        kb = np.full(ni, st.khuge, self.it)
        k = np.full(ni, N, int)
        for s in range(ns):
            kr = self._key(q[:, s])
            kd = self._key(den[:, s])
            kr = np.where(kr < 0, 0, kr)
            kr = np.where(kd > st.ktol, kr, st.khuge)
            bt = kr < kb
            kb = np.where(bt, kr, kb)
            k = np.where(bt, s, k)
        alpha = self._fval(kb)
        # REMOVE-mode without a candidate: lam to lams, remove the most negative slot
        stuck = remm & (k == N) & (st.cid[ar, st.kmin] != self.M)
        k = np.where(stuck, st.kmin, k)
        alpha = np.where(stuck, one, alpha)
        gam = self.Sd[j] - xv
        sing = addm & ((gam <= self.TOLS * self.Sd[j]) | (st.nfree == 0))
        isadd = addm & ~sing
        isexc = sing & (k < N)
        isrem = remm & (k < N) & (st.nfree < N)
        st.infeas |= sing & (k == N)
        ischg = isrem | isexc
        isin = isadd | isexc
        kk = np.where(ischg, k, N)
        return SimpleNamespace(alpha=alpha, gam=gam, isadd=isadd, ischg=ischg, isexc=isexc,
                               isin=isin, isrem=isrem, j=j, k=k, kk=kk, sj=sj, xl=xl)


__all__ = ["DasIteration", "IterState", "pk_index"]
