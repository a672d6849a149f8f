"""The QP a generated solver solves every period, as constant data.

    minimise 1/2 z'Hz + g'z   subject to   G z <= h,

with z = [du_0; ...; du_{M-1}] (inputs as deviations from the operating point),
G = kron(I_M, [Ku; -Ku]) (lower rows only when every row has a lower bound) and
h = [b_up; b_lo] per move.  The rows are the design's input limits: coil currents
(Ku, b_up = i_max - i0, b_lo = i0 - i_min) and/or per-input limits (rows I).

An input far from size 1 (a heater in W, a force in kN) is measured in a power-of-two unit
near its size (``u_scale``, :func:`ofmpc_gen.design.region.qp_input_scale`; the data below
in that unit, :func:`spec_from_record`); ``<name>_qp_solve`` scales on the way in and out.

With a rate limit ``du_max`` (eq. 2.23) the rows |u_k - u_{k-1}| <= du_max follow, move by
move (``+D_k`` then ``-D_k``), with u_{-1} = u_prev, the previous period's input: their
right-hand side moves with it, h(s) = h + E_s s with s = u_prev; holding u_prev is always
feasible.

With output limits (``y_min`` / ``y_max``) the input rows are followed by the output rows,
per constrained prediction step k the rows ``+Gy_k`` (y_max) then ``-Gy_k`` (y_min), whose
right-hand side is the band less the prediction's free response f (the part of y_k that z
does not move: it depends on the state estimate, the disturbance and the targets):
``Gy z <= y_up - f``, ``-Gy z <= f - y_lo``, *soft* (a violation s costs |s|^2 / (2 delta),
:func:`ofmpc_gen.design.exact_qp.soften`).  An instance of the QP is p = [g; u_prev; f]
(:attr:`QpSolverSpec.n_param`; each part where it exists).  :class:`QpSolverSpec`
validates this data once; every QP method reads it.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from ...design.region import qp_input_scale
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

    def to_qp(self, p) -> np.ndarray:
        """Instances (rows) in the design's units -> the QP's, exactly: g times
        :attr:`z_scale`, u_prev / s, the free responses as they are."""
        s = np.ones(self.nu) if self.u_scale is None else self.u_scale
        return np.asarray(p, float) * np.concatenate(
            [self.z_scale, 1.0 / s if self.has_rate else np.zeros(0), np.ones(self.n_out)])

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


#: The specs built, per record (frozen) and name: one generate asks for them a dozen times.
_SPECS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def spec_from_record(record, *, name: Optional[str] = None) -> QpSolverSpec:
    """The solver data of a :class:`~ofmpc_gen.design.DesignRecord`, in the QP's input
    units (built once per record and name; the record and the spec are frozen).  A
    DesignError when the design's QP is not the per-move input rows (with rate and output
    rows) the solvers implement, or has no input limits at all."""
    known = _SPECS.setdefault(record, {})
    key = name or record.name
    if key not in known:
        known[key] = _build_spec(record, key)
    return known[key]


def _build_spec(record, name: str) -> QpSolverSpec:
    """:func:`spec_from_record`'s work."""
    lim = record.limits
    if lim is None:
        raise DesignError("u_max", "the generated QP solver needs input limits: a coil map, "
                                   "or u_min and u_max")
    du = record.options.constraints.du_max
    qp = record.qp
    G, h = np.asarray(qp.G, float), np.asarray(qp.h, float).reshape(-1)
    du = None if du is None else np.broadcast_to(np.asarray(du, float), (lim.A.shape[1],))
    # the rows checked in the design's units; H (placeholder here) in the QP's
    spec = QpSolverSpec(name=name, H=np.eye(qp.nv), Ku=np.asarray(lim.A, float),
                        b_up=lim.up, b_lo=lim.lo, M=int(record.M), du_max=du,
                        **_output_part(record, G, h))
    E = np.asarray(qp.E)
    if E.size and np.any(E != 0.0):
        # theta = [xhat; dhat; u_t; u_prev]: only u_prev moves bounds outside the output rows
        a, b = qp.y_rows
        rest = np.delete(E, np.arange(a, b), axis=0)
        Es = np.delete(spec.E_shift()[:, :spec.n_uprev], np.arange(a, b), axis=0)
        nth = E.shape[1]
        if np.any(rest[:, :nth - spec.n_uprev]) \
                or not np.array_equal(rest[:, nth - spec.n_uprev:], Es):
            raise DesignError("qp", "the generated solver's bounds may move with the last "
                                    "input (du_max) and the free response (y_min / y_max) "
                                    "only")
    if G.shape != (spec.nc, spec.nv) or not np.array_equal(G, spec.G()) \
            or not np.array_equal(h, spec.h()):
        raise DesignError("qp", "the design's G, h are not the per-move input rows "
                                "kron(I_M, [Ku; -Ku]), [b_up; b_lo] (and output and rate "
                                "rows) the generated solver implements")
    return in_qp_units(spec, qp_input_scale(record), np.asarray(qp.H, float))


def in_qp_units(spec: QpSolverSpec, s: np.ndarray, H: np.ndarray) -> QpSolverSpec:
    """``spec`` (its rows in the design's units) with Hessian ``H`` of the design's and
    input i in units of s_i (z = S z~): S H S (checked there: a conditioning verdict in
    the QP's units), du_max / s, Gy S, and the rows Ku S, each with its bounds divided by
    the power of two nearest its largest entry."""
    if np.all(s == 1.0):
        return replace(spec, H=H)
    z = np.tile(s, spec.M)
    Ku = spec.Ku * s[None, :]
    r = 2.0 ** np.round(np.log2(np.abs(Ku).max(axis=1)))
    out = {"H": z[:, None] * H * z[None, :], "Ku": Ku / r[:, None],
           "b_up": spec.b_up / r, "b_lo": None if spec.b_lo is None else spec.b_lo / r,
           "du_max": None if spec.du_max is None else spec.du_max / s,
           "Gy": None if spec.Gy is None else spec.Gy * z[None, :]}
    return replace(spec, u_scale=s, **out)


def _output_part(record, G: np.ndarray, h: np.ndarray) -> dict:
    """The spec's output fields (Gy, y_up, y_lo, y_soft, y_step) of the record's output
    rows; DesignError when only one side of the band is given."""
    if record.qp.y_rows == (0, 0):
        return {}
    o = record.options
    if o.constraints.y_min is None or o.constraints.y_max is None:
        raise DesignError("y_min" if o.constraints.y_min is None else "y_max",
                          "the generated controller's output rows are two-sided: give both "
                          "y_min and y_max (a far bound for the side that does not matter)")
    q = record.model.ny
    plus = record.qp.plus_rows(q)
    soft = np.asarray(record.qp.soft_rows, float)
    return {"Gy": G[plus], "y_up": h[plus], "y_lo": -h[plus + q], "y_soft": soft[plus],
            "y_step": q}


__all__ = ["QpSolverSpec", "in_qp_units", "spec_from_record"]
