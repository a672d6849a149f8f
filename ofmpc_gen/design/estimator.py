"""Kalman predictor of the augmented model with Doyle's robustification (seed 4.5.3).

Two forms, named after what they estimate:

- ``predictor``: xhat(k+1|k) = Aaug xhat(k|k-1) + Baug u(k) + L (y(k) - Caug xhat(k|k-1)).
  This is the seed's form (eq. 3.12 / 4.16); Tables 3.2 and 4.3 list its L.
- ``current``: xhat(k|k) = xhat(k|k-1) + Lc (y(k) - Caug xhat(k|k-1)), then
  xhat(k+1|k) = Aaug xhat(k|k) + Baug u(k).  L = Aaug Lc.

Covariances: W(rho) = W0 + rho^2 Baug Baug' (eq. 4.18a), V = V0 (eq. 4.18b).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from .augment import AugmentedModel
from ..errors import DesignError
from ..validate import finite_scalar, matrix, per_channel, psd

FORMS = ("predictor", "current")


@dataclass(frozen=True)
class Measurement:
    """What one period's measurement gives the estimator.

    Attributes
    ----------
    innovation : (ny,) array
        y - Caug xa, or zero when the measurement is rejected (predict only).
    xa_now : (nx + nd,) array
        The estimate the controller uses this period: xa itself (predictor form) or
        xa + Lc e (current form).
    """

    innovation: np.ndarray
    xa_now: np.ndarray


@dataclass(frozen=True)
class Estimator:
    """Steady-state Kalman gains for the augmented model (rows [x; d]).

    One period of the estimator is :meth:`measure` (innovation, the estimate used this
    period) followed, once the input is known, by :meth:`update` (the estimate for the
    next period).  The reference controller, the PID read-off and the delta-u form all
    run it this way; the generated C does the same arithmetic.

    Attributes
    ----------
    L : (nx + nd, ny) array
        Predictor gain.
    Lc : (nx + nd, ny) array
        Current-estimate (filter) gain, L = Aaug Lc.
    Pcov : array
        A-priori error covariance of the DARE.
    W, V : arrays
        Process (robustified) and measurement noise covariances.
    rho : float
        Doyle's robustification.
    form : {"predictor", "current"}
        Which form runs.
    spectral_radius : float
        Of Aaug - L Caug.
    """

    L: np.ndarray
    Lc: np.ndarray
    Pcov: np.ndarray
    W: np.ndarray
    V: np.ndarray
    rho: float
    form: str
    spectral_radius: float

    def measure(self, aug: "AugmentedModel", xa: np.ndarray, y: "np.ndarray | None") -> Measurement:
        """Innovation of measurement ``y`` (None: rejected, predict only) and this period's
        estimate."""
        if y is None:
            e = np.zeros(aug.Caug.shape[0])
        else:
            e = np.asarray(y, float) - aug.Caug @ xa
        xa_now = xa + self.Lc @ e if self.form == "current" else xa
        return Measurement(innovation=e, xa_now=xa_now)

    def update(self, aug: "AugmentedModel", xa: np.ndarray, m: Measurement,
               u: np.ndarray) -> np.ndarray:
        """The estimate of the next period, with the input ``u`` actually applied.

        Predictor form: Aaug xa + Baug u + L e; current form: Aaug xa_now + Baug u.
        """
        if self.form == "current":
            return aug.Aaug @ m.xa_now + aug.Baug @ u
        return aug.Aaug @ xa + aug.Baug @ u + self.L @ m.innovation


#: Largest rho^2 |Baug|_2^2 / lambda_min(V0): beyond 1/eps the measurement noise is below
#: the rounding of the robustified process noise, so the estimator Riccati equation is
#: numerically singular (V0 is invisible next to W) and its gain undefined.
RHO_RATIO_MAX = 1.0 / float(np.finfo(float).eps)


def noise_covariances(aug: AugmentedModel, W0, V0, rho) -> tuple:
    """(W, V, rho): W = W0 + rho^2 Baug Baug' (eq. 4.18a), V = V0, validated.

    Raises DesignError for a rho so large that V0 vanishes below the rounding of W
    (:data:`RHO_RATIO_MAX`); the ratio is evaluated in logarithms, so no value of rho
    overflows.
    """
    n = aug.Aaug.shape[0]
    ny = aug.Caug.shape[0]
    W0 = psd("W0", matrix("W0", W0, (n, n)))
    V0 = psd("V0", matrix("V0", V0, (ny, ny)), strict=True)
    rho = finite_scalar("rho", rho, lower=0.0)
    bb = float(np.linalg.norm(aug.Baug, 2)) ** 2
    if rho > 0.0 and bb > 0.0:
        vmin = float(np.linalg.eigvalsh(V0)[0])
        log_ratio = 2.0 * math.log10(rho) + math.log10(bb) - math.log10(vmin)
        if log_ratio > math.log10(RHO_RATIO_MAX):
            rho_max = math.sqrt(RHO_RATIO_MAX * vmin / bb)
            ratio = f"{10 ** log_ratio:.3g}" if log_ratio < 300 else f"1e{log_ratio:.0f}"
            raise DesignError("rho", f"{rho:g} makes rho^2 |Baug|^2 {ratio} "
                                     "times the smallest measurement-noise variance: the "
                                     "estimator Riccati equation is numerically singular; use "
                                     f"rho <= {rho_max:.3g} (or raise var_wn)")
    return W0 + rho ** 2 * aug.Baug @ aug.Baug.T, V0, rho


def kalman(aug: AugmentedModel, W0, V0, rho: float = 0.0, form: str = "predictor") -> Estimator:
    """Solve the filter DARE and return both gains; ``form`` says which one runs."""
    if form not in FORMS:
        raise DesignError("estimator", f"must be one of {FORMS}, got {form!r}")
    W, V, rho = noise_covariances(aug, W0, V0, rho)
    A, C = aug.Aaug, aug.Caug
    try:
        P = solve_discrete_are(A.T, C.T, W, V)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError("W0", f"the estimator Riccati equation has no stabilising solution "
                                f"({exc}); increase var_wd or rho") from None
    S = C @ P @ C.T + V
    Lc = np.linalg.solve(S.T, (P @ C.T).T).T
    L = A @ Lc
    rad = float(max(abs(np.linalg.eigvals(A - L @ C))))
    if not np.isfinite(rad) or rad >= 1.0:
        raise DesignError("W0", f"estimator is not stable (spectral radius {rad:.6g}); "
                                "increase var_wd or rho")
    return Estimator(L=L, Lc=Lc, Pcov=P, W=W, V=V, rho=rho, form=form, spectral_radius=rad)


def disturbance_scale(aug: AugmentedModel, y_scale: np.ndarray) -> np.ndarray:
    """The size of each constant disturbance channel in the outputs' terms: the d_i whose
    steady-state effect on the outputs, Gd = C (I - A)^+ Bd + Cd (least squares where A has
    an eigenvalue at 1), reaches y_scale on the output it moves most.  A default variance
    in these units does not depend on the units the plant writes d in (newtons or
    kilonewtons give the same estimator); a channel with no steady-state effect keeps 1."""
    nx, nd = aug.nx, aug.nd_const
    A, C = aug.Aaug[:nx, :nx], aug.Caug[:, :nx]
    Gd = C @ np.linalg.lstsq(np.eye(nx) - A, aug.Bd[:, :nd], rcond=None)[0] + aug.Cd[:, :nd]
    effect = np.max(np.abs(Gd) / np.asarray(y_scale, float).reshape(-1, 1), axis=0)
    out = np.ones(nd)
    ok = np.isfinite(effect) & (effect > 0.0)
    out[ok] = 1.0 / effect[ok]
    return out


def block_covariance(nx: int, nd: int, var_wx, var_wd) -> np.ndarray:
    """W0 = blockdiag(var_wx I, var_wd I) (eq. 4.17a) from scalars or per-channel lists."""
    wx = per_channel("var_wx", var_wx, nx, lower=0.0)
    wd = per_channel("var_wd", var_wd, nd, lower=0.0)
    return np.diag(np.concatenate([wx, wd]))


@dataclass(frozen=True)
class DerivativeFilter:
    """First-order filtered derivative per output (seed 4.5.3 and Table 4.4).

    v(k) = a v(k-1) + (1 - a) (y(k) - y(k-1)) / Ts, a = exp(-Ts / tau_f): the
    discrete form of s / (tau_f s + 1) with its pole matched.
    """

    a: np.ndarray
    Ts: float

    def step(self, v: np.ndarray, y: np.ndarray, y_prev: np.ndarray) -> np.ndarray:
        """The filtered derivative after measurement ``y`` (previous ``y_prev``, state ``v``)."""
        return self.a * v + (1.0 - self.a) * (y - y_prev) / self.Ts


def derivative_filter(tau_inv, ny: int, Ts: float) -> DerivativeFilter:
    """First-order filtered derivative of each output with bandwidths ``tau_inv`` [1/s] (pole
    matched: a = exp(-Ts tau_inv))."""
    t = per_channel("pid_tau_inv", tau_inv, ny, lower=0.0, lower_open=True)
    return DerivativeFilter(a=np.exp(-Ts * t), Ts=Ts)
