/* A primal active-set method for the SQP's stage-wise QP with input boxes, each of its
 * equality-constrained subproblems solved by a Riccati recursion. Built by
 * solvers/sqp/backends/riccati_backend.py with gcc and called through ctypes, one call per QP.
 *
 * The QP (solvers/sqp/transcription.py, in its stage blocks): stage k < N has the state step
 * dx_k (nx) and the input step du_k (nu), cost block H_k over [dx_k; du_k] (column-major,
 * n = nx + nu) and gradient q_k; the terminal block T acts on [dx_N; du_{N-1}] with the
 * gradient q_N on dx_N; dynamics dx_{k+1} = A_k dx_k + B_k du_k + c_k, dx_0 = x0, and the
 * boxes lbu_k <= du_k <= ubu_k. Every matrix is column-major.
 *
 * Method (Nocedal and Wright, Numerical Optimization, 2nd ed., algorithm 16.3, on the
 * inputs; the states follow from the dynamics): a working set W of inputs held at one of
 * their bounds; each iteration solves the QP with W's inputs fixed (the Riccati recursion
 * of the free inputs, the fixed ones entering as constants), then either steps to the
 * nearest bound that blocks the way (adding it to W) or, at the subproblem's solution,
 * drops the held input whose multiplier has the wrong sign (the most negative multiplier
 * times the input's range). The subproblem's solution depends on W alone, so after a
 * change of W at stage j the backward sweep restarts at stage j: the later stages' value
 * functions are kept. The terminal block is folded into stage N-1 through the last
 * dynamics row (the value function at N is zero).
 *
 * Warm start: W starts as the inputs whose current value is on a bound (du's room to that
 * bound below tol_bound times the input's range): the shifted previous solution of an MPC
 * step, or the last QP's solution within an SQP solve, has the previous active set there.
 *
 * The multipliers come from the gradient of the cost at the solution by the backward
 * costate recursion.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <stdio.h>

#include "stage_qp.h"
#include "riccati_qp.h"

enum { RQP_SOLVED, RQP_ITERATION_CAP, RQP_NOT_DEFINITE = STAGE_QP_NOT_DEFINITE,
       RQP_BAD_BOUNDS, RQP_NON_FINITE };
static const char *RQP_STATUS[] = {"solved", "iteration cap",
                                   "reduced Hessian not positive definite", "empty box",
                                   "non-finite step"};

/* The state and input sizes as compile-time constants (-DRQP_NX=7 -DRQP_NU=4: fixed trip
 * counts let gcc unroll and vectorise the small products), else the handle's. */
#ifdef RQP_NX
#define NX_OF(s) RQP_NX
#define NU_OF(s) RQP_NU
#else
#define NX_OF(s) ((s)->nx)
#define NU_OF(s) ((s)->nu)
#endif

typedef struct {
    int N, nx, nu, n;
    double *Hf, *qf;    /* the last stage's block and gradient with the terminal folded in */
    double *P, *p;      /* value function at stage k: Hessian (nx nx) and gradient, k <= N */
    double *K, *kf;     /* feedback (nu nx; rows of held inputs zero) and feedforward (nu) */
    double *du, *dux;   /* current iterate of the inputs; the subproblem's inputs */
    double *dx;         /* the subproblem's states (N+1) nx */
    double *g;          /* cost gradient at the subproblem's solution (N n + nx) */
    double *PA, *PB, *s, *Qh, *S, *Rh, *qx, *r, *L, *rhs, *tmp; /* stage scratch */
    int *W;             /* working set: 0 free, -1 held at lbu, +1 held at ubu */
    int *free_idx;
    double *scale;      /* the inputs' ranges (nu) */
    int *a_start, *a_rows; /* A's structural pattern by columns: rows a_rows[a_start[j]..] */
    int *b_start, *b_rows; /* B's, likewise (dense until rqp_set_pattern) */
    double tol_bound, tol_dual;
    int max_iter;
} rqp_t;

