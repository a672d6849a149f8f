"""Python-interface peers: each set up once, then only the linear term changes.

Every factory takes the solver spec and returns ``solve(g) -> (z, iterations)``;
an ImportError (or any failure while setting up) makes the bench skip the peer
and say why.  Times of these include the Python call overhead (stated in the
table); their instruction counts are not measured.
"""
from __future__ import annotations

import time
from typing import Callable, Dict, Tuple

import numpy as np

from .peers_c import OSQP_SETTINGS, qp_rows

Solve = Callable[[np.ndarray], Tuple[np.ndarray, int]]


def _osqp(spec) -> Solve:
    import osqp
    import scipy.sparse as sp
    A, lo, up = qp_rows(spec)
    m = osqp.OSQP()
    m.setup(sp.triu(sp.csc_matrix(spec.H), format="csc"), np.zeros(spec.nv),
            sp.csc_matrix(A), lo, up, **OSQP_SETTINGS)

    def solve(g):
        m.update(q=g)
        r = m.solve(raise_error=False)
        return np.asarray(r.x, float), int(r.info.iter)
    return solve


def _clarabel(spec) -> Solve:
    import clarabel
    import scipy.sparse as sp
    G, h = spec.G(), spec.h()
    P = sp.triu(sp.csc_matrix(spec.H), format="csc")
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.presolve_enable = False
    cones = [clarabel.NonnegativeConeT(G.shape[0])]
    solver = clarabel.DefaultSolver(P, np.zeros(spec.nv), sp.csc_matrix(G), h, cones, st)

    def solve(g):
        solver.update(q=np.asarray(g, float))
        s = solver.solve()
        return np.asarray(s.x, float), int(s.iterations)
    return solve


def _daqp(spec) -> Solve:
    import daqp
    A, lo, up = qp_rows(spec)
    sense = np.zeros(A.shape[0], dtype=np.intc)

    def solve(g):
        x, _, _, info = daqp.solve(spec.H, np.asarray(g, float), A, up, lo, sense)
        return np.asarray(x, float), int(info["iterations"])
    return solve


def _piqp(spec) -> Solve:
    import piqp
    A, lo, up = qp_rows(spec)
    s = piqp.DenseSolver()
    s.settings.verbose = False
    s.setup(np.asfortranarray(spec.H), np.zeros(spec.nv), None, None, np.asfortranarray(A),
            lo, up)

    def solve(g):
        s.update(c=np.asarray(g, float))
        s.solve()
        return np.asarray(s.result.x, float), int(s.result.info.iter)
    return solve


def _proxqp(spec) -> Solve:
    import proxsuite
    A, lo, up = qp_rows(spec)
    qp = proxsuite.proxqp.dense.QP(spec.nv, 0, A.shape[0])
    qp.settings.eps_abs = 1e-9
    qp.settings.verbose = False
    qp.init(spec.H, np.zeros(spec.nv), None, None, A, lo, up)

    def solve(g):
        qp.update(g=np.asarray(g, float))
        qp.solve()
        return np.asarray(qp.results.x, float), int(qp.results.info.iter)
    return solve


def _quadprog(spec) -> Solve:
    import quadprog
    G, h = spec.G(), spec.h()
    C = -G.T.copy()
    b = -h

    def solve(g):
        x, _, _, it, _, _ = quadprog.solve_qp(spec.H, -np.asarray(g, float), C, b, 0)
        return np.asarray(x, float), int(it[0])
    return solve


def _qpoases(spec) -> Solve:
    # qpOASES has no distribution on PyPI; this runs only where its Python interface is built
    from qpoases import PyOptions, PyPrintLevel, PyQProblem
    A, lo, up = qp_rows(spec)
    big = np.full(spec.nv, 1e20)

    def solve(g):
        qp = PyQProblem(spec.nv, A.shape[0])
        opt = PyOptions()
        opt.printLevel = PyPrintLevel.NONE
        qp.setOptions(opt)
        nwsr = np.array([1000])
        qp.init(spec.H, np.asarray(g, float), A, -big, big, lo, up, nwsr)
        x = np.zeros(spec.nv)
        qp.getPrimalSolution(x)
        return x, int(nwsr[0])
    return solve


#: name -> (factory, what is timed)
PEERS: Dict[str, Tuple[Callable, str]] = {
    "DAQP (Python)": (_daqp, "daqp.solve (one-shot: includes the factorisation of H)"),
    "OSQP (Python)": (_osqp, "update(q) + solve, eps 1e-6, cold start"),
    "Clarabel (Python)": (_clarabel, "update(q) + solve, default tolerances"),
    "PIQP (Python)": (_piqp, "DenseSolver update(c) + solve"),
    "ProxQP (Python)": (_proxqp, "proxsuite dense update(g) + solve, eps_abs 1e-9"),
    "quadprog (Python)": (_quadprog, "solve_qp (one-shot, Goldfarb-Idnani)"),
    "qpOASES (Python)": (_qpoases, "QProblem.init (one-shot, online active set)"),
}


def run_peer(solve: Solve, gs: np.ndarray, reps: int):
    """(z rows, iterations, per-instance median time [ns], per-instance max [ns])."""
    n = len(gs)
    Z = np.empty_like(gs)
    it = np.empty(n)
    tmed, tmax = np.empty(n), np.empty(n)
    for i, g in enumerate(gs):
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter_ns()
            z, k = solve(g)
            ts.append(time.perf_counter_ns() - t0)
        Z[i], it[i] = z, k
        tmed[i], tmax[i] = float(np.median(ts)), float(max(ts))
    return Z, it, tmed, tmax
