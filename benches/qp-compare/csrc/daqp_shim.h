/* The benchmark's view of DAQP (see daqp_shim.c). */
#ifndef QPD_SHIM_H
#define QPD_SHIM_H

struct qpd_solver;

/* n variables, m constraints of which the first ms are simple bounds; h (n x n) and the
 * m - ms general rows a (row-major); soft[i] != 0 marks a soft constraint. NULL on failure. */
struct qpd_solver *qpd_new(int n, int m, int ms, const double *h, const double *a,
                           const int *soft);
/* Overrides DAQP's settings (an argument <= 0 keeps the current value). */
void qpd_configure(struct qpd_solver *s, int iter_limit, int cycle_tol, double primal_tol,
                   double pivot_tol);
/* Solves with linear cost f (n), bounds bl <= (x; a x) <= bu (m; +-1e30 for none) and, if
 * rho is not NULL, each soft constraint's reciprocal quadratic weight (penalty
 * s^2 / (2 rho)). Writes x (n) and the iterations; returns DAQP's exit flag. */
int qpd_solve(struct qpd_solver *s, const double *f, const double *bu, const double *bl,
              const double *rho, double *x, int *iter);
void qpd_free(struct qpd_solver *s);

#endif
