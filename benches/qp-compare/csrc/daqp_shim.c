/*
 * A small, owned DAQP workspace for the benchmark: set up once for a fixed Hessian, rows and
 * soft/hard pattern, then solved sample after sample with new f, bounds and soft weights.
 * DAQP keeps its working set between solves, so each solve is warm-started from the last
 * one's active set (the way DAQP is used in MPC). Only this file's functions are called from
 * Rust, so the Rust side never needs DAQP's struct layouts.
 */
#include <stdlib.h>
#include <string.h>

#include "api.h"
#include "utils.h"
#include "daqp_shim.h"

struct qpd_solver {
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPResult res;
    int n;
    int m;
};

static void qpd_release(struct qpd_solver *s)
{
    free(s->qp.H);
    free(s->qp.f);
    free(s->qp.A);
    free(s->qp.bupper);
    free(s->qp.blower);
    free(s->qp.sense);
    free(s->res.x);
    free(s->res.lam);
    free(s);
}

struct qpd_solver *qpd_new(int n, int m, int ms, const double *h, const double *a,
                           const int *soft)
{
    struct qpd_solver *s;
    size_t nn = (size_t)n, mm = (size_t)m, rows = (size_t)(m - ms);
    int i;
    if (n <= 0 || m < ms || ms < 0) {
        return NULL;
    }
    s = calloc(1, sizeof(*s));
    if (s == NULL) {
        return NULL;
    }
    s->n = n;
    s->m = m;
    s->qp.n = n;
    s->qp.m = m;
    s->qp.ms = ms;
    s->qp.H = malloc(nn * nn * sizeof(double));
    s->qp.f = calloc(nn, sizeof(double));
    s->qp.A = malloc((rows * nn + 1) * sizeof(double));
    s->qp.bupper = malloc(mm * sizeof(double));
    s->qp.blower = malloc(mm * sizeof(double));
    s->qp.sense = calloc(mm, sizeof(int));
    s->res.x = calloc(nn, sizeof(double));
    s->res.lam = calloc(mm, sizeof(double));
    if (s->qp.H == NULL || s->qp.f == NULL || s->qp.A == NULL || s->qp.bupper == NULL ||
        s->qp.blower == NULL || s->qp.sense == NULL || s->res.x == NULL || s->res.lam == NULL) {
        qpd_release(s);
        return NULL;
    }
    memcpy(s->qp.H, h, nn * nn * sizeof(double));
    memcpy(s->qp.A, a, rows * nn * sizeof(double));
    for (i = 0; i < m; i++) {
        s->qp.bupper[i] = DAQP_INF;
        s->qp.blower[i] = -DAQP_INF;
        s->qp.sense[i] = soft[i] ? DAQP_SOFT : 0;
    }
    s->work.settings = NULL;
    if (setup_daqp(&s->qp, &s->work, NULL) < 0) {
        qpd_release(s);
        return NULL;
    }
    return s;
}

void qpd_configure(struct qpd_solver *s, int iter_limit, int cycle_tol, double primal_tol,
                   double pivot_tol)
{
    if (iter_limit > 0) {
        s->work.settings->iter_limit = iter_limit;
    }
    if (cycle_tol > 0) {
        s->work.settings->cycle_tol = cycle_tol;
    }
    if (primal_tol > 0) {
        s->work.settings->primal_tol = primal_tol;
    }
    if (pivot_tol > 0) {
        s->work.settings->pivot_tol = pivot_tol;
    }
}

int qpd_solve(struct qpd_solver *s, const double *f, const double *bu, const double *bl,
              const double *rho, double *x, int *iter)
{
    size_t nn = (size_t)s->n, mm = (size_t)s->m;
    int flag;
    memcpy(s->qp.f, f, nn * sizeof(double));
    memcpy(s->qp.bupper, bu, mm * sizeof(double));
    memcpy(s->qp.blower, bl, mm * sizeof(double));
    flag = daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, &s->work, &s->qp);
    if (flag < 0) {
        return flag;
    }
    /* DAQP takes non-const pointers but only reads the weights. */
    if (rho != NULL && !daqp_set_soft_weights(&s->work, (double *)rho, (double *)rho, NULL, NULL)) {
        return -100;
    }
    daqp_solve(&s->res, &s->work);
    memcpy(x, s->res.x, nn * sizeof(double));
    *iter = s->res.iter;
    return s->res.exitflag;
}

void qpd_free(struct qpd_solver *s)
{
    if (s == NULL) {
        return;
    }
    free_daqp_workspace(&s->work);
    free_daqp_ldp(&s->work);
    qpd_release(s);
}
