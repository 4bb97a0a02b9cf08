/* The sparsity-preserving convexification of the exact Hessian's stage blocks where a G_ww
 * is not positive definite: convexify of solvers/sqp/convexify.py, in its order, for the
 * SQP's C iterations (sqp_engine.c).
 *
 * Inputs as the linearisation has them: H (N blocks of nb x nb), HT (nb x nb), read as
 * numpy reads their flat arrays (row-major), A_k (nx x nx) and B_k (nx x nu) column-major,
 * c_k (nx) the dynamics rows' right-hand sides, scale (nu) the inputs' ranges, held (N nu)
 * the inputs the last QP held on a bound. Outputs: out_H (N blocks, row-major as numpy's
 * ravel), out_lin (N nb), P_next (N blocks nx x nx, row-major), Txw (nx x nu,
 * column-major), P0 (nx x nx, row-major). Returns 1 when a shift had to touch a free
 * input, 0 otherwise, -1 when no shift makes a G_ww definite (non-finite blocks).
 */
#include <math.h>
#include <string.h>

#include "sqp_sweep.h"

/* The upper Cholesky factor U (U^T U = S, row-major n x n) of the symmetric S; 0, or 1 if
 * S is not positive definite (LAPACK's dpotrf, unblocked). */
static int cholesky(const double *S, int n, double *U) {
    int i, j, k;
    memset(U, 0, sizeof(double) * n * n);
    for (j = 0; j < n; j++) {
        double s = S[j * n + j], inv;
        for (k = 0; k < j; k++) s -= U[k * n + j] * U[k * n + j];
        if (!(s > 0.0)) return 1;
        U[j * n + j] = sqrt(s);
        inv = 1.0 / U[j * n + j];
        for (i = j + 1; i < n; i++) {
            double v = S[j * n + i];
            for (k = 0; k < j; k++) v -= U[k * n + j] * U[k * n + i];
            U[j * n + i] = v * inv;
        }
    }
    return 0;
}

/* X (n x m, row-major) solving U^T U X = R (LAPACK's dpotrs). */
static void cholesky_solve(const double *U, int n, const double *R, int m, double *X) {
    int i, j, k;
    for (j = 0; j < m; j++) {
        for (i = 0; i < n; i++) { /* U^T y = r */
            double v = R[i * m + j];
            for (k = 0; k < i; k++) v -= U[k * n + i] * X[k * m + j];
            X[i * m + j] = v / U[i * n + i];
        }
        for (i = n - 1; i >= 0; i--) { /* U x = y */
            double v = X[i * m + j];
            for (k = i + 1; k < n; k++) v -= U[i * n + k] * X[k * m + j];
            X[i * m + j] = v / U[i * n + i];
        }
    }
}

/* The least shift max(1e-8 size, 1e-12) 10^j (size: max(max_i |G_ii| scale_i^2, 1e-4), up
 * to 1e8 size) with which G + shift diag(which / scale^2) is positive definite: its factor
 * in U, the shift in *shift; 1 if none. T: n x n work. */
static int shift_until_definite(const double *G, int n, const double *scale, const double *which,
                                double *U, double *T, double *shift) {
    int i;
    double size = 0.0;
    for (i = 0; i < n; i++) size = fmax(size, fabs(G[i * n + i]) * (scale[i] * scale[i]));
    size = fmax(size, 1e-4);
    for (*shift = fmax(1e-8 * size, 1e-12); *shift <= 1e8 * size; *shift *= 10.0) {
        memcpy(T, G, sizeof(double) * n * n);
        for (i = 0; i < n; i++) T[i * n + i] += *shift * (which[i] / (scale[i] * scale[i]));
        if (cholesky(T, n, U) == 0) return 0;
    }
    return 1;
}

/* G_ww (nu x nu, row-major, in G of nb x nb) made positive definite in place, its factor in
 * U: shifted on the held inputs alone where that suffices, else on every input. Returns 1
 * when a free input was shifted, 0 otherwise, -1 when no shift does. */
