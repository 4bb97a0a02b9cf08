/* The types the SQP engine's two C files share (sqp_engine.c: the solve's control flow;
 * sqp_merit.c: the evaluations on the z layout and the line search). Internal: Python sees
 * only sqp_engine.h. */
#ifndef SQP_ENGINE_INTERNAL_H
#define SQP_ENGINE_INTERNAL_H

#include "sqp_engine.h"
#include "stage_qp.h"

#define ENGINE_INTERNAL __attribute__((visibility("hidden")))

typedef long long int casadi_int;
typedef int (*casadi_fn)(const double **arg, double **res, casadi_int *iw, double *w, int mem);

/* the outputs of sqp_linearise (the exact-Hessian transcription has all, or the first 10
 * unconvexified; the Gauss-Newton one the first 8) */
enum { OUT_H, OUT_G, OUT_A, OUT_B, OUT_DEFECT, OUT_HT, OUT_GT, OUT_J, OUT_H_GN, OUT_HT_GN,
       OUT_CVX_H, OUT_CVX_LIN, OUT_CVX_P, OUT_CVX_TXW, OUT_CVX_PIVOT, OUT_CVX_P0, MAX_OUT };

typedef struct {
    double *out[MAX_OUT];
    double *c;   /* NLP equality residual [x_0 - xi0; -defect] (n_eq) */
    double feas; /* max |c|, NaN if any entry is */
} lin_t;

typedef struct {
    int N, nx, nu, nb, n, n_eq, m, exact, convexified, n_out;
    casadi_fn lin_fn, merit_fn, step_fn;
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
    lin_t slot[2];
    stage_qp_solve qp_solve, exact_solve; /* the backend's QP solver; the Riccati active set */
    void *qp, *exact_qp;
    sqp_io io;
    double *lb, *ub, *scale, *range;                 /* nu, nu, n, nu */
    double *theta; /* the runtime parameters, the last input of every generated function */
    double *grad, *q, *x0, *c_qp, *lbu, *ubu, *Hzero; /* the QP's data */
    double *d, *d_soc, *y_prev, *y_soc, *y_first, *z_trial, *merit_c, *merit_defect;
    double *sw_H, *sw_lin, *sw_P, *sw_Txw, *sw_P0, *sw_work; /* the sweep with shifts */
    int *held; /* N nu: the inputs the last QP held on a bound */
} engine_t;

/* One solve's running state beside its counters and report. */
typedef struct {
    engine_t *e;
    const sqp_settings *s;
    sqp_counters *c;
    sqp_report *r;
    double *z, *y, *rho;
    const double *xi0;
    int cur;          /* the slot of the current linearisation */
    int convexified;  /* this iteration's QP is a convexified one */
    int gauss_newton; /* this iteration's QP has the Gauss-Newton blocks */
    int by_riccati;   /* the exact QP by the Riccati active set first (a free input shifted) */
    double time_limit;
    const double *H, *T, *lin; /* this iteration's QP blocks; the convexification's q terms */
    const double *cvx_P, *cvx_Txw, *cvx_P0; /* the convexification's multiplier map */
    stage_qp_solve solve; /* the QP solver of this iteration's QP and its correction */
    void *qp;
    stage_qp_report qp_report;
} run_t;

ENGINE_INTERNAL void sqp_eng_linearise(engine_t *e, lin_t *slot, const double *z,
                                       const double *xi0, double alpha, const double *y);
ENGINE_INTERNAL void sqp_eng_timed_linearise(run_t *u, lin_t *slot, const double *z,
                                             const double *y);
ENGINE_INTERNAL void sqp_eng_gradient(const engine_t *e, const lin_t *slot, double *grad);
ENGINE_INTERNAL double sqp_eng_kkt_residual(const engine_t *e, const lin_t *slot,
                                            const double *grad, const double *y);
ENGINE_INTERNAL void sqp_eng_count_qp(run_t *u);
ENGINE_INTERNAL int sqp_eng_line_search(run_t *u, const lin_t *L, double *t, const double **step,
                                        int *accepted);
void sqp_engine_warm_start(void *handle, const double *states, const double *inputs,
                           const double *xi0, int shift, double *z);
void sqp_engine_unpack(void *handle, const double *z, double box_tol, double *states,
                       double *inputs);

#endif
