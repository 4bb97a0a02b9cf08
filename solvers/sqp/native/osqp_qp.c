/* OSQP on the SQP's sparse QP through OSQP's C API (the library inside the osqp wheel), set
 * up once and updated by value every QP: OsqpBackend of solvers/sqp/backends/osqp_backend.py
 * in C, with the stage_qp.h signature, so that the C iterations of sqp_engine.c call it
 * directly.
 *
 * The QP is OSQP's form min 1/2 d^T P d + q^T d, l <= A d <= u of
 * solvers/sqp/transcription.py: P (upper triangle) and A on fixed CSC patterns, whose values
 * are scattered from the stage blocks by index maps made in Python (P: the upper entries of
 * [H_0 .. H_{N-1}, T], duplicates summed; A: the entries -A_k, -B_k into a template holding
 * the unit entries); rows [initial state; dynamics; input boxes]. The equilibration of
 * OsqpBackend (variable scaling s, row scaling r, their products on P's and A's entries) is
 * applied here; the solution is unscaled. Each QP: values updated, ADMM started from d = 0
 * with the last multipliers, polished; if polishing fails, re-solved once at eps_retry
 * (warm) and accepted polished or not, as OsqpBackend does.
 *
 * The polish, by default OSQP's (the reduced KKT system of its active set, factorised by
 * QDLDL), can be the Riccati recursion of riccati_qp.c instead (oqp_polish_by_riccati): the
 * inputs that OSQP's ADMM iterate holds on a bound (OSQP's own test: lower when
 * z - l < -y, upper when u - z < y, in its scaled rows) are fixed there and the QP solved
 * with them by one backward and forward sweep; that is the QP's solution when the free
 * inputs stay in their boxes and the held ones' multipliers have the right sign (checked),
 * else OSQP polishes as without it.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "osqp_api_constants.h"
#include "osqp_api_functions.h"
#include "osqp_api_types.h"
#include "stage_qp.h"
#include "riccati_qp.h"

/* The active-set iterations' cap (Riccati recursions) where the polish goes on from
 * OSQP's active set. */
#define RICCATI_MAX_ITER 100

typedef struct {
    int N, nx, nu, nb, n, m, nnzP, nnzA, n_src, n_dyn;
    OSQPSolver *solver;
    OSQPSettings settings;
    double eps, eps_retry;
    OSQPInt *Pp, *Pi, *Ap, *Ai;
    int *P_src, *P_dst, *A_dyn;
    double *A_template, *s, *r, *P_factor, *A_factor;
    double *Px, *Ax, *q, *l, *u, *zero;          /* this QP's scaled data */
    double *Px0, *Ax0, *q0, *l0, *u0;            /* the first QP's, for a reset */
    void *rqp;                                   /* the Riccati polish, NULL: OSQP's */
    int *held;                                   /* its active set (N nu: -1, 0, +1) */
    long long polished_by[3];  /* QPs polished by Riccati, by OSQP, by the active set */
} oqp_t;

static int *copy_int(const int *from, int count) {
    int *to = malloc(sizeof(int) * (count > 0 ? count : 1));
    memcpy(to, from, sizeof(int) * count);
    return to;
}

static OSQPInt *copy_osqp_int(const int *from, int count) {
    OSQPInt *to = malloc(sizeof(OSQPInt) * count);
    int i;
    for (i = 0; i < count; i++) to[i] = (OSQPInt)from[i];
    return to;
}

static double *copy_double(const double *from, int count) {
    double *to = malloc(sizeof(double) * (count > 0 ? count : 1));
    memcpy(to, from, sizeof(double) * count);
    return to;
}

/* The library's defaults as its headers state them: a check that this file was compiled
 * against headers that match the library (struct layout, number types). */
static int defaults_as_expected(const OSQPSettings *st) {
    return st->rho == 0.1 && st->sigma == 1e-6 && st->alpha == 1.6 && st->max_iter == 4000 &&
           st->eps_abs == 1e-3 && st->eps_rel == 1e-3 && st->eps_prim_inf == 1e-4 &&
           st->eps_dual_inf == 1e-4 && st->time_limit == 1e10 && st->delta == 1e-6 &&
           st->polish_refine_iter == 3 && st->check_termination == OSQP_CHECK_TERMINATION &&
           st->scaling == 10 && st->polishing == 0 && st->warm_starting == 1;
}

static int setup(oqp_t *e) {
    OSQPCscMatrix P = {e->n, e->n, e->Pp, e->Pi, e->Px0, e->nnzP, -1, 0};
    OSQPCscMatrix A = {e->m, e->n, e->Ap, e->Ai, e->Ax0, e->nnzA, -1, 0};
    if (e->solver) osqp_cleanup(e->solver);
    e->solver = NULL;
    return osqp_setup(&e->solver, &P, e->q0, &A, e->l0, e->u0, e->m, e->n, &e->settings);
}

