/* The Riccati-based primal active-set QP solver of riccati_qp.c (its comment states the QP,
 * the layouts and the conventions). */
#ifndef RICCATI_QP_H
#define RICCATI_QP_H

enum { RQP_SOLVED = 0, RQP_ITERATION_CAP = 1, RQP_NOT_DEFINITE = 2, RQP_BAD_BOUNDS = 3 };

void *rqp_create(int N, int nx, int nu);
void rqp_free(void *handle);
int rqp_solve(void *handle, const double *H, const double *T, const double *A,
              const double *B, const double *q, const double *c, const double *x0,
              const double *lbu, const double *ubu, const double *scale, double tol_bound,
              double tol_dual, int max_iter, double *d, double *y0, double *y_dyn,
              double *y_box, int *active, int *iterations);

#endif
