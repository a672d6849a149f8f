"""The command of a period whose QP ended NOT_CONVERGED: defined, feasible, no worse.

When the fixed schedule cannot certify its answer, ``<name>_step`` does not pass the
solver's last iterate on as it is.  It builds a second feasible plan, the unconstrained
minimiser z* = -H^-1 g with each move shrunk toward u = 0 into its limits (what a
saturated linear controller would command; u = 0, the operating point, is strictly
inside), and keeps whichever of the two plans has the lower QP cost 0.5 z'Hz + g'z.
Both are inside the limits, so the command is feasible; its cost is at most the cost of
either, so it is never worse for the QP than the last iterate, and never worse than
"clipped LQ".

Why this rule (``docs/generated-c.md``, measured on the certification run of amb_cone
with the das solver cut to K = 2 / 4 / 8 iterations to force failures): the last iterate
alone let the peak deviation grow from 0.41 to 0.48-0.50 of the air gap at K = 2-4; the
previous period's plan shifted lost the rotor within 25 periods (amb_1dof: 100); the
projected unconstrained plan and the lower-cost choice kept the exact solution's peak at
every K, the lower-cost choice with the lower RMS (at K = 8 the last iterate alone was
1 % lower in RMS, its peak the same).

Arithmetic: with H = L L' (Cholesky, lower), z* comes from two triangular solves with the
reciprocals of diag(L) stored (no division), and the cost comparison uses
cost(z) - cost(z*) = |L'(z - z*)|^2 / 2, so the one matrix stored is L (packed rows,
NV (NV + 1) / 2 numbers).  The shrink keeps a rounding margin as the das solver's does:
a row counts |Ku| |u| times (NU + 2) units in the last place, so the shrunk move meets
its limits in the build's precision.
"""
from __future__ import annotations

from typing import List, Optional

import numpy as np

from .. import fixedla
from ..design.limits import shrink_plan
from .literals import c_literal
from .qp.spec import QpSolverSpec


def fallback_plan(spec: QpSolverSpec, g: np.ndarray, z: np.ndarray,
                  eps: float = float(np.finfo(np.float64).eps),
                  u_prev: Optional[np.ndarray] = None) -> np.ndarray:
    """The plan ``<name>_step`` uses when the QP returned ``z`` with NOT_CONVERGED (the
    Python statement of the C, float64): the lower-cost of ``z`` and the shrunk
    unconstrained minimiser (``u_prev``: the previous input, with rate rows)."""
    H = np.asarray(spec.H, float)
    zs = -np.linalg.solve(H, np.asarray(g, float))
    zb = shrink_plan(spec.Ku, spec.b_up, spec.b_lo, zs, eps, spec.du_max, u_prev)
    L = np.linalg.cholesky(H)
    cb = float(np.sum((L.T @ (zb - zs)) ** 2))
    cz = float(np.sum((L.T @ (np.asarray(z, float) - zs)) ** 2))
    return zb if cb < cz else np.array(z, float)


def _packed(L: np.ndarray) -> List[float]:
    return [float(L[i, j]) for i in range(L.shape[0]) for j in range(i + 1)]


def _array(name: str, doc: str, values, per_line: int = 4) -> dict:
    """One constant array of the fallback's C: its name, comment, size and the literals
    ``per_line`` to a line (``templates/fallback.c.j2`` writes it)."""
    items = [f"LIT({c_literal(float(v))})" for v in values]
    return {"name": name, "doc": doc, "size": len(values),
            "lines": [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]}


def fallback_code(spec: QpSolverSpec, NAME: str, unit: str = "input units", *,
                  plan: bool = True) -> str:
    """The C of the fallback for ``templates/controller.c.j2`` (``templates/fallback.c.j2``
    with this design's numbers): the limits, ``fb_shrink(z, moves)`` and, with ``plan``,
    H's factor and ``fallback(g, z)`` (the PID controller needs the shrink only)."""
    from .env import render
    lo: Optional[np.ndarray] = spec.b_lo
    arrays = []
    if plan:
        L = fixedla.cholesky(spec.H)       # the same bits on every CPU
        arrays += [
            _array("FB_L", "H = L L' (Cholesky of the QP Hessian), packed rows of the lower "
                           "triangle", _packed(L)),
            _array("FB_LDINV", "1 / diag(L)", [1.0 / float(v) for v in np.diag(L)])]
    arrays += [
        _array("FB_KU", "rows of one move, Ku (row-major, NCOIL x NU)",
               [float(v) for v in spec.Ku.ravel()]),
        _array("FB_UP", f"Ku du <= FB_UP per move [{unit}]", [float(v) for v in spec.b_up]),
    ]
    if lo is not None:
        arrays.append(_array("FB_LO", f"-Ku du <= FB_LO per move [{unit}]",
                             [float(v) for v in lo]))
    rate = bool(spec.has_rate)
    du = _array("FB_DU", f"rate limit |u_k - u_(k-1)| <= FB_DU [{unit} per period]",
                [float(v) for v in spec.du_max]) if rate else None
    toward = ("toward the move before it (u_prev before move 0) into its limits and rate "
              "limits" if rate else "toward u = 0 into its\n * limits")
    return render("fallback.c.j2", {"arrays": arrays, "du": du, "rate": rate, "plan": plan,
                                    "lower": lo is not None, "ncoil": spec.Ku.shape[0],
                                    "NAME": NAME, "toward": toward})


__all__ = ["fallback_code", "fallback_plan"]