/* Px, Ax, q, l, u: the first QP, unscaled; options: [eps, eps_retry, max_iter,
 * check_termination, polish_refine_iter, scaling (OSQP's Ruiz iterations), rho]. Returns
 * NULL if the library does not match its headers or OSQP's set-up fails. */
void *oqp_create(int N, int nx, int nu, int nnzP, const int *Pp, const int *Pi, int n_src,
                 const int *P_src, const int *P_dst, int nnzA, const int *Ap, const int *Ai,
                 const double *A_template, const int *A_dyn, const double *s,
                 const double *r, const double *P_factor, const double *A_factor,
                 const double *Px, const double *Ax, const double *q, const double *l,
                 const double *u, const double *options) {
    oqp_t *e = calloc(1, sizeof(oqp_t));
    int i;
    e->N = N;
    e->nx = nx;
    e->nu = nu;
    e->nb = nx + nu;
    e->n = N * e->nb + nx;
    e->m = nx * (N + 1) + nu * N;
    e->nnzP = nnzP;
    e->nnzA = nnzA;
    e->n_src = n_src;
    e->n_dyn = N * nx * e->nb;
    osqp_set_default_settings(&e->settings);
    if (!defaults_as_expected(&e->settings)) {
        free(e);
        return NULL;
    }
    e->eps = options[0];
    e->eps_retry = options[1];
    e->settings.verbose = 0;
    e->settings.eps_abs = e->settings.eps_rel = e->eps;
    e->settings.polishing = 1;
    e->settings.polish_refine_iter = (OSQPInt)options[4];
    e->settings.warm_starting = 1;
    e->settings.max_iter = (OSQPInt)options[2];
    e->settings.check_termination = (OSQPInt)options[3];
    e->settings.scaling = (OSQPInt)options[5];
    e->settings.rho = options[6];
    e->Pp = copy_osqp_int(Pp, e->n + 1);
    e->Pi = copy_osqp_int(Pi, nnzP);
    e->Ap = copy_osqp_int(Ap, e->n + 1);
    e->Ai = copy_osqp_int(Ai, nnzA);
    e->P_src = copy_int(P_src, n_src);
    e->P_dst = copy_int(P_dst, n_src);
    e->A_dyn = copy_int(A_dyn, e->n_dyn);
    e->A_template = copy_double(A_template, nnzA);
    e->s = copy_double(s, e->n);
    e->r = copy_double(r, e->m);
    e->P_factor = copy_double(P_factor, nnzP);
    e->A_factor = copy_double(A_factor, nnzA);
    e->Px = calloc(nnzP, sizeof(double));
    e->Ax = calloc(nnzA, sizeof(double));
    e->q = calloc(e->n, sizeof(double));
    e->l = calloc(e->m, sizeof(double));
    e->u = calloc(e->m, sizeof(double));
    e->zero = calloc(e->n, sizeof(double));
    e->Px0 = malloc(sizeof(double) * nnzP);
    e->Ax0 = malloc(sizeof(double) * nnzA);
    e->q0 = malloc(sizeof(double) * e->n);
    e->l0 = malloc(sizeof(double) * e->m);
    e->u0 = malloc(sizeof(double) * e->m);
    for (i = 0; i < nnzP; i++) e->Px0[i] = Px[i] * P_factor[i];
    for (i = 0; i < nnzA; i++) e->Ax0[i] = Ax[i] * A_factor[i];
    for (i = 0; i < e->n; i++) e->q0[i] = s[i] * q[i];
    for (i = 0; i < e->m; i++) {
        e->l0[i] = r[i] * l[i];
        e->u0[i] = r[i] * u[i];
    }
    if (setup(e) != 0) {
        e->solver = NULL;
        return NULL; /* leaks the copies: only on a broken installation */
    }
    return e;
}

/* Set OSQP up afresh from the first QP (its warm start and adapted rho forgotten). */
int oqp_reset(void *handle) { return setup(handle); }

void oqp_free(void *handle) {
    oqp_t *e = handle;
    if (!e) return;
    if (e->solver) osqp_cleanup(e->solver);
    free(e->Pp); free(e->Pi); free(e->Ap); free(e->Ai); free(e->P_src); free(e->P_dst);
    free(e->A_dyn); free(e->A_template); free(e->s); free(e->r); free(e->P_factor);
    free(e->A_factor); free(e->Px); free(e->Ax); free(e->q); free(e->l); free(e->u);
    free(e->zero); free(e->Px0); free(e->Ax0); free(e->q0); free(e->l0); free(e->u0);
    rqp_free(e->rqp); free(e->held);
    free(e);
}