/* scale (nu): the inputs' ranges; tol_bound: warm-start tolerance (fraction of the range);
 * tol_dual: a held input is released when its multiplier times its range is below
 * -tol_dual times the largest such product (at least 1); max_iter: subproblems a QP.
 * NULL if the sizes differ from those compiled in. */
void *rqp_create(int N, int nx, int nu, const double *scale, double tol_bound,
                 double tol_dual, int max_iter) {
    rqp_t *s;
    int n = nx + nu, i;
#ifdef RQP_NX
    if (nx != RQP_NX || nu != RQP_NU) return NULL;
#endif
    s = calloc(1, sizeof(rqp_t));
    s->scale = calloc(nu, sizeof(double));
    for (i = 0; i < nu; i++) s->scale[i] = scale[i];
    s->tol_bound = tol_bound;
    s->tol_dual = tol_dual;
    s->max_iter = max_iter;
    s->N = N;
    s->nx = nx;
    s->nu = nu;
    s->n = n;
    s->Hf = calloc(n * n, sizeof(double));
    s->qf = calloc(n, sizeof(double));
    s->P = calloc((N + 1) * nx * nx, sizeof(double));
    s->p = calloc((N + 1) * nx, sizeof(double));
    s->K = calloc(N * nu * nx, sizeof(double));
    s->kf = calloc(N * nu, sizeof(double));
    s->du = calloc(N * nu, sizeof(double));
    s->dux = calloc(N * nu, sizeof(double));
    s->dx = calloc((N + 1) * nx, sizeof(double));
    s->g = calloc(N * n + nx, sizeof(double));
    s->PA = calloc(nx * nx, sizeof(double));
    s->PB = calloc(nx * nu, sizeof(double));
    s->s = calloc(nx, sizeof(double));
    s->Qh = calloc(nx * nx, sizeof(double));
    s->S = calloc(nu * nx, sizeof(double));
    s->Rh = calloc(nu * nu, sizeof(double));
    s->qx = calloc(nx, sizeof(double));
    s->r = calloc(nu, sizeof(double));
    s->L = calloc(nu * nu, sizeof(double));
    s->rhs = calloc(nu * (nx + 1) + n, sizeof(double));
    s->tmp = calloc(n * n, sizeof(double));
    s->W = calloc(N * nu, sizeof(int));
    s->free_idx = calloc(nu, sizeof(int));
    s->a_start = calloc(nx + 1, sizeof(int));
    s->a_rows = calloc(nx * nx, sizeof(int));
    s->b_start = calloc(nu + 1, sizeof(int));
    s->b_rows = calloc(nx * nu, sizeof(int));
    rqp_set_pattern(s, NULL, NULL, NULL, NULL);
    return s;
}

/* A pattern of `cols` columns of `nx` rows by columns (start, rows: CSC, rows ascending)
 * into (out_start, out_rows); NULL: every entry. */
static void copy_pattern(int nx, int cols, const int *start, const int *rows,
                         int *out_start, int *out_rows) {
    int j, l, m = 0;
    out_start[0] = 0;
    for (j = 0; j < cols; j++) {
        if (start == NULL)
            for (l = 0; l < nx; l++) out_rows[m++] = l;
        else
            for (l = start[j]; l < start[j + 1]; l++) out_rows[m++] = rows[l];
        out_start[j + 1] = m;
    }
}

/* The structural patterns of every stage's A (nx x nx) and B (nx x nu), by columns (CSC,
 * rows ascending; NULL: dense): the backward sweep's products skip the entries outside
 * them, which are exact zeros, in the dense products' order, so its results are the
 * dense sweep's to the bit. */
void rqp_set_pattern(void *handle, const int *a_start, const int *a_rows,
                     const int *b_start, const int *b_rows) {
    rqp_t *s = handle;
    copy_pattern(s->nx, s->nx, a_start, a_rows, s->a_start, s->a_rows);
    copy_pattern(s->nx, s->nu, b_start, b_rows, s->b_start, s->b_rows);
}

