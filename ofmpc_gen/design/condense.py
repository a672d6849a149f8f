"""Condensed QP with move blocking (seed section 2.5, 4.5.5, Appendix A.4 getHF).

Decision z = [u_0; ...; u_{M-1}] (absolute inputs). Inputs after move M-1 are
frozen at the target u_t, i.e. zero in deviation variables (eq. 4.20d), and
are *not* accumulated into the last column of Su (as getHF does):

    x_k - x_t = A^k (x_0 - x_t) + sum_{j < min(k, M)} A^(k-1-j) B (u_j - u_t)

    min 1/2 z'Hz + g'z,  g = F'(x - x_t) - H [u_t; ...; u_t]
    H = Su' Qbar Su + Rbar,  F = Sx' Qbar Su,  Qbar = blkdiag(Q, ..., Q, P)

Constraints G z <= h + E theta, theta = [xhat; dhat; u_t; u_prev]; with only
the coil limits (the default) E = 0 and h is constant.  The output rows (y_min / y_max,
:func:`_state_rows`) are soft: ``CondensedQP.soft`` holds their softness delta
(:func:`soft_deltas`), and the QP is min 1/2 z'Hz + g'z + sum_r s_r^2 / (2 delta_r) with
s_r their violations (:func:`ofmpc_gen.design.exact_qp.soften`).

The delta-u form (seed section 2.6, ``delta_u=True``) is the same QP in the same z with
another cost: R weighs the moves du_k = u_k - u_{k-1} (u_{-1} the input applied last
period, du_k = 0 for k >= M: inputs after move M-1 hold u_{M-1}) and no input level,

    J = 1/2 sum_{k=1..N-1} (x_k - x_t)' Q (x_k - x_t) + 1/2 e_N' P e_N + 1/2 sum_{k<M} du_k' R du_k

with e_N = x_N - x_t (P n_x square) or [x_N - x_t; u_{N-1} - u_t] (P square of n_x + n_u,
the delta-u model's Riccati solution, ``P=dare``).  Its gradient gains a term in the
previous input, g = F'(x - x_t) - H [u_t; ...; u_t] + Gp (u_prev - u_t), Gp = -[R; 0; ...].
With the disturbance model Bd = B, Cd = 0 and exact targets this is the seed's (2.27) -
(2.31): u-hat(t) of (2.28) is u(t-1) + d-hat.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from ..errors import DesignError
from .linear import DiscreteModel
from .limits import InputLimits, input_reach, qp_units
from ..validate import per_channel


@dataclass(frozen=True)
class CondensedQP:
    """The condensed QP min 1/2 z'Hz + g'z s.t. G z <= h + E theta, with g = F'(x - xt) - H
    ut_stack (N horizon, M moves, nu inputs per move)."""
    H: np.ndarray
    F: np.ndarray
    G: np.ndarray
    h: np.ndarray
    E: np.ndarray   # (nc, nx + nd + 2 nu): h(theta) = h + E theta
    N: int
    M: int
    nu: int
    Gp: Optional[np.ndarray] = None   # (nv, nu): g's term in u_prev - u_t (delta-u form)
    y_rows: Tuple[int, int] = (0, 0)   # rows [start, stop) of G: the output rows (y_min/y_max)
    soft: Optional[np.ndarray] = None  # (nc,) softness delta_r of every row (0: hard)

    @property
    def nv(self) -> int:
        """Decision variables, nu * M."""
        return self.H.shape[0]

    @property
    def nc(self) -> int:
        """Constraint rows."""
        return self.G.shape[0]

    def gradient(self, dx: np.ndarray, ut: np.ndarray,
                 u_prev: Optional[np.ndarray] = None) -> np.ndarray:
        """g = F'(x - x_t) - H [u_t; ...; u_t] (+ Gp (u_prev - u_t) in the delta-u form,
        u_prev the input applied last period)."""
        g = self.F.T @ dx - self.H @ np.tile(ut, self.M)
        if self.Gp is None:
            return g
        if u_prev is None:
            raise ValueError("the delta-u form's gradient needs the previous input")
        return g + self.Gp @ (np.asarray(u_prev, float) - ut)

    @property
    def soft_rows(self) -> np.ndarray:
        """(nc,) softness of every row: delta_r > 0 on the output rows (the soft QP's
        penalty is |s_r|^2 / (2 delta_r) on their violation s_r, :func:`~.exact_qp.soften`), 0 on the
        hard input and rate rows."""
        return np.zeros(self.nc) if self.soft is None else self.soft

    def plus_rows(self, ny: int) -> np.ndarray:
        """Indices of the y_max rows among the output rows (per step the ny y_max rows, then
        the ny y_min rows); empty without output rows."""
        a, b = self.y_rows
        if (a, b) == (0, 0):
            return np.zeros(0, int)
        return np.concatenate([np.arange(r, r + ny) for r in range(a, b, 2 * ny)])

    def free_response_map(self, ny: int) -> np.ndarray:
        """(n_out, ntheta) F: the free responses f = F theta of the output rows (the
        constrained predictions with every move at the operating point, theta = [xhat;
        dhat; u_t; u_prev]); the y_max rows' E is -F.  (0, ntheta) without output rows."""
        E = np.asarray(self.E, float)
        if self.y_rows == (0, 0):
            return np.zeros((0, E.shape[1]))
        return -E[self.plus_rows(ny)]

    def rhs(self, theta: np.ndarray) -> np.ndarray:
        """Right-hand side h + E theta for theta = [xhat; dhat; u_t; u_prev] (h when the bounds
        are constant)."""
        return self.h + self.E @ theta if self.E.size else self.h


