"""Render context of the interior-point method: its sizes, tolerances and printed constants.

All arithmetic on the constants happens here (in double precision, printed round-trip
exact); the templates ``qp_ipm.h.j2`` / ``qp_ipm.c.j2`` only substitute, and the
algorithm itself is the static ``templates/qp_ipm.c``.
"""
from __future__ import annotations

from typing import Dict, Mapping

import numpy as np

from .... import fixedla
from ...abi import QP_INFO_FIELDS, QP_STATUS
from ...literals import c_literal, literals
from ..spec import QpSolverSpec
from .kernels import factor_work, kernel_context


#: Machine epsilons of the two builds.
EPS = {"double": float(np.finfo(np.float64).eps), "float": float(np.finfo(np.float32).eps)}

#: Polish regularisation delta relative to the largest diagonal entry of H, and the number
#: of iterative-refinement passes, per precision (measured in certify.py runs).
POLISH_DELTA = {"double": 1e-9, "float": 1e-4}
POLISH_REFINE = {"double": 1, "float": 3}
#: Cap of lam/s in the Newton matrix (relative to max diag(H) / |Ku_j|^2): keeps the
#: Cholesky factorisation well defined once the iterate has converged.
W_MAX = {"double": 1e12, "float": 1e5}
#: Smallest centring target sigma*mu, relative to lam_scale^2 / W_MAX (below it a
#: typical active row would need lam/s above the cap).
MU_MIN = {"double": 1e-18, "float": 1e-3}
#: Polish steps of a spec that is not given them (and of a certificate that does not record
#: them, e.g. forced iteration counts).
DEFAULT_POLISH_STEPS = {"double": 8, "float": 6}
#: Polish acceptance: multipliers >= -TOL_LAM lam_scale, G z - h <= TOL_FEAS max(h).
TOL_LAM = {"double": 1e-9, "float": 1e-5}
TOL_FEAS = {"double": 1e-11, "float": 1e-5}
#: Polish acceptance: stationarity relative to |g|.
TOL_STAT = {"double": 1e-11, "float": 1e-5}
#: Polish steps that always use the full primal-dual active-set update; later steps with
#: a primal feasible candidate drop one row only (breaks cycles at degenerate vertices).
PDAS_FULL_STEPS = 3
#: Largest Cholesky work (multiply-adds) for which the unrolled kernels are the default:
#: beyond it (amb_cone M >= 4: 1,330 and more) the straight-line code outgrows a small
#: MCU's flash (M = 5 double on Cortex-M7: 76 KB against 23 KB with loops).
UNROLL_LIMIT = 1000
#: Status tolerances: stationarity relative to |g|, gap relative to |g| |h|.
TOL_DUAL = {"double": 1e-9, "float": 1e-4}
TOL_GAP = {"double": 1e-10, "float": 5e-4}


# ----------------------------------------------------------------------------- printing
def _float_safe_below(values) -> np.ndarray:
    """Largest float32 not above each value (so that float bounds never loosen a limit)."""
    v = np.asarray(values, float)
    f = v.astype(np.float32)
    f = np.where(f.astype(float) > v, np.nextafter(f, np.float32(-np.inf)), f)
    return f.astype(float)


