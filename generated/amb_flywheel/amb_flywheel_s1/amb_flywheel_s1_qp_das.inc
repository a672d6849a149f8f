/* qp_das.c -- the fixed-work dual active-set QP algorithm of ofmpc_gen (static C).
 *
 *   minimise 1/2 z'Hz + g'z  subject to  lo <= A z <= up      (H, A, lo, up constant)
 *
 * except, with rate rows (NUSHIFT = NU), the bounds of move 0's rate rows, which are
 * centred on the previous input u_prev, and, with output rows (NYSHIFT > 0), the bounds
 * of the output rows, which are the band less the free response yfree: arguments of the
 * solve (see das_hold).  The output rows are soft (NSOFT > 0): their softness SOFT is in
 * S's diagonal, a working soft row's residual is a'z - b - SOFT lams, and the final
 * shrink and the status leave it the violation SOFT lams (the soft QP's optimum).
 *
 * Copied verbatim into every generated folder as <name>_qp_das.inc and included by the
 * generated <name>_qp.c three ways, selected by QP_DAS_PART:
 *   1  common definitions (after the data and kernels of the generated file);
 *   2  one iteration and its kernels for working sets in slots 0..NS-1 (NS defined),
 *      once per phase of the iteration schedule;
 *   3  the solve function.
 * The generated file defines first, for its own problem (its data and the kernels
 * come between parts 1 and 2, so that the kernels can use part 1's helpers):
 *   types and names   real_t, LIT(x), QP_USE_FLOAT (float build), QP_WORK, QP_INFO,
 *                     QP_SOLVE, QP_WORK_SIZE, QP_OK, QP_NOT_CONVERGED, QP_BAD_INPUT
 *   sizes             NV (variables), NSL (working-set slots: NV, plus one per output
 *                     row pair with soft rows), NROW (rows, the first NROW2 two-sided),
 *                     NNZ (most nonzeros of a row), NPK (packed (NSL+1)x(NSL+1) triangle),
 *                     NSHIFT = NUSHIFT + NYSHIFT (NU with rate rows; the output rows'
 *                     free responses), NSOFT (soft rows)
 *   schedule          ITERATIONS, NPH and PH<p>_NS / PH<p>_END (phase p runs iterations
 *                     [PH<p-1>_END, PH<p>_END) on PH<p>_NS slots; the last runs to the end)
 *   constants         S_TAB (S = A H^-1 A', NROW x (NROW+1), last column 0), S_DIAG, UP,
 *                     LO (NROW+1: row NROW is the dummy row of free slots, bounds 0), THR,
 *                     UNSCALE (1 / row scaling), IDX (packed index of slot pairs) and the
 *                     scalars TOLP0, TOLP1, TOLD0, TOLD1, TOLS, TOLV, EPSR, HUGEV (a row in
 *                     the working set; no ratio), M_H, QP_SQRT, QP_FABS
 *   kernels           k_hiw (z = zu - H^-1 w), k_atl (w = A'l), k_az (y = A z), k_az_abs
 *                     (and |A||z|), k_hz (H z), k_primal (z(l) and the most violated row);
 *                     with rate or output rows also MID, SHIFTED (rows whose bounds
 *                     move) and k_bounds (this call's bounds from [u_prev; yfree]);
 *                     with rate rows DU_MAX; with soft rows SOFT
 * all written per design into that file.  Only QP_SOLVE and QP_WORK_SIZE are exported.
 *
 * Dual active set in the spirit of DAQP, cold-started at the unconstrained minimiser
 * zu = -H^-1 g. The working set W (row, side) lives in NSL slots (NV, and with soft rows
 * one more per output pair: a soft row's slack makes room for it); the inverse B of the
 * working-set matrix S~_WW (rows signed by their side) is kept in slot storage (packed
 * symmetric), so an addition, a removal and a degenerate exchange are all one symmetric
 * rank-2 update of B and nothing is shifted; the working-set multipliers lams = B r_W follow
 * in O(NSL). Every iteration executes every step with selects and 0/1 masks, with no
 * data-dependent branch, so its cost does not depend on the data. One iteration:
 *   1. z = zu - H^-1 A' lc (lc = sg lams by row), j = the most violated row (max of
 *      |a'z - mid| - thr, first on ties, on the IEEE bit patterns as integers);
 *   2. REMOVE-mode if min lams < -told, else ADD-mode if the violation of j > tolp;
 *   3. x = S~_Wj (zero unless adding), v = B x, gamma = S_jj - x'v;
 *   4. ratio test k = argmin max(num, 0) / den over den > TOLV (first on ties):
 *      (lam, lam - lams) in REMOVE-mode, (lams, v) otherwise;
 *   5. ADD j into the top free slot if gamma > TOLS S_jj and a slot is free; else, in
 *      ADD-mode, EXCHANGE (j dependent on W: along the dual ray (-v, 1) slot k leaves and
 *      j takes it, multiplier the ratio); REMOVE slot k stepping lam to the ratio (no slot
 *      qualifying, as rounding can leave lam < 0: lam to lams, and the slot of min lams);
 *      or nothing;
 *   6. B += c1 col col' + c2 nu nu', lams += tau1 col + tau2 nu, row k of B rewritten.
 * After ITERATIONS: one refinement step on the residual of the working rows, the status,
 * and a shrink z = t z (z = 0 is strictly feasible) so that lo <= A z <= up holds on the
 * hard rows; with rate rows z = zf + t (z - zf) toward zf, u_prev held over every move
 * (feasible).
 */
