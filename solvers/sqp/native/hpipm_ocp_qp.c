/* One OCP-structured QP solve by HPIPM's interior-point method, with every HPIPM object
 * (dimensions, QP, solution, options, workspace) made once and reused: the way acados calls
 * HPIPM. Built by solvers/sqp/backends/hpipm_backend.py with gcc against one of two HPIPM
 * builds (the casadi wheel's, BLASFEO's generic target; acados's, its X64_INTEL_HASWELL
 * target: a newer HPIPM whose dimensions count the soft constraints of the state boxes,
 * input boxes and general rows apart, MOMPC_HPIPM_SOFT_SPLIT) and called through ctypes,
 * one call per QP.
 *
 * The QP is the SQP's multiple-shooting QP (solvers/sqp/transcription.py) in its stage blocks:
 * stage k < N has state dx_k (nx) and input dw_k (nu), cost block H_k over [dx_k; dw_k]
 * (column-major, (nx+nu)^2) and gradient q_k, dynamics dx_{k+1} = A_k dx_k + B_k dw_k + c_k.
 * The terminal cost couples dx_N with dw_{N-1}, so the last stage's state is augmented with
 * a copy of dw_{N-1}: [dx_N; c] (nx+nu), with the extra gap rows c = dw_{N-1}; the terminal
 * block T acts on [dx_N; c]. Bounds: dx_0 fixed to its value, lbu <= dw_k <= ubu.
 *
 * Multipliers come back in the suite's convention (P d + q + A^T y = 0 for the rows
 * dx_{k+1} - A_k dx_k - B_k dw_k = c_k, dx_0 = x0 and the input boxes).
 */
#include <stdlib.h>
#include <string.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

typedef struct {
    int N, nx, nu;
    struct d_ocp_qp_dim *dim;
    struct d_ocp_qp *qp;
    struct d_ocp_qp_sol *sol;
    struct d_ocp_qp_ipm_arg *arg;
    struct d_ocp_qp_ipm_ws *ws;
    void *mem[5];
    double *buf; /* scratch for the augmented last stage and the split cost blocks */
} solver_t;

void *hpipm_ocp_qp_create(int N, int nx, int nu, int mode, int iter_max, double tol) {
    solver_t *s = calloc(1, sizeof(solver_t));
    int *nxs = calloc(N + 1, sizeof(int)), *nus = calloc(N + 1, sizeof(int));
    int *nbx = calloc(N + 1, sizeof(int)), *nbu = calloc(N + 1, sizeof(int));
    int *ng = calloc(N + 1, sizeof(int)), *ns = calloc(N + 1, sizeof(int));
    int *idx = calloc(nx + nu, sizeof(int));
    int k, i, value;
    double real;
    s->N = N;
    s->nx = nx;
    s->nu = nu;
    for (k = 0; k < N; k++) {
        nxs[k] = nx;
        nus[k] = nu;
        nbu[k] = nu;
    }
    nxs[N] = nx + nu;
    nbx[0] = nx;
    s->dim = malloc(d_ocp_qp_dim_strsize());
    s->mem[0] = malloc(d_ocp_qp_dim_memsize(N));
    d_ocp_qp_dim_create(N, s->dim, s->mem[0]);
#ifdef MOMPC_HPIPM_SOFT_SPLIT
    d_ocp_qp_dim_set_all(nxs, nus, nbx, nbu, ng, ns, ns, ns, s->dim);
#else
    d_ocp_qp_dim_set_all(nxs, nus, nbx, nbu, ng, ns, s->dim);
#endif
    s->qp = malloc(d_ocp_qp_strsize());
    s->mem[1] = malloc(d_ocp_qp_memsize(s->dim));
    d_ocp_qp_create(s->dim, s->qp, s->mem[1]);
    s->sol = malloc(d_ocp_qp_sol_strsize());
    s->mem[2] = malloc(d_ocp_qp_sol_memsize(s->dim));
    d_ocp_qp_sol_create(s->dim, s->sol, s->mem[2]);
    s->arg = malloc(d_ocp_qp_ipm_arg_strsize());
    s->mem[3] = malloc(d_ocp_qp_ipm_arg_memsize(s->dim));
    d_ocp_qp_ipm_arg_create(s->dim, s->arg, s->mem[3]);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)mode, s->arg);
    value = iter_max;
    d_ocp_qp_ipm_arg_set_iter_max(&value, s->arg);
    real = tol;
    d_ocp_qp_ipm_arg_set_tol_stat(&real, s->arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&real, s->arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&real, s->arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&real, s->arg);
    s->ws = malloc(d_ocp_qp_ipm_ws_strsize());
    s->mem[4] = malloc(d_ocp_qp_ipm_ws_memsize(s->dim, s->arg));
    d_ocp_qp_ipm_ws_create(s->dim, s->arg, s->ws, s->mem[4]);
    /* bound indices: all of dx_0, all inputs */
    for (i = 0; i < nx + nu; i++) idx[i] = i;
    d_ocp_qp_set_idxbx(0, idx, s->qp);
    for (k = 0; k < N; k++) d_ocp_qp_set_idxbu(k, idx, s->qp);
    s->buf = calloc(4 * (nx + nu) * (nx + nu), sizeof(double));
    free(nxs); free(nus); free(nbx); free(nbu); free(ng); free(ns); free(idx);
    return s;
}

void hpipm_ocp_qp_free(void *handle) {
    solver_t *s = handle;
    int i;
    if (!s) return;
    for (i = 0; i < 5; i++) free(s->mem[i]);
    free(s->dim); free(s->qp); free(s->sol); free(s->arg); free(s->ws); free(s->buf);
    free(s);
}

