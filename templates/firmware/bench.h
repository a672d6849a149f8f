/* bench.h -- the measurement record shared by meas.S and the harness mains. */
#ifndef BENCH_H
#define BENCH_H
#include <stdint.h>

/* Phases of the vernier mode (-DBENCH_VERNIER): one SysTick tick at shift=0 = 40 ns. */
#define BENCH_PHASES 40

struct meas {                   /* offsets fixed: meas.S */
    void (*fn)(void);           /*  0 function called */
    const void *a[4];           /*  4 its arguments r0..r3 */
    uint32_t s0, s1;            /* 20 SYST_CVR before / after */
    uint32_t ret;               /* 28 r0 on return */
    uint32_t sp;                /* 32 SP at the blx */
    uint32_t p0, p1;            /* 36 APB timer 0 VALUE before / after */
    uint32_t fa[2];             /* 44 the real argument in s0 / d0 (-DBENCH_FP_ARG only) */
};

void meas_call(struct meas *m);
void meas_empty(void);
void bench_emit(const char *s);
void bench_timers_start(void);
void bench_sync(unsigned p);
void bench_call(char tag, int k, struct meas *m, const void *out, int nwords,
                void *state, const void *snapshot, unsigned state_bytes);
void bench_paint(void);
uint32_t bench_lowest(void);
void bench_record(char tag, int k, const struct meas *m, uint32_t lowest,
                  const void *out, int nwords);
#endif
