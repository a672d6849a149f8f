"""Unbalance rejection: a disturbance that rotates with the rotor (docs/scheduling.md).

A rotor's unbalance is a force (static unbalance) and a moment (couple unbalance) fixed in
the rotor, so in the bearing frame they turn at the spin speed omega.  With
``--set unbalance=true`` each pair of disturbance channels the plant names in
``PlantModel.synchronous`` (e.g. (F_x, F_y) and (M_x, M_y)) gets two estimator states
s = [a; b] with

    ds/dt = omega [[0, -1], [1, 0]] s,   the pair's disturbance = s,

discretised exactly with the plant (one matrix exponential of [[A, Bd_pair], [0, Omega]]:
the force turns by omega Ts within a period, which a zero-order hold of it would miss by
half a period).  The augmented model is [x; d; s] with disturbance dynamics
blkdiag(I, Rs), Rs = exp(Omega Ts).

The offset-free targets become the regulator equations (Francis): the state and input that
hold the controlled outputs at the reference while the rotating disturbance acts,
xt(k) = Tx [d; r] + Pi s(k), ut(k) = Tu [d; r] + Gamma s(k), with

    Pi Rs = A Pi + B Gamma + Bs,   Hsel C Pi = 0,

so that the deviations x - xt(k), u - ut(k) obey the plant's own model and the MPC is the
same QP on them (the QP's H, G, h do not change).  The rotating input target over the moves
adds one constant term to the QP's linear term: g = F'(xhat - xt) - H [ut; ...; ut] + Gs s
with Gs = -H [Gamma (Rs^k - I)]_{k=0..M-1}.  In steady state the synchronous orbit is
zero up to the estimator's error: the controller puts the synchronous current in.

The speed the states turn at is the design's (the plant's ``omega``, the linearisation
point) unless the measured speed is given each period (``<name>_set_speed`` in C,
``ReferenceController.set_speed``): then only the rotation Rs follows the speed, while Bs,
Pi, Gamma, Gs and the estimator gain stay the design's.  That is enough for the orbit: an
internal model of the right frequency in a stable loop regulates the synchronous output to
zero whatever the rest of the model's error (measured on the flywheel: a design at 28,125
rpm run at 30,000 rpm keeps its 170x; with the design speed's rotation it rejects nothing).
A scheduled controller passes its measured speed to the active cell every period.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
from scipy.linalg import expm

from ..errors import DesignError


@dataclass(frozen=True, eq=False)
class SynchronousModel:
    """The rotating disturbance states of a design.

    Attributes
    ----------
    pairs : tuple of (int, int)
        Plant disturbance channels (cosine, sine) of each rotating pair.
    omega : float
        Speed the states turn at [rad/s].
    Bs : (nx, ns) array
        Their exact discrete input into the state (design coordinates).
    Rs : (ns, ns) array
        Their rotation over one period.
    Pi, Gamma : (nx, ns), (nu, ns) arrays
        The regulator-equation targets (module docstring).
    Gs : (nv, ns) array
        The QP linear term's rotation part.
    """
    pairs: Tuple[Tuple[int, int], ...]
    omega: float
    Bs: np.ndarray
    Rs: np.ndarray
    Pi: np.ndarray
    Gamma: np.ndarray
    Gs: np.ndarray

    @property
    def ns(self) -> int:
        """Rotating states, two per pair."""
        return 2 * len(self.pairs)

    def to_dict(self) -> dict:
        """For design.json."""
        return {"pairs": [list(p) for p in self.pairs], "omega": self.omega,
                "Bs": self.Bs.tolist(), "Rs": self.Rs.tolist(), "Pi": self.Pi.tolist(),
                "Gamma": self.Gamma.tolist(), "Gs": self.Gs.tolist()}

    @classmethod
    def from_dict(cls, d) -> "SynchronousModel":
        """Inverse of :meth:`to_dict`."""
        return cls(tuple((int(a), int(b)) for a, b in d["pairs"]), float(d["omega"]),
                   *(np.array(d[k], float) for k in ("Bs", "Rs", "Pi", "Gamma", "Gs")))


def synchronous_pairs(names: Sequence[str], declared, field: str = "unbalance"
                      ) -> Tuple[Tuple[int, int], ...]:
    """Channel indices of the plant's declared pairs (DesignError naming ``field``)."""
    if not declared:
        raise DesignError(field, "the plant declares no synchronous disturbance pairs "
                                 "(PlantModel.synchronous, e.g. (('F_x', 'F_y'),)): nothing "
                                 "rotates with a rotor here")
    out = []
    for pair in declared:
        try:
            out.append((list(names).index(pair[0]), list(names).index(pair[1])))
        except (ValueError, IndexError):
            raise DesignError(field, f"synchronous pair {pair!r} names no disturbance "
                                     f"channels; channels: {', '.join(names)}") from None
    return tuple(out)