static int definite_input_block(double *G, int nx, int nu, const double *scale,
                                const int *held, double *U, double *work) {
    int nb = nx + nu, i, j, nf = 0, any_held = 0, free_definite = 1, found;
    double *Gww = work, *T = Gww + nu * nu, *which = T + nu * nu, *sub = which + nu, shift;
    for (i = 0; i < nu; i++)
        for (j = 0; j < nu; j++) Gww[i * nu + j] = G[(nx + i) * nb + nx + j];
    if (cholesky(Gww, nu, U) == 0) return 0;
    for (i = 0; i < nu; i++) {
        which[i] = held[i] ? 1.0 : 0.0;
        any_held |= held[i];
    }
    for (i = 0; i < nu; i++) /* the free inputs' block */
        if (!held[i]) {
            int m = 0;
            for (j = 0; j < nu; j++)
                if (!held[j]) sub[nf * nu + m++] = Gww[i * nu + j];
            nf++;
        }
    if (nf) {
        for (i = 0; i < nf; i++) memmove(T + i * nf, sub + i * nu, sizeof(double) * nf);
        free_definite = cholesky(T, nf, sub) == 0;
    }
    found = any_held && free_definite ? shift_until_definite(Gww, nu, scale, which, U, T, &shift) == 0 : 0;
    if (!found) {
        for (i = 0; i < nu; i++) which[i] = 1.0;
        if (shift_until_definite(Gww, nu, scale, which, U, T, &shift) != 0) return -1;
    }
    for (i = 0; i < nu; i++) G[(nx + i) * nb + nx + i] += shift * (which[i] / (scale[i] * scale[i]));
    return !found;
}

/* The terminal block's cross term moved into stage N-1 (into Hl, nb x nb): the terminal
 * P_N into P, T_xw into Txw (column-major), the linear terms it adds into lin (nb). */
static void terminal_into_last_stage(int nx, int nu, const double *Hl0, const double *T,
                                     const double *A, const double *B, const double *c,
                                     double *Hl, double *P, double *Txw, double *lin) {
    int nb = nx + nu, r, q, i;
    memcpy(Hl, Hl0, sizeof(double) * nb * nb);
    for (r = 0; r < nx; r++)
        for (q = 0; q < nu; q++) {
            double v = 0.0;
            Txw[r + q * nx] = T[r * nb + nx + q];
            for (i = 0; i < nx; i++) v += A[r * nx + i] * T[i * nb + nx + q]; /* A^T Txw */
            Hl[r * nb + nx + q] += v;
            Hl[(nx + q) * nb + r] += v;
        }
    for (r = 0; r < nu; r++)
        for (q = 0; q < nu; q++) {
            double bt = 0.0, tb = 0.0;
            for (i = 0; i < nx; i++) bt += B[r * nx + i] * T[i * nb + nx + q];
            for (i = 0; i < nx; i++) tb += T[i * nb + nx + r] * B[q * nx + i];
            Hl[(nx + r) * nb + nx + q] += bt + tb + T[(nx + r) * nb + nx + q];
        }
    memset(lin, 0, sizeof(double) * nb);
    for (q = 0; q < nu; q++) {
        double v = 0.0;
        for (i = 0; i < nx; i++) v += T[i * nb + nx + q] * c[i];
        lin[nx + q] = 0.0 + v;
    }
    for (r = 0; r < nx; r++)
        for (q = 0; q < nx; q++) P[r * nx + q] = 0.5 * (T[r * nb + q] + T[q * nb + r]);
}

/* One stage of the backward sweep: G = H_k + M^T P M (M = [A_k B_k]) symmetrised, its G_ww
 * made definite, P_k = G_xx - G_xw G_ww^-1 G_wx into Pk, the linear terms M^T P c_k added
 * to lin, the block G - diag(P_k, 0) into out. Returns definite_input_block's code. */
