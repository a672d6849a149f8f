/* qp_ipm.c -- the fixed-iteration interior-point QP algorithm of ofmpc_gen (static C).
 *
 * Copied verbatim into every generated folder as <name>_qp_ipm.inc and included by the
 * generated <name>_qp.c, which defines first, for its own problem:
 *   types and names   real_t, LIT(x), QP_WORK, QP_INFO, QP_SOLVE, QP_WORK_SIZE,
 *                     QP_OK, QP_NOT_CONVERGED, QP_BAD_INPUT, QP_POLISH
 *   sizes             NU, NM, NV, NCOIL, NROWM, NC, HAS_LOWER, KU_NNZ, UNROLL
 *   schedule          ITERATIONS, POLISH_STEPS, PDAS_FULL_STEPS
 *   constants         QP_H, AINV, Z0C, HB, B_UP, B_LO, KU_ROW, KU_COL, KU_VAL and the
 *                     scalar tolerances (EPS_H, GAMMA, FLOOR, PIVMIN, TOL_*, W_MAX, MU_MIN,
 *                     INV_DELTA, N_REFINE, STEP_FRACTION, MERIT_RP, MERIT_RD, PDAS_C,
 *                     PDAS_TIE, M_H, REAL_MAX, QP_SQRT)
 *   kernels           g_mul, gt_mul (products with G, G'), and with UNROLL the unrolled
 *                     newton_factor / newton_solve, without it the blk_* block kernels
 * (all written per design into that file). Everything here is static: the only exported symbols
 * are QP_SOLVE and QP_WORK_SIZE, which the generated file names with its prefix.
 *
 * QP: minimise 1/2 z'Hz + g'z s.t. G z + s = h, s >= 0, multipliers lam >= 0.
 * Row r of move k, coil j: upper r = k*NROWM + j        (Ku u_k <= i_max - i0),
 *                          lower r = k*NROWM + NCOIL + j (-Ku u_k <= i0 - i_min).
 * Newton matrix H + G' W G: G' W G is block diagonal, block k = Ku' diag(w_up + w_lo) Ku.
 */
#ifndef QP_SOLVE
#error "qp_ipm.c is included by a generated <name>_qp.c, which defines its names and data"
#endif

size_t QP_WORK_SIZE(void)
{
    return sizeof(QP_WORK);
}

/* out = H z (overwrites out); column form, so that the inner loop vectorises */
static void h_mul(const real_t *restrict z, real_t *restrict out)
{
    int i, j;
    for (i = 0; i < NV; ++i) {
        out[i] = LIT(0);
    }
    for (j = 0; j < NV; ++j) {
        const real_t zj = z[j];
        for (i = 0; i < NV; ++i) {
            out[i] += QP_H[j * NV + i] * zj;
        }
    }
}

/* wc = per coil, the weight of its upper plus lower row, for every move */
static void coil_weights(const real_t *w, real_t *wc)
{
    int k, j;
    for (k = 0; k < NM; ++k) {
        for (j = 0; j < NCOIL; ++j) {
#if HAS_LOWER
            wc[k * NCOIL + j] = w[k * NROWM + j] + w[k * NROWM + NCOIL + j];
#else
            wc[k * NCOIL + j] = w[k * NROWM + j];
#endif
        }
    }
}

/* L L' = H + G' diag(w) G, kinv = 1/diag(L): the generated straight-line factorisation
 * (UNROLL), or loops over moves calling the generated NU x NU block kernels. */
#if UNROLL
static void newton_factor(real_t *L, real_t *kinv, const real_t *w)
{
    real_t wc[NM * NCOIL];
    coil_weights(w, wc);
    factor_unrolled(L, kinv, wc);
}

/* x = (L L')^-1 x in place */
static void newton_solve(const real_t *L, const real_t *kinv, real_t *x)
{
    solve_unrolled(L, kinv, x);
}
#else
/* L L' = H + G' diag(w) G by NU x NU blocks (lower blocks of the row-major K), block
 * kinv = 1/diag(L). Loops over moves, straight-line block kernels. */
