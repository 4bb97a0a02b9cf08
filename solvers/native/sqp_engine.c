/* The SQP's iterations in C around the compiled linearisation and the Riccati active-set
 * QP (riccati_qp.c): SqpSolver.solve of solvers/sqp_osqp.py on its regular path, one call
 * per solve. Built by solvers/sqp_fused.py with gcc; the linearisation is the CasADi
 * function sqp_linearise of solvers/qp_transcription.py, compiled by CasADi's code
 * generator and handed over as a function pointer.
 *
 * Each iteration: the convergence tests at the current linearisation, the QP assembled from
 * the stage blocks and solved, the multipliers mapped back through the convexification,
 * and (without the real-time iteration) the full step's linearisation, whose cost and
 * defects are the l1 merit's parts: accepted, it is the next iteration's linearisation.
 * The comparisons are those of the Python loop, in its order. Whatever that loop does
 * beyond this path returns control to it ("hand back") with the state at the start of the
 * iteration: a warm start to re-initialise, a convexification that needs a shift (the
 * compiled sweep's smallest pivot not positive), a non-finite linearisation, a failed QP,
 * a full step the merit rejects (the second-order correction and the backtracking).
 *
 * Layouts: z = [x_0, w_0, ..., x_{N-1}, w_{N-1}, x_N] (n = N (nx + nu) + nx); multipliers
 * y = [initial rows (nx), dynamics rows (N nx), input boxes (N nu)] in OSQP's convention.
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "riccati_qp.h"

typedef long long int casadi_int;
typedef int (*casadi_fn)(const double **arg, double **res, casadi_int *iw, double *w, int mem);

/* the outputs of sqp_linearise (the exact-Hessian transcription has all, Gauss-Newton 8) */
enum { OUT_H, OUT_G, OUT_A, OUT_B, OUT_DEFECT, OUT_HT, OUT_GT, OUT_J, OUT_H_GN, OUT_HT_GN,
       OUT_CVX_H, OUT_CVX_LIN, OUT_CVX_P, OUT_CVX_TXW, OUT_CVX_PIVOT, MAX_OUT };

/* return codes of sqp_engine_solve */
enum { ENG_CONVERGED = 0, ENG_WORKING_PRECISION = 1, ENG_REAL_TIME = 2,
       ENG_ITERATION_LIMIT = 3, ENG_DEADLINE = 4, ENG_HAND_BACK = 5 };

typedef struct {
    double *out[MAX_OUT];
    double *c;   /* NLP equality residual [x_0 - xi0; -defect] (n_eq) */
    double feas; /* max |c|, NaN if any entry is */
} lin_t;

typedef struct {
    int N, nx, nu, nb, n, n_eq, m, exact, n_out;
    casadi_fn fn;
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
    lin_t slot[2];
    void *qp;
    double *lb, *ub, *scale, *range;       /* nu, nu, n, nu */
    double *q, *grad, *x0, *lbu, *ubu, *T0; /* the QP's data */
    double *d, *y_prev, *z_trial, *Hzero;
    int *active;
    double tol_bound, tol_dual;
    int qp_max_iter;
} engine_t;

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* sizes: n_out output sizes of the linearisation; work: sz_arg, sz_res, sz_iw, sz_w */
void *sqp_engine_create(int N, int nx, int nu, int exact, void *fn, const long long *work,
                        int n_out, const int *sizes, const double *lb, const double *ub,
                        double tol_bound, double tol_dual, int qp_max_iter) {
    engine_t *e = calloc(1, sizeof(engine_t));
    int i, s, k;
    e->N = N;
    e->nx = nx;
    e->nu = nu;
    e->nb = nx + nu;
    e->n = N * e->nb + nx;
    e->n_eq = nx * (N + 1);
    e->m = e->n_eq + nu * N;
    e->exact = exact;
    e->n_out = n_out;
    e->fn = (casadi_fn)fn;
    e->arg = calloc(work[0] > 5 ? work[0] : 5, sizeof(double *));
    e->res = calloc(work[1] > MAX_OUT ? work[1] : MAX_OUT, sizeof(double *));
    e->iw = calloc(work[2] > 1 ? work[2] : 1, sizeof(casadi_int));
    e->w = calloc(work[3] > 1 ? work[3] : 1, sizeof(double));
    for (s = 0; s < 2; s++) {
        for (i = 0; i < n_out; i++) e->slot[s].out[i] = calloc(sizes[i], sizeof(double));
        e->slot[s].c = calloc(e->n_eq, sizeof(double));
    }
    e->qp = rqp_create(N, nx, nu);
    e->lb = calloc(nu, sizeof(double));
    e->ub = calloc(nu, sizeof(double));
    e->range = calloc(nu, sizeof(double));
    e->scale = calloc(e->n, sizeof(double));
    for (i = 0; i < nu; i++) {
        e->lb[i] = lb[i];
        e->ub[i] = ub[i];
        e->range[i] = ub[i] - lb[i];
    }
    for (i = 0; i < e->n; i++) e->scale[i] = 1.0;
    for (k = 0; k < N; k++)
        for (i = 0; i < nu; i++) e->scale[k * e->nb + nx + i] = e->range[i];
    e->q = calloc(e->n, sizeof(double));
    e->grad = calloc(e->n, sizeof(double));
    e->x0 = calloc(nx, sizeof(double));
    e->lbu = calloc(N * nu, sizeof(double));
    e->ubu = calloc(N * nu, sizeof(double));
    e->Hzero = calloc(e->nb * e->nb, sizeof(double));
    e->d = calloc(e->n, sizeof(double));
    e->y_prev = calloc(e->m, sizeof(double));
    e->z_trial = calloc(e->n, sizeof(double));
    e->active = calloc(N * nu, sizeof(int));
    e->tol_bound = tol_bound;
    e->tol_dual = tol_dual;
    e->qp_max_iter = qp_max_iter;
    return e;
}

