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


def _array(name: str, doc: str, values, per_line: int = 4) -> str:
    items = [f"LIT({c_literal(v)})" for v in values]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    body = ",\n    ".join(lines)
    return f"/* {doc} */\nstatic const real_t {name}[{len(values)}] = {{\n    {body}\n}};\n"


def fallback_code(spec: QpSolverSpec, NAME: str, unit: str = "input units", *,
                  plan: bool = True) -> str:
    """The C of the fallback for ``templates/controller.c.j2``: the limits, ``fb_shrink(z,
    moves)`` and, with ``plan``, H's factor and ``fallback(g, z)`` (the PID controller
    needs the shrink only)."""
    lo: Optional[np.ndarray] = spec.b_lo
    parts = []
    if plan:
        L = fixedla.cholesky(spec.H)       # the same bits on every CPU
        parts += [
            _array("FB_L", "H = L L' (Cholesky of the QP Hessian), packed rows of the lower "
                           "triangle", _packed(L)),
            _array("FB_LDINV", "1 / diag(L)", [1.0 / float(v) for v in np.diag(L)])]
    parts += [
        _array("FB_KU", "rows of one move, Ku (row-major, NCOIL x NU)",
               [float(v) for v in spec.Ku.ravel()]),
        _array("FB_UP", f"Ku du <= FB_UP per move [{unit}]", [float(v) for v in spec.b_up]),
    ]
    if lo is not None:
        parts.append(_array("FB_LO", f"-Ku du <= FB_LO per move [{unit}]",
                            [float(v) for v in lo]))
    shrink = _C_SHRINK.replace("@LOWER@", "1" if lo is not None else "0") \
        .replace("@NCOIL@", str(spec.Ku.shape[0])).replace("@NAME@", NAME)
    if spec.has_rate and plan:   # the plan shrinks toward the move before: no fb_shrink
        shrink = shrink[:shrink.index("/* each move t u")]
    parts.append(shrink)
    if spec.has_rate and plan:
        parts += [_array("FB_DU", f"rate limit |u_k - u_(k-1)| <= FB_DU [{unit} per period]",
                         [float(v) for v in spec.du_max]), _C_SHRINK_RATE]
    if plan:
        rate = spec.has_rate
        parts.append(_C_PLAN.replace("@UPREV@", ", const real_t *u_prev" if rate else "")
                     .replace("@SHRINK@", "fb_shrink_rate(zb, u_prev, NM)" if rate
                              else "fb_shrink(zb, NM)")
                     .replace("@TOWARD@", "toward the move before it (u_prev before move 0) "
                              "into its limits and rate limits" if rate
                              else "toward u = 0 into its\n * limits"))
    return "\n".join(parts)


_C_SHRINK = r"""/* ---- the input limits of one move and the shrink into them (codegen/fallback.py) */
#define FB_NCOIL @NCOIL@
#ifdef @NAME@_USE_FLOAT
#define FB_EPS LIT(1.1920928955078125e-07)   /* FLT_EPSILON */
#else
#define FB_EPS LIT(2.220446049250313e-16)    /* DBL_EPSILON */
#endif
#define FB_LOWER @LOWER@   /* 1: the rows have lower bounds */

/* each move t u with the largest t in (0, 1] inside its rows (u = 0 is inside) */
static void fb_shrink(real_t *z, int moves)
{
    const real_t gam = ((real_t)NU + LIT(2)) * FB_EPS;
    int k, j, i;
    for (k = 0; k < moves; ++k) {
        real_t *u = z + k * NU;
        real_t t = LIT(1);
        for (j = 0; j < FB_NCOIL; ++j) {
            real_t a = LIT(0), aa = LIT(0), hi, lo;
            for (i = 0; i < NU; ++i) {
                real_t kv = FB_KU[j * NU + i];
                a += kv * u[i];
                aa += ((kv < LIT(0)) ? -kv : kv) * ((u[i] < LIT(0)) ? -u[i] : u[i]);
            }
            hi = a + gam * aa;
            lo = -a + gam * aa;
            t = (hi * t > FB_UP[j]) ? FB_UP[j] / hi : t;
#if FB_LOWER
            t = (lo * t > FB_LO[j]) ? FB_LO[j] / lo : t;
#else
            (void)lo;
#endif
        }
        for (i = 0; i < NU; ++i) {
            u[i] = t * u[i];
        }
    }
}

"""