void rqp_free(void *handle) {
    rqp_t *s = handle;
    if (!s) return;
    free(s->Hf); free(s->qf); free(s->P); free(s->p); free(s->K); free(s->kf);
    free(s->du); free(s->dux); free(s->dx); free(s->g); free(s->PA); free(s->PB);
    free(s->s); free(s->Qh); free(s->S); free(s->Rh); free(s->qx); free(s->r); free(s->L);
    free(s->rhs); free(s->tmp); free(s->W); free(s->free_idx); free(s->scale);
    free(s->a_start); free(s->a_rows); free(s->b_start); free(s->b_rows);
    free(s);
}

/* sum_l a[l] b[l] over m entries (both contiguous). */
static inline double dot(const double *restrict a, const double *restrict b, int m) {
    double v = 0.0;
    int l;
    for (l = 0; l < m; l++) v += a[l] * b[l];
    return v;
}

/* sum_l a[l] col[l] over the rows l of a pattern's column (count entries, ascending). */
static inline double pattern_dot(const double *restrict a, const double *restrict col,
                                 const int *restrict rows, int count) {
    double v = 0.0;
    int l;
    for (l = 0; l < count; l++) v += a[rows[l]] * col[rows[l]];
    return v;
}

/* Fold the terminal cost into stage N-1: [dx_N; du] = E [dx; du] + e with
 * E = [A B; 0 I], e = [c; 0]; Hf = H + E^T T E, qf = q + E^T (T e + [q_N; 0]). T is
 * symmetric, so its rows are read as its columns. */
static void fold_terminal(rqp_t *s, const double *H, const double *T, const double *A,
                          const double *B, const double *q, const double *c) {
    const int nx = NX_OF(s), nu = NU_OF(s), n = nx + nu;
    int N = s->N, i, j;
    const double *Ak = A + (N - 1) * nx * nx, *Bk = B + (N - 1) * nx * nu;
    const double *ck = c + (N - 1) * nx, *qN = q + N * n;
    double *restrict TE = s->tmp, *restrict Te = s->rhs; /* T E (n n), T e + [q_N; 0] (n) */
    /* E column j: j < nx -> [A(:, j); 0], else [B(:, j - nx); e_{j - nx}] */
    for (j = 0; j < n; j++) {
        const double *Ej = j < nx ? Ak + j * nx : Bk + (j - nx) * nx;
        for (i = 0; i < n; i++)
            TE[i + j * n] = dot(T + i * n, Ej, nx) + (j < nx ? 0.0 : T[i + j * n]);
    }
    for (i = 0; i < n; i++) Te[i] = (i < nx ? qN[i] : 0.0) + dot(T + i * n, ck, nx);
    memcpy(s->Hf, H + (N - 1) * n * n, sizeof(double) * n * n);
    memcpy(s->qf, q + (N - 1) * n, sizeof(double) * n);
    for (j = 0; j < n; j++)
        for (i = 0; i < n; i++) { /* (E^T TE)(i, j) = E(:, i)^T TE(:, j) */
            const double *Ei = i < nx ? Ak + i * nx : Bk + (i - nx) * nx;
            s->Hf[i + j * n] += dot(Ei, TE + j * n, nx) + (i < nx ? 0.0 : TE[i + j * n]);
        }
    for (i = 0; i < n; i++) {
        const double *Ei = i < nx ? Ak + i * nx : Bk + (i - nx) * nx;
        s->qf[i] += dot(Ei, Te, nx) + (i < nx ? 0.0 : Te[i]);
    }
}

/* In-place Cholesky of the m x m leading block of L (column-major, leading dimension ld):
 * lower factor; returns 0 if not positive definite. */
static int cholesky(double *L, int m, int ld) {
    int i, j, l;
    double v;
    for (j = 0; j < m; j++) {
        v = L[j + j * ld];
        for (l = 0; l < j; l++) v -= L[j + l * ld] * L[j + l * ld];
        if (!(v > 0.0)) return 0;
        v = sqrt(v);
        L[j + j * ld] = v;
        for (i = j + 1; i < m; i++) {
            double w = L[i + j * ld];
            for (l = 0; l < j; l++) w -= L[i + l * ld] * L[j + l * ld];
            L[i + j * ld] = w / v;
        }
    }
    return 1;
}