def prediction_matrices(A: np.ndarray, B: np.ndarray, N: int, M: int, hold_last: bool = False):
    """Sx = [A; A^2; ...; A^N] and Su (blocked, nx N x nu M) as in getHF; ``hold_last``:
    inputs after move M-1 hold u_{M-1} (the delta-u form) instead of being frozen at 0."""
    nx, nu = B.shape
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Sx = np.vstack(powers[1:])
    Su = np.zeros((nx * N, nu * M))
    for k in range(1, N + 1):          # x_k
        for j in range(k if hold_last else min(k, M)):     # u_j
            col = min(j, M - 1)
            Su[(k - 1) * nx:k * nx, col * nu:(col + 1) * nu] += powers[k - 1 - j] @ B
    return Sx, Su, powers


def _state_rows(model: DiscreteModel, Su, powers, N, M, y_min, y_max, Bd, Cd, hold_last):
    """Output constraints y_min <= C x_k + Cd dhat <= y_max, k = 1..N (N here the constraint
    horizon), as rows in z with E: per step the y_max rows of every output, then the y_min
    rows.  An output step no move reaches (C x_k independent of z) gets no rows: its
    violation is the same for every z."""
    nx, nu = model.nx, model.nu
    ny = model.ny
    C = model.C
    G_rows, h_rows, E_rows = [], [], []
    reach = [np.abs(C @ Su[(k - 1) * nx:k * nx]).max(initial=0.0) for k in range(1, N + 1)]
    tiny = 1e-12 * max(reach, default=0.0)
    for k in range(1, N + 1):
        Ck = C @ Su[(k - 1) * nx:k * nx]
        if reach[k - 1] <= tiny:
            continue
        Ax = C @ powers[k]
        Ad = C @ sum(powers[i] for i in range(k)) @ Bd + Cd
        frozen = () if hold_last else range(M, k)     # inputs frozen at ut after move M-1
        Au = C @ sum((powers[k - 1 - j] for j in frozen), np.zeros((nx, nx))) @ model.B
        # y_k = Ck z + Ax xhat + Ad dhat + Au ut
        for sign, bound in ((1.0, y_max), (-1.0, y_min)):
            if bound is None:
                continue
            G_rows.append(sign * Ck)
            h_rows.append(sign * bound)
            E_rows.append(-sign * np.hstack([Ax, Ad, Au, np.zeros((ny, nu))]))
    return G_rows, h_rows, E_rows