#ifndef QP_SOLVE
#error "qp_das.c is included by a generated <name>_qp.c, which defines its names and data"
#endif

#if QP_DAS_PART == 1
#include <stdint.h>

#if defined(__GNUC__)
#define DAS_NOINLINE __attribute__((noinline))
#else
#define DAS_NOINLINE
#endif
#define DAS_ABS(x) QP_FABS(x) /* vabs / andps: one instruction, and +NaN on every target */

/* the bounds of row c in this call: the constants, or (rate rows) the call's own */
#if NSHIFT > 0
#define ROW_UP(c) (st->bu[c])
#define ROW_LO(c) (st->bl[c])
#define K_PRIMAL(st, z, best, side) das_primal(st, z, best, side)
#else
#define ROW_UP(c) (UP[c])
#define ROW_LO(c) (LO[c])
#define K_PRIMAL(st, z, best, side) k_primal((st)->lc, (st)->zu, (st)->thr, z, best, side)
#endif
/* soft rows: the violation row c may keep in this call (SOFT lams, set in das_finish) and
 * 1 for a hard row, 0 for a soft one */
#if NSOFT > 0
#define SOFT_ALLOW(c) (st->sa[c])
#define HARD_ROW(c) ((SOFT[c] == LIT(0)) ? LIT(1) : LIT(0))
#else
#define SOFT_ALLOW(c) LIT(0)
#define HARD_ROW(c) LIT(1)
#endif

/* Optimisation barriers (no instruction): the compiler must treat the value as unknown,
 * so it cannot turn a select into a branch that skips computing it. Only needed for the
 * constant instruction count; no-ops for other compilers. */
#if defined(__GNUC__)
#define DAS_OPAQUE_I(x) __asm__("" : "+r"(x))
#if defined(__arm__) && defined(QP_USE_FLOAT)
#define DAS_OPAQUE_R(x) __asm__("" : "+t"(x))
#elif defined(__arm__)
#define DAS_OPAQUE_R(x) __asm__("" : "+w"(x))
#elif defined(__x86_64__) || defined(__i386__)
#define DAS_OPAQUE_R(x) __asm__("" : "+x"(x))
#else
#define DAS_OPAQUE_R(x) ((void)0)
#endif
#else
#define DAS_OPAQUE_I(x) ((void)0)
#define DAS_OPAQUE_R(x) ((void)0)
#endif

/* full unrolling of the fixed-size loops (all trip counts are compile-time constants);
 * QP_COMPACT keeps them rolled and runs one phase (NPH 1, every iteration on all NSL
 * slots, one copy of the kernels): the slots a phase leaves out are free, and free slots
 * add only signed zeros that no decision tells apart (keys clamp negatives to 0, -0 < 0
 * is false, additions need a violation above tolp > 0), so the results are the same bit
 * for bit (tested), in about a third of the flash and 1.5 - 2x the instructions
 * (docs/benchmark.md) */
#if defined(__GNUC__) && !defined(__clang__) && !defined(QP_COMPACT)
#define DAS_UNROLL _Pragma("GCC unroll 128")
#else
#define DAS_UNROLL
#endif

#define DAS_CAT2(a, b) a##b
#define DAS_CAT(a, b) DAS_CAT2(a, b)
#define PK(i, j) ((i) * ((i) + 1) / 2 + (j)) /* packed index, j <= i */
#if NPH > 4
#error "the iteration schedule has at most 4 phases"
#endif

/* IEEE bit patterns as signed integers: ordered like the values for x >= 0, and every
 * negative value (or -0) orders below every positive one. Integer selects are
 * if-converted reliably (no data-dependent branch). */
#ifdef QP_USE_FLOAT
typedef int32_t das_key;
#else
typedef int64_t das_key;
#endif
typedef union {
    real_t f;
    das_key k;
} das_bits;

static das_key das_fkey(real_t x)
{
    das_bits u;
    u.f = x;
    return u.k;
}

static real_t das_fval(das_key k)
{
    das_bits u;
    u.k = k;
    return u.f;
}

size_t QP_WORK_SIZE(void)
{
    return sizeof(QP_WORK);
}

/* v = B x on all NSL slots (the final refinement) */
DAS_NOINLINE static void das_symv_full(const real_t *restrict B, const real_t *restrict x,
                                       real_t *restrict v)
{
    int i, j;
    DAS_UNROLL
    for (i = 0; i < NSL; ++i) {
        real_t acc = B[PK(i, i)] * x[i];
        DAS_UNROLL
        for (j = 0; j < i; ++j) {
            acc = B[PK(i, j)] * x[j] + acc;
        }
        DAS_UNROLL
        for (j = i + 1; j < NSL; ++j) {
            acc = B[PK(j, i)] * x[j] + acc;
        }
        v[i] = acc;
    }
}
#endif /* QP_DAS_PART == 1 */

#if QP_DAS_PART == 2
#ifndef NS
#error "define NS (the phase's slots) before including the iteration part"
#endif
#define SYMV DAS_CAT(das_symv_, NS)
#define RANK2 DAS_CAT(das_rank2_, NS)
#define RATIO DAS_CAT(das_ratio_, NS)
#define VECUPD DAS_CAT(das_vecupd_, NS)
#define ITER DAS_CAT(das_iter_, NS)