/* Solve L L^T x = b in place for ncol columns of b (leading dimension ldb). */
static void cholesky_solve(const double *L, int m, int ld, double *b, int ncol, int ldb) {
    int i, l, col;
    for (col = 0; col < ncol; col++) {
        double *x = b + col * ldb;
        for (i = 0; i < m; i++) {
            double v = x[i];
            for (l = 0; l < i; l++) v -= L[i + l * ld] * x[l];
            x[i] = v / L[i + i * ld];
        }
        for (i = m - 1; i >= 0; i--) {
            double v = x[i];
            for (l = i + 1; l < m; l++) v -= L[l + i * ld] * x[l];
            x[i] = v / L[i + i * ld];
        }
    }
}

/* One stage's products of the backward sweep into the handle's scratch: PA = Pn A,
 * PB = Pn B, s = Pn c + pn, Qh = Hxx + A^T PA (upper triangle), S = Hux + B^T PA,
 * Rh = Huu + B^T PB, qx = q_x + A^T s, r = q_u + B^T s; A's and B's columns over their
 * patterns. */
static void stage_products(rqp_t *s, const double *Hk, const double *qk, const double *Ak,
                           const double *Bk, const double *ck, const double *Pn,
                           const double *pn) {
    const int nx = NX_OF(s), nu = NU_OF(s), n = nx + nu;
    const int *as = s->a_start, *ar = s->a_rows, *bs = s->b_start, *br = s->b_rows;
    double *restrict PA = s->PA, *restrict PB = s->PB, *restrict sv = s->s;
    double *restrict Qh = s->Qh, *restrict S = s->S, *restrict Rh = s->Rh;
    int i, j, a, b;
    /* PA = Pn A, PB = Pn B, s = Pn c + pn (A's and B's columns over their patterns) */
    for (j = 0; j < nx; j++)
        for (i = 0; i < nx; i++)
            PA[i + j * nx] = pattern_dot(Pn + i * nx, Ak + j * nx, ar + as[j], as[j + 1] - as[j]);
    for (j = 0; j < nu; j++)
        for (i = 0; i < nx; i++)
            PB[i + j * nx] = pattern_dot(Pn + i * nx, Bk + j * nx, br + bs[j], bs[j + 1] - bs[j]);
    for (i = 0; i < nx; i++) sv[i] = pn[i] + dot(Pn + i * nx, ck, nx);
    /* Qh = Hxx + A^T PA (upper triangle), S = Hux + B^T PA, Rh = Huu + B^T PB, qx, r */
    for (j = 0; j < nx; j++)
        for (i = 0; i <= j; i++)
            Qh[i + j * nx] = Hk[i + j * n] +
                             pattern_dot(PA + j * nx, Ak + i * nx, ar + as[i], as[i + 1] - as[i]);
    for (j = 0; j < nx; j++)
        for (a = 0; a < nu; a++)
            S[a + j * nu] = Hk[(nx + a) + j * n] +
                            pattern_dot(PA + j * nx, Bk + a * nx, br + bs[a], bs[a + 1] - bs[a]);
    for (b = 0; b < nu; b++)
        for (a = 0; a < nu; a++)
            Rh[a + b * nu] = Hk[(nx + a) + (nx + b) * n] +
                             pattern_dot(PB + b * nx, Bk + a * nx, br + bs[a], bs[a + 1] - bs[a]);
    for (i = 0; i < nx; i++)
        s->qx[i] = qk[i] + pattern_dot(sv, Ak + i * nx, ar + as[i], as[i + 1] - as[i]);
    for (a = 0; a < nu; a++)
        s->r[a] = qk[nx + a] + pattern_dot(sv, Bk + a * nx, br + bs[a], bs[a + 1] - bs[a]);
}

/* Backward Riccati sweep of the subproblem (W's inputs fixed at du) from stage `top` down
 * to 0; stages above keep their value functions. Every product is a dot product of
 * contiguous columns (P symmetric: its rows are its columns), those with A or B over their
 * patterns (rqp_set_pattern). Returns 0 if a reduced input
 * Hessian is not positive definite. */
