"""MPC weights: the seed's alpha rule (eq. 4.22) or Q, R given; terminal weight P.

alpha rule (Bryson-like scaling around a nominal trade-off, alpha_j in [0, 1]):

    Q = C' diag(alpha) C / (y_frac * y_scale)^2        (eq. 4.22a, y_frac = 0.25, y_scale = g0)
    R = diag(1 - alpha) / (u_frac * u_max)^2           (eq. 4.22b)

SEED_NOTES: eq. (4.22b) is garbled by the OCR ("1/(0.20 u_max^2)^2").  Its
printed gain K (alpha = 0.2, section 4.6.3) is met exactly by R = 0.2589 I,
i.e. (1 - alpha) / 3.09; the nearest clean reading, u_frac = 0.5 with
u_max = 3.5 A, gives (1 - alpha) / 3.0625 and K within 1 %; readings with
(0.2 u_max)^2 give K_z near 1800 instead of 9911.  We use u_frac = 0.5 (set
``u_frac`` or ``R`` to override).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from ..errors import DesignError
from .linear import DiscreteModel
from ..validate import finite_scalar, matrix, per_channel, psd


def alpha_vector(alpha, n: int) -> np.ndarray:
    """alpha as one value per output, each in [0, 1]."""
    return per_channel("alpha", alpha, n, lower=0.0, upper=1.0)


def alpha_weights(model: DiscreteModel, alpha, y_scale, u_scale, y_frac=0.25, u_frac=0.5):
    """(Q, R) of eq. (4.22) for per-output alpha.

    Outputs and inputs are paired one to one when there are as many of each; otherwise
    alpha must be a scalar (one trade-off for every output and input).  ``y_scale`` and
    ``u_scale`` are scalars or per channel [output / input units].
    """
    ny, nu = model.ny, model.nu
    if ny != nu and np.ndim(alpha) != 0:
        raise DesignError("alpha", f"a list of alphas pairs each output with one input; this "
                                   f"plant has {ny} outputs and {nu} inputs: give one alpha "
                                   "(a number), or Q and R")
    a = alpha_vector(alpha, ny)
    a_u = a if ny == nu else np.full(nu, float(a[0]))
    y_frac = finite_scalar("y_frac", y_frac, lower=0.0, lower_open=True)
    u_frac = finite_scalar("u_frac", u_frac, lower=0.0, lower_open=True)
    y_scale = per_channel("y_scale", y_scale, ny, lower=0.0, lower_open=True)
    u_scale = per_channel("u_scale", u_scale, nu, lower=0.0, lower_open=True)
    Qy = np.diag(a / (y_frac * y_scale) ** 2)
    Q = model.C.T @ Qy @ model.C
    R = np.diag(1.0 - a_u) / (u_frac * u_scale) ** 2
    return Q, R


def check_weights(model: DiscreteModel, Q, R):
    """Q (nx x nx) and R (nu x nu) as validated symmetric positive semidefinite matrices."""
    Q = psd("Q", matrix("Q", Q, (model.nx, model.nx)))
    R = psd("R", matrix("R", R, (model.nu, model.nu)))
    return Q, R


def terminal_weight(model: DiscreteModel, Q: np.ndarray, R: np.ndarray, P) -> np.ndarray:
    """P = Q, P = DARE solution (eq. 3.18 / 4.23), or a given matrix."""
    if isinstance(P, str):
        key = P.lower()
        if key == "q":
            return Q.copy()
        if key == "dare":
            try:
                return solve_discrete_are(model.A, model.B, Q, R)
            except (np.linalg.LinAlgError, ValueError) as exc:
                raise DesignError("P", f"the control Riccati equation has no solution ({exc}); "
                                       "use P=Q or make R positive definite") from None
        raise DesignError("P", f"must be 'Q', 'dare' or a matrix, got {P!r}")
    return psd("P", matrix("P", P, (model.nx, model.nx)))


def delta_u_terminal(model: DiscreteModel, Q: np.ndarray, R: np.ndarray, P) -> np.ndarray:
    """The delta-u form's terminal weight: P = Q on x_N (the seed's (2.29): every output
    alike), 'dare' the delta-u model's Riccati solution on [x_N; u_{N-1}] (model (2.27) with
    state weight blkdiag(Q, 0) and R on the moves), or a matrix (n_x or n_x + n_u square)."""
    nx, nu = model.nx, model.nu
    if isinstance(P, str) and P.lower() == "dare":
        Axi = np.block([[model.A, model.B], [np.zeros((nu, nx)), np.eye(nu)]])
        Bxi = np.vstack([model.B, np.eye(nu)])
        Qxi = np.block([[Q, np.zeros((nx, nu))], [np.zeros((nu, nx)), np.zeros((nu, nu))]])
        try:
            return solve_discrete_are(Axi, Bxi, Qxi, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError("P", f"the delta-u model's Riccati equation has no solution "
                                   f"({exc}); use P=Q") from None
    if isinstance(P, str):
        return terminal_weight(model, Q, R, P)
    P = np.asarray(P, float)
    n = nx + nu if P.ndim == 2 and P.shape[0] == nx + nu else nx
    return psd("P", matrix("P", P, (n, n)))