def _precision(spec: QpSolverSpec, p: str, nnz_row: int) -> Dict[str, object]:
    """The printed bounds and tolerances of precision ``p`` (float bounds rounded inwards)."""
    h, Ku, M = spec.h(), spec.Ku, spec.M
    hmax = float(np.max(np.diag(spec.H)))
    scale_d = hmax * float(np.max(h))             # typical size of H z and g
    knorm2 = float(np.max(np.sum(Ku ** 2, axis=1)))  # largest |Ku_j|^2
    lam_scale = scale_d / knorm2 ** 0.5             # typical multiplier
    eps = EPS[p]
    bup = spec.b_up if p == "double" else _float_safe_below(spec.b_up)
    blo = spec.b_lo if (p == "double" or spec.b_lo is None) else _float_safe_below(spec.b_lo)
    delta = POLISH_DELTA[p] * hmax
    tiny = 1e-40 if p == "double" else 1e-20
    hb = np.tile(np.concatenate([bup, blo]) if blo is not None else bup, M)
    return {
        "rounded": p == "float",
        "b_up": literals(bup),
        "hb": literals(hb),
        "b_lo": literals(blo) if blo is not None else [],
        "inv_delta": c_literal(1.0 / delta),
        "refine": POLISH_REFINE[p],
        "eps_h": c_literal(eps * float(np.max(h))),
        # shrink when a + gamma * sum|Ku_ji u_i| > b: covers the rounding of a row product
        "gamma": c_literal((2 * nnz_row + 4) * eps),
        "floor": c_literal(tiny),
        "pivmin": c_literal(hmax * eps),
        "tol_lam": c_literal(TOL_LAM[p] * lam_scale),
        "tol_feas": c_literal(TOL_FEAS[p] * float(np.max(h))),
        "tol_dual": c_literal(TOL_DUAL[p] * scale_d),
        "tol_stat": c_literal(TOL_STAT[p] * scale_d),
        "tol_gap": c_literal(TOL_GAP[p] * scale_d * float(np.max(h))),
        "w_max": c_literal(W_MAX[p] * hmax / knorm2),
        "mu_min": c_literal(MU_MIN[p] * lam_scale ** 2 / (W_MAX[p] * hmax / knorm2)),
    }


def solver_context(spec: QpSolverSpec, counts: Mapping[str, Mapping[str, object]],
                   digest: str) -> Dict[str, object]:
    """Render context: sizes, names and printed constant arrays (no arithmetic left).

    ``counts`` maps "double" / "float" to {"iterations": k, "polish_steps": s} (the values
    printed as the header's defaults); ``digest`` is printed into the file comments.
    """
    nu, nv, M, Ku = spec.nu, spec.nv, spec.M, spec.Ku
    G, h, H = spec.G(), spec.h(), spec.H
    # Initial point (CVXOPT's): z0 = (H + G'G)^-1 (G'h - g) = Z0C - AINV g.
    ainv = fixedla.spd_inverse(H + fixedla.matmul(G.T, G))   # the same bits on every CPU
    z0c = fixedla.matmul(ainv, fixedla.matmul(G.T, h))
    # Sparse Ku (row-major triplets) and the products Ku_jp Ku_jq (p >= q) of Ku' W Ku.
    ku = [(j, p, Ku[j, p]) for j in range(spec.n_coil) for p in range(nu) if Ku[j, p] != 0.0]
    nnz_row = int(np.max(np.sum(Ku != 0.0, axis=1)))
    m_h = float(fixedla.eigvalsh(H)[0])
    hmax = float(np.max(np.diag(H)))
    prec = {p: _precision(spec, p, nnz_row) for p in ("double", "float")}
    return {
        "name": spec.name,
        "NAME": spec.name.upper(),
        "digest": digest,
        "nu": nu, "nm": M, "nv": nv, "ncoil": spec.n_coil,
        "has_lower": 1 if spec.has_lower else 0,
        "nrow_move": spec.rows_per_move, "nc": spec.nc,
        "iterations": counts["double"]["iterations"],
        "iterations_float": counts["float"]["iterations"],
        "polish_steps": counts["double"]["polish_steps"],
        "polish_steps_float": counts["float"]["polish_steps"],
        "qp_status": QP_STATUS, "info_fields": QP_INFO_FIELDS,
        "pdas_c": c_literal(hmax / float(np.max(h))),
        "pdas_full_steps": PDAS_FULL_STEPS,
        "merit_rp": c_literal(hmax * float(np.max(h)) / float(np.max(np.sum(Ku ** 2, axis=1))) ** 0.5),
        "merit_rd": c_literal(float(np.max(h))),
        "H": [literals(row) for row in H],
        "ainv": [literals(row) for row in ainv],
        "z0c": literals(z0c),
        "ku_nnz": len(ku),
        "ku_row": [str(j) for j, _, _ in ku], "ku_col": [str(p) for _, p, _ in ku],
        "ku_val": [c_literal(v) for _, _, v in ku],
        **kernel_context(H, Ku, M, spec.has_lower),
        "unroll": 1 if factor_work(nv) <= UNROLL_LIMIT else 0, "unroll_limit": UNROLL_LIMIT,
        "m_h": c_literal(m_h),
        "d": prec["double"], "f": prec["float"],
    }