/* Split the stage block H (column-major over [x; u], n = nx + nu) into HPIPM's Q, S, R. */
static void split_block(const double *H, int nx, int nu, double *Q, double *S, double *R) {
    int n = nx + nu, i, j;
    for (j = 0; j < nx; j++)
        for (i = 0; i < nx; i++) Q[i + j * nx] = H[i + j * n];
    for (j = 0; j < nx; j++)
        for (i = 0; i < nu; i++) S[i + j * nu] = H[(nx + i) + j * n];
    for (j = 0; j < nu; j++)
        for (i = 0; i < nu; i++) R[i + j * nu] = H[(nx + i) + (nx + j) * n];
}

/* Returns HPIPM's status (0: solved to tolerance); writes the step d (N (nx+nu) + nx), the
 * multipliers of the initial rows y0 (nx), of the dynamics rows y_dyn (N nx) and of the
 * input boxes y_box (N nu), HPIPM's largest residuals (stationarity, equality, inequality,
 * complementarity) and the iterations. */
int hpipm_ocp_qp_solve(void *handle, const double *H, const double *T, const double *A,
                       const double *B, const double *q, const double *c, const double *x0,
                       const double *lbu, const double *ubu, double *d, double *y0,
                       double *y_dyn, double *y_box, double *residuals, int *iterations) {
    solver_t *s = handle;
    int N = s->N, nx = s->nx, nu = s->nu, n = nx + nu, k, i, j, status;
    double *Q = s->buf, *S = Q + n * n, *R = S + n * n, *tmp = R + n * n;
    for (k = 0; k < N; k++) {
        split_block(H + k * n * n, nx, nu, Q, S, R);
        d_ocp_qp_set_Q(k, Q, s->qp);
        d_ocp_qp_set_S(k, S, s->qp);
        d_ocp_qp_set_R(k, R, s->qp);
        d_ocp_qp_set_q(k, (double *)(q + k * n), s->qp);
        d_ocp_qp_set_r(k, (double *)(q + k * n + nx), s->qp);
        d_ocp_qp_set_lbu(k, (double *)(lbu + k * nu), s->qp);
        d_ocp_qp_set_ubu(k, (double *)(ubu + k * nu), s->qp);
        if (k < N - 1) {
            d_ocp_qp_set_A(k, (double *)(A + k * nx * nx), s->qp);
            d_ocp_qp_set_B(k, (double *)(B + k * nx * nu), s->qp);
            d_ocp_qp_set_b(k, (double *)(c + k * nx), s->qp);
        }
    }
    /* last gap, augmented: [dx_N; c] = [A; 0] dx + [B; I] dw + [c; 0] (column-major, n rows) */
    memset(tmp, 0, sizeof(double) * n * n);
    for (j = 0; j < nx; j++)
        for (i = 0; i < nx; i++) tmp[i + j * n] = A[(N - 1) * nx * nx + i + j * nx];
    d_ocp_qp_set_A(N - 1, tmp, s->qp);
    memset(tmp, 0, sizeof(double) * n * n);
    for (j = 0; j < nu; j++) {
        for (i = 0; i < nx; i++) tmp[i + j * n] = B[(N - 1) * nx * nu + i + j * nx];
        tmp[nx + j + j * n] = 1.0;
    }
    d_ocp_qp_set_B(N - 1, tmp, s->qp);
    memset(tmp, 0, sizeof(double) * n);
    for (i = 0; i < nx; i++) tmp[i] = c[(N - 1) * nx + i];
    d_ocp_qp_set_b(N - 1, tmp, s->qp);
    /* terminal stage: cost T over [dx_N; c], gradient [q_xN; 0] */
    d_ocp_qp_set_Q(N, (double *)T, s->qp);
    memset(tmp, 0, sizeof(double) * n);
    for (i = 0; i < nx; i++) tmp[i] = q[N * n + i];
    d_ocp_qp_set_q(N, tmp, s->qp);
    d_ocp_qp_set_lbx(0, (double *)x0, s->qp);
    d_ocp_qp_set_ubx(0, (double *)x0, s->qp);

    d_ocp_qp_ipm_solve(s->qp, s->sol, s->arg, s->ws);
    d_ocp_qp_ipm_get_status(s->ws, &status);
    d_ocp_qp_ipm_get_iter(s->ws, iterations);
    d_ocp_qp_ipm_get_max_res_stat(s->ws, residuals);
    d_ocp_qp_ipm_get_max_res_eq(s->ws, residuals + 1);
    d_ocp_qp_ipm_get_max_res_ineq(s->ws, residuals + 2);
    d_ocp_qp_ipm_get_max_res_comp(s->ws, residuals + 3);

    for (k = 0; k < N; k++) {
        d_ocp_qp_sol_get_x(k, s->sol, d + k * n);
        d_ocp_qp_sol_get_u(k, s->sol, d + k * n + nx);
        d_ocp_qp_sol_get_pi(k, s->sol, tmp);
        for (i = 0; i < nx; i++) y_dyn[k * nx + i] = -tmp[i];
        d_ocp_qp_sol_get_lam_lbu(k, s->sol, Q);
        d_ocp_qp_sol_get_lam_ubu(k, s->sol, S);
        for (i = 0; i < nu; i++) y_box[k * nu + i] = S[i] - Q[i];
    }
    d_ocp_qp_sol_get_x(N, s->sol, tmp);
    for (i = 0; i < nx; i++) d[N * n + i] = tmp[i];
    d_ocp_qp_sol_get_lam_lbx(0, s->sol, Q);
    d_ocp_qp_sol_get_lam_ubx(0, s->sol, S);
    for (i = 0; i < nx; i++) y0[i] = S[i] - Q[i];
    return status;
}