static void newton_factor(real_t *restrict L, real_t *restrict kinv, const real_t *restrict w)
{
    int i, j, m, p;
    real_t wc[NM * NCOIL];
    coil_weights(w, wc);
    for (i = 0; i < NV; ++i) {
        for (p = 0; p < (i / NU + 1) * NU; ++p) {
            L[i * NV + p] = QP_H[i * NV + p];
        }
    }
    for (i = 0; i < NM; ++i) {
        real_t *lii = L + (i * NU) * NV + i * NU;
        for (j = 0; j < i; ++j) {
            real_t *lij = L + (i * NU) * NV + j * NU;
            for (m = 0; m < j; ++m) {
                blk_gemm(lij, L + (i * NU) * NV + m * NU, L + (j * NU) * NV + m * NU);
            }
            blk_trsm(lij, L + (j * NU) * NV + j * NU, kinv + j * NU);
        }
        blk_addw(lii, wc + i * NCOIL);
        for (m = 0; m < i; ++m) {
            blk_syrk(lii, L + (i * NU) * NV + m * NU);
        }
        blk_potrf(lii, kinv + i * NU);
    }
}

/* x = (L L')^-1 x in place, by blocks */
static void newton_solve(const real_t *restrict L, const real_t *restrict kinv, real_t *restrict x)
{
    int i, j;
    for (i = 0; i < NM; ++i) {
        for (j = 0; j < i; ++j) {
            blk_gemv(x + i * NU, L + (i * NU) * NV + j * NU, x + j * NU);
        }
        blk_trsv(L + (i * NU) * NV + i * NU, kinv + i * NU, x + i * NU);
    }
    for (i = NM - 1; i >= 0; --i) {
        for (j = i + 1; j < NM; ++j) {
            blk_gemv_t(x + i * NU, L + (j * NU) * NV + i * NU, x + j * NU);
        }
        blk_trsv_t(L + (i * NU) * NV + i * NU, kinv + i * NU, x + i * NU);
    }
}
#endif

/* z = Z0C - AINV g: the initial point (column form) */
static void init_point(const real_t *restrict g, real_t *restrict z)
{
    int i, j;
    for (i = 0; i < NV; ++i) {
        z[i] = Z0C[i];
    }
    for (j = 0; j < NV; ++j) {
        const real_t gj = g[j];
        for (i = 0; i < NV; ++i) {
            z[i] -= AINV[j * NV + i] * gj;
        }
    }
}

/* Largest a in (0, 1] with s + a ds >= 0 and l + a dl >= 0. */
static real_t max_step(const real_t *s, const real_t *ds, const real_t *l, const real_t *dl)
{
    real_t a = LIT(1);
    int r;
    for (r = 0; r < NC; ++r) {
        if (ds[r] * a < -s[r]) {
            a = -s[r] / ds[r];
        }
        if (dl[r] * a < -l[r]) {
            a = -l[r] / dl[r];
        }
    }
    return a;
}

/* From dz: ds = -rp - G dz, dlam = w (G dz + rp) + v. */
static void directions(QP_WORK *ws)
{
    int r;
    g_mul(ws->dz, ws->gz);
    for (r = 0; r < NC; ++r) {
        ws->ds[r] = -ws->rp[r] - ws->gz[r];
        ws->dlam[r] = ws->w[r] * (ws->gz[r] + ws->rp[r]) + ws->v[r];
    }
}

/* dz = (H + G'WG)^-1 (-rd - G'(w rp + v)) with the current factorisation. */
static void newton_direction(QP_WORK *ws)
{
    int i, r;
    for (r = 0; r < NC; ++r) {
        ws->gz[r] = ws->w[r] * ws->rp[r] + ws->v[r];
    }
    gt_mul(ws->gz, ws->dz);
    for (i = 0; i < NV; ++i) {
        ws->dz[i] = -ws->rd[i] - ws->dz[i];
    }
    newton_solve(ws->K, ws->kinv, ws->dz);
    directions(ws);
}