/* x = xs sg .* S_{cid,j} (the signed column S~_{W,j}), v = B x (B packed symmetric),
 * out = (x'v, x'lams); slots 0..NS-1 */
DAS_NOINLINE static void SYMV(const QP_WORK *restrict st, const real_t *restrict Sj, real_t xs,
                              real_t *restrict v, real_t *restrict out)
{
    const real_t *restrict B = st->B;
    real_t x[NS], xv = LIT(0), xl = LIT(0);
    int i, j;
    DAS_UNROLL
    for (i = 0; i < NS; ++i) {
        x[i] = (xs * st->sg[i]) * Sj[st->cid[i]];
    }
    DAS_UNROLL
    for (i = 0; i < NS; ++i) {
        real_t acc = B[PK(i, i)] * x[i];
        DAS_UNROLL
        for (j = 0; j < i; ++j) {
            acc = B[PK(i, j)] * x[j] + acc;
        }
        DAS_UNROLL
        for (j = i + 1; j < NS; ++j) {
            acc = B[PK(j, i)] * x[j] + acc;
        }
        v[i] = acc;
    }
    DAS_UNROLL
    for (i = 0; i < NS; ++i) {
        xv = x[i] * v[i] + xv;
        xl = x[i] * st->lams[i] + xl;
    }
    out[0] = xv;
    out[1] = xl;
}

/* B += c1 b b' + c2 d d' (lower triangle of slots 0..NS-1) */
DAS_NOINLINE static void RANK2(real_t *restrict B, const real_t *restrict b, real_t c1,
                               const real_t *restrict d, real_t c2)
{
    int i, j;
    DAS_UNROLL
    for (i = 0; i < NS; ++i) {
        real_t ai = c1 * b[i], ci = c2 * d[i];
        DAS_UNROLL
        for (j = 0; j <= i; ++j) {
            B[PK(i, j)] = ai * b[j] + (ci * d[j] + B[PK(i, j)]);
        }
    }
}

/* the ratio test argmin max(num_s, 0) / den_s over den_s > TOLV (first on ties), on
 * integer keys; out[2] = the ratio. Every quotient is computed and stored: the compiler
 * must not sink the divisions under the eligibility test. */
DAS_NOINLINE static int RATIO(const real_t *restrict num, const real_t *restrict den,
                              real_t *restrict q, real_t *out)
{
    das_key khuge = das_fkey(HUGEV);
    das_key kb = khuge;
    das_key ktol = das_fkey(TOLV);
    int s, k = NSL;
    DAS_UNROLL
    for (s = 0; s < NS; ++s) {
        q[s] = num[s] / den[s];
    }
    DAS_UNROLL
    for (s = 0; s < NS; ++s) {
        das_key kr = das_fkey(q[s]);
        das_key kd = das_fkey(den[s]);
        int bt;
        kr = (kr < 0) ? 0 : kr;
        DAS_OPAQUE_I(kr);
        kr = (kd > ktol) ? kr : khuge;
        DAS_OPAQUE_I(kr);
        bt = kr < kb;
        kb = bt ? kr : kb;
        k = bt ? s : k;
    }
    out[2] = das_fval(kb);
    return k;
}

/* nu = v - om col - e_rs; lam += a1 (lams - lam) - a2 v; lams += t1 col + t2 nu;
 * dl = lam - lams; lc[cid] = sg lams; returns min lams (its slot in st->kmin, NV if none
 * is negative) over the slots that keep their row: not the leaving slot kk, whose value
 * here is the old row's multiplier stepped to zero (rounding leaves about eps |lams|,
 * of either sign; a removal then clears the slot, an exchange puts row j's multiplier
 * in it below).  Counting that residue set REMOVE-mode on a slot that had none (a
 * cart-pole with a rate limit, float: -3.8e-6 against told = 3.2e-6, multipliers ~100) */
DAS_NOINLINE static real_t VECUPD(QP_WORK *restrict st, const unsigned short *restrict ix, int rs,
                                  int kk, real_t om, real_t a1, real_t a2, real_t t1, real_t t2)
{
    real_t lmin = LIT(0);
    int s, km = NSL;
    DAS_UNROLL
    for (s = 0; s < NS; ++s) {
        real_t vs = st->v[s], cs = st->B[ix[s]], ls = st->lams[s], l0 = st->lam[s];
        real_t n2 = vs - om * cs;
        real_t l1 = l0 + a1 * (ls - l0) - a2 * vs;
        real_t ls1 = t2 * n2 + (t1 * cs + ls);
        int neg = (ls1 < lmin) & (s != kk);
        st->col[s] = cs;
        st->nu2[s] = n2;
        st->lam[s] = l1;
        st->lams[s] = ls1;
        st->dl[s] = l1 - ls1;
        st->lc[st->cid[s]] = st->sg[s] * ls1;
        km = neg ? s : km;
        lmin = neg ? ls1 : lmin;
    }
    /* the -e_rs part of nu (nu[rs] = -1 exactly is set by the caller) */
    {
        real_t ls1 = st->lams[rs] - t2;
        st->lams[rs] = ls1;
        st->lc[st->cid[rs]] = st->sg[rs] * ls1;
        km = (ls1 < lmin) ? rs : km;
        lmin = (ls1 < lmin) ? ls1 : lmin;
    }
    st->kmin = km;
    return lmin;
}