void sqp_engine_free(void *handle) {
    engine_t *e = handle;
    int i, s;
    if (!e) return;
    for (s = 0; s < 2; s++) {
        for (i = 0; i < e->n_out; i++) free(e->slot[s].out[i]);
        free(e->slot[s].c);
    }
    rqp_free(e->qp);
    free(e->arg); free(e->res); free(e->iw); free(e->w);
    free(e->lb); free(e->ub); free(e->range); free(e->scale); free(e->q); free(e->grad);
    free(e->x0); free(e->lbu); free(e->ubu); free(e->Hzero); free(e->d); free(e->y_prev);
    free(e->z_trial); free(e->active);
    free(e);
}

/* The linearisation at z with the dynamics rows' multipliers of y into slot, its equality
 * residual and feasibility. */
static void linearise(engine_t *e, lin_t *slot, const double *z, const double *xi0,
                      double alpha, const double *y) {
    int i, nan = 0;
    double feas = 0.0, v;
    e->arg[0] = z;
    e->arg[1] = z + e->N * e->nb;
    e->arg[2] = xi0;
    e->arg[3] = &alpha;
    e->arg[4] = y + e->nx;
    for (i = 0; i < e->n_out; i++) e->res[i] = slot->out[i];
    e->fn(e->arg, e->res, e->iw, e->w, 0);
    for (i = 0; i < e->nx; i++) slot->c[i] = z[i] - xi0[i];
    for (i = 0; i < e->n_eq - e->nx; i++) slot->c[e->nx + i] = -slot->out[OUT_DEFECT][i];
    for (i = 0; i < e->n_eq; i++) {
        v = fabs(slot->c[i]);
        if (isnan(v)) nan = 1;
        if (v > feas) feas = v;
    }
    slot->feas = nan ? NAN : feas;
}

/* The NLP cost's gradient at the linearisation point (n): stage gradients, the terminal
 * gradient on [x_N; w_{N-1}]. */
static void gradient(const engine_t *e, const lin_t *slot, double *grad) {
    int N = e->N, nx = e->nx, nb = e->nb, i;
    const double *gT = slot->out[OUT_GT];
    memcpy(grad, slot->out[OUT_G], sizeof(double) * N * nb);
    for (i = 0; i < nx; i++) grad[N * nb + i] = gT[i];
    for (i = 0; i < e->nu; i++) grad[(N - 1) * nb + nx + i] += gT[nx + i];
}

