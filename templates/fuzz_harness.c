/* fuzz_harness.c -- the static part of the libFuzzer harness of a generated controller
 * (ofmpc_gen.toolchain.fuzz). Included by the rendered fuzz_step.c, which defines the
 * controller's names (WS_T, FN_*, S_*, Y_LIMIT, CTRL_NAME), sizes and coil data first.
 * See fuzz_step.c's header comment for the input format and the checked properties.
 */
#ifndef FN_STEP
#error "fuzz_harness.c is included by a rendered fuzz_step.c"
#endif

typedef struct {
    const uint8_t *p;
    size_t n;
} reader;

static void fail(const char *what, int k)
{
    fprintf(stderr, "fuzz_step " CTRL_NAME ": %s (index %d)\n", what, k);
    abort();
}

static uint8_t next_byte(reader *rd)
{
    uint8_t b = 0;
    if (rd->n > 0) {
        b = *rd->p;
        ++rd->p;
        --rd->n;
    }
    return b;
}

static int finite(real_t v)
{
    return v >= -R_MAX && v <= R_MAX;
}

/* One real: special values, raw bits, or scale * (b - 128) / 96 * 2^e. */
static real_t next_value(reader *rd, real_t scale)
{
    uint8_t sel = next_byte(rd);
    real_t v = (real_t)0;
    unsigned char raw[sizeof(real_t)];
    size_t i;
    switch (sel % 16u) {
    case 0: v = (real_t)R_MAX; v = v * (real_t)2; v = v - v;                /* NaN */
        if (sel & 16u) v = -v; break;
    case 1: v = (real_t)R_MAX; v = v * (real_t)2; break;                   /* +Inf */
    case 2: v = -(real_t)R_MAX; v = v * (real_t)2; break;                  /* -Inf */
    case 3: v = (sel & 16u) ? (real_t)R_MAX : -(real_t)R_MAX; break;
    case 4: v = (sel & 16u) ? (real_t)R_MIN : -(real_t)R_MIN; break;
    case 5: v = (real_t)R_MIN * (real_t)R_EPS * (real_t)(1 + next_byte(rd)); break;  /* denormal */
    case 6: v = (sel & 16u) ? -(real_t)0 : (real_t)0; break;
    case 7: case 8:
        for (i = 0; i < sizeof(real_t); ++i) raw[i] = next_byte(rd);
        memcpy(&v, raw, sizeof v); break;
    default: {
        int e = (int)(next_byte(rd) % 24u) - 16;
        v = scale * (real_t)((int)next_byte(rd) - 128) / (real_t)96;
        while (e < 0) { v = v / (real_t)2; ++e; }
        while (e > 0) { v = v * (real_t)2; --e; }
        if (sel >= 233u && sel <= 239u) v = (sel & 1u) ? scale : -scale;   /* on the edge */
        if (sel >= 249u) v = scale * (real_t)((sel & 1u) ? 1 : -1) * (real_t)(1.0 + R_EPS);
        break;
    }
    }
    return v;
}

/* The rows on the move du of u[] (absolute: du = u - u0, whose rounding the tolerance
 * covers through |Ku u0|; else u[] is the move itself, e.g. z). */
static void check_currents(const real_t *u, int k, int absolute)
{
    int j, c;
    for (j = 0; j < NCOIL; ++j) {
        double i = I0[j], mag = (I0[j] < 0 ? -I0[j] : I0[j]) + I_MAX[j];
        for (c = 0; c < NU; ++c) {
            double u0 = absolute ? (double)U0_(c) : 0.0;
            double t = KU[j][c] * ((double)u[c] - u0), t0 = KU[j][c] * u0;
            i += t;
            mag += (t < 0 ? -t : t) + (t0 < 0 ? -t0 : t0);
        }
        if (i > I_MAX[j] + TOL_ULPS * R_EPS * mag) fail("coil current above i_max", k * NCOIL + j);
        if (HAS_LOWER && i < I_MIN[j] - TOL_ULPS * R_EPS * mag) fail("coil current below i_min", k * NCOIL + j);
    }
}

/* |u_k - u_{k-1}| <= du_max + TOL for the moves of z (NM of them) after u_prev, every
 * value a deviation from u0 */
static void check_rates(const real_t *prev, const real_t *z, int moves)
{
    int k, c;
    for (k = 0; HAS_RATE && k < moves; ++k) {
        for (c = 0; c < NU; ++c) {
            double a = (double)z[k * NU + c], b = (k == 0) ? (double)prev[c]
                                                           : (double)z[(k - 1) * NU + c];
            double d = a - b, mag = (a < 0 ? -a : a) + (b < 0 ? -b : b) + DU_MAX[c];
            if ((d < 0 ? -d : d) > DU_MAX[c] + TOL_ULPS * R_EPS * mag) fail("rate limit exceeded", k * NU + c);
        }
    }
}

static void check_all_finite(const real_t *v, int n, const char *what)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!finite(v[i])) fail(what, i);
    }
}