/* one iteration (the rules: see the top of this file) */
DAS_NOINLINE static void ITER(QP_WORK *restrict st, real_t *restrict z)
{
    int s, j, k, kk, rs, rz, oldc, addm, remm, sing, isadd, isrem, isexc, ischg, isin, top;
    int stuck;
    real_t best, side, sj, xs, gam, xv, xl, alpha, bkk, vk, lk, om;
    real_t c1, c2, tau1, tau2, a1, a2, lrs, qq, out[3];
    const real_t *Sj;
    const unsigned short *ix;
    const real_t *nums[2];
    const real_t *dens[2];

    /* (1) primal point z(lams), the most violated row */
    j = K_PRIMAL(st, z, &best, &side);
    sj = (side >= LIT(0)) ? LIT(1) : LIT(-1);
    remm = st->lmin < -st->told;
    addm = (!remm) & (best > st->tolp);

    /* (2) x = S~_{W,j} (zero unless adding), v = B x, x'v, x'lams */
    xs = (real_t)addm * sj;
    Sj = S_TAB + j * (NROW + 1);
    SYMV(st, Sj, xs, st->v, out);

    /* (3) the ratio test: removal (lam / (lam - lams)) or exchange (lams / v) */
    nums[0] = st->lams;
    nums[1] = st->lam;
    dens[0] = st->v;
    dens[1] = st->dl;
    k = RATIO(nums[remm], dens[remm], st->q, out);
    xv = out[0];
    xl = out[1];
    alpha = out[2];
    /* REMOVE-mode without a candidate: rounding left lam < 0 on the slot whose lams is
     * below -told, so no lam / (lam - lams) qualifies. Step lam to lams (alpha = 1) and
     * remove that slot, the most negative multiplier (it would otherwise stay forever) */
    stuck = remm & (k == NSL) & (st->cid[st->kmin] != NROW);
    k = stuck ? st->kmin : k;
    alpha = stuck ? LIT(1) : alpha;
    gam = S_DIAG[j] - xv;
    sing = addm & ((gam <= TOLS * S_DIAG[j]) | (st->nfree == 0));
    isadd = addm & !sing;
    isexc = sing & (k < NSL);
    isrem = remm & (k < NSL) & (st->nfree < NSL);
    st->infeas |= sing & (k == NSL);
    ischg = isrem | isexc;
    isin = isadd | isexc;
    kk = ischg * k + (1 - ischg) * NSL;

    /* (4) the leaving slot's column is read in VECUPD (slots >= NS are free) */
    ix = IDX + kk * (NSL + 1);
    bkk = st->B[PK(kk, kk)];
    vk = st->v[kk];
    lk = st->lams[kk];

    /* (5) scalars: B += c1 col col' + c2 nu nu', lams += tau1 col + tau2 nu
     * (0/1 masks instead of selects: no data-dependent branch) */
    {
        int isup = sj > LIT(0);
        real_t fch = (real_t)ischg, fex = (real_t)isexc, fin = (real_t)isin;
        real_t frem = (real_t)isrem, fsp = (real_t)isup, bsafe, gsafe, gam2, xl2, rj;
        bsafe = fch * bkk + (LIT(1) - fch);
        c1 = -fch / bsafe;
        om = fex * vk / bsafe;
        gam2 = gam + vk * om;
        xl2 = xl - lk * om;
        gsafe = fin * gam2 + (LIT(1) - fin);
        c2 = fin / gsafe;
        rj = fsp * st->rup[j] + (LIT(1) - fsp) * st->rlo[j];
        tau1 = c1 * lk;
        tau2 = c2 * (xl2 - rj);
        a1 = fin + frem * alpha;
        a2 = fex * alpha;
        lrs = fex * alpha;
    }
    top = st->fs[st->nfree - (st->nfree > 0)];
    rs = isadd * top + isexc * kk + (1 - isadd - isexc) * NSL; /* slot receiving j */
    rz = isrem * kk + (1 - isrem) * NSL;                        /* slot emptied */
    oldc = st->cid[kk];

    /* (6) slot bookkeeping: j into slot rs, slot rz freed */
    st->lc[oldc] = LIT(0);
    st->thr[oldc] = THR[oldc];
    st->thr[isin ? j : NROW] = HUGEV;
    st->sg[rs] = sj;
    st->cid[rs] = (rs < NSL) ? j : NROW;
    st->sg[rz] = LIT(0);
    st->cid[rz] = NROW;
    st->fs[st->nfree] = rz;
    st->nfree += isrem - isadd;
    st->nwork += ischg | isin;

    /* (7) vectors, lam, lams, lc; the rank-2 update; row kk rewritten exactly */
    st->lmin = VECUPD(st, ix, rs, kk, om, a1, a2, tau1, tau2);
    st->lc[NROW] = LIT(0);
    st->lam[rs] = lrs;
    st->lam[rz] = LIT(0);
    st->lams[rz] = LIT(0);
    st->dl[rs] = lrs - st->lams[rs];
    st->dl[rz] = LIT(0);
    st->nu2[rs] = LIT(-1); /* the dummy slot NSL stays finite: its cid is NROW */
    RANK2(st->B, st->col, c1, st->nu2, c2);
    qq = -c2 * (real_t)isexc;
    DAS_UNROLL
    for (s = 0; s < NS; ++s) {
        st->B[ix[s]] = qq * st->nu2[s];
    }
}

