/* The boundary of the SQP's C iterations (sqp_engine.c) with Python: solvers/sqp/engine.py
 * mirrors each structure below as a ctypes.Structure, field for field (a test parses this
 * header and compares). One declaration per line: "type name; comment".
 *
 * Layouts: z = [x_0, w_0, ..., x_{N-1}, w_{N-1}, x_N] (n = N (nx + nu) + nx); multipliers
 * y = [initial rows (nx), dynamics rows (N nx), input boxes (N nu)] in OSQP's convention
 * (m = nx (N + 1) + nu N, the first n_eq = nx (N + 1) of them the equality rows); states
 * (N+1, nx) and inputs (N, nu) row-major. Times in s on CLOCK_MONOTONIC (Python's
 * time.perf_counter on Linux).
 */
#ifndef SQP_ENGINE_H
#define SQP_ENGINE_H

/* How a solve ended (sqp_engine_solve's return). */
enum { ENG_CONVERGED, ENG_WORKING_PRECISION, ENG_REAL_TIME, ENG_ITERATION_LIMIT,
       ENG_DEADLINE, ENG_NON_FINITE, ENG_QP_FAILED, ENG_LINE_SEARCH_FAILED };

/* What one solve is asked (read only). */
typedef struct {
    int rti; /* the real-time iteration: one QP, its full step, no line search */
    int max_iter; /* SQP iterations */
    int warm; /* 1: z from warm_states and warm_inputs; 0: z as the caller wrote it */
    int shift; /* the warm start advanced by one stage (the closed loop) */
    int warm_y; /* 1: the first linearisation's multipliers from warm_y (else zeros) */
    int reinit; /* a drifted warm start may be re-initialised by the rollout of its inputs */
    int gn_phase; /* Gauss-Newton QPs until near a KKT point (exact Hessian, cold start) */
    int indefinite_shift; /* where a free input's G_ww is shifted, keep that QP (else the exact
                             QP by the Riccati active set, else the Gauss-Newton QP) */
    double alpha; /* the objective weighting */
    double kkt_tol; /* scaled KKT residual to converge */
    double feas_tol; /* largest defect to converge (m, rad, m/s, rad/s) */
    double reinit_defect; /* largest defect of a warm start above which it is re-initialised */
    double step_floor; /* scaled step below which a near-converged iterate is final */
    double gn_phase_kkt; /* KKT residual below which the Gauss-Newton phase ends */
    double gn_phase_feas; /* largest defect below which the Gauss-Newton phase ends */
    double box_tol; /* input box excess (fraction of the range) clipped as round-off */
    double watch_start; /* when the solve started */
    double planned; /* s after watch_start the iterations may use (+inf: no budget) */
} sqp_settings;

/* What a solve counted (written). */
typedef struct {
    int nit; /* SQP iterations */
    int have_y; /* y holds a QP's multipliers */
    int reinit; /* the warm start may still be re-initialised */
    int reinitialised; /* the warm start was re-initialised */
    int qp_iterations; /* the QP solver's own iterations, summed */
    int timed_out; /* the failed QP stopped at its time limit */
    int gn_phase; /* still in the Gauss-Newton phase */
    int gauss_newton_qps; /* QPs with the Gauss-Newton Hessian */
    int exact_qps; /* exact QPs by the Riccati active set where a free input was shifted */
} sqp_counters;

/* The solve's residuals, cost and time split (written). */
typedef struct {
    double kkt; /* scaled KKT residual at the last linearisation (NaN before a QP) */
    double feas; /* largest equality residual there */
    double J; /* the cost there */
    double t_lin; /* time in the linearisation and merit functions */
    double t_build; /* time passing QPs to the QP solver */
    double t_qp; /* time in the QP solver */
    double watch_last; /* when the last iteration ended */
    double watch_slowest; /* the longest iteration */
    char status[64]; /* the QP solver's status text, after ENG_QP_FAILED */
} sqp_report;

/* The arrays a solve reads and writes, bound once (sqp_engine_bind; the caller owns them). */
typedef struct {
    double *z; /* n: the iterate (in with warm 0; out) */
    double *y; /* m: the last QP's multipliers (out, where have_y) */
    double *rho; /* n_eq: the merit's penalties (out) */
    double *xi0; /* nx: the measured state (in) */
    double *warm_states; /* (N+1) nx: the warm start's states (in with warm) */
    double *warm_inputs; /* N nu: the warm start's inputs (in with warm) */
    double *warm_y; /* m: the warm start's multipliers (in with warm_y) */
    double *states; /* (N+1) nx: the solution's states (out) */
    double *inputs; /* N nu: its inputs, round-off outside the boxes clipped (out) */
} sqp_io;

void sqp_engine_bind(void *handle, const sqp_io *io);
void sqp_engine_exact_solver(void *handle, void *solve, void *qp);
int sqp_engine_solve(void *handle, const sqp_settings *s, sqp_counters *c, sqp_report *r);
int sqp_engine_layout(int which);

#endif