#if QP_POLISH
/* Equality QP on the set A = {w > 0}: N_REFINE passes of iterative refinement of its
 * KKT system, each solved with the regularised matrix H + G_A' G_A / delta, started
 * from (ws->zp, ws->lp); dependent active rows keep multipliers near the start.
 * Expects and keeps ws->gz = G zp and ws->rhs = H zp. Returns 1 if (zp, lp) is primal
 * and dual feasible and stationary within TOL_FEAS, TOL_LAM, TOL_STAT. */
static int eqp_solve(QP_WORK *ws, const real_t *g)
{
    int i, r, it, ok = 1;
    newton_factor(ws->K, ws->kinv, ws->w);
    for (it = 0; it < N_REFINE; ++it) {
        /* r2 = h_A - G_A zp (in v); r1 = -g - H zp - G'(lp - W r2) (in dz) */
        for (r = 0; r < NC; ++r) {
            ws->v[r] = (ws->w[r] > LIT(0)) ? HB[r] - ws->gz[r] : LIT(0);
            ws->rp[r] = ws->lp[r] - ws->w[r] * ws->v[r];
        }
        gt_mul(ws->rp, ws->rd);
        for (i = 0; i < NV; ++i) {
            ws->dz[i] = -g[i] - ws->rhs[i] - ws->rd[i];
        }
        newton_solve(ws->K, ws->kinv, ws->dz);
        g_mul(ws->dz, ws->rp);
        for (i = 0; i < NV; ++i) {
            ws->zp[i] += ws->dz[i];
        }
        for (r = 0; r < NC; ++r) {
            ws->lp[r] += ws->w[r] * (ws->rp[r] - ws->v[r]);
            ws->gz[r] += ws->rp[r];
        }
        h_mul(ws->zp, ws->rhs);
    }
    /* written so that a NaN anywhere rejects the candidate */
    for (r = 0; r < NC; ++r) {
        if (!(ws->lp[r] >= -TOL_LAM && ws->gz[r] - HB[r] <= TOL_FEAS)) {
            ok = 0;
        }
    }
    gt_mul(ws->lp, ws->rd);
    for (i = 0; i < NV; ++i) {
        real_t t = ws->rhs[i] + g[i] + ws->rd[i];
        if (!(t <= TOL_STAT && -t <= TOL_STAT)) {
            ok = 0;
        }
    }
    return ok;
}

/* Next active set after polish step `step` (0-based). The first PDAS_FULL_STEPS steps,
 * and any primal infeasible candidate: the primal-dual active-set rule
 * A = {lp + PDAS_C (G zp - h) > 0} (adds violated rows, drops negative multipliers).
 * Later, a primal feasible candidate (only its multipliers fail) drops just the row with
 * the most negative multiplier: at a degenerate vertex (dependent active rows) the
 * multipliers are not unique, and dropping every negative one at once can cycle (seen on
 * amb_cone M = 5: a 4-step cycle, 1 of 10,000 instances). Depends only on the step
 * index, not on POLISH_STEPS, so a shorter polish is a prefix of a longer one. */
static void pdas_update(QP_WORK *ws, int step)
{
    int r, worst = -1, single = step >= PDAS_FULL_STEPS;  /* single drop if feasible */
    real_t lmin = -TOL_LAM;
    for (r = 0; r < NC; ++r) {
        if (!(ws->gz[r] - HB[r] <= TOL_FEAS)) {
            single = 0;
        }
        if (ws->w[r] > LIT(0) && ws->lp[r] < lmin) {
            lmin = ws->lp[r];
            worst = r;
        }
    }
    for (r = 0; r < NC; ++r) {
        /* ties (a tight row with a zero multiplier) leave the set, whatever the rounding */
        int act = single ? (ws->w[r] > LIT(0) && r != worst)
                           : (ws->lp[r] + PDAS_C * (ws->gz[r] - HB[r]) > PDAS_TIE);
        ws->w[r] = act ? INV_DELTA : LIT(0);
        ws->lp[r] = (act && ws->lp[r] > LIT(0)) ? ws->lp[r] : LIT(0);
    }
}