static int backward(rqp_t *s, int top, const double *H, const double *A, const double *B,
                    const double *q, const double *c) {
    const int nx = NX_OF(s), nu = NU_OF(s), n = nx + nu;
    int N = s->N, k, i, j, a, b, nf;
    const double *restrict Qh = s->Qh, *restrict S = s->S, *restrict Rh = s->Rh;
    for (k = top; k >= 0; k--) {
        const double *Hk = k == N - 1 ? s->Hf : H + k * n * n;
        const double *qk = k == N - 1 ? s->qf : q + k * n;
        const double *Ak = A + k * nx * nx, *Bk = B + k * nx * nu, *ck = c + k * nx;
        const double *Pn = s->P + (k + 1) * nx * nx, *pn = s->p + (k + 1) * nx;
        double *restrict Pk = s->P + k * nx * nx, *restrict pk = s->p + k * nx;
        double *restrict Kk = s->K + k * nu * nx, *restrict kk = s->kf + k * nu;
        const double *v = s->du + k * nu;
        const int *Wk = s->W + k * nu;
        double x;
        stage_products(s, Hk, qk, Ak, Bk, ck, Pn, pn);
        /* the free inputs' reduced Hessian and right-hand sides [S_F, r_F + Rh_FC v_C] */
        nf = 0;
        for (a = 0; a < nu; a++)
            if (Wk[a] == 0) s->free_idx[nf++] = a;
        for (j = 0; j < nf; j++)
            for (i = 0; i < nf; i++) s->L[i + j * nu] = Rh[s->free_idx[i] + s->free_idx[j] * nu];
        if (!cholesky(s->L, nf, nu)) return 0;
        for (i = 0; i < nf; i++) {
            a = s->free_idx[i];
            for (j = 0; j < nx; j++) s->rhs[i + j * nu] = S[a + j * nu];
            x = s->r[a];
            for (b = 0; b < nu; b++)
                if (Wk[b] != 0) x += Rh[a + b * nu] * v[b];
            s->rhs[i + nx * nu] = x;
        }
        cholesky_solve(s->L, nf, nu, s->rhs, nx + 1, nu);
        /* K = -Rh_FF^-1 S_F, k = -Rh_FF^-1 (r_F + Rh_FC v_C); held rows: K = 0, k = v */
        for (a = 0; a < nu; a++)
            if (Wk[a] != 0) {
                for (j = 0; j < nx; j++) Kk[a + j * nu] = 0.0;
                kk[a] = v[a];
            }
        for (i = 0; i < nf; i++) {
            a = s->free_idx[i];
            for (j = 0; j < nx; j++) Kk[a + j * nu] = -s->rhs[i + j * nu];
            kk[a] = -s->rhs[i + nx * nu];
        }
        /* P = Qh + S^T K (K's held rows are zero; upper triangle, mirrored), p = qx + S^T k */
        for (j = 0; j < nx; j++)
            for (i = 0; i <= j; i++) {
                x = Qh[i + j * nx] + dot(S + i * nu, Kk + j * nu, nu);
                Pk[i + j * nx] = x;
                Pk[j + i * nx] = x;
            }
        for (i = 0; i < nx; i++) pk[i] = s->qx[i] + dot(S + i * nu, kk, nu);
    }
    return 1;
}

