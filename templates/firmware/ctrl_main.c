/* ctrl_main.c -- harness of one measured controller function (ofmpc_gen.toolchain.qemu).
 *
 * bench_cfg.h (written per build) names the controller and the function:
 *   BENCH_HDR, BENCH_WS, BENCH_REAL, BENCH_INIT, BENCH_NIN, BENCH_NOUT,
 *   BENCH_FN and BENCH_ARGS(ws, in, out) -> its arguments (three or four; on the
 *   target they are passed in r0..r3, missing ones as 0).  A function with a real
 *   argument besides (a scheduler's step(ws, y, r, omega, u), omega = in[BENCH_NIN - 1]):
 *   BENCH_ARGS is the C call, BENCH_REG_ARGS(ws, in, out) the four pointers for r0..r3
 *   and BENCH_FP(in) the real; the image is built with -DBENCH_FP_ARG (meas.S loads it
 *   into s0 / d0).
 * bench_in.c holds the replayed inputs bench_in[bench_n][BENCH_NIN].
 * Target: BENCH_EMPTY calls of the empty function (tag E: the overhead), then the
 * workspace is initialised and call k gets row k (tag R), each call between two
 * SysTick reads (meas.S); -DBENCH_VERNIER: each call BENCH_PHASES times from the same
 * workspace (bench.c).  Host (-DBENCH_HOST): the same calls, no timing.
 */
#include <stddef.h>
#include <string.h>
#include "bench_cfg.h"
#include BENCH_HDR
#include "bench.h"

#ifndef BENCH_EMPTY
#define BENCH_EMPTY 8
#endif

extern const BENCH_REAL bench_in[][BENCH_NIN];
extern const int bench_n;
static BENCH_WS bench_ws;
static BENCH_REAL bench_out[BENCH_NOUT];

#define NWORDS ((int)(sizeof bench_out / 4u))

#ifdef BENCH_HOST
int main(void)
{
    struct meas m = {0};
    int k;
    BENCH_INIT(&bench_ws);
    for (k = 0; k < bench_n; k++) {
        m.ret = (uint32_t)BENCH_FN(BENCH_ARGS(&bench_ws, bench_in[k], bench_out));
        bench_record('R', k, &m, 0u, bench_out, NWORDS);
    }
    return 0;
}
#else
#ifdef BENCH_VERNIER
static BENCH_WS bench_snapshot;     /* the state before the call, restored per phase */
#endif

#ifdef BENCH_FP_ARG
#ifndef BENCH_REG_ARGS
#error "BENCH_FP_ARG needs BENCH_REG_ARGS and BENCH_FP in bench_cfg.h"
#endif
#define TARGET_ARGS BENCH_REG_ARGS
#define CALL_FP(in) BENCH_FP(in)
#else
#define TARGET_ARGS BENCH_ARGS
#define CALL_FP(in) ((BENCH_REAL)0)
#endif

static void call(char tag, int k, void (*fn)(void), const void *a0, const void *a1,
                 const void *a2, const void *a3, BENCH_REAL fa, const void *out, int nwords)
{
    struct meas m = {0};
    m.fn = fn;
    m.a[0] = a0;
    m.a[1] = a1;
    m.a[2] = a2;
    m.a[3] = a3;
    memcpy(m.fa, &fa, sizeof fa);      /* meas.S loads it only with -DBENCH_FP_ARG */
#ifdef BENCH_VERNIER
    bench_snapshot = bench_ws;
    bench_call(tag, k, &m, out, nwords, &bench_ws, &bench_snapshot, sizeof bench_ws);
#else
    bench_call(tag, k, &m, out, nwords, 0, 0, 0u);
#endif
}

#define CALL_ARGS(...) CALL_ARGS4(__VA_ARGS__, 0, 0)
#define CALL_ARGS4(a, b, c, d, ...) (const void *)(a), (const void *)(b), (const void *)(c), \
    (const void *)(d)

int main(void)
{
    int k;
    bench_timers_start();
    for (k = 0; k < BENCH_EMPTY; k++)
        call('E', k, meas_empty, 0, 0, 0, 0, (BENCH_REAL)0, 0, 0);
    BENCH_INIT(&bench_ws);
    for (k = 0; k < bench_n; k++)
        call('R', k, (void (*)(void))BENCH_FN,
             CALL_ARGS(TARGET_ARGS(&bench_ws, bench_in[k], bench_out)), CALL_FP(bench_in[k]),
             bench_out, NWORDS);
    return 0;
}
#endif