/* Active-set polish: A = {lam > s} of the last interior-point iterate, then
 * POLISH_STEPS - 1 primal-dual active-set updates A = {lp + PDAS_C (G zp - h) > 0}
 * (they add violated rows and drop negative multipliers, which resolves nearly
 * degenerate rows the interior point cannot tell apart). All steps always run
 * (fixed work); the first accepted candidate is left in ws->zb, ws->lb and its step
 * (1-based) returned, 0 if none was accepted. */
static int polish(QP_WORK *ws, const real_t *g)
{
    int i, r, step, accepted = 0;
    for (r = 0; r < NC; ++r) {
        int act = ws->lam[r] > ws->s[r];
        ws->w[r] = act ? INV_DELTA : LIT(0);
        ws->lp[r] = act ? ws->lam[r] : LIT(0);
    }
    for (i = 0; i < NV; ++i) {
        ws->zp[i] = ws->z[i];
    }
    g_mul(ws->zp, ws->gz);
    h_mul(ws->zp, ws->rhs);
    for (step = 0; step < POLISH_STEPS; ++step) {
        if (eqp_solve(ws, g) && !accepted) {
            for (i = 0; i < NV; ++i) {
                ws->zb[i] = ws->zp[i];
            }
            for (r = 0; r < NC; ++r) {
                ws->lb[r] = ws->lp[r];
            }
            accepted = step + 1;
        }
        pdas_update(ws, step);
    }
    return accepted;
}
#endif

/* Shrink each move toward u = 0 (strictly feasible) until every coil row holds,
 * with an allowance GAMMA * sum|Ku_ji u_i| for the rounding of the row product. */
static void make_feasible(real_t *z)
{
    int k, n, i;
    real_t a[NCOIL], m[NCOIL];
    for (k = 0; k < NM; ++k) {
        real_t t = LIT(1);
        for (n = 0; n < NCOIL; ++n) {
            a[n] = LIT(0);
            m[n] = LIT(0);
        }
        for (n = 0; n < KU_NNZ; ++n) {
            real_t p = KU_VAL[n] * z[k * NU + KU_COL[n]];
            a[KU_ROW[n]] += p;
            m[KU_ROW[n]] += (p < LIT(0)) ? -p : p;
        }
        for (n = 0; n < NCOIL; ++n) {
            real_t up = a[n] + GAMMA * m[n];
            if (up > B_UP[n] && up * t > B_UP[n]) {
                t = B_UP[n] / up;
            }
#if HAS_LOWER
            {
                real_t lo = -a[n] + GAMMA * m[n];
                if (lo > B_LO[n] && lo * t > B_LO[n]) {
                    t = B_LO[n] / lo;
                }
            }
#endif
        }
        if (t < LIT(1)) {
            for (i = 0; i < NU; ++i) {
                z[k * NU + i] *= t;
            }
        }
    }
}