/* Forward rollout of the subproblem's solution into dx, dux (column by column: axpy). */
static void forward(rqp_t *s, const double *A, const double *B, const double *c,
                    const double *x0) {
    const int nx = NX_OF(s), nu = NU_OF(s);
    int N = s->N, k, i, j;
    memcpy(s->dx, x0, sizeof(double) * nx);
    for (k = 0; k < N; k++) {
        const double *restrict xk = s->dx + k * nx, *Kk = s->K + k * nu * nx;
        const double *Ak = A + k * nx * nx, *Bk = B + k * nx * nu, *ck = c + k * nx;
        double *restrict uk = s->dux + k * nu, *restrict xn = s->dx + (k + 1) * nx;
        for (i = 0; i < nu; i++) uk[i] = s->kf[k * nu + i];
        for (j = 0; j < nx; j++)
            for (i = 0; i < nu; i++) uk[i] += Kk[i + j * nu] * xk[j];
        for (i = 0; i < nx; i++) xn[i] = ck[i];
        for (j = 0; j < nx; j++)
            for (i = 0; i < nx; i++) xn[i] += Ak[i + j * nx] * xk[j];
        for (j = 0; j < nu; j++)
            for (i = 0; i < nx; i++) xn[i] += Bk[i + j * nx] * uk[j];
    }
}

/* Multipliers of the subproblem's solution (dx, dux) from the cost gradient g = P d + q
 * (original, symmetric blocks): y_dyn[N-1] = -g_xN, y_dyn[k-1] = -g_xk + A_k^T y_dyn[k],
 * y0 = -g_x0 + A_0^T y_dyn[0], y_box[k] = -g_uk + B_k^T y_dyn[k]. */
static void multipliers(rqp_t *s, const double *H, const double *T, const double *A,
                        const double *B, const double *q, double *y0, double *y_dyn,
                        double *y_box) {
    const int nx = NX_OF(s), nu = NU_OF(s), n = nx + nu;
    int N = s->N, k, i;
    double *restrict g = s->g, *restrict z = s->tmp, v;
    for (k = 0; k < N; k++) {
        const double *Hk = H + k * n * n;
        memcpy(z, s->dx + k * nx, sizeof(double) * nx);
        memcpy(z + nx, s->dux + k * nu, sizeof(double) * nu);
        for (i = 0; i < n; i++) g[k * n + i] = q[k * n + i] + dot(Hk + i * n, z, n);
    }
    memcpy(z, s->dx + N * nx, sizeof(double) * nx);
    memcpy(z + nx, s->dux + (N - 1) * nu, sizeof(double) * nu);
    for (i = 0; i < n; i++) {
        v = dot(T + i * n, z, n);
        if (i < nx)
            g[N * n + i] = q[N * n + i] + v;
        else
            g[(N - 1) * n + i] += v;
    }
    for (i = 0; i < nx; i++) y_dyn[(N - 1) * nx + i] = -g[N * n + i];
    for (k = N - 1; k >= 0; k--) {
        const double *Ak = A + k * nx * nx, *Bk = B + k * nx * nu, *yk = y_dyn + k * nx;
        double *out = k > 0 ? y_dyn + (k - 1) * nx : y0;
        for (i = 0; i < nx; i++) out[i] = -g[k * n + i] + dot(Ak + i * nx, yk, nx);
        for (i = 0; i < nu; i++) y_box[k * nu + i] = -g[k * n + nx + i] + dot(Bk + i * nx, yk, nx);
    }
}

/* Before a backward sweep from stage N-1: the terminal block folded into the last stage,
 * the value function at N zero. */
static void terminal_value(rqp_t *s, const double *H, const double *T, const double *A,
                           const double *B, const double *q, const double *c) {
    int N = s->N, nx = s->nx;
    fold_terminal(s, H, T, A, B, q, c);
    memset(s->P + N * nx * nx, 0, sizeof(double) * nx * nx);
    memset(s->p + N * nx, 0, sizeof(double) * nx);
}

/* The held input whose multiplier has the most wrong sign beyond the tolerance (the
 * multiplier times the input's range below -tol_dual times the largest such product, at
 * least 1), or -1 if none. */
static int most_wrong_sign(const rqp_t *s, const double *y_box) {
    int nw = s->N * s->nu, nu = s->nu, i, release = -1;
    double worst, worst_size = 1.0;
    for (i = 0; i < nw; i++) {
        double size = fabs(y_box[i]) * s->scale[i % nu];
        if (size > worst_size) worst_size = size;
    }
    worst = -s->tol_dual * worst_size;
    for (i = 0; i < nw; i++) {
        double lam;
        if (s->W[i] == 0) continue;
        lam = (s->W[i] > 0 ? y_box[i] : -y_box[i]) * s->scale[i % nu];
        if (lam < worst) {
            worst = lam;
            release = i;
        }
    }
    return release;
}

