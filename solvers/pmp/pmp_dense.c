/* The dense Newton step of the barrier-PMP controller (pmp_controller.c with MOMPC_DENSE,
 * the suite's `pmp[linear_solver=dense]`; not part of the standalone export): the Newton
 * matrix from the generated mompc_iteration (the dense Jacobian dF/dU), range-scaled and
 * shifted, factorised and solved by the LAPACK routines the caller hands over
 * (mompc_set_lapack: scipy's, those scipy.linalg.lapack calls), the slope by BLAS's dot. */
#include <math.h>

#include "mompc_controller.h"
#include "mompc_fn_iteration.h"

#define NW (MOMPC_N * MOMPC_NU)

static const double LB[MOMPC_NU] = MOMPC_LB;
static const double UB[MOMPC_NU] = MOMPC_UB;
static const double GAMMA = MOMPC_GAMMA; /* the barrier weight */

static double width(int i) { return UB[i % MOMPC_NU] - LB[i % MOMPC_NU]; }

/* The largest t <= 1 with u + t d keeping MOMPC_FRACTION_TO_BOUNDARY of every bound gap
 * (NaN-propagating like numpy's min, then Python's min(1.0, x)). */
static double max_interior_step(const double* u, const double* d) {
    double m = INFINITY;
    for (int i = 0; i < NW && !isnan(m); ++i) {
        const int j = i % MOMPC_NU;
        const double v = d[i] > 0 ? (UB[j] - u[i]) / d[i]
                                  : (d[i] < 0 ? (LB[j] - u[i]) / d[i] : INFINITY);
        if (isnan(v) || v < m) m = v;
    }
    const double t = MOMPC_FRACTION_TO_BOUNDARY * m;
    return t < 1.0 ? t : 1.0;
}

/* The dense Newton step at u with shift mu: d from (D H D + mu I) D^-1 d = -D F with
 * D = diag(width) by LAPACK's Cholesky (upper), then its step length, size, slope and
 * residual; returns 0 when the matrix is not positive definite. */
int mompc_dense_iteration(mompc_controller* c, mompc_iterate* it, const double* xi0,
                          const double* u, double alpha, double mu) {
    c->arg[0] = xi0;
    c->arg[1] = u;
    c->arg[2] = &alpha;
    c->arg[3] = &GAMMA;
    c->arg[4] = c->theta;
    c->res[0] = it->F;
    c->res[1] = c->H;
    c->res[2] = &it->phi;
    mompc_iteration(c->arg, c->res, c->iw, c->w, 0);
    it->grid = -1;
    int n = NW, one = 1, info = 0;
    char upper = 'U';
    for (int j = 0; j < NW; ++j)
        for (int i = 0; i < NW; ++i) c->H[i + NW * j] = c->H[i + NW * j] * width(i) * width(j);
    if (mu != 0.0)
        for (int i = 0; i < NW; ++i) c->H[i + NW * i] += mu;
    c->potrf(&upper, &n, c->H, &n, &info);
    if (info != 0) return 0;
    for (int i = 0; i < NW; ++i) it->d[i] = -it->F[i] * width(i);
    c->potrs(&upper, &n, &one, c->H, &n, it->d, &n, &info);
    double step = -INFINITY;
    for (int i = 0; i < NW; ++i) {
        it->d[i] = it->d[i] * width(i);
        const double v = fabs(it->d[i]) / width(i);
        if (isnan(v) || isnan(step)) step = NAN;
        else if (v > step) step = v;
    }
    it->step = step;
    it->t = max_interior_step(u, it->d);
    it->slope = c->dot(&n, it->F, &one, it->d, &one);
    it->residual = mompc_residual_norm(it->F, it->phi);
    return 1;
}

void mompc_set_lapack(mompc_controller* c, mompc_potrf_fn potrf, mompc_potrs_fn potrs,
                      mompc_dot_fn dot) {
    c->potrf = potrf;
    c->potrs = potrs;
    c->dot = dot;
}
