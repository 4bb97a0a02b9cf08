/* The SQP engine's evaluations on the z layout (sqp_engine_internal.h): the compiled
 * linearisation and merit called with their arguments, the equality residual, the NLP
 * gradient and KKT residual, A d, the l1 merit and its line search (SqpLoop._line_search),
 * and the warm start and unpacking of z. The arithmetic is that of the Python loop
 * (solvers/sqp/loop.py, solvers/sqp/transcription.py), in its order.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "sqp_engine_internal.h"

/* c = [x_0 - xi0; -defect] (n_eq) and max |c| (NaN if any entry is). */
static double residual(const engine_t *e, const double *z, const double *xi0,
                       const double *defect, double *c) {
    int i, nan = 0;
    double feas = 0.0, v;
    for (i = 0; i < e->nx; i++) c[i] = z[i] - xi0[i];
    for (i = 0; i < e->n_eq - e->nx; i++) c[e->nx + i] = -defect[i];
    for (i = 0; i < e->n_eq; i++) {
        v = fabs(c[i]);
        if (isnan(v)) nan = 1;
        if (v > feas) feas = v;
    }
    return nan ? NAN : feas;
}

/* The linearisation at z with the dynamics rows' multipliers of y into slot. */
void sqp_eng_linearise(engine_t *e, lin_t *slot, const double *z, const double *xi0,
                       double alpha, const double *y) {
    int i;
    e->arg[0] = z;
    e->arg[1] = z + e->N * e->nb;
    e->arg[2] = xi0;
    e->arg[3] = &alpha;
    e->arg[4] = y + e->nx;
    e->arg[5] = e->theta;
    for (i = 0; i < e->n_out; i++) e->res[i] = slot->out[i];
    e->lin_fn(e->arg, e->res, e->iw, e->w, 0);
    slot->feas = residual(e, z, xi0, slot->out[OUT_DEFECT], slot->c);
}

/* The cost at z and its equality residual into e->merit_c (QpTranscription.merit_parts). */
static double merit_parts(engine_t *e, const double *z, const double *xi0, double alpha) {
    double J;
    e->arg[0] = z;
    e->arg[1] = z + e->N * e->nb;
    e->arg[2] = xi0;
    e->arg[3] = &alpha;
    e->arg[4] = e->theta;
    e->res[0] = &J;
    e->res[1] = e->merit_defect;
    e->merit_fn(e->arg, e->res, e->iw, e->w, 0);
    residual(e, z, xi0, e->merit_defect, e->merit_c);
    return J;
}

/* The NLP cost's gradient at the linearisation point (n): stage gradients, the terminal
 * gradient on [x_N; w_{N-1}]. */
void sqp_eng_gradient(const engine_t *e, const lin_t *slot, double *grad) {
    int N = e->N, nx = e->nx, nb = e->nb, i;
    const double *gT = slot->out[OUT_GT];
    memcpy(grad, slot->out[OUT_G], sizeof(double) * N * nb);
    for (i = 0; i < nx; i++) grad[N * nb + i] = gT[i];
    for (i = 0; i < e->nu; i++) grad[(N - 1) * nb + nx + i] += gT[nx + i];
}

/* max_i |grad + A^T y|_i scale_i / max(1, |J|) (SqpLoop.kkt_residual), A^T y summed in
 * the order of QpTranscription.A_transpose_times (A's CSC entries column by column). */