static int sweep_stage(int nx, int nu, const double *Hk, const double *A, const double *B,
                       const double *c, const double *P, const double *scale, const int *held,
                       double *out, double *lin, double *Pk, double *work) {
    int nb = nx + nu, r, q, i, code;
    double *M = work, *X = M + nx * nb, *G = X + nb * nx, *U = G + nb * nb, *K = U + nu * nu;
    double *rest = K + nu * nx;
    for (i = 0; i < nx; i++)
        for (q = 0; q < nb; q++) M[i * nb + q] = q < nx ? A[q * nx + i] : B[(q - nx) * nx + i];
    for (r = 0; r < nb; r++) /* X = M^T P */
        for (q = 0; q < nx; q++) {
            double v = 0.0;
            for (i = 0; i < nx; i++) v += M[i * nb + r] * P[i * nx + q];
            X[r * nx + q] = v;
        }
    for (r = 0; r < nb; r++)
        for (q = 0; q < nb; q++) {
            double v = 0.0;
            for (i = 0; i < nx; i++) v += X[r * nx + i] * M[i * nb + q];
            out[r * nb + q] = Hk[r * nb + q] + v;
        }
    for (r = 0; r < nb; r++)
        for (q = 0; q < nb; q++) G[r * nb + q] = 0.5 * (out[r * nb + q] + out[q * nb + r]);
    if ((code = definite_input_block(G, nx, nu, scale, held, U, rest)) < 0) return code;
    for (r = 0; r < nu; r++) /* the right-hand side G_wx, then K = G_ww^-1 G_wx */
        for (q = 0; q < nx; q++) rest[r * nx + q] = G[(nx + r) * nb + q];
    cholesky_solve(U, nu, rest, nx, K);
    for (r = 0; r < nx; r++)
        for (q = 0; q < nx; q++) {
            double v = 0.0;
            for (i = 0; i < nu; i++) v += G[r * nb + nx + i] * K[i * nx + q];
            Pk[r * nx + q] = G[r * nb + q] - v;
        }
    for (r = 0; r < nb; r++) {
        double v = 0.0;
        for (i = 0; i < nx; i++) v += X[r * nx + i] * c[i];
        lin[r] += v;
    }
    for (r = 0; r < nx; r++)
        for (q = 0; q < nx; q++) G[r * nb + q] -= Pk[r * nx + q];
    memcpy(out, G, sizeof(double) * nb * nb);
    return code;
}

int sqp_sweep(int N, int nx, int nu, const double *H, const double *HT, const double *A,
              const double *B, const double *c, const double *scale, const int *held,
              double *out_H, double *out_lin, double *P_next, double *Txw, double *P0,
              double *work) {
    int nb = nx + nu, k, r, q, code, shifted = 0;
    double *Hl = work, *P = Hl + nb * nb, *Pk = P + nx * nx, *stage_work = Pk + nx * nx;
    memset(out_lin, 0, sizeof(double) * N * nb);
    terminal_into_last_stage(nx, nu, H + (N - 1) * nb * nb, HT, A + (N - 1) * nx * nx,
                             B + (N - 1) * nx * nu, c + (N - 1) * nx, Hl, P, Txw,
                             out_lin + (N - 1) * nb);
    for (k = N - 1; k >= 0; k--) {
        const double *Hk = k == N - 1 ? Hl : H + k * nb * nb;
        code = sweep_stage(nx, nu, Hk, A + k * nx * nx, B + k * nx * nu, c + k * nx, P, scale,
                           held + k * nu, out_H + k * nb * nb, out_lin + k * nb, Pk, stage_work);
        if (code < 0) return code;
        shifted |= code;
        memcpy(P_next + k * nx * nx, P, sizeof(double) * nx * nx);
        for (r = 0; r < nx; r++)
            for (q = 0; q < nx; q++) P[r * nx + q] = 0.5 * (Pk[r * nx + q] + Pk[q * nx + r]);
    }
    memcpy(P0, P, sizeof(double) * nx * nx);
    return shifted;
}