/* The subproblem's solution as the step d (stage_qp.h's layout); RQP_NON_FINITE if an entry
 * is not finite, else `status`. */
static int pack_step(const rqp_t *s, int status, double *d) {
    int N = s->N, nx = s->nx, nu = s->nu, n = s->n, k, i;
    for (k = 0; k < N; k++) {
        memcpy(d + k * n, s->dx + k * nx, sizeof(double) * nx);
        memcpy(d + k * n + nx, s->du + k * nu, sizeof(double) * nu);
    }
    memcpy(d + N * n, s->dx + N * nx, sizeof(double) * nx);
    for (i = 0; i < N * n + nx && status == RQP_SOLVED; i++)
        if (!isfinite(d[i])) status = RQP_NON_FINITE;
    return status;
}

/* The active-set iterations from the working set and inputs in the handle (W, du: held
 * inputs on their bounds, free ones within their boxes) to the QP's solution into d and y;
 * the subproblems solved into *iterations. */
static int iterate(rqp_t *s, const double *H, const double *T, const double *A,
                   const double *B, const double *q, const double *c, const double *x0,
                   const double *lbu, const double *ubu, double *d, double *y,
                   int *iterations) {
    int N = s->N, nx = s->nx, nu = s->nu, nw = N * nu, i, it, top, status;
    double *y0 = y, *y_dyn = y + nx, *y_box = y + nx * (N + 1);
    int max_iter = s->max_iter;
    terminal_value(s, H, T, A, B, q, c);
    top = N - 1;
    status = RQP_ITERATION_CAP;
    for (it = 1; it <= max_iter; it++) {
        double alpha = 1.0;
        int block = -1, release;
        if (!backward(s, top, H, A, B, q, c)) {
            status = RQP_NOT_DEFINITE;
            break;
        }
        forward(s, A, B, c, x0);
        for (i = 0; i < nw; i++) { /* ratio test on the free inputs */
            double step = s->dux[i] - s->du[i], to;
            if (s->W[i] != 0 || step == 0.0) continue;
            to = step > 0.0 ? (ubu[i] - s->du[i]) / step : (lbu[i] - s->du[i]) / step;
            if (to < 0.0) to = 0.0; /* round-off outside its bound: block at once */
            if (to < alpha) {
                alpha = to;
                block = i;
            }
        }
        if (block >= 0) {
            double step_b = s->dux[block] - s->du[block];
            for (i = 0; i < nw; i++)
                if (s->W[i] == 0) s->du[i] += alpha * (s->dux[i] - s->du[i]);
            s->W[block] = step_b > 0.0 ? 1 : -1;
            s->du[block] = step_b > 0.0 ? ubu[block] : lbu[block];
            top = block / nu;
            continue;
        }
        memcpy(s->du, s->dux, sizeof(double) * nw);
        multipliers(s, H, T, A, B, q, y0, y_dyn, y_box);
        release = most_wrong_sign(s, y_box);
        if (release < 0) {
            status = RQP_SOLVED;
            break;
        }
        s->W[release] = 0;
        top = release / nu;
    }
    *iterations = it > max_iter ? max_iter : it;
    return pack_step(s, status, d);
}

/* The QP's solution (stage_qp_solve; the module comment states the method): the working
 * set is left in the handle for inspection. */