#undef SYMV
#undef RANK2
#undef RATIO
#undef VECUPD
#undef ITER
#endif /* QP_DAS_PART == 2 */

#if QP_DAS_PART == 3
#if WIDE_REFINE
/* Float builds of ill-conditioned QPs: z -= H^-1 rd with the stationarity residual
 * rd = H z + g + A' lc accumulated in double-float (the explicit H^-1 in float leaves an
 * error of about cond(H) eps |b| in z; the residual to twice float's precision removes
 * it).  Each sum is Dot2 (Ogita, Rump and Oishi 2005): every product split exactly into
 * x + e (TwoProd by Veltkamp's split, 4097 = 2^12 + 1), every addition into t + q
 * (TwoSum), the errors summed in float: as accurate as the sum in twice the precision,
 * rounded.  Float operations only, a fixed count: no software double on an FPU without
 * it.  H = HWH + HWL.  A residual that does not come out finite (a huge instance:
 * the split overflows) is dropped: z then stays unrefined. */
typedef struct {
    real_t p; /* the sum so far */
    real_t s; /* the sum of its rounding errors */
} das_dot;

static real_t das_hi(real_t a)
{
    real_t c = LIT(4097) * a;
    return c - (c - a);
}

/* d += a b, error-free up to the final p + s */
static void das_dot_add(das_dot *restrict d, real_t a, real_t b)
{
    real_t x = a * b;
    real_t ah = das_hi(a), bh = das_hi(b);
    real_t al = a - ah, bl = b - bh;
    real_t e = ((ah * bh - x) + ah * bl + al * bh) + al * bl; /* a b = x + e */
    real_t t = d->p + x;
    real_t bv = t - d->p;
    real_t q = (d->p - (t - bv)) + (x - bv);                  /* p + x = t + q */
    d->p = t;
    d->s = d->s + (q + e);
}

static void das_wide_refine(QP_WORK *restrict st, real_t *restrict z)
{
    das_dot rd[NV];
    int i, j, c, k;
    for (i = 0; i < NV; ++i) {
        rd[i].p = st->gg[i];   /* g (0 when g was not finite) */
        rd[i].s = LIT(0);
        for (j = 0; j < NV; ++j) {
            das_dot_add(&rd[i], HWH[i * NV + j], z[j]);
            rd[i].s = rd[i].s + HWL[i * NV + j] * z[j];
        }
    }
    for (c = 0; c < NROW; ++c) {
        for (k = 0; k < NNZ; ++k) {
            das_dot_add(&rd[ACOL[c * NNZ + k]], AVAL[c * NNZ + k], st->lc[c]);
        }
    }
    for (i = 0; i < NV; ++i) {
        real_t t0 = z[i];
        real_t r = rd[i].p + rd[i].s;
        DAS_OPAQUE_R(t0); /* no memcpy */
        st->w[i] = (r - r == LIT(0)) ? r : LIT(0);
        st->gg[i] = t0;
    }
    k_hiw(st->gg, st->w, z);   /* z = z - H^-1 rd */
}
#endif

#if NSHIFT > 0
#if NUSHIFT > 0
/* Rate rows: u = u_prev (0 where not finite) shrunk toward 0 into the input rows (with
 * the rounding margin of the final shrink), the u_prev part s[0..NU-1] of this call's
 * bounds (move 0's rate rows centred on u_prev as given when the shrink is within 64
 * margins of 1, a saturated previous input, else on the shrunk u, an input no solve
 * returned), and the point the
 * final shrink goes toward, zf_k = max(0, 1 - (k + 1) beta) u with beta = min(1,
 * DU_MAX / 2|u|): each move half a rate step closer to 0, so zf is strictly inside every
 * row by at least about DU_MAX / 2 (u itself may lie on a limit, where a shrink toward
 * it would cost the rounding margin over a zero gap). Returns whether u_prev was finite. */