def rotating_input(Ac: np.ndarray, Bdc: np.ndarray, pairs, omega: float, Ts: float,
                   Tx: Optional[np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
    """(Bs, Rs): the rotating states' exact discrete input and rotation (module docstring);
    ``Ac``, ``Bdc`` continuous (plant coordinates), ``Tx`` the design state transform."""
    nx, ns = Ac.shape[0], 2 * len(pairs)
    blk = np.zeros((nx + ns, nx + ns))
    blk[:nx, :nx] = Ac
    for k, (i, j) in enumerate(pairs):
        blk[:nx, nx + 2 * k] = Bdc[:, i]
        blk[:nx, nx + 2 * k + 1] = Bdc[:, j]
        blk[nx + 2 * k:nx + 2 * k + 2, nx + 2 * k:nx + 2 * k + 2] = [[0.0, -omega], [omega, 0.0]]
    E = expm(blk * Ts)
    Bs = E[:nx, nx:]
    return (Tx @ Bs if Tx is not None else Bs), E[nx:, nx:]


def regulator(A: np.ndarray, B: np.ndarray, C: np.ndarray, Hsel: np.ndarray, Bs: np.ndarray,
              Rs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(Pi, Gamma) of Pi Rs = A Pi + B Gamma + Bs, Hsel C Pi = 0 (least input when fewer
    outputs are controlled than there are inputs).

    Raises
    ------
    DesignError
        When no exact solution exists (a transmission zero at the rotation frequency: the
        controlled outputs cannot be held still against this disturbance).
    """
    nx, nu, ns = A.shape[0], B.shape[1], Bs.shape[1]
    nr = Hsel.shape[0]
    Is = np.eye(ns)
    lhs = np.vstack([np.hstack([np.kron(Rs.T, np.eye(nx)) - np.kron(Is, A), -np.kron(Is, B)]),
                     np.hstack([np.kron(Is, Hsel @ C), np.zeros((nr * ns, nu * ns))])])
    rhs = np.concatenate([Bs.reshape(-1, order="F"), np.zeros(nr * ns)])
    sol = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    resid = float(np.max(np.abs(lhs @ sol - rhs)))
    if not resid <= 1e-9 * max(1.0, float(np.max(np.abs(Bs)))):
        raise DesignError("unbalance", f"the regulator equations have no solution (residual "
                                       f"{resid:.3g}): a zero of the plant at the rotation "
                                       "frequency; the controlled outputs cannot be held "
                                       "against this rotating disturbance")
    Pi = sol[:nx * ns].reshape((nx, ns), order="F")
    Gamma = sol[nx * ns:].reshape((nu, ns), order="F")
    return Pi, Gamma


def rotation_gradient(H: np.ndarray, Gamma: np.ndarray, Rs: np.ndarray, M: int) -> np.ndarray:
    """Gs = -H [Gamma (Rs^k - I)]_{k=0..M-1} (module docstring)."""
    ns = Rs.shape[0]
    blocks, Rk = [], np.eye(ns)
    for _ in range(M):
        blocks.append(Gamma @ (Rk - np.eye(ns)))
        Rk = Rs @ Rk
    return -H @ np.vstack(blocks)


#: Largest |omega Ts| the generated rotation accepts [rad]; beyond, it is clamped (a quarter
#: turn per period: 60,000 rpm at 4 kHz).
THETA_MAX = 0.5 * np.pi


def rotation(theta: float, ns: int) -> np.ndarray:
    """blkdiag of [[cos, -sin], [sin, cos]](theta), ns / 2 blocks."""
    c, s = float(np.cos(theta)), float(np.sin(theta))
    return np.kron(np.eye(ns // 2), np.array([[c, -s], [s, c]]))


def state_names(dist_names: Sequence[str], pairs) -> Tuple[str, ...]:
    """Names of the rotating states: ``<channel>~`` for each channel of each pair."""
    return tuple(f"{dist_names[c]}~" for p in pairs for c in p)


__all__ = ["SynchronousModel", "THETA_MAX", "regulator", "rotation", "rotating_input", "rotation_gradient",
           "state_names", "synchronous_pairs"]
