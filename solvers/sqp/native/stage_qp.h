/* The one C signature of the SQP's stage-wise QP solvers (riccati_qp.c, osqp_qp.c), which
 * the C iterations (sqp_engine.c) call through a function pointer.
 *
 * The QP (solvers/sqp/transcription.py, by stages): stage k < N has the state step dx_k
 * (nx) and the input step du_k (nu), cost block H_k over [dx_k; du_k] (column-major,
 * nb = nx + nu) and gradient q_k; the terminal block T acts on [dx_N; du_{N-1}] with the
 * gradient q_N on dx_N (q has N nb + nx entries); dynamics dx_{k+1} = A_k dx_k + B_k du_k
 * + c_k (A_k nx x nx, B_k nx x nu, column-major), dx_0 = x0, boxes lbu_k <= du_k <= ubu_k.
 *
 * Solution: the step d = [dx_0, du_0, ..., dx_{N-1}, du_{N-1}, dx_N] and the multipliers
 * y = [initial rows (nx), dynamics rows (N nx), input boxes (N nu)] in OSQP's convention
 * (P d + q + A^T y = 0 for the rows dx_0 = x0, dx_{k+1} - A_k dx_k - B_k du_k = c_k and
 * the boxes; positive on an upper bound).
 */
#ifndef STAGE_QP_H
#define STAGE_QP_H

typedef struct {
    int iterations;   /* the solver's own iterations */
    int timed_out;    /* stopped by time_limit */
    double build_s;   /* s spent passing the data */
    double solve_s;   /* s spent solving */
    char status[64];  /* the solver's status text */
} stage_qp_report;

/* The return code of a solver that takes unconvexified stage blocks (riccati_qp.c) when a
 * stage's reduced input Hessian is not positive definite. */
#define STAGE_QP_NOT_DEFINITE 2

/* Returns 0 when d and y hold the QP's solution, STAGE_QP_NOT_DEFINITE (see above), other
 * codes for other failures. time_limit: s, negative for none (solvers without a time limit
 * ignore it). */
typedef int (*stage_qp_solve)(void *handle, const double *H, const double *T, const double *A,
                              const double *B, const double *q, const double *c,
                              const double *x0, const double *lbu, const double *ubu,
                              double time_limit, double *d, double *y,
                              stage_qp_report *report);

#include <time.h>

/* CLOCK_MONOTONIC in s: the clock of Python's time.perf_counter on Linux. */
static inline double stage_qp_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

#endif