/* The status flags that y and r call for (NOT_CONVERGED is the QP's to set). */
static int expected_input_flags(const real_t *y, const real_t *r)
{
    int i, flags = (y == NULL) ? S_BAD_MEASUREMENT : 0;
    for (i = 0; y != NULL && i < NY; ++i) {
        if (!finite(y[i])) flags = S_BAD_MEASUREMENT;
    }
    for (i = 0; y != NULL && i < NY && flags == 0; ++i) {
        real_t v = y[i] - Y0_(i);
        if (v > Y_LIMIT[i] || v < -Y_LIMIT[i]) flags = S_OUT_OF_RANGE;
    }
    for (i = 0; r != NULL && i < NR; ++i) {   /* non-finite or beyond the reference range */
        real_t v = r[i] - R0_(i);
        if (!finite(r[i]) || v > R_LIMIT[i] || v < -R_LIMIT[i]) {
            flags |= S_BAD_REFERENCE;
        }
    }
    return flags;
}

#ifdef FUZZ_TRACE
static void trace(const char *what, const real_t *v, int n)
{
    int i;
    fprintf(stderr, "%s", what);
    for (i = 0; v != NULL && i < n; ++i) fprintf(stderr, " %.17g", (double)v[i]);
    fprintf(stderr, "%s\n", v == NULL ? " NULL" : "");
}
#define TRACE(what, v, n) trace(what, v, n)
#else
#define TRACE(what, v, n) ((void)0)
#endif

static void do_step(WS_T *ws, const real_t *y, const real_t *r)
{
    real_t u[NU], xa[NXA], prev[NU], du[NU];
    int i, status;
    for (i = 0; i < NU; ++i) prev[i] = ws->u_prev[i];
    TRACE("step y", y, NY);
    TRACE("     r", r, NR);
    status = FN_STEP(ws, y, r, u);
    TRACE("     u", u, NU);
    FN_GET_ESTIMATE(ws, xa);
    TRACE("     xa", xa, NXA);
    if ((status & ~STATUS_ALL) != 0) fail("unknown status bits", status);
    if ((status & ~S_NOT_CONVERGED) != expected_input_flags(y, r)) fail("status does not match the inputs", status);
    check_all_finite(u, NU, "u not finite");
    check_currents(u, 0, 1);
    for (i = 0; i < NU; ++i) {
        if (U0_(i) + ws->u_prev[i] != u[i]) fail("fed-back input differs from the command", i);
        du[i] = ws->u_prev[i];
    }
    check_rates(prev, du, 1);
    FN_GET_ESTIMATE(ws, xa);
    check_all_finite(xa, NXA, "estimate not finite");
}

static void do_qp(WS_T *ws, const real_t *g)
{
    real_t z[NV];
    int k, bad = 0, status;
    TRACE("qp g", g, NV);
    status = FN_QP_SOLVE(ws, g, z);
    TRACE("   z", z, NV);
    for (k = 0; k < NV; ++k) bad |= !finite(g[k]);
    if (status < S_QP_OK || status > S_QP_BAD_INPUT) fail("unknown QP status", status);
    if ((status == S_QP_BAD_INPUT) != bad) fail("QP BAD_INPUT does not match g", status);
    check_all_finite(z, NV, "z not finite");
    for (k = 0; k < NM; ++k) check_currents(&z[k * NU], k, 0);
    check_rates(ws->u_prev, z, NM);
}

static void recover(WS_T *ws)
{
    real_t y[NY], r[NR];
    int k;
    for (k = 0; k < NY; ++k) y[k] = Y0_(k);   /* the operating point */
    for (k = 0; k < NR; ++k) r[k] = R0_(k);
    for (k = 0; k < RECOVERY; ++k) do_step(ws, y, r);
    check_all_finite(ws->xa, NXA, "workspace xa");
    check_all_finite(ws->u_prev, NU, "workspace u_prev");
    check_all_finite(ws->r_prev, NR, "workspace r_prev");
    check_all_finite(ws->xt, NX, "workspace xt");
    check_all_finite(ws->ut, NU, "workspace ut");
    check_all_finite(ws->g, NV, "workspace g");
    check_all_finite(ws->z, NV, "workspace z");
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static WS_T ws;
    reader rd;
    real_t y[NY], r[NR], g[NV];
    int i;
    rd.p = data;
    rd.n = size;
    FN_INIT(&ws);
    while (rd.n > 0) {
        uint8_t op = next_byte(&rd);
        if (op % 8u <= 4u) {
            for (i = 0; i < NY; ++i) y[i] = Y0_(i) + next_value(&rd, Y_LIMIT[i]);
            for (i = 0; i < NR; ++i) r[i] = R0_(i) + next_value(&rd, R_LIMIT[i]);
            do_step(&ws, (op & 16u) ? NULL : y, (op & 8u) ? NULL : r);
        } else if (op % 8u <= 6u) {
            for (i = 0; i < NV; ++i) {
                g[i] = next_value(&rd, (real_t)(1 + (op >> 3)));
                if (QP_G_CLAMP && finite(g[i]) && g[i] > G_MAX) g[i] = G_MAX;
                if (QP_G_CLAMP && finite(g[i]) && g[i] < -G_MAX) g[i] = -G_MAX;
            }
            do_qp(&ws, g);
        } else {
            FN_INIT(&ws);
        }
    }
    recover(&ws);
    return 0;
}