_C_SHRINK_RATE = r"""/* each move base + t (u - base), base the move before (u_prev before move 0), with
 * the largest t in [0, 1] inside its rows and within FB_DU of base (base meets them) */
static void fb_shrink_rate(real_t *z, const real_t *u_prev, int moves)
{
    const real_t gam = ((real_t)NU + LIT(2)) * FB_EPS;
    int k, j, i;
    for (k = 0; k < moves; ++k) {
        real_t *u = z + k * NU;
        const real_t *base = (k == 0) ? u_prev : z + (k - 1) * NU;
        real_t t = LIT(1);
        for (j = 0; j < FB_NCOIL; ++j) {
            real_t a = LIT(0), ab = LIT(0), aa = LIT(0), room;
            for (i = 0; i < NU; ++i) {
                real_t kv = FB_KU[j * NU + i];
                a += kv * (u[i] - base[i]);
                ab += kv * base[i];
                aa += ((kv < LIT(0)) ? -kv : kv) * (((u[i] < LIT(0)) ? -u[i] : u[i])
                                                    + ((base[i] < LIT(0)) ? -base[i] : base[i]));
            }
            room = FB_UP[j] - ab - gam * aa;
            t = (a * t > room) ? room / a : t;
#if FB_LOWER
            room = FB_LO[j] + ab - gam * aa;
            t = (-a * t > room) ? room / -a : t;
#endif
        }
        for (i = 0; i < NU; ++i) {
            real_t d = u[i] - base[i];
            d = (d < LIT(0)) ? -d : d;
            t = (d * t > FB_DU[i]) ? FB_DU[i] / d : t;
        }
        t = (t > LIT(0)) ? t : LIT(0);
        for (i = 0; i < NU; ++i) {
            u[i] = base[i] + t * (u[i] - base[i]);
        }
    }
}

"""

_C_PLAN = r"""/* ---- the command after NOT_CONVERGED (ofmpc_gen/codegen/fallback.py) -----------
 * The solver's z is feasible but not certified.  The second candidate is the
 * unconstrained minimiser zs = -H^-1 g with every move shrunk @TOWARD@; the one of lower QP cost is kept.  Runs only in a NOT_CONVERGED period:
 * about 2 NV^2 multiply-adds and at most NM NCOIL divisions more than a certified step. */
/* L(i, j) of the packed lower triangle */
#define FB_LIJ(i, j) FB_L[((i) * ((i) + 1)) / 2 + (j)]

/* zs = -H^-1 g: L w = -g, then L' zs = w (the unconstrained minimiser of the QP). */
static void fb_unconstrained(const real_t *g, real_t *zs)
{
    int i, j;
    for (i = 0; i < NV; ++i) {
        real_t s = -g[i];
        for (j = 0; j < i; ++j) {
            s -= FB_LIJ(i, j) * zs[j];
        }
        zs[i] = s * FB_LDINV[i];
    }
    for (i = NV - 1; i >= 0; --i) {
        real_t s = zs[i];
        for (j = i + 1; j < NV; ++j) {
            s -= FB_LIJ(j, i) * zs[j];
        }
        zs[i] = s * FB_LDINV[i];
    }
}

/* 2 (cost(z) - cost(zs)) = |L'(z - zs)|^2 */
static real_t fb_excess(const real_t *z, const real_t *zs)
{
    real_t c = LIT(0);
    int i, j;
    for (j = 0; j < NV; ++j) {
        real_t s = LIT(0);
        for (i = j; i < NV; ++i) {
            s += FB_LIJ(i, j) * (z[i] - zs[i]);
        }
        c += s * s;
    }
    return c;
}

/* NOT_CONVERGED: z (feasible) or the shrunk unconstrained plan, whichever costs less */
static void fallback(const real_t *g@UPREV@, real_t *z)
{
    real_t zs[NV], zb[NV];
    int i;
    for (i = 0; i < NV; ++i) {   /* defined before the substitutions read back */
        zs[i] = LIT(0);
    }
    fb_unconstrained(g, zs);
    for (i = 0; i < NV; ++i) {
        zb[i] = zs[i];
    }
    @SHRINK@;
    if (all_finite(zb, NV) && fb_excess(zb, zs) < fb_excess(z, zs)) {
        for (i = 0; i < NV; ++i) {
            z[i] = zb[i];
        }
    }
}
"""
