
#include <string.h>
#include "api.h"
#include "bench_data.h"
static DAQPWorkspace work;
static DAQPProblem qp;
static double f[NV], x[NV], lam[NC];
static int sense[NC];
static DAQPResult res;
int bench_init(void) {
    double t = 0.0;
    memset(&work, 0, sizeof work); memset(&qp, 0, sizeof qp);
    qp.n = NV; qp.m = NC; qp.ms = 0; qp.H = H; qp.f = f; qp.A = A;
    qp.bupper = BU; qp.blower = BL; qp.sense = sense;
    return setup_daqp(&qp, &work, &t) < 0 ? 1 : 0;
}
void bench_prepare(int i, const double *in) { (void)i; memcpy(f, in, sizeof f); }
int bench_solve(void) {
    memset(sense, 0, sizeof sense);
    daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_sense, &work, &qp);
    res.x = x; res.lam = lam;
    daqp_solve(&res, &work);
    return res.exitflag > 0 ? res.iter : -res.iter;
}
void bench_result(int i, double *out) { (void)i; memcpy(out, x, sizeof x); }