double sqp_eng_kkt_residual(const engine_t *e, const lin_t *slot, const double *grad,
                            const double *y) {
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, k, i, j, nan = 0;
    const double *A = slot->out[OUT_A], *B = slot->out[OUT_B];
    double worst = 0.0, r, v, J = slot->out[OUT_J][0];
    for (k = 0; k <= N; k++) {
        const double *yk = y + nx * k, *yn = y + nx * (k + 1);
        for (j = 0; j < nx; j++) { /* x_k: its row, then -A_k on the next rows */
            v = 0.0 + 1.0 * yk[j];
            if (k < N)
                for (i = 0; i < nx; i++) v += -A[k * nx * nx + i + j * nx] * yn[i];
            r = fabs(grad[k * nb + j] + v);
            if (isnan(r)) nan = 1;
            if (r > worst) worst = r;
        }
        if (k == N) break;
        for (j = 0; j < nu; j++) { /* w_k: -B_k on the next rows, then its box row */
            v = 0.0;
            for (i = 0; i < nx; i++) v += -B[k * nx * nu + i + j * nx] * yn[i];
            v += 1.0 * y[e->n_eq + k * nu + j];
            r = fabs(grad[k * nb + nx + j] + v) * e->range[j];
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

/* d's equality rows A d: [dx_0; dx_{k+1} - A_k dx_k - B_k dw_k] into out (n_eq), summed in
 * the order of QpTranscription.A_times (A's CSC entries column by column). */
static void equality_rows(const engine_t *e, const lin_t *L, const double *d, double *out) {
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, k, i, j;
    const double *A = L->out[OUT_A], *B = L->out[OUT_B];
    for (i = 0; i < nx; i++) out[i] = 0.0 + 1.0 * d[i];
    for (k = 0; k < N; k++)
        for (i = 0; i < nx; i++) {
            double v = 0.0;
            for (j = 0; j < nx; j++) v += -A[k * nx * nx + i + j * nx] * d[k * nb + j];
            for (j = 0; j < nu; j++) v += -B[k * nx * nu + i + j * nx] * d[k * nb + nx + j];
            out[nx * (k + 1) + i] = v + 1.0 * d[(k + 1) * nb + i];
        }
}

void sqp_eng_count_qp(run_t *u) {
    u->r->t_build += u->qp_report.build_s;
    u->r->t_qp += u->qp_report.solve_s;
    u->c->qp_iterations += u->qp_report.iterations;
}

void sqp_eng_timed_linearise(run_t *u, lin_t *slot, const double *z, const double *y) {
    double tic = stage_qp_now();
    sqp_eng_linearise(u->e, slot, z, u->xi0, u->s->alpha, y);
    u->r->t_lin += stage_qp_now() - tic;
}

/* The second-order correction (A d_soc = A d - c(z + d), the same QP otherwise): 1 when its
 * step decreases the merit enough (then in e->d_soc). *tic: the linearisation clock. */
static int correction(run_t *u, const lin_t *L, const lin_t *trial, double m0, double slope,
                      double *tic) {
    engine_t *e = u->e;
    int N = e->N, nx = e->nx, i, code;
    double J_t;
    equality_rows(e, L, e->d, e->y_soc);
    for (i = 0; i < nx; i++) e->x0[i] = e->y_soc[i] - trial->c[i];
    for (i = 0; i < N * nx; i++) e->c_qp[i] = e->y_soc[nx + i] - trial->c[nx + i];
    u->r->t_lin += stage_qp_now() - *tic;
    code = u->solve(u->qp, u->H, u->T, L->out[OUT_A], L->out[OUT_B], e->q, e->c_qp, e->x0,
                    e->lbu, e->ubu, u->time_limit, e->d_soc, e->y_soc, &u->qp_report);
    sqp_eng_count_qp(u);
    *tic = stage_qp_now();
    if (code != 0) return 0;
    for (i = 0; i < e->n; i++) e->z_trial[i] = u->z[i] + e->d_soc[i];
    J_t = merit_parts(e, e->z_trial, u->xi0, u->s->alpha);
    return merit(e, J_t, e->merit_c, u->rho) <= m0 + 1e-4 * slope;
}

/* SqpLoop._line_search: the full step (linearised there: *accepted), the second-order
 * correction (*step = e->d_soc), or backtracking from t = 1/2 (*t); -1 when a step is
 * found, else ENG_LINE_SEARCH_FAILED. */
int sqp_eng_line_search(run_t *u, const lin_t *L, double *t, const double **step,
                        int *accepted) {
    engine_t *e = u->e;
    lin_t *trial = &e->slot[1 - u->cur];
    int n = e->n, n_eq = e->n_eq, i, j, found = 0;
    double m0, dot = 0.0, penalty = 0.0, slope, tiny, J_t, tic;
    for (i = 0; i < n_eq; i++) u->rho[i] = fmax(u->rho[i], 1.1 * fabs(u->y[i]) + 1e-8);
    m0 = merit(e, L->out[OUT_J][0], L->c, u->rho);
    for (i = 0; i < n; i++) dot += e->grad[i] * e->d[i];
    for (i = 0; i < n_eq; i++) penalty += u->rho[i] * fabs(L->c[i]);
    slope = dot - penalty;
    tiny = 1e3 * DBL_EPSILON * fmax(1.0, fabs(m0));
    for (i = 0; i < n; i++) e->z_trial[i] = u->z[i] + e->d[i];
    tic = stage_qp_now();
    sqp_eng_linearise(e, trial, e->z_trial, u->xi0, u->s->alpha, u->y);
    if (merit(e, trial->out[OUT_J][0], trial->c, u->rho) <= m0 + 1e-4 * slope || -slope <= tiny) {
        found = *accepted = 1;
    } else if (!u->convexified && correction(u, L, trial, m0, slope, &tic)) {
        found = 1;
        *step = e->d_soc;
    }
    if (!found) /* backtracking from t = 1/2 */
        for (*t = 0.5, j = 0; j < 30; j++, *t *= 0.5) {
            for (i = 0; i < n; i++) e->z_trial[i] = u->z[i] + *t * e->d[i];
            J_t = merit_parts(e, e->z_trial, u->xi0, u->s->alpha);
            if (merit(e, J_t, e->merit_c, u->rho) <= m0 + 1e-4 * *t * slope) {
                found = 1;
                break;
            }
        }
    u->r->t_lin += stage_qp_now() - tic;
    return found ? -1 : ENG_LINE_SEARCH_FAILED;
}

/* The starting z of a warm-started solve (solvers.warmstart.initial_trajectory): with
 * shift, the previous states (N+1, nx) and inputs (N, nu) (row-major) advanced by one
 * stage, the last input repeated and the last state its Euler step, headings moved by the
 * multiple of 2 pi that the measurement's re-wrapping introduced (rounded half to even, as
 * Python's round); without, as they are; the first state replaced by xi0. */
void sqp_engine_warm_start(void *handle, const double *states, const double *inputs,
                           const double *xi0, int shift, double *z) {
    engine_t *e = handle;
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, k, i, off = shift ? 1 : 0;
    double *last = z + N * nb, turn = 0.0;
    for (k = 0; k < N; k++) {
        int from = k + off < N ? k + off : N - 1; /* the last input repeated */
        memcpy(z + k * nb, states + (k + off) * nx, sizeof(double) * nx);
        memcpy(z + k * nb + nx, inputs + from * nu, sizeof(double) * nu);
    }
    if (shift) {
        e->arg[0] = states + N * nx;
        e->arg[1] = inputs + (N - 1) * nu;
        e->arg[2] = e->theta;
        e->res[0] = last;
        e->step_fn(e->arg, e->res, e->iw, e->w, 0);
        turn = 2.0 * M_PI * nearbyint((xi0[2] - z[2]) / (2.0 * M_PI));
        for (k = 0; k < N; k++) z[k * nb + 2] += turn;
        last[2] += turn;
    } else {
        memcpy(last, states + N * nx, sizeof(double) * nx);
    }
    for (i = 0; i < nx; i++) z[i] = xi0[i];
}

/* The states (N+1, nx) and inputs (N, nu) (row-major) of z, the inputs clipped onto their
 * bounds when none lies outside by more than box_tol of its range (round-off), else left
 * (solvers.warmstart.within_bounds). */
void sqp_engine_unpack(void *handle, const double *z, double box_tol, double *states,
                       double *inputs) {
    engine_t *e = handle;
    int N = e->N, nx = e->nx, nu = e->nu, nb = e->nb, k, i, out = 0, nan = 0;
    double worst = 0.0;
    for (k = 0; k < N; k++) {
        memcpy(states + k * nx, z + k * nb, sizeof(double) * nx);
        memcpy(inputs + k * nu, z + k * nb + nx, sizeof(double) * nu);
    }
    memcpy(states + N * nx, z + N * nb, sizeof(double) * nx);
    for (k = 0; k < N * nu; k++) {
        double below = e->lb[k % nu] - inputs[k], above = inputs[k] - e->ub[k % nu];
        double rel = fmax(below, above) / e->range[k % nu];
        if (below > 0.0 || above > 0.0) out = 1;
        if (isnan(below) || isnan(above)) nan = 1;
        if (rel > worst) worst = rel;
    }
    if (!out || nan || !(worst <= box_tol)) return;
    for (k = 0; k < N * nu; k++) {
        i = k % nu;
        inputs[k] = inputs[k] < e->lb[i] ? e->lb[i] : (inputs[k] > e->ub[i] ? e->ub[i] : inputs[k]);
    }
}
