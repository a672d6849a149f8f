"""Render context of the dual active-set method: sizes, printed tables and kernels.

All arithmetic on the constants happens in :mod:`.model` (double precision, the float
build's values rounded there); here they are only printed (round-trip exact) and split
into lines, and the straight-line kernels' sums of :mod:`.kernels` are added.  The templates
``qp_das.h.j2`` / ``qp_das.c.j2`` substitute, and the algorithm is the static
``templates/qp_das.c``.
"""
from __future__ import annotations

from typing import Dict, List, Mapping

import numpy as np

from ...abi import QP_STATUS, info_fields
from ...literals import literals
from .kernels import kernel_context
from .model import DasModel, HUGE

#: Entries per line of the printed tables.
PER_LINE = 6


def _lines(items: List[str], per_line: int = PER_LINE) -> List[str]:
    return [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]


def _reals(values) -> List[str]:
    return _lines([f"LIT({x})" for x in literals(values)])


def _ints(values, per_line: int = 16) -> List[str]:
    return _lines([str(int(v)) for v in np.asarray(values).reshape(-1)], per_line)


def packed_index(nv: int) -> np.ndarray:
    """(nv + 1) x (nv + 1) table: packed index of slot pair (s, k), slot nv the dummy."""
    n1 = nv + 1
    return np.array([[max(s, k) * (max(s, k) + 1) // 2 + min(s, k) for s in range(n1)]
                     for k in range(n1)])


def _precision(model: DasModel, p: str) -> Dict[str, object]:
    c = model.prec[p]
    S = np.hstack([c.S, np.zeros((model.m, 1))])   # column NROW: 0 (free slots point there)
    return {
        "rounded": p == "float",
        "S": _reals(S), "Sd": _reals(c.Sd),
        "up": _reals(np.append(c.up, 0.0)), "lo": _reals(np.append(c.lo, 0.0)),
        "mid": _reals(np.append(c.mid, 0.0)), "thr": _reals(np.append(c.thr, 0.0)),
        "aval": _reals(c.aval),
        "soft": _reals(np.append(c.soft, 0.0)) if model.n_soft else [],
        "tolp0": literals([c.tolp0])[0], "tolp1": literals([c.tolp1])[0],
        "told0": literals([c.told0])[0], "told1": literals([c.told1])[0],
        "tols": literals([c.tols])[0], "tolv": literals([c.tolv])[0],
        "eps": literals([c.eps])[0],
        "tolpc": literals([c.tolpc])[0], "toldc": literals([c.toldc])[0],
    }


def solver_context(model: DasModel, counts: Mapping[str, Mapping[str, object]],
                   digest: str) -> Dict[str, object]:
    """Render context of ``model``; ``counts`` maps "double" / "float" to
    {"iterations": K} (the header's defaults), ``digest`` is printed into the comments."""
    spec = model.spec
    phases = model.phases
    return {
        "name": spec.name, "NAME": spec.name.upper(), "digest": digest,
        "nu": spec.nu, "nm": spec.M, "nv": spec.nv, "ncoil": spec.n_coil,
        "has_lower": 1 if spec.has_lower else 0, "nrow_move": spec.rows_per_move,
        "nc": spec.nc, "nrow": model.m, "nrow2": model.m2, "nnz": model.nnz,
        "npk": model.npk, "nph": len(phases),
        "phases": [{"ns": ns, "end": end} for ns, end in phases[:-1]],
        "phase_sizes": [ns for ns, _ in phases],
        "scaled": 0 if np.all(model.scale == 1.0) else 1,
        "iterations": counts["double"]["iterations"],
        "iterations_float": counts["float"]["iterations"],
        "qp_status": QP_STATUS, "info_fields": info_fields("das"),
        "acol": _ints(model.acol), "idx": _ints(packed_index(model.nsl)), "nsl": model.nsl,
        "unscale": _reals(1.0 / model.scale),
        "huge": literals([HUGE])[0], "m_h": literals([model.m_h])[0],
        "k": kernel_context(model), "nshift": model.n_shift,
        "shifted": _ints(model.shifted.astype(int)) if model.n_shift else [],
        "nuprev": spec.n_uprev, "nout": spec.n_out, "nsoft": model.n_soft,
        "du_max": literals(spec.du_max) if spec.has_rate else [],
        "du_max_lit": _reals(spec.du_max) if spec.has_rate else [],
        "d": _precision(model, "double"), "f": _precision(model, "float"),
        "wide": 1 if model.wide_refine else 0,
        **_wide_tables(model),
    }


def _wide_tables(model: DasModel) -> Dict[str, List[str]]:
    """HWH and HWL (H as float pairs) of a float build that refines wide, else empty."""
    if not model.wide_refine:
        return {"hwh": [], "hwl": []}
    hi, lo = model.hw_pair()
    return {"hwh": _reals(hi), "hwl": _reals(lo)}


__all__ = ["PER_LINE", "packed_index", "solver_context"]