/* Residuals and a posteriori error bound of the output z with multipliers max(lam, 0). */
static void measure(QP_WORK *ws, const real_t *g, const real_t *z, const real_t *lam,
                    QP_INFO *info)
{
    int i, r;
    real_t rp = LIT(0), rdmax = LIT(0), rd2 = LIT(0), gap = LIT(0), b;
    g_mul(z, ws->gz);
    for (r = 0; r < NC; ++r) {
        real_t sl = HB[r] - ws->gz[r];
        real_t l = (lam[r] > LIT(0)) ? lam[r] : LIT(0);
        ws->v[r] = l;
        if (-sl > rp) {
            rp = -sl;
        }
        gap += l * sl;
    }
    gt_mul(ws->v, ws->rd);
    h_mul(z, ws->rhs);
    for (i = 0; i < NV; ++i) {
        real_t t = ws->rhs[i] + g[i] + ws->rd[i];
        rd2 += t * t;
        t = (t < LIT(0)) ? -t : t;
        if (t > rdmax) {
            rdmax = t;
        }
    }
    if (gap < LIT(0)) {
        gap = LIT(0);
    }
    b = QP_SQRT(LIT(2) / M_H * (gap + rd2 / (LIT(2) * M_H)));
    info->res_prim = rp;
    info->res_dual = rdmax;
    info->gap = gap;
    info->err_bound = b;  /* valid for a feasible z (rp = 0) */
    info->status = (rp <= LIT(0) && rdmax <= TOL_DUAL && gap <= TOL_GAP)
                   ? QP_OK : QP_NOT_CONVERGED;
}