static int das_hold_uprev(QP_WORK *restrict st, const real_t *restrict u_prev,
                          real_t *restrict s)
{
    real_t uc[NUSHIFT], t = LIT(1), gamr = LIT(4) * ((real_t)NNZ + LIT(2)) * EPSR;
    real_t beta = LIT(1), lk = LIT(1);
    int i, c, near, ufin = 1;
    DAS_UNROLL
    for (i = 0; i < NUSHIFT; ++i) {
        real_t d = u_prev[i] - u_prev[i];
        ufin &= (d == LIT(0));
    }
    DAS_UNROLL
    for (c = 0; c < NV; c += NUSHIFT) {   /* u_prev on every move */
        DAS_UNROLL
        for (i = 0; i < NUSHIFT; ++i) {
            st->zf[c + i] = ufin ? u_prev[i] : LIT(0);
        }
    }
    k_az_abs(st->zf, st->yf, st->yfa);
    DAS_UNROLL
    for (c = 0; c < NROW; ++c) {   /* rows with constant bounds (the shifted ones hold) */
        real_t keep = (real_t)(1 - SHIFTED[c]);
        real_t hi = keep * (st->yf[c] + gamr * st->yfa[c]);
        real_t lo = keep * (-st->yf[c] + gamr * st->yfa[c]);
        real_t th = UP[c] / ((hi > LIT(0)) ? hi : LIT(1));
        real_t tl = -LO[c] / ((lo > LIT(0)) ? lo : LIT(1));
        t = (hi * t > UP[c]) ? th : t;
        t = (lo * t > -LO[c]) ? tl : t;
    }
    near = t >= LIT(1) - LIT(64) * gamr;
    DAS_UNROLL
    for (i = 0; i < NUSHIFT; ++i) {
        real_t a;
        uc[i] = t * st->zf[i];
        s[i] = near ? st->zf[i] : uc[i];
        a = LIT(2) * DAS_ABS(uc[i]);
        beta = (a * beta > DU_MAX[i]) ? DU_MAX[i] / a : beta;
    }
    DAS_UNROLL
    for (c = 0; c < NV; c += NUSHIFT) {   /* move k: max(0, 1 - (k + 1) beta) uc */
        real_t f;
        lk -= beta;
        f = (lk > LIT(0)) ? lk : LIT(0);
        DAS_UNROLL
        for (i = 0; i < NUSHIFT; ++i) {
            st->zf[c + i] = f * uc[i];
        }
    }
    return ufin;
}
#endif

/* This call's bounds from s = [u_prev; yfree] (k_bounds) and the shrink's centre zf
 * (rate rows: das_hold_uprev; else 0), A zf and |A| |zf|.  A non-finite yfree[i] is taken
 * as 0.  Returns whether u_prev and yfree were finite. */
static int das_hold(QP_WORK *restrict st, const real_t *restrict u_prev,
                    const real_t *restrict yfree)
{
    real_t s[NSHIFT];
    int fin = 1;
#if NYSHIFT > 0
    real_t *sy = &s[NUSHIFT];   /* the yfree part of s */
    int i;
    DAS_UNROLL
    for (i = 0; i < NYSHIFT; ++i) {
        real_t d = yfree[i] - yfree[i];
        int ok = d == LIT(0);
        fin &= ok;
        sy[i] = ok ? yfree[i] : LIT(0);
    }
#else
    (void)yfree;
#endif
#if NUSHIFT > 0
    fin &= das_hold_uprev(st, u_prev, s);
#else
    int k;
    (void)u_prev;
    DAS_UNROLL
    for (k = 0; k < NV; ++k) {
        st->zf[k] = LIT(0);
    }
#endif
    k_bounds(s, st->bu, st->bl, st->bm);
    k_az_abs(st->zf, st->yf, st->yfa);
    return fin;
}
#define ZF(i) (st->zf[i])
#else
#define ZF(i) LIT(0)
#endif

/* status, then the shrink z = t z (rate rows: z = zf + t (z - zf)) into lo <= A z <= up,
 * then the residuals of the returned z with the multipliers max(lams, 0) (the IPM's info
 * fields, same meaning) */
