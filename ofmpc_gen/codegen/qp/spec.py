"""The QP a generated solver solves every period, as constant data.

    minimise 1/2 z'Hz + g'z   subject to   G z <= h,

with z = [du_0; ...; du_{M-1}] (inputs as deviations from the operating point),
G = kron(I_M, [Ku; -Ku]) (lower rows only when every row has a lower bound) and
h = [b_up; b_lo] per move.  The rows are the design's input limits: coil currents
(Ku, b_up = i_max - i0, b_lo = i0 - i_min) and/or per-input limits (rows I).

An input far from size 1 (a heater in W, a force in kN) is measured in a power-of-two unit
near its size (``u_scale``, :func:`ofmpc_gen.design.region.qp_input_scale`): the QP's
z_i = du_i / s_i, its data are H = S H_u S, Ku S (each row and its bounds divided by a
power of two), du_max / s, Gy S (S = diag(s) over the moves), and an instance is
[S g_u; u_prev / s; f] (:meth:`QpSolverSpec.to_qp`).  The generated ``<name>_qp_solve``
scales on the way in and out, so its callers see the design's units; the certificate's
figures are in the QP's.

With a rate limit ``du_max`` (eq. 2.23) the rows |u_k - u_{k-1}| <= du_max follow, move by
move (``+D_k`` then ``-D_k``), with u_{-1} = u_prev, the previous period's input: their
right-hand side moves with it, h(s) = h + E_s s with s = u_prev.  An *instance* of the QP is
then p = [g; u_prev] (:attr:`QpSolverSpec.n_param` entries; g alone without rate rows), and
holding u_prev, z = [u_prev; ...; u_prev], is always feasible.

With output limits (``y_min`` / ``y_max``) the input rows are followed by the output rows,
per constrained prediction step k the rows ``+Gy_k`` (y_max) then ``-Gy_k`` (y_min), whose
right-hand side is the band less the prediction's free response f (the part of y_k that z
does not move: it depends on the state estimate, the disturbance and the targets):
``Gy z <= y_up - f``, ``-Gy z <= f - y_lo``.  They are *soft*: a violation s costs
|s|^2 / (2 delta) (:func:`ofmpc_gen.design.exact_qp.soften`), so the QP stays feasible
from every state.  The instance is then p = [g; u_prev; f] (u_prev with rate rows only).
:class:`QpSolverSpec` validates this data once; every QP method reads it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...errors import DesignError
from ...validate import int_in, matrix, psd


@dataclass(frozen=True, eq=False)
class QpSolverSpec:
    """The constant data of the QP, validated.

    Parameters
    ----------
    name : str
        Controller name, a C identifier; every exported symbol starts with it.
    H : (nv, nv) array
        QP Hessian, symmetric positive definite [cost units / input units^2].
    Ku : (n_coil, nu) array
        Rows of one move (the coil map, or I for per-input limits).
    b_up : (n_coil,) array
        Upper bounds Ku du <= b_up, all positive (the operating point is inside).
    b_lo : (n_coil,) array or None
        Lower bounds -Ku du <= b_lo, all positive; None: no lower rows.
    M : int
        Number of moves (z has M * nu entries).
    du_max : (nu,) array or None
        Rate limit per input, |u_k - u_{k-1}| <= du_max [input units per period], all
        positive; None: no rate rows.
    Gy : (n_out, nv) array or None
        Output rows, the moves' effect on the constrained predictions (step by step, the
        outputs of a step together) [output units / input units]; None: no output rows.
    y_up, y_lo : (n_out,) arrays
        The output band, y_lo < y_up, as deviations from the operating point [output units].
    y_soft : (n_out,) array
        Softness delta > 0 of each output row pair.
    y_step : int
        Outputs per constrained step (the rows of one step in Gy).
    u_scale : (nu,) array or None
        The power of two s_i in which the QP measures input i (z_i = du_i / s_i; every
        datum above already in these units); None: every input in its own unit.
    """

    name: str
    H: np.ndarray
    Ku: np.ndarray
    b_up: np.ndarray
    b_lo: Optional[np.ndarray]
    M: int
    du_max: Optional[np.ndarray] = None
    Gy: Optional[np.ndarray] = None
    y_up: Optional[np.ndarray] = None
    y_lo: Optional[np.ndarray] = None
    y_soft: Optional[np.ndarray] = None
    y_step: int = 1
    u_scale: Optional[np.ndarray] = None

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.isidentifier() and self.name.isascii()):
            raise DesignError("name", f"must be a C identifier, got {self.name!r}")
        Ku = matrix("Ku", self.Ku, (None, None))
        n_coil, nu = Ku.shape
        M = int_in("M", self.M, 1)
        H = psd("H", matrix("H", self.H, (nu * M, nu * M)), strict=True)
        up = matrix("b_up", np.broadcast_to(np.asarray(self.b_up, float), (n_coil,)), (n_coil,))
        if not np.all(up > 0):
            raise DesignError("i0", "the operating point must lie strictly inside the upper "
                                    f"limits (bounds {up.tolist()})")
        lo = None
        if self.b_lo is not None:
            lo = matrix("b_lo", np.broadcast_to(np.asarray(self.b_lo, float), (n_coil,)),
                        (n_coil,))
            if not np.all(lo > 0):
                raise DesignError("i0", "the operating point must lie strictly inside the "
                                        f"lower limits (bounds {lo.tolist()})")
        if np.any(np.all(Ku == 0.0, axis=1)):
            raise DesignError("Ku", "has an all-zero row (a coil no input drives)")
        object.__setattr__(self, "Ku", Ku)
        object.__setattr__(self, "H", 0.5 * (H + H.T))
        object.__setattr__(self, "b_up", up.copy())
        object.__setattr__(self, "b_lo", None if lo is None else lo.copy())
        object.__setattr__(self, "M", M)
        if self.du_max is not None:
            du = matrix("du_max", np.broadcast_to(np.asarray(self.du_max, float), (nu,)), (nu,))
            if not np.all(du > 0):
                raise DesignError("du_max", f"must be positive on every input, got {du.tolist()}")
            object.__setattr__(self, "du_max", du.copy())
        if self.Gy is not None:
            self._check_outputs()
        if self.u_scale is not None:
            sc = matrix("u_scale", self.u_scale, (nu,))
            if not np.all((sc > 0) & (np.frexp(sc)[0] == 0.5)):
                raise DesignError("u_scale", f"must be positive powers of two, got {sc.tolist()}")
            object.__setattr__(self, "u_scale", None if np.all(sc == 1.0) else sc.copy())

    def _check_outputs(self) -> None:
        """Validate the output rows (Gy, y_up, y_lo, y_soft, y_step)."""
        Gy = matrix("Gy", self.Gy, (None, self.nv))
        n = Gy.shape[0]
        up, lo, soft = (matrix(k, getattr(self, k), (n,)) for k in ("y_up", "y_lo", "y_soft"))
        if not np.all(lo < up):
            raise DesignError("y_min", "must be below y_max on every output")
        if not np.all(soft > 0):
            raise DesignError("y_soft", "must be positive")
        if not (self.y_step >= 1 and n % self.y_step == 0):
            raise DesignError("y_horizon", f"{n} output rows are not whole steps of "
                                           f"{self.y_step} outputs")
        for k, v in (("Gy", Gy), ("y_up", up), ("y_lo", lo), ("y_soft", soft)):
            object.__setattr__(self, k, v.copy())

    @property
    def nu(self) -> int:
        """Inputs per move."""
        return self.Ku.shape[1]

    @property
    def n_coil(self) -> int:
        """Coil rows of Ku."""
        return self.Ku.shape[0]

    @property
    def nv(self) -> int:
        """Decision variables, nu * M."""
        return self.nu * self.M

    @property
    def has_lower(self) -> bool:
        """Whether the QP has the lower rows -Ku du <= b_lo."""
        return self.b_lo is not None

    @property
    def rows_per_move(self) -> int:
        """Constraint rows of one move."""
        return self.n_coil * (2 if self.has_lower else 1)

    @property
    def has_rate(self) -> bool:
        """Whether the QP has rate rows (their bounds move with u_prev)."""
        return self.du_max is not None

    @property
    def n_out(self) -> int:
        """Output row pairs (0 without y_min / y_max)."""
        return 0 if self.Gy is None else self.Gy.shape[0]

    @property
    def has_outputs(self) -> bool:
        """Whether the QP has (soft) output rows."""
        return self.Gy is not None

    @property
    def n_input_rows(self) -> int:
        """Input rows, rows_per_move * M (first in G)."""
        return self.rows_per_move * self.M

    @property
    def n_rate(self) -> int:
        """Rate rows, 2 nu M (0 without du_max)."""
        return 2 * self.nu * self.M if self.has_rate else 0

    @property
    def nc(self) -> int:
        """Constraint rows: the input rows, the output rows (2 n_out), the rate rows."""
        return self.n_input_rows + 2 * self.n_out + self.n_rate

    @property
    def n_uprev(self) -> int:
        """Entries of u_prev in an instance: nu with rate rows, else 0."""
        return self.nu if self.has_rate else 0

    @property
    def n_shift(self) -> int:
        """Run-time entries of the right-hand side: u_prev (nu, with rate rows) and the
        free responses f (n_out, with output rows)."""
        return self.n_uprev + self.n_out

    @property
    def n_param(self) -> int:
        """Entries of an instance p = [g; u_prev; f] (each part only where it exists)."""
        return self.nv + self.n_shift

    def split(self, p) -> tuple:
        """(g, s) of instance ``p``, s = [u_prev; f] the run-time part of the bounds (empty
        with constant bounds)."""
        p = np.asarray(p, float).reshape(-1)
        if p.size != self.n_param:
            raise DesignError("instance", f"has {p.size} entries; this QP's have {self.n_param} "
                                          "([g; u_prev; f]: u_prev with rate rows, f with "
                                          "output rows)")
        return p[:self.nv], p[self.nv:]

    @property
    def z_scale(self) -> np.ndarray:
        """(nv,) the unit of every entry of z (s over the moves; ones without scaling)."""
        return np.tile(np.ones(self.nu) if self.u_scale is None else self.u_scale, self.M)

    def instance_scale(self) -> np.ndarray:
        """(n_param,) v with the QP's instance p = v * [g; u_prev; f] of the design's
        (:attr:`z_scale` on g, 1 / s on u_prev, 1 on the free responses)."""
        s = np.ones(self.nu) if self.u_scale is None else self.u_scale
        return np.concatenate([self.z_scale, 1.0 / s if self.has_rate else np.zeros(0),
                               np.ones(self.n_out)])

    def to_qp(self, p) -> np.ndarray:
        """Instances (rows) in the design's units -> the QP's (exact: powers of two)."""
        return np.asarray(p, float) * self.instance_scale()

    def soft(self) -> np.ndarray:
        """(nc,) softness of every row: y_soft on both rows of an output pair, 0 (hard)
        elsewhere."""
        out = np.zeros(self.nc)
        if self.has_outputs:
            r0 = self.n_input_rows
            out[r0:r0 + 2 * self.n_out] = self._out_layout(self.y_soft, self.y_soft)
        return out

    def _out_layout(self, plus: np.ndarray, minus: np.ndarray) -> np.ndarray:
        """Per-pair values laid out as G's output rows: step by step, the + rows of the
        step's outputs then their - rows."""
        q = self.y_step
        return np.concatenate([np.concatenate([plus[i:i + q], minus[i:i + q]])
                               for i in range(0, self.n_out, q)])

    def output_rows(self) -> np.ndarray:
        """(2 n_out, nv) output rows as laid out in G; (0, nv) without y_min / y_max."""
        if not self.has_outputs:
            return np.zeros((0, self.nv))
        q = self.y_step
        return np.vstack([np.vstack([self.Gy[i:i + q], -self.Gy[i:i + q]])
                          for i in range(0, self.n_out, q)])

    def G_move(self) -> np.ndarray:
        """Rows of one move: [Ku; -Ku] (or Ku)."""
        return np.vstack([self.Ku, -self.Ku]) if self.has_lower else self.Ku.copy()

    def rate_rows(self) -> np.ndarray:
        """The rate rows, [D_0; -D_0; D_1; -D_1; ...] with D_k z = u_k - u_{k-1} (u_{-1}
        taken to the right-hand side); (0, nv) without du_max."""
        nu, M = self.nu, self.M
        out = []
        for k in range(M if self.has_rate else 0):
            D = np.zeros((nu, nu * M))
            D[:, k * nu:(k + 1) * nu] = np.eye(nu)
            if k > 0:
                D[:, (k - 1) * nu:k * nu] = -np.eye(nu)
            out += [D, -D]
        return np.vstack(out) if out else np.zeros((0, nu * M))

    def G(self) -> np.ndarray:
        """Dense G = [kron(I_M, [Ku; -Ku]); output rows; rate rows]."""
        return np.vstack([np.kron(np.eye(self.M), self.G_move()), self.output_rows(),
                          self.rate_rows()])

    def E_shift(self) -> np.ndarray:
        """(nc, n_shift): h(s) = h() + E_shift s, s = [u_prev; f] (+I, -I on move 0's rate
        rows for u_prev; -1 on an output pair's + row and +1 on its - row for f)."""
        E = np.zeros((self.nc, self.n_shift))
        if self.has_outputs:
            r0, q, n = self.n_input_rows, self.y_step, self.n_out
            for i in range(n):
                step, o = divmod(i, q)
                E[r0 + 2 * q * step + o, self.n_uprev + i] = -1.0
                E[r0 + 2 * q * step + q + o, self.n_uprev + i] = 1.0
        if self.has_rate:
            r0 = self.n_input_rows + 2 * self.n_out
            E[r0:r0 + self.nu, :self.nu] = np.eye(self.nu)
            E[r0 + self.nu:r0 + 2 * self.nu, :self.nu] = -np.eye(self.nu)
        return E

    def h(self, s=None) -> np.ndarray:
        """Dense h: [b_up; b_lo] per move, the output band (y_up, -y_lo), du_max per rate
        row; plus E_shift s when the run-time part s = [u_prev; f] is given."""
        hm = np.concatenate([self.b_up, self.b_lo]) if self.has_lower else self.b_up
        out = np.concatenate([np.tile(hm, self.M),
                              self._out_layout(self.y_up, -self.y_lo) if self.has_outputs
                              else np.zeros(0),
                              np.tile(self.du_max, 2 * self.M) if self.has_rate
                              else np.zeros(0)])
        if s is not None and self.n_shift:
            out = out + self.E_shift() @ np.asarray(s, float).reshape(-1)
        return out

    def rhs(self, p) -> np.ndarray:
        """h of instance ``p`` = [g; u_prev; f]."""
        return self.h(self.split(p)[1])

    def hold(self, u_prev) -> np.ndarray:
        """z holding u_prev over every move (feasible when u_prev meets the input rows)."""
        return np.tile(np.asarray(u_prev, float).reshape(-1), self.M)


__all__ = ["QpSolverSpec"]