int QP_SOLVE(QP_WORK *ws, const real_t g[], real_t z[], QP_INFO *info)
{
    int i, r, it, polished = 0, finite = 1;
    real_t a, mu, mu_aff, sigma, smin, lmin, best = LIT(0);
    QP_INFO local;
    if (info == NULL) {
        info = &local;
    }
    for (i = 0; i < NV; ++i) {
        if (!(g[i] >= -REAL_MAX && g[i] <= REAL_MAX)) {  /* NaN or +-Inf */
            for (i = 0; i < NV; ++i) {
                z[i] = LIT(0);
            }
            info->status = QP_BAD_INPUT;
            info->iterations = 0;
            info->polished = 0;
            info->res_prim = LIT(0);
            info->res_dual = LIT(0);
            info->gap = LIT(0);
            info->err_bound = LIT(0);
            return QP_BAD_INPUT;
        }
    }

    /* Initial point (CVXOPT): z = (H + G'G)^-1 (G'h - g), s = h - G z, lam = -s, shifted. */
    init_point(g, ws->z);
    g_mul(ws->z, ws->gz);
    smin = LIT(0);
    for (r = 0; r < NC; ++r) {
        ws->s[r] = HB[r] - ws->gz[r];
        if (r == 0 || ws->s[r] < smin) {
            smin = ws->s[r];
        }
    }
    lmin = -smin;
    for (r = 0; r < NC; ++r) {
        if (-ws->s[r] < lmin) {
            lmin = -ws->s[r];
        }
    }
    for (r = 0; r < NC; ++r) {
        ws->lam[r] = -ws->s[r];
        if (smin <= LIT(0)) {
            ws->s[r] += LIT(1) - smin;
        }
        if (lmin <= LIT(0)) {
            ws->lam[r] += LIT(1) - lmin;
        }
    }

    for (it = 0; it <= ITERATIONS; ++it) {
        /* residuals rd = Hz + g + G'lam, rp = Gz + s - h; scaling w = lam / s */
        real_t merit = LIT(0), rdn = LIT(0), rpn = LIT(0);
        gt_mul(ws->lam, ws->rd);
        h_mul(ws->z, ws->dz);
        g_mul(ws->z, ws->gz);
        mu = LIT(0);
        for (i = 0; i < NV; ++i) {
            ws->rd[i] += ws->dz[i] + g[i];
            if (ws->rd[i] > rdn || -ws->rd[i] > rdn) {
                rdn = (ws->rd[i] > LIT(0)) ? ws->rd[i] : -ws->rd[i];
            }
        }
        for (r = 0; r < NC; ++r) {
            ws->rp[r] = ws->gz[r] + ws->s[r] - HB[r];
            if (ws->rp[r] > rpn || -ws->rp[r] > rpn) {
                rpn = (ws->rp[r] > LIT(0)) ? ws->rp[r] : -ws->rp[r];
            }
            ws->w[r] = ws->lam[r] / ws->s[r];
            if (ws->w[r] > W_MAX) {
                ws->w[r] = W_MAX;
            }
            mu += ws->s[r] * ws->lam[r];
        }
        mu /= LIT(NC);
        /* keep the best iterate seen (a rounding-limited iteration can lose ground) */
        merit = mu + MERIT_RP * rpn + MERIT_RD * rdn;
        if (it == 0 || merit < best) {
            best = merit;
            for (i = 0; i < NV; ++i) {
                ws->zk[i] = ws->z[i];
            }
            for (r = 0; r < NC; ++r) {
                ws->sk[r] = ws->s[r];
                ws->lk[r] = ws->lam[r];
            }
        }
        if (it == ITERATIONS) {
            break;  /* the loop runs ITERATIONS steps plus this last evaluation */
        }
        newton_factor(ws->K, ws->kinv, ws->w);

        /* predictor (affine scaling): S^-1 rc = -lam */
        for (r = 0; r < NC; ++r) {
            ws->v[r] = -ws->lam[r];
        }
        newton_direction(ws);
        a = max_step(ws->s, ws->ds, ws->lam, ws->dlam);
        mu_aff = LIT(0);
        for (r = 0; r < NC; ++r) {
            mu_aff += (ws->s[r] + a * ws->ds[r]) * (ws->lam[r] + a * ws->dlam[r]);
        }
        mu_aff /= LIT(NC);
        sigma = mu_aff / (mu + FLOOR);
        if (sigma > LIT(1)) {
            sigma = LIT(1);
        }
        if (sigma < LIT(0)) {
            sigma = LIT(0);
        }
        sigma = sigma * sigma * sigma;

        /* corrector: S^-1 (sigma mu - s lam - ds_aff dlam_aff) */
        for (r = 0; r < NC; ++r) {
            ws->v[r] = (((sigma * mu > MU_MIN) ? sigma * mu : MU_MIN) - ws->s[r] * ws->lam[r] - ws->ds[r] * ws->dlam[r]) / ws->s[r];
        }
        newton_direction(ws);
        a = max_step(ws->s, ws->ds, ws->lam, ws->dlam);
        a *= STEP_FRACTION;
        for (i = 0; i < NV; ++i) {
            ws->z[i] += a * ws->dz[i];
        }
        for (r = 0; r < NC; ++r) {
            ws->s[r] += a * ws->ds[r];
            ws->lam[r] += a * ws->dlam[r];
            if (!(ws->s[r] > FLOOR)) {
                ws->s[r] = FLOOR;
            }
            if (!(ws->lam[r] > FLOOR)) {
                ws->lam[r] = FLOOR;
            }
        }
    }

    for (i = 0; i < NV; ++i) {
        ws->z[i] = ws->zk[i];
    }
    for (r = 0; r < NC; ++r) {
        ws->s[r] = ws->sk[r];
        ws->lam[r] = ws->lk[r];
    }
#if QP_POLISH
    polished = polish(ws, g);
#endif
    if (polished) {
        for (i = 0; i < NV; ++i) {
            z[i] = ws->zb[i];
        }
    } else {
        for (i = 0; i < NV; ++i) {
            z[i] = ws->z[i];
        }
        for (r = 0; r < NC; ++r) {
            ws->lb[r] = ws->lam[r];
        }
    }
    for (i = 0; i < NV; ++i) {
        if (!(z[i] >= -REAL_MAX && z[i] <= REAL_MAX)) {
            finite = 0;  /* overflow on extreme data: fall back to u = 0 (feasible) */
        }
    }
    if (!finite) {
        for (i = 0; i < NV; ++i) {
            z[i] = LIT(0);
        }
        for (r = 0; r < NC; ++r) {
            ws->lb[r] = LIT(0);
        }
    }
    make_feasible(z);
    measure(ws, g, z, ws->lb, info);
    if (!finite) {
        info->status = QP_NOT_CONVERGED;
    }
    info->iterations = ITERATIONS;
    info->polished = polished;
    return info->status;
}