int rqp_solve(void *handle, const double *H, const double *T, const double *A,
              const double *B, const double *q, const double *c, const double *x0,
              const double *lbu, const double *ubu, double time_limit, double *d, double *y,
              stage_qp_report *report) {
    rqp_t *s = handle;
    int N = s->N, nu = s->nu, nw = N * nu, i, status;
    const double *scale = s->scale;
    double tic = stage_qp_now();
    (void)time_limit; /* a few Riccati sweeps: no time limit */
    report->timed_out = 0;
    report->build_s = 0.0;
    for (i = 0; i < nw; i++) {
        double room = s->tol_bound * scale[i % nu];
        if (!(lbu[i] <= ubu[i])) {
            report->iterations = 0;
            report->solve_s = stage_qp_now() - tic;
            snprintf(report->status, sizeof(report->status), "riccati: %s",
                     RQP_STATUS[RQP_BAD_BOUNDS]);
            return RQP_BAD_BOUNDS;
        }
        if (ubu[i] <= room) {
            s->W[i] = 1;
            s->du[i] = ubu[i];
        } else if (lbu[i] >= -room) {
            s->W[i] = -1;
            s->du[i] = lbu[i];
        } else {
            s->W[i] = 0;
            s->du[i] = 0.0;
        }
    }
    status = iterate(s, H, T, A, B, q, c, x0, lbu, ubu, d, y, &report->iterations);
    snprintf(report->status, sizeof(report->status), "%s%s", status ? "riccati: " : "",
             RQP_STATUS[status]);
    report->solve_s = stage_qp_now() - tic;
    return status;
}

/* The QP's solution by the active-set iterations from the working set `held` (as
 * rqp_solve_on takes it; the free inputs start at du = 0, inside their boxes when the
 * linearisation point is inside its bounds): 0 when found, else rqp_solve's failure codes;
 * the subproblems solved into *iterations. A polish that goes on where the held set was not
 * the QP's active set. */
int rqp_solve_from(void *handle, const int *held, const double *H, const double *T,
                   const double *A, const double *B, const double *q, const double *c,
                   const double *x0, const double *lbu, const double *ubu, double *d,
                   double *y, int *iterations) {
    rqp_t *s = handle;
    int nw = s->N * s->nu, i;
    for (i = 0; i < nw; i++) {
        if (!(lbu[i] <= 0.0 && 0.0 <= ubu[i])) {
            *iterations = 0;
            return RQP_BAD_BOUNDS;
        }
        s->W[i] = held[i];
        s->du[i] = held[i] > 0 ? ubu[i] : (held[i] < 0 ? lbu[i] : 0.0);
    }
    return iterate(s, H, T, A, B, q, c, x0, lbu, ubu, d, y, iterations);
}

/* The QP with the inputs of `held` (N nu entries: 0 free, -1 on lbu, +1 on ubu) fixed on
 * those bounds, by one Riccati recursion: the step d and the multipliers y as rqp_solve
 * gives them. Returns 0 when that is the QP's solution (every free input within its box to
 * tol_bound of its range, every held one's multiplier of the right sign to tol_dual, as
 * rqp_solve's optimality test), 1 when it is not, 2 when a reduced Hessian is not positive
 * definite or the step not finite. A polish: the QP's exact solution on an active set that
 * another solver estimated. */
int rqp_solve_on(void *handle, const int *held, const double *H, const double *T,
                 const double *A, const double *B, const double *q, const double *c,
                 const double *x0, const double *lbu, const double *ubu, double *d,
                 double *y) {
    rqp_t *s = handle;
    int N = s->N, nx = s->nx, nu = s->nu, nw = N * nu, i;
    for (i = 0; i < nw; i++) {
        s->W[i] = held[i];
        s->du[i] = held[i] > 0 ? ubu[i] : (held[i] < 0 ? lbu[i] : 0.0);
    }
    terminal_value(s, H, T, A, B, q, c);
    if (!backward(s, N - 1, H, A, B, q, c)) return 2;
    forward(s, A, B, c, x0);
    memcpy(s->du, s->dux, sizeof(double) * nw);
    if (pack_step(s, RQP_SOLVED, d) != RQP_SOLVED) return 2;
    for (i = 0; i < nw; i++) {
        double room = s->tol_bound * s->scale[i % nu];
        if (held[i] == 0 && !(s->du[i] >= lbu[i] - room && s->du[i] <= ubu[i] + room)) return 1;
    }
    multipliers(s, H, T, A, B, q, y, y + nx, y + nx * (N + 1));
    return most_wrong_sign(s, y + nx * (N + 1)) < 0 ? 0 : 1;
}
