/* The entry points of riccati_qp.c that other C files call (osqp_qp.c polishes with it). */
#ifndef RICCATI_QP_H
#define RICCATI_QP_H

void *rqp_create(int N, int nx, int nu, const double *scale, double tol_bound,
                 double tol_dual, int max_iter);
void rqp_set_pattern(void *handle, const int *a_start, const int *a_rows,
                     const int *b_start, const int *b_rows);
void rqp_free(void *handle);
int rqp_solve_on(void *handle, const int *held, const double *H, const double *T,
                 const double *A, const double *B, const double *q, const double *c,
                 const double *x0, const double *lbu, const double *ubu, double *d,
                 double *y);
int rqp_solve_from(void *handle, const int *held, const double *H, const double *T,
                   const double *A, const double *B, const double *q, const double *c,
                   const double *x0, const double *lbu, const double *ubu, double *d,
                   double *y, int *iterations);

#endif
