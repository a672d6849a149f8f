
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef BENCH_CALLGRIND
#include <valgrind/callgrind.h>
#endif
int bench_init(void);
void bench_prepare(int i, const double *in);
int bench_solve(void);
void bench_result(int i, double *out);

static double now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}
static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
int main(int argc, char **argv) {
    int hdr[3], reps, i, r, cg;
    FILE *f;
    double *in, *out, *t;
    if (argc < 4) { fprintf(stderr, "usage: in out reps\n"); return 2; }
    reps = atoi(argv[3]);
    cg = argc > 4 && strcmp(argv[4], "cg") == 0;
    if (reps < 1) reps = 1;
    f = fopen(argv[1], "rb");
    if (!f || fread(hdr, sizeof(int), 3, f) != 3) return 3;
    in = malloc(sizeof(double) * (size_t)hdr[0] * (size_t)hdr[1]);
    if (fread(in, sizeof(double), (size_t)hdr[0] * (size_t)hdr[1], f) != (size_t)hdr[0] * (size_t)hdr[1]) return 3;
    fclose(f);
    out = malloc(sizeof(double) * (size_t)hdr[0] * (size_t)(hdr[2] + 3));
    t = malloc(sizeof(double) * (size_t)reps);
    if (bench_init() != 0) return 4;
    for (i = 0; i < hdr[0]; i++) {
        double *o = out + (size_t)i * (size_t)(hdr[2] + 3);
        int it = 0;
        for (r = 0; r < reps; r++) {
            double t0;
            bench_prepare(i, in + (size_t)i * (size_t)hdr[1]);
            if (cg) {
#ifdef BENCH_CALLGRIND
                CALLGRIND_ZERO_STATS;
                it = bench_solve();
                CALLGRIND_DUMP_STATS;
#else
                it = bench_solve();
#endif
                t[r] = 0.0;
                continue;
            }
            t0 = now_ns();
            it = bench_solve();
            t[r] = now_ns() - t0;
        }
        bench_result(i, o);
        qsort(t, (size_t)reps, sizeof(double), cmp);
        o[hdr[2]] = (double)it;
        o[hdr[2] + 1] = t[reps / 2];
        o[hdr[2] + 2] = t[reps - 1];
    }
    f = fopen(argv[2], "wb");
    if (!f) return 5;
    fwrite(out, sizeof(double), (size_t)hdr[0] * (size_t)(hdr[2] + 3), f);
    fclose(f);
    return 0;
}