/* Polish by the Riccati recursion from now on (the file's comment): ranges (nu) the inputs'
 * ranges, tol_bound and tol_dual the optimality test's tolerances (riccati_qp.c's
 * rqp_create). Returns 0, or 1 if the recursion could not be set up. */
int oqp_polish_by_riccati(void *handle, const double *ranges, double tol_bound,
                          double tol_dual) {
    oqp_t *e = handle;
    rqp_free(e->rqp);
    e->rqp = rqp_create(e->N, e->nx, e->nu, ranges, tol_bound, tol_dual, RICCATI_MAX_ITER);
    if (!e->rqp) return 1;
    if (!e->held) e->held = calloc(e->N * e->nu, sizeof(int));
    e->settings.polishing = 0;
    osqp_update_settings(e->solver, &e->settings);
    return 0;
}

/* counts (3, out): the QPs polished so far by the Riccati recursion on OSQP's active set,
 * by OSQP, and by the active-set iterations from OSQP's active set. */
void oqp_polish_counts(void *handle, long long *counts) {
    oqp_t *e = handle;
    counts[0] = e->polished_by[0];
    counts[1] = e->polished_by[1];
    counts[2] = e->polished_by[2];
}

static void polishing_to(oqp_t *e, int on) {
    e->settings.polishing = on;
    osqp_update_settings(e->solver, &e->settings);
}

/* The Riccati polish of OSQP's solved ADMM iterate into d, y (unscaled): 0 when it is the
 * QP's solution (by one recursion on ADMM's active set; where that fails the optimality
 * test, by the active-set iterations from that set: *by_iterations set), else not 0;
 * *sweeps: the recursions of the iterations. */
static int riccati_polish(oqp_t *e, const double *H, const double *T, const double *A,
                          const double *B, const double *q, const double *c,
                          const double *x0, const double *lbu, const double *ubu, double *d,
                          double *y, int *by_iterations, int *sweeps) {
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, n_eq = nx * (N + 1), k, i;
    const double *x = e->solver->solution->x, *ys = e->solver->solution->y;
    for (k = 0; k < N; k++)
        for (i = 0; i < nu; i++) {
            int row = n_eq + k * nu + i, var = k * nb + nx + i;
            double z = e->r[row] * e->s[var] * x[var]; /* the scaled box row of A d */
            e->held[k * nu + i] = z - e->l[row] < -ys[row] ? -1 : (e->u[row] - z < ys[row] ? 1 : 0);
        }
    *by_iterations = 0;
    *sweeps = 0;
    switch (rqp_solve_on(e->rqp, e->held, H, T, A, B, q, c, x0, lbu, ubu, d, y)) {
    case 0: return 0;
    case 1: break; /* not the QP's active set: iterate from it */
    default: return 2;
    }
    *by_iterations = 1;
    return rqp_solve_from(e->rqp, e->held, H, T, A, B, q, c, x0, lbu, ubu, d, y, sweeps);
}

/* OSQP's time limit for the next solves (s; negative: OSQP's default 1e10, i.e. none). */
static void time_limit_to(oqp_t *e, double seconds) {
    e->settings.time_limit = seconds < 0.0 ? 1e10 : fmax(seconds, 1e-9);
    osqp_update_settings(e->solver, &e->settings);
}

static void tolerance_to(oqp_t *e, double eps) {
    e->settings.eps_abs = e->settings.eps_rel = eps;
    osqp_update_settings(e->solver, &e->settings);
}

/* The QP's data into OSQP, scaled by the equilibration: P's and A's CSC values from the
 * stage blocks, q, and the row bounds within OSQP's infinity. */