def _rate_rows(nu, nx, nd, M, du_max):
    """|u_k - u_{k-1}| <= du_max for k = 0..M-1, u_{-1} = previous applied input."""
    du = du_max
    G_rows, h_rows, E_rows = [], [], []
    for k in range(M):
        D = np.zeros((nu, nu * M))
        D[:, k * nu:(k + 1) * nu] = np.eye(nu)
        if k > 0:
            D[:, (k - 1) * nu:k * nu] = -np.eye(nu)
        Eprev = np.eye(nu) if k == 0 else np.zeros((nu, nu))
        for sign in (1.0, -1.0):
            G_rows.append(sign * D)
            h_rows.append(du)
            E_rows.append(np.hstack([np.zeros((nu, nx + nd + nu)), sign * Eprev]))
    return G_rows, h_rows, E_rows


def _input_rows(limits: InputLimits, nu: int, M: int, ntheta: int):
    """The rows of ``limits`` for every move (constant right-hand side)."""
    Gu, hu = limits.rows
    G_rows, h_rows, E_rows = [], [], []
    for k in range(M):
        row = np.zeros((Gu.shape[0], nu * M))
        row[:, k * nu:(k + 1) * nu] = Gu
        G_rows.append(row)
        h_rows.append(hu)
        E_rows.append(np.zeros((Gu.shape[0], ntheta)))
    return G_rows, h_rows, E_rows


def condense(model: DiscreteModel, Q, R, P, N: int, M: int,
             limits: Optional[InputLimits] = None, y_min=None, y_max=None,
             du_max=None, *, Bd=None, Cd=None, delta_u: bool = False,
             y_horizon: Optional[int] = None, y_soft: float = 0.05) -> CondensedQP:
    """The condensed QP of ``model`` with weights Q, R, P, horizon N, M moves (inputs frozen at
    u_t after move M-1), the input rows of ``limits`` and optional output (deviation
    coordinates) and rate rows; ``delta_u``: the cost of the delta-u form (module docstring:
    R on the moves, inputs after move M-1 held).  ``Bd``, ``Cd``: the disturbance model the
    output rows predict with (default the plant's Bd, Cd = 0).  The output rows cover the
    predictions k = 1..``y_horizon`` (default N) and are soft with relative softness
    ``y_soft`` (:func:`soft_deltas`).  Raises DesignError when H is not positive definite
    or the prediction overflows."""
    nx, nu = model.nx, model.nu
    Bd = model.Bd if Bd is None else np.asarray(Bd, float)
    Cd = np.zeros((model.ny, Bd.shape[1])) if Cd is None else np.asarray(Cd, float)
    nd = Bd.shape[1]        # the estimate's disturbances (theta's dhat), not the plant's
    y_min = None if y_min is None else per_channel("y_min", y_min, model.ny)
    y_max = None if y_max is None else per_channel("y_max", y_max, model.ny)
    if y_min is not None and y_max is not None and np.any(y_min >= y_max):
        raise DesignError("y_min", "must be below y_max on every output")
    du_max = None if du_max is None else per_channel("du_max", du_max, nu, lower=0.0,
                                                     lower_open=True)
    with np.errstate(over="ignore", invalid="ignore"):
        Sx, Su, powers = prediction_matrices(model.A, model.B, N, M, hold_last=delta_u)
    _check_growth(model, N, powers[-1])
    if delta_u:
        H, F, Gp = _delta_u_cost(Sx, Su, Q, R, P, N, M, nu)
    else:
        Qbar = np.kron(np.eye(N), Q)
        Qbar[-nx:, -nx:] = P
        H, F, Gp = Su.T @ Qbar @ Su + np.kron(np.eye(M), R), Sx.T @ Qbar @ Su, None
    H = 0.5 * (H + H.T)
    # decided in the QP's units (every input of size 1/4 to 4), not the plant's
    z = np.tile(qp_units(input_reach(*limits.rows)) if limits else np.ones(nu), M)
    ev = np.linalg.eigvalsh(z[:, None] * H * z[None, :])
    if ev[0] <= 1e-12 * max(1.0, ev[-1]):
        raise DesignError("R", f"QP Hessian is not positive definite (smallest eigenvalue "
                               f"{ev[0]:.3g} in the QP's units); make R positive definite "
                               "(alpha < 1)")
    ntheta = nx + nd + 2 * nu
    G_rows, h_rows, E_rows = _input_rows(limits, nu, M, ntheta) if limits else ([], [], [])
    y0 = sum(r.shape[0] for r in G_rows)
    if y_min is not None or y_max is not None:
        for acc, part in zip((G_rows, h_rows, E_rows),
                             _state_rows(model, Su, powers, N if y_horizon is None
                                         else min(int(y_horizon), N), M, y_min, y_max, Bd, Cd,
                                         delta_u)):
            acc += part
    y_rows = (y0, sum(r.shape[0] for r in G_rows))
    if du_max is not None:
        for acc, part in zip((G_rows, h_rows, E_rows), _rate_rows(nu, nx, nd, M, du_max)):
            acc += part
    G = np.vstack(G_rows) if G_rows else np.zeros((0, nu * M))
    h = np.concatenate(h_rows) if h_rows else np.zeros(0)
    E = np.vstack(E_rows) if E_rows else np.zeros((0, ntheta))
    if not np.any(E):
        E = np.zeros((G.shape[0], 0)) if G.shape[0] else np.zeros((0, 0))
    y_rows = y_rows if y_rows[1] > y_rows[0] else (0, 0)
    soft = None
    if y_rows != (0, 0):
        soft = np.zeros(G.shape[0])
        soft[y_rows[0]:y_rows[1]] = soft_deltas(H, G[y_rows[0]:y_rows[1]], y_soft, model.ny)
    return CondensedQP(H=H, F=F, G=G, h=h, E=E, N=N, M=M, nu=nu, Gp=Gp, y_rows=y_rows,
                       soft=soft)