static int das_finish(QP_WORK *restrict st, const real_t *restrict g, real_t *restrict z,
                      int zu_finite, real_t lmin, QP_INFO *restrict info)
{
    real_t viol = -HUGEV, t = LIT(1), gamr = LIT(4) * ((real_t)NNZ + LIT(2)) * EPSR;
    real_t rp = LIT(0), rdmax = LIT(0), rd2 = LIT(0), gap = LIT(0), tpc, tdc;
    real_t vsoft = LIT(0);   /* soft rows: the largest violation beyond their give */
    int i, c, s, status, finite, zfin = 1;
    k_az_abs(z, st->y, st->ya);
#if NSOFT > 0
    /* a working soft row may be violated by SOFT lams (the soft QP's optimum) */
    DAS_UNROLL
    for (c = 0; c <= NROW; ++c) {
        st->sa[c] = LIT(0);
    }
    DAS_UNROLL
    for (s = 0; s < NSL; ++s) {
        int cs = st->cid[s];
        real_t mu = (st->lams[s] > LIT(0)) ? st->lams[s] : LIT(0);
        st->sa[cs] = SOFT[cs] * mu;
    }
#endif
    DAS_UNROLL
    for (c = 0; c < NROW; ++c) {
        real_t vu = st->y[c] - ROW_UP(c) - SOFT_ALLOW(c);
        real_t vl = ROW_LO(c) - st->y[c] - SOFT_ALLOW(c);
        real_t keep = HARD_ROW(c);   /* the shrink and tolp: hard rows only */
#if NSHIFT > 0
        real_t d = st->y[c] - st->yf[c], mu = gamr * (st->ya[c] + st->yfa[c]);
        real_t bup = keep * (ROW_UP(c) - st->yf[c]) + (LIT(1) - keep);
        real_t blo = keep * (st->yf[c] - ROW_LO(c)) + (LIT(1) - keep);
#else
        real_t d = st->y[c], mu = gamr * st->ya[c];
        real_t bup = keep * UP[c] + (LIT(1) - keep), blo = keep * -LO[c] + (LIT(1) - keep);
#endif
        real_t hi = keep * (d + mu);
        real_t lo = keep * (-d + mu);
        real_t th = bup / ((hi > LIT(0)) ? hi : LIT(1));
        real_t tl = blo / ((lo > LIT(0)) ? lo : LIT(1));
#if NSOFT > 0
        real_t vs = (vu > vl) ? vu : vl;   /* a soft row counts in vsoft, not in viol */
        vsoft = (vs * (LIT(1) - keep) > vsoft) ? vs : vsoft;
        vu = keep * vu - (LIT(1) - keep) * HUGEV;
        vl = keep * vl - (LIT(1) - keep) * HUGEV;
#endif
        viol = (vu > viol) ? vu : viol;
        viol = (vl > viol) ? vl : viol;
        t = (hi * t > bup) ? th : t;
        t = (lo * t > blo) ? tl : t;
    }
#if NSHIFT > 0
    t = (t > LIT(0)) ? t : LIT(0);   /* zf within rounding of a row's edge: z = zf */
#endif
    /* primal: the instance's tolerance capped at the certified accuracy (TOLPC); dual: a
     * negative multiplier matters by the move of z it stands for, so TOLDC alone (the
     * instance's told is far smaller on a float degenerate vertex: false alarms) */
    tpc = (st->tolp < TOLPC) ? st->tolp : TOLPC;
    tdc = TOLDC;
    /* soft rows: their bounds can be far larger than the hard rows' (a step the moves
     * barely reach), so their rounding is measured against the cap alone */
    status = ((viol <= LIT(2) * tpc) & (vsoft <= LIT(2) * TOLPC) & (lmin >= LIT(-2) * tdc)
              & !st->infeas) ? QP_OK : QP_NOT_CONVERGED;
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
#if NSHIFT > 0
        real_t zi = ZF(i) + t * (z[i] - ZF(i));
#else
        real_t zi = t * z[i];
#endif
        zfin &= (zi - zi == LIT(0));
        z[i] = zi;
    }
    /* non-finite on extreme data (g finite but huge): u = 0 (rate rows: zf), feasible */
    finite = zu_finite & zfin;
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
        z[i] = finite ? z[i] : ZF(i);
    }
    status = finite ? status : QP_NOT_CONVERGED;
    /* residuals of the returned z */
    k_az(z, st->y);
    st->y[NROW] = LIT(0);
    DAS_UNROLL
    for (c = 0; c <= NROW; ++c) {
        st->lc[c] = LIT(0);
    }
    DAS_UNROLL
    for (c = 0; c < NROW; ++c) {
        real_t vu = (st->y[c] - ROW_UP(c) - SOFT_ALLOW(c)) * UNSCALE[c];
        real_t vl = (ROW_LO(c) - st->y[c] - SOFT_ALLOW(c)) * UNSCALE[c];
        rp = (vu > rp) ? vu : rp;
        rp = (vl > rp) ? vl : rp;
    }
    DAS_UNROLL
    for (s = 0; s < NSL; ++s) {
        int cs = st->cid[s], isup = st->sg[s] > LIT(0);
        real_t sgs = st->sg[s], fp = (real_t)isup;
        real_t mu = (st->lams[s] > LIT(0)) ? st->lams[s] : LIT(0);
        real_t sl = fp * (ROW_UP(cs) - st->y[cs]) + (LIT(1) - fp) * (st->y[cs] - ROW_LO(cs));
#if NSOFT > 0
        sl += SOFT[cs] * mu;   /* the soft row's slack in the soft QP */
#endif
        mu = finite ? mu : LIT(0);
        gap += (sgs * sgs) * mu * sl;
        st->lc[cs] = sgs * mu;
    }
    st->lc[NROW] = LIT(0);
    k_atl(st->lc, st->w);
    k_hz(z, st->gg);
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
        real_t r = st->gg[i] + g[i] + st->w[i];
        r = finite ? r : LIT(0);
        rd2 += r * r;
        r = DAS_ABS(r);
        rdmax = (r > rdmax) ? r : rdmax;
    }
    gap = (gap > LIT(0)) ? gap : LIT(0);
    info->status = status;
    info->iterations = ITERATIONS;
    info->polished = st->nwork;
    info->res_prim = rp;
    info->res_dual = rdmax;
    info->gap = gap;
    info->err_bound = QP_SQRT(LIT(2) / M_H * (gap + rd2 / (LIT(2) * M_H))); /* for rp = 0 */
    return status;
}

/* the run-time bound arguments each build takes (an absent one: NULL, never read) */
#if NUSHIFT > 0 && NYSHIFT > 0
#define DAS_UPREV u_prev
#define DAS_YFREE yfree
int QP_SOLVE(QP_WORK *ws, const real_t g[], const real_t u_prev[], const real_t yfree[],
             real_t z[], QP_INFO *info)
#elif NUSHIFT > 0
#define DAS_UPREV u_prev
#define DAS_YFREE NULL
int QP_SOLVE(QP_WORK *ws, const real_t g[], const real_t u_prev[], real_t z[], QP_INFO *info)
#elif NYSHIFT > 0
#define DAS_UPREV NULL
#define DAS_YFREE yfree
int QP_SOLVE(QP_WORK *ws, const real_t g[], const real_t yfree[], real_t z[], QP_INFO *info)
#else
int QP_SOLVE(QP_WORK *ws, const real_t g[], real_t z[], QP_INFO *info)
#endif
{
    QP_WORK *restrict st = ws;
    QP_INFO local;
    int i, s, c, it, finite, gfin = 1, ufin = 1, status;
    real_t zs = LIT(0), lmin = LIT(0), zr = LIT(0), dum;

    if (info == NULL) {
        info = &local;
    }
    DAS_OPAQUE_R(zr); /* a zero the compiler cannot see: no memset for the clearing loops */
    /* non-finite g: the solve runs on g = 0 (same cost) and returns z = 0 */
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
        real_t d = g[i] - g[i];
        gfin &= (d == LIT(0));
    }
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
        st->gg[i] = gfin ? g[i] : LIT(0);
        st->w[i] = zr;
    }