/* max_i |grad + A^T y|_i scale_i / max(1, |J|) (SqpSolver.kkt_residual). */
static double kkt_residual(const engine_t *e, const lin_t *slot, const double *grad,
                           const double *y) {
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, k, i, j, nan = 0;
    const double *A = slot->out[OUT_A], *B = slot->out[OUT_B];
    double worst = 0.0, r, J = slot->out[OUT_J][0];
    for (k = 0; k <= N; k++) {
        const double *yk = y + nx * k, *yn = y + nx * (k + 1);
        for (j = 0; j < nx; j++) { /* x_k: its row, minus A_k^T on the next */
            r = grad[k * nb + j] + yk[j];
            if (k < N)
                for (i = 0; i < nx; i++) r -= A[k * nx * nx + i + j * nx] * yn[i];
            r = fabs(r);
            if (isnan(r)) nan = 1;
            if (r > worst) worst = r;
        }
        if (k == N) break;
        for (j = 0; j < nu; j++) { /* w_k: minus B_k^T on the next row, its box row */
            r = grad[k * nb + nx + j] + y[e->n_eq + k * nu + j];
            for (i = 0; i < nx; i++) r -= B[k * nx * nu + i + j * nx] * yn[i];
            r = fabs(r) * e->range[j];
            if (isnan(r)) nan = 1;
            if (r > worst) worst = r;
        }
    }
    if (nan) return NAN;
    return worst / fmax(1.0, fabs(J));
}

static double merit(const engine_t *e, double J, const double *c, const double *rho) {
    double v = J;
    int i;
    for (i = 0; i < e->n_eq; i++) v += rho[i] * fabs(c[i]);
    return v;
}

/* settings: [rti, max_iter, kkt_tol, feas_tol, reinit_defect, step_floor, watch_start,
 * planned end (the budget's usable part; +inf: none)].
 * counters (in/out): [nit, have_y, reinit, qp_iterations].
 * report (in/out): [kkt, feas, J, t_lin, t_build, t_qp, watch_last, watch_slowest].
 * z (n), y (m), rho (n_eq) in/out; y_first (m): multipliers of the first linearisation.
 * Returns one of the ENG_ codes; on ENG_HAND_BACK the state is that at the start of the
 * iteration that left the regular path. */