def soft_deltas(H: np.ndarray, rows: np.ndarray, y_soft: float, ny: int) -> np.ndarray:
    """The softness delta of every output row (``rows``: per step ny y_max rows, then ny
    y_min rows): y_soft times the largest a_r' H^-1 a_r among the rows of the same output.

    A soft row a'z <= b costs |s|^2 / (2 delta) on its violation s = max(a'z - b, 0).  In
    the dual this adds delta to the row's diagonal of A H^-1 A', so on the output's best
    reached step a row that is the only one active gives way by y_soft / (1 + y_soft) of
    the violation the unconstrained minimiser would have (y_soft: the relative give, free of
    units), and one penalty per output holds for all its steps: a step the moves barely
    reach (the first, on a plant of relative degree two) is not made stiffer than the
    others, which would let it push z by its free response alone."""
    d = np.einsum("ij,ji->i", rows, np.linalg.solve(H, rows.T))
    out = np.empty(rows.shape[0])
    for i in range(ny):
        idx = np.nonzero(np.arange(rows.shape[0]) % ny == i)[0]
        out[idx] = float(y_soft) * d[idx].max()
    return out


def _check_growth(model: DiscreteModel, N: int, last_power: np.ndarray) -> None:
    """Refuse a horizon over which the open-loop prediction overflows double's precision."""
    growth = float(np.max(np.abs(last_power))) if np.all(np.isfinite(last_power)) else np.inf
    if growth > 1e12:
        rho = float(max(abs(np.linalg.eigvals(model.A))))
        raise DesignError("N", f"the prediction over N Ts = {N * model.Ts:g} s grows by "
                               f"{growth:.3g} (open-loop spectral radius {rho:.6g} per period): "
                               "the condensed QP would lose all precision; shorten the horizon "
                               "N or sample faster (smaller Ts)")


