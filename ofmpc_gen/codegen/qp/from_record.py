"""The QP data of a design record (:class:`~.spec.QpSolverSpec`): its input, rate and output
rows checked against what the generated solvers implement, and the inputs measured in the
QP's units (:func:`ofmpc_gen.design.region.qp_input_scale`)."""
from __future__ import annotations

import weakref
from dataclasses import replace
from typing import Optional

import numpy as np

from ...design.region import qp_input_scale
from ...errors import DesignError
from .spec import QpSolverSpec


#: The specs built, per record (frozen) and name: one generate asks for them a dozen times.
_SPECS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def spec_from_record(record, *, name: Optional[str] = None) -> QpSolverSpec:
    """The solver data of a :class:`~ofmpc_gen.design.DesignRecord` (built once per record
    and name; the record and the spec are frozen).

    Raises
    ------
    DesignError
        When the design's QP is not the per-move input rows (with rate and output rows) the
        solvers implement, or has no input limits at all.
    """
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
    du = record.options.du_max
    qp = record.qp
    G, h = np.asarray(qp.G, float), np.asarray(qp.h, float).reshape(-1)
    spec = QpSolverSpec(name=name, H=np.asarray(qp.H, float),
                        Ku=np.asarray(lim.A, float), b_up=lim.up, b_lo=lim.lo,
                        M=int(record.M),
                        du_max=None if du is None else np.broadcast_to(
                            np.asarray(du, float), (lim.A.shape[1],)),
                        **_output_part(record, G, h))
    E = np.asarray(qp.E)
    if E.size and np.any(E != 0.0):
        # theta = [xhat; dhat; u_t; u_prev]: outside the output rows only u_prev may move
        # the bounds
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
    return _scaled(spec, qp_input_scale(record))


def _scaled(spec: QpSolverSpec, s: np.ndarray) -> QpSolverSpec:
    """``spec`` with input i measured in units of s_i (z = S z~): H~ = S H S, du_max / s
    (the rate rows keep their +-1 pattern), Gy S, and the input rows Ku S with each row
    and its bounds divided by the power of two nearest its largest entry (a limit of one
    input stays a unit row, its bound in the QP's units)."""
    if np.all(s == 1.0):
        return spec
    z = np.tile(s, spec.M)
    Ku = spec.Ku * s[None, :]
    r = 2.0 ** np.round(np.log2(np.abs(Ku).max(axis=1)))
    out = {"H": z[:, None] * spec.H * z[None, :], "Ku": Ku / r[:, None],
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
    if o.y_min is None or o.y_max is None:
        raise DesignError("y_min" if o.y_min is None else "y_max",
                          "the generated controller's output rows are two-sided: give both "
                          "y_min and y_max (a far bound for the side that does not matter)")
    q = record.model.ny
    plus = record.qp.plus_rows(q)
    soft = np.asarray(record.qp.soft_rows, float)
    return {"Gy": G[plus], "y_up": h[plus], "y_lo": -h[plus + q], "y_soft": soft[plus],
            "y_step": q}


__all__ = ["spec_from_record"]