#if NSHIFT > 0
    ufin = das_hold(st, DAS_UPREV, DAS_YFREE);  /* zf and this call's bounds */
#endif
    k_hiw(st->w, st->gg, st->zu); /* zu = -H^-1 g */
    k_az(st->zu, st->y);
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
        real_t a = DAS_ABS(st->zu[i]);
        zs = (a > zs) ? a : zs;
    }
    /* a finite g so large that zu overflows: the iterations still run (same cost, every
     * index stays in range: each is a bounded argmin / argmax or a select), z = 0 */
    finite = gfin & (zs - zs == LIT(0));
    st->tolp = TOLP0 + TOLP1 * zs;
    st->told = TOLD0 + TOLD1 * zs;
    DAS_UNROLL
    for (c = 0; c < NROW; ++c) {
        st->rup[c] = st->y[c] - ROW_UP(c);
        st->rlo[c] = ROW_LO(c) - st->y[c];
        st->thr[c] = THR[c];
        st->lc[c] = zr;
    }
    st->lc[NROW] = LIT(0);
    st->thr[NROW] = LIT(0);
    DAS_UNROLL
    for (i = 0; i < NPK; ++i) {
        st->B[i] = zr;
    }
    DAS_UNROLL
    for (s = 0; s <= NSL; ++s) {
        st->sg[s] = zr;
        st->lam[s] = zr;
        st->lams[s] = zr;
        st->dl[s] = zr;
        st->v[s] = zr;
        st->col[s] = zr;
        st->nu2[s] = zr;
        st->x[s] = zr;
        st->cid[s] = NROW;     /* free slots point at the dummy row NROW */
        st->fs[s] = NSL - 1 - s; /* free-slot stack, top = fs[nfree - 1] = slot 0 */
    }
    st->nfree = NSL;
    st->lmin = LIT(0);
    st->kmin = NSL;
    st->infeas = 0;
    st->nwork = 0;

    /* the fixed schedule: ITERATIONS iterations, the first ones on fewer slots */
    for (it = 0; it < ITERATIONS; ++it) {
#if NPH >= 2
        if (it < PH1_END) {
            DAS_CAT(das_iter_, PH1_NS)(st, z);
            continue;
        }
#endif
#if NPH >= 3
        if (it < PH2_END) {
            DAS_CAT(das_iter_, PH2_NS)(st, z);
            continue;
        }
#endif
#if NPH >= 4
        if (it < PH3_END) {
            DAS_CAT(das_iter_, PH3_NS)(st, z);
            continue;
        }
#endif
        DAS_CAT(das_iter_, NSL)(st, z);
    }

    /* one refinement step on the small residual of the working rows (rho = (sg A)_W z -
     * b_W, no cancellation): lams += B rho, z -= H^-1 A_W' B rho */
    (void)K_PRIMAL(st, z, &dum, &dum);
#if WIDE_REFINE
    das_wide_refine(st, z);
#endif
    k_az(z, st->y);
    st->y[NROW] = LIT(0);
    DAS_UNROLL
    for (s = 0; s < NSL; ++s) {
        int cs = st->cid[s], isup = st->sg[s] > LIT(0);
        real_t ru = st->y[cs] - ROW_UP(cs);
        real_t rl = ROW_LO(cs) - st->y[cs];
        real_t sgs = st->sg[s], fp = (real_t)isup;
#if NSOFT > 0
        st->x[s] = (sgs * sgs) * ((fp * ru + (LIT(1) - fp) * rl) - SOFT[cs] * st->lams[s]);
#else
        st->x[s] = (sgs * sgs) * (fp * ru + (LIT(1) - fp) * rl);
#endif
    }
    das_symv_full(st->B, st->x, st->v);
    DAS_UNROLL
    for (c = 0; c <= NROW; ++c) {
        st->lc[c] = zr;
    }
    DAS_UNROLL
    for (s = 0; s < NSL; ++s) {
        st->lams[s] += st->v[s];
        lmin = (st->lams[s] < lmin) ? st->lams[s] : lmin;
        st->lc[st->cid[s]] = st->sg[s] * st->v[s];
    }
    st->lc[NROW] = LIT(0);
    k_atl(st->lc, st->w);
    DAS_UNROLL
    for (i = 0; i < NV; ++i) {
        real_t t0 = z[i];
        DAS_OPAQUE_R(t0); /* no memcpy */
        st->gg[i] = t0;
    }
    k_hiw(st->gg, st->w, z);
    status = das_finish(st, g, z, finite, lmin, info);
    if (!(gfin & ufin)) {   /* g, u_prev or yfree not finite */
        info->status = QP_BAD_INPUT;
        status = QP_BAD_INPUT;
    }
    return status;
}
#endif /* QP_DAS_PART == 3 */