def _delta_u_cost(Sx, Su, Q, R, P, N: int, M: int, nu: int):
    """(H, F, Gp) of the delta-u cost (module docstring) in deviations from the targets."""
    nx = Q.shape[0]
    Qbar = np.kron(np.eye(N), Q)
    Qbar[-nx:, -nx:] = P[:nx, :nx]
    H = Su.T @ Qbar @ Su
    F = Sx.T @ Qbar @ Su
    if P.shape[0] > nx:                # P on [x_N; u_{N-1}], u_{N-1} = u_{M-1} (held)
        last = np.zeros((nu, nu * M))
        last[:, (M - 1) * nu:] = np.eye(nu)
        SuN, SxN = Su[-nx:], Sx[-nx:]
        cross = SuN.T @ P[:nx, nx:] @ last
        H = H + cross + cross.T + last.T @ P[nx:, nx:] @ last
        F = F + SxN.T @ P[:nx, nx:] @ last
    D = np.eye(nu * M) - np.eye(nu * M, k=-nu)      # du = D (u - ut) - [I; 0; ...] (u_prev - ut)
    Rbar = np.kron(np.eye(M), R)
    H = H + D.T @ Rbar @ D
    Gp = -(D.T @ Rbar)[:, :nu]
    return H, F, Gp


def first_move_gain(qp: CondensedQP) -> np.ndarray:
    """K: the first nu rows of H^-1 F' (eq. 2.22 / 4.27); u_0 = -K (x - x_t) + u_t (less
    :func:`previous_input_gain` (u_prev - u_t) in the delta-u form)."""
    return np.linalg.solve(qp.H, qp.F.T)[:qp.nu]


def previous_input_gain(qp: CondensedQP) -> Optional[np.ndarray]:
    """Kp, the unconstrained first move's gain on u_prev - u_t (the first nu rows of
    H^-1 Gp); None outside the delta-u form (no such term)."""
    if qp.Gp is None:
        return None
    return np.linalg.solve(qp.H, qp.Gp)[:qp.nu]


def loop_matrix(A: np.ndarray, B: np.ndarray, K: np.ndarray,
                Kp: Optional[np.ndarray] = None) -> np.ndarray:
    """The nominal unconstrained loop: A - B K, or with the delta-u form's ``Kp`` the loop on
    [x - x_t; u_prev - u_t] with u - u_t = -K (x - x_t) - Kp (u_prev - u_t),
    [[A - B K, -B Kp], [-K, -Kp]]."""
    if Kp is None:
        return A - B @ K
    return np.block([[A - B @ K, -B @ Kp], [-K, -Kp]])


def loop_radius(A: np.ndarray, B: np.ndarray, K: np.ndarray,
                Kp: Optional[np.ndarray] = None) -> float:
    """Spectral radius of :func:`loop_matrix` (inf when the gains are not finite)."""
    with np.errstate(all="ignore"):
        loop = loop_matrix(A, B, K, Kp)
        if not np.all(np.isfinite(loop)):
            return float("inf")
        return float(max(abs(np.linalg.eigvals(loop))))


@dataclass(frozen=True)
class PDGains:
    """Decentralised PD per output read off K (Table 4.4), with derivative filter."""

    Kp: np.ndarray        # [A/m]
    Kd: np.ndarray        # [A s/m]
    tau_inv: np.ndarray   # 1/tau_f [1/s]
    coupling: float       # largest |K| entry dropped, relative to the largest kept


def pd_gains(K: np.ndarray, model: DiscreteModel, tau_inv) -> PDGains:
    """Requires x = [y; dy/dt] (positions then velocities, outputs = positions)."""
    ny, nx = model.ny, model.nx
    if nx != 2 * ny or not np.allclose(model.C, np.hstack([np.eye(ny), np.zeros((ny, ny))]),
                                       atol=1e-12):
        raise DesignError("pid", "PD extraction needs states [y; dy/dt] with C = [I 0]")
    Kp = np.array([K[j, j] for j in range(ny)])
    Kd = np.array([K[j, ny + j] for j in range(ny)])
    kept = np.zeros_like(K, dtype=bool)
    for j in range(ny):
        kept[j, j] = kept[j, ny + j] = True
    dropped = np.max(np.abs(K[~kept])) if np.any(~kept) else 0.0
    tau = np.broadcast_to(np.asarray(tau_inv, float), (ny,)).copy()
    kmax = float(np.max(np.abs(Kp)))
    coupling = float(dropped / kmax) if kmax > 0 else float("inf") if dropped > 0 else 0.0
    return PDGains(Kp=Kp, Kd=Kd, tau_inv=tau, coupling=coupling)