int sqp_engine_solve(void *handle, double *z, const double *xi0, double alpha,
                     const double *y_first, double *y, double *rho, const double *settings,
                     int *counters, double *report) {
    engine_t *e = handle;
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, n = e->n, n_eq = e->n_eq, k, i;
    int rti = settings[0] != 0.0, max_iter = (int)settings[1];
    double kkt_tol = settings[2], feas_tol = settings[3], reinit_defect = settings[4];
    double step_floor = settings[5], start = settings[6], planned = settings[7];
    int nit = counters[0], have_y = counters[1], reinit = counters[2], qp_iters = counters[3];
    double kkt = report[0], t_lin = report[3], t_build = report[4], t_qp = report[5];
    double last = report[6], slowest = report[7], tic, toc;
    int cur = 0, code = ENG_HAND_BACK, iterations, status;
    lin_t *L;

    tic = now_s();
    linearise(e, &e->slot[cur], z, xi0, alpha, have_y ? y : y_first);
    t_lin += now_s() - tic;
    for (;;) {
        L = &e->slot[cur];
        if (reinit && !(L->feas <= reinit_defect)) break; /* the warm start's nodes drifted */
        reinit = 0;
        if (!(isfinite(L->out[OUT_J][0]) && isfinite(L->feas))) break;
        gradient(e, L, e->grad);
        if (have_y) {
            kkt = kkt_residual(e, L, e->grad, y);
            if (kkt <= kkt_tol && L->feas <= feas_tol) {
                code = ENG_CONVERGED;
                break;
            }
        }
        if (nit == max_iter) {
            code = ENG_ITERATION_LIMIT;
            break;
        }
        if (nit && !(now_s() - start + slowest <= planned)) {
            code = ENG_DEADLINE;
            break;
        }
        if (e->exact && !(L->out[OUT_CVX_PIVOT][0] > 0.0)) break; /* needs a shift */
        /* the QP: convexified blocks and linear terms, or the Gauss-Newton ones */
        tic = now_s();
        {
            const double *H = e->exact ? L->out[OUT_CVX_H] : L->out[OUT_H];
            const double *T = e->exact ? e->Hzero : L->out[OUT_HT];
            memcpy(e->q, e->grad, sizeof(double) * n);
            if (e->exact)
                for (i = 0; i < N * nb; i++) e->q[i] += L->out[OUT_CVX_LIN][i];
            for (i = 0; i < nx; i++) e->x0[i] = xi0[i] - z[i];
            for (k = 0; k < N; k++)
                for (i = 0; i < nu; i++) {
                    double wk = z[k * nb + nx + i];
                    e->lbu[k * nu + i] = e->lb[i] - wk;
                    e->ubu[k * nu + i] = e->ub[i] - wk;
                }
            memcpy(e->y_prev, y, sizeof(double) * e->m);
            toc = now_s();
            t_build += toc - tic;
            status = rqp_solve(e->qp, H, T, L->out[OUT_A], L->out[OUT_B], e->q,
                               L->out[OUT_DEFECT], e->x0, e->lbu, e->ubu, e->range,
                               e->tol_bound, e->tol_dual, e->qp_max_iter, e->d, y,
                               y + nx, y + n_eq, e->active, &iterations);
            t_qp += now_s() - toc;
        }
        qp_iters += iterations;
        for (i = 0; i < n && status == RQP_SOLVED; i++)
            if (!isfinite(e->d[i])) status = -1;
        if (status != RQP_SOLVED) { /* the Python loop records the failure */
            memcpy(y, e->y_prev, sizeof(double) * e->m);
            qp_iters -= iterations;
            break;
        }
        if (e->exact) { /* multipliers of the original QP (nlp_multipliers) */
            const double *P = L->out[OUT_CVX_P], *Txw = L->out[OUT_CVX_TXW];
            for (k = 0; k < N; k++) {
                const double *dxn = e->d + (k + 1) * nb, *Pk = P + k * nx * nx;
                double *yk = y + nx * (k + 1);
                for (i = 0; i < nx; i++) {
                    double v = 0.0;
                    int j;
                    for (j = 0; j < nx; j++) v += Pk[i * nx + j] * dxn[j];
                    yk[i] -= v;
                }
            }
            for (i = 0; i < nx; i++) {
                double v = 0.0;
                int a;
                for (a = 0; a < nu; a++) v += Txw[i + a * nx] * e->d[(N - 1) * nb + nx + a];
                y[nx * N + i] -= v;
            }
        }
        if (rti) { /* the step is the plan: its inputs onto the QP's boxes */
            for (k = 0; k < N; k++)
                for (i = 0; i < nu; i++) {
                    double *dw = e->d + k * nb + nx + i;
                    double lo = e->lbu[k * nu + i], hi = e->ubu[k * nu + i];
                    *dw = *dw < lo ? lo : (*dw > hi ? hi : *dw);
                }
        } else if (kkt <= 100.0 * kkt_tol && L->feas <= feas_tol) {
            double step = 0.0;
            for (i = 0; i < n; i++) step = fmax(step, fabs(e->d[i]) / e->scale[i]);
            if (step <= step_floor) {
                have_y = 1;
                code = ENG_WORKING_PRECISION;
                break;
            }
        }
        if (!rti) { /* the full step, its linearisation the merit's parts */
            lin_t *trial = &e->slot[1 - cur];
            double m0, slope = 0.0, tiny;
            for (i = 0; i < n_eq; i++) rho[i] = fmax(rho[i], 1.1 * fabs(y[i]) + 1e-8);
            m0 = merit(e, L->out[OUT_J][0], L->c, rho);
            for (i = 0; i < n; i++) slope += e->grad[i] * e->d[i];
            for (i = 0; i < n_eq; i++) slope -= rho[i] * fabs(L->c[i]);
            tiny = 1e3 * DBL_EPSILON * fmax(1.0, fabs(m0));
            for (i = 0; i < n; i++) e->z_trial[i] = z[i] + e->d[i];
            tic = now_s();
            linearise(e, trial, e->z_trial, xi0, alpha, y);
            t_lin += now_s() - tic;
            if (!(merit(e, trial->out[OUT_J][0], trial->c, rho) <= m0 + 1e-4 * slope ||
                  -slope <= tiny)) { /* backtracking: the Python loop, from this iteration */
                memcpy(y, e->y_prev, sizeof(double) * e->m);
                break;
            }
            memcpy(z, e->z_trial, sizeof(double) * n);
            cur = 1 - cur;
        } else {
            for (i = 0; i < n; i++) z[i] += e->d[i];
        }
        have_y = 1;
        nit++;
        toc = now_s();
        slowest = fmax(slowest, toc - last);
        last = toc;
        if (rti) {
            code = ENG_REAL_TIME;
            break;
        }
    }
    L = &e->slot[cur];
    counters[0] = nit;
    counters[1] = have_y;
    counters[2] = reinit;
    counters[3] = qp_iters;
    report[0] = kkt;
    report[1] = L->feas;
    report[2] = L->out[OUT_J][0];
    report[3] = t_lin;
    report[4] = t_build;
    report[5] = t_qp;
    report[6] = last;
    report[7] = slowest;
    return code;
}
