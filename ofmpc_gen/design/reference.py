"""Python reference controller: estimator -> targets -> exact QP.

This is what the generated C is compared with, so it is kept exact and plain.
One call of :meth:`ReferenceController.step` is one control period:

1. (current form only) measurement update xhat(k|k) = xhat(k|k-1) + Lc e(k);
2. targets [xt; ut] = T [dhat; r] (or the constrained target QP);
3. QP  min 1/2 z'Hz + g'z, g = F'(xhat - xt) - H ut_stack, G z <= h, solved exactly
   (Clarabel + active-set polish, :mod:`ofmpc_gen.design.exact_qp`);
4. time update with the input actually commanded: predictor form
   xhat(k+1|k) = Aaug xhat(k|k-1) + Baug u(k) + L e(k), current form
   xhat(k+1|k) = Aaug xhat(k|k) + Baug u(k).

With ``observer='reduced'`` (seed 4.5.3, Fig. 4.10 a) the QP is fed with the
measured outputs and their filtered derivatives instead of xhat; the
estimator still runs and provides dhat.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .record import DesignRecord
from .exact_qp import solve_soft
from .limits import shrink_plan
from .targets import constrained_target

#: How far the exact QP's plan may pass a hard row, relative to 1 + the largest hard bound,
#: before the reference controller takes the fallback plan instead (the solvers' own
#: accuracy: Clarabel's answer on a lost plant's 1e5 states passes 20 A by 1.4e-8 A).
HARD_ROW_TOL = 1e-9

@dataclass
class QPSolution:
    """A QP answer: the minimiser z, the solver's status word and whether the active-set polish
    was accepted."""
    z: np.ndarray
    status: str
    polished: bool


class ExactQP:
    """min 1/2 z'Hz + g'z s.t. G z <= h: Clarabel followed by the active-set polish of
    :func:`ofmpc_gen.design.exact_qp.solve_exact` (exact to rounding when the polish is accepted);
    rows with ``soft[r]`` > 0 soft (:func:`ofmpc_gen.design.exact_qp.soften`: the output
    rows).

    With ``fast`` the unconstrained minimiser -H^-1 g is tried first: H is positive
    definite, so where it satisfies G z <= h it is the unique optimum (the same answer,
    much faster near the centre; the scenarios' long runs).  ``n_fast`` / ``n_exact``
    count the solves each way."""

    def __init__(self, H: np.ndarray, G: np.ndarray, soft: Optional[np.ndarray] = None, *,
                 fast: bool = False):
        self.H = np.asarray(H, float)
        self.G = np.asarray(G, float)
        self.soft = None if soft is None else np.asarray(soft, float)
        self._Hinv = np.linalg.inv(self.H) if fast else None
        self.n_fast = self.n_exact = 0

    def solve(self, g: np.ndarray, h: np.ndarray) -> QPSolution:
        """Solve for the linear term g and right-hand side h; returns a :class:`QPSolution`."""
        if self.G.shape[0] == 0:
            return QPSolution(z=-np.linalg.solve(self.H, g), status="Solved", polished=True)
        if self._Hinv is not None:
            z = -self._Hinv @ g
            if np.all(self.G @ z <= h + 1e-12):
                self.n_fast += 1
                return QPSolution(z=z, status="Solved", polished=True)
        self.n_exact += 1
        sol = solve_soft(self.H, g, self.G, h, self.soft)
        return QPSolution(z=sol.z, status=sol.clarabel_status, polished=sol.polished)


@dataclass
class StepInfo:
    """What one controller period computed: the estimate (xhat, dhat), the targets (xt, ut), the
    QP status and the QP solution z."""
    xhat: np.ndarray
    dhat: np.ndarray
    xt: np.ndarray
    ut: np.ndarray
    qp_status: str
    z: np.ndarray = field(repr=False)


class ReferenceController:
    """Offset-free MPC in Python, the reference for the generated C."""

    def __init__(self, design: DesignRecord, qp_solver=None, offset_free: bool = True):
        """``offset_free=False`` gives the seed's plain MPC (targets at the origin, Fig. 3.5 b)."""
        self.d = design
        self.offset_free = offset_free
        self.qp_solver = qp_solver or ExactQP(design.qp.H, design.qp.G, design.qp.soft)
        self._hard = design.qp.soft_rows == 0.0   # the input and rate rows (not soft)
        self.reset()

    def reset(self, xhat0: Optional[np.ndarray] = None):
        """Start again: estimate ``xhat0`` (default zero), previous input and reference zero."""
        n = self.d.aug.Aaug.shape[0]
        self.xa = np.zeros(n) if xhat0 is None else np.asarray(xhat0, float).copy()
        self.u_prev = np.zeros(self.d.model.nu)
        self.y_prev: Optional[np.ndarray] = None
        self.v_filt = np.zeros(self.d.model.ny)
        self.r_prev = np.zeros(self.d.targets.Hsel.shape[0])
        self.reference_fault = False
        self.aug_now, self._omega = self.d.aug, None

    def set_speed(self, omega: float) -> None:
        """The rotating unbalance states turn at the measured ``omega`` [rad/s] from now on
        (the C's ``<name>_set_speed``; clamped to |omega Ts| <= THETA_MAX, a non-finite
        value keeps the last); no effect without unbalance rejection."""
        if self.d.sync is None or not np.isfinite(omega):
            return
        from .synchronous import THETA_MAX
        lim = THETA_MAX / self.d.Ts
        omega = min(max(float(omega), -lim), lim)
        if omega != getattr(self, "_omega", None):   # a constant speed builds it once
            self.aug_now, self._omega = self.d.augmented_at(omega), omega

    def _reference(self, r) -> np.ndarray:
        """The reference as a deviation from the operating point.  None holds the operating
        point; a non-finite r, or one beyond the physical range, is rejected and the last
        valid one kept (the C's BAD_REFERENCE)."""
        self.reference_fault = False
        d = self.d
        if r is None:
            self.r_prev = np.zeros(d.targets.Hsel.shape[0])
        else:
            r_dev = np.asarray(r, float) - d.targets.Hsel @ d.info.y0
            rng = None if d.y_range is None else d.targets.Hsel @ d.y_range
            if self._fault(r_dev, rng):
                self.reference_fault = True
            else:
                self.r_prev = r_dev.copy()
        return self.r_prev

    @staticmethod
    def _fault(v: np.ndarray, rng) -> str:
        if not np.all(np.isfinite(v)):
            return "non-finite"
        if rng is not None and np.any(np.abs(v) > rng):
            return "out of range"
        return ""

    def _measurement_fault(self, y_dev: np.ndarray) -> str:
        """'' or why y is rejected: non-finite, or |y - y0| beyond the physical range (the
        gap), the same rule as the generated C (status BAD_MEASUREMENT / OUT_OF_RANGE)."""
        return self._fault(y_dev, self.d.y_range)

    def _reduced_state(self, y: np.ndarray) -> np.ndarray:
        f = self.d.dfilter
        if self.y_prev is None:
            self.y_prev = y.copy()
        self.v_filt = f.step(self.v_filt, y, self.y_prev)
        self.y_prev = y.copy()
        return np.concatenate([y, self.v_filt])

    def step(self, y, r=None) -> tuple:
        """One control period: measured outputs y, references r of the controlled outputs
        (absolute; None: hold the operating point); returns (u absolute, StepInfo in
        deviations from the operating point)."""
        d = self.d
        y = np.asarray(y, float) - d.info.y0
        r = self._reference(r)
        nx = d.model.nx
        self.fault = self._measurement_fault(y)
        # a sensor fault: no measurement update, the estimator predicts only
        meas = d.est.measure(self.aug_now, self.xa, None if self.fault else y)
        xa_now = meas.xa_now
        xhat, dhat = xa_now[:nx], xa_now[nx:]
        if not self.offset_free:
            xt, ut = np.zeros(nx), np.zeros(d.model.nu)
        elif d.options.constraints.target == "constrained" and d.limits is not None:
            xt, ut = constrained_target(d.target_qp, d.targets, dhat, r)
        else:
            xt, ut = d.targets(dhat, r)
        if self.uses_filtered_state:
            xq = self._reduced_state(d.aug.Caug @ xa_now if self.fault else y)
        else:
            xq = xhat
        du, status, z = self._command(xq, dhat, xt, ut)
        self.xa = d.est.update(self.aug_now, self.xa, meas, du)
        self.u_prev = du
        return d.info.u0 + du, StepInfo(xhat=xhat, dhat=dhat, xt=xt, ut=ut,
                                        qp_status=status, z=z)

    @property
    def uses_filtered_state(self) -> bool:
        """Whether the command starts from [y; filtered dy/dt] (the reduced observer)."""
        return self.d.options.estimation.observer == "reduced"

    def _command(self, xq, dhat, xt, ut):
        """(du, status, z) of one period: the QP from state ``xq`` and the targets."""
        d = self.d
        g = d.gradient(xq - xt, ut, dhat, self.u_prev)
        # the QP rows' theta = [x; d; u_t; u_prev]: the rotating states of unbalance
        # rejection (last in dhat) enter g only
        dq = dhat if d.sync is None else dhat[:dhat.size - d.sync.ns]
        theta = np.concatenate([xq, dq, ut, self.u_prev])
        h = d.qp.rhs(theta)
        sol = self.qp_solver.solve(g, h)
        hard = self._hard
        off = float(np.max(d.qp.G[hard] @ sol.z - h[hard], initial=0.0))
        if d.limits is not None and ((sol.status != "Solved" and not sol.polished)
                                     or off > HARD_ROW_TOL * (1.0 + float(np.max(np.abs(h[hard]))))):
            z = self._held_plan(g)     # the solver failed (a lost plant: huge states)
            return z[:d.model.nu].copy(), "Fallback", z
        return sol.z[:d.model.nu].copy(), sol.status, sol.z

    def _held_plan(self, g: np.ndarray) -> np.ndarray:
        """The unconstrained minimiser with each move shrunk into the input (and rate)
        limits (:func:`~.limits.shrink_plan`): a defined, feasible command when the exact
        QP fails, as the C's fallback plan."""
        d, lim = self.d, self.d.limits
        du = d.options.constraints.du_max
        return shrink_plan(lim.A, lim.up, lim.lo, -np.linalg.solve(d.qp.H, g),
                           float(np.finfo(float).eps),
                           None if du is None else np.broadcast_to(
                               np.asarray(du, float), (d.model.nu,)), self.u_prev)