static void load_data(oqp_t *e, const double *H, const double *T, const double *A,
                      const double *B, const double *q, const double *c, const double *x0,
                      const double *lbu, const double *ubu) {
    int N = e->N, nx = e->nx, nu = e->nu, n = e->n, m = e->m, i, j;
    int n_eq = nx * (N + 1), n_H = N * e->nb * e->nb, n_A = N * nx * nx;
    memset(e->Px, 0, sizeof(double) * e->nnzP);
    for (j = 0; j < e->n_src; j++) { /* stage blocks, then the terminal block */
        int from = e->P_src[j];
        e->Px[e->P_dst[j]] += from < n_H ? H[from] : T[from - n_H];
    }
    for (j = 0; j < e->nnzP; j++) e->Px[j] *= e->P_factor[j];
    memcpy(e->Ax, e->A_template, sizeof(double) * e->nnzA);
    for (j = 0; j < e->n_dyn; j++) e->Ax[e->A_dyn[j]] = -(j < n_A ? A[j] : B[j - n_A]);
    for (j = 0; j < e->nnzA; j++) e->Ax[j] *= e->A_factor[j];
    for (i = 0; i < n; i++) e->q[i] = e->s[i] * q[i];
    for (i = 0; i < nx; i++) e->l[i] = e->u[i] = x0[i];
    for (i = 0; i < N * nx; i++) e->l[nx + i] = e->u[nx + i] = c[i];
    for (i = 0; i < N * nu; i++) {
        e->l[n_eq + i] = lbu[i];
        e->u[n_eq + i] = ubu[i];
    }
    for (i = 0; i < m; i++) { /* scaled, and within OSQP's infinity (its Python interface) */
        e->l[i] = fmax(e->r[i] * e->l[i], -OSQP_INFTY);
        e->u[i] = fmin(e->r[i] * e->u[i], OSQP_INFTY);
    }
    osqp_update_data_vec(e->solver, e->q, e->l, e->u);
    osqp_update_data_mat(e->solver, e->Px, NULL, e->nnzP, e->Ax, NULL, e->nnzA);
}

int oqp_solve(void *handle, const double *H, const double *T, const double *A,
              const double *B, const double *q, const double *c, const double *x0,
              const double *lbu, const double *ubu, double time_limit, double *d, double *y,
              stage_qp_report *report) {
    oqp_t *e = handle;
    int n = e->n, m = e->m, i;
    int iterations, timed_out, retried, polished, ok, by_iterations, sweeps;
    OSQPInfo *info;
    double tic = stage_qp_now(), mid, toc;
    if (time_limit >= 0.0) time_limit_to(e, time_limit);
    load_data(e, H, T, A, B, q, c, x0, lbu, ubu);
    osqp_warm_start(e->solver, e->zero, NULL); /* ADMM from d = 0 and the last y */
    mid = stage_qp_now();
    osqp_solve(e->solver);
    info = e->solver->info;
    iterations = (int)info->iter;
    timed_out = info->status_val == OSQP_TIME_LIMIT_REACHED;
    if (e->rqp && info->status_val == OSQP_SOLVED) {
        int polish = riccati_polish(e, H, T, A, B, q, c, x0, lbu, ubu, d, y, &by_iterations,
                                    &sweeps);
        if (polish == 0) {
            e->polished_by[by_iterations ? 2 : 0]++;
            snprintf(report->status, sizeof(report->status), "%s", info->status);
            report->iterations = iterations;
            report->timed_out = 0;
            report->build_s = mid - tic;
            if (time_limit >= 0.0) time_limit_to(e, -1.0);
            report->solve_s = stage_qp_now() - mid;
            return 0;
        }
        polishing_to(e, 1); /* OSQP polishes from its iterate (and in the retry) */
        osqp_solve(e->solver);
        iterations += (int)info->iter;
        timed_out = info->status_val == OSQP_TIME_LIMIT_REACHED;
    }
    e->polished_by[1] += info->status_polish == 1;
    retried = info->status_polish != 1 && !timed_out;
    if (retried) {
        if (time_limit >= 0.0) time_limit_to(e, time_limit - (stage_qp_now() - tic));
        tolerance_to(e, e->eps_retry);
        osqp_solve(e->solver);
        iterations += (int)info->iter;
        tolerance_to(e, e->eps);
        timed_out = info->status_val == OSQP_TIME_LIMIT_REACHED;
    }
    if (e->rqp && e->settings.polishing) polishing_to(e, 0);
    if (time_limit >= 0.0) time_limit_to(e, -1.0);
    toc = stage_qp_now();
    polished = info->status_polish == 1;
    ok = info->status_val == OSQP_SOLVED && (polished || retried);
    for (i = 0; i < n && ok; i++)
        if (!isfinite(e->solver->solution->x[i])) ok = 0;
    if (info->status_val == OSQP_SOLVED && !polished)
        snprintf(report->status, sizeof(report->status), "%s",
                 ok ? "solved at eps_retry, polish failed" : "solved, polish failed");
    else
        snprintf(report->status, sizeof(report->status), "%s", info->status);
    report->iterations = iterations;
    report->timed_out = timed_out;
    report->build_s = mid - tic;
    report->solve_s = toc - mid;
    for (i = 0; i < n; i++) d[i] = ok ? e->s[i] * e->solver->solution->x[i] : 0.0;
    for (i = 0; i < m; i++) y[i] = ok ? e->r[i] * e->solver->solution->y[i] : 0.0;
    return ok ? 0 : 1;
}
