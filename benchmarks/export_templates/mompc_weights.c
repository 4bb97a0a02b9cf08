/* mompc_weights.c: the heading re-wrap and the logistic weight (mompc_weights.h), in the
 * arithmetic order of formulations/problem.py and formulations/weights.py. */
#include <math.h>

#include "mompc_fn_eta_error.h"
#include "mompc_weights.h"

#define MOMPC_PI 3.141592653589793 /* math.pi */

static const double LOGISTIC_A[3] = MOMPC_LOGISTIC_A;

/* e = [x - p_x(s), y - p_y(s), psi - p_psi(s)], heading difference not wrapped. */
static void eta_error(const double xi[MOMPC_NX], double e[3]) {
    const casadi_real* arg[mompc_eta_error_SZ_ARG + 1] = {xi};
    casadi_real* res[mompc_eta_error_SZ_RES + 1] = {e};
    casadi_int iw[mompc_eta_error_SZ_IW + 1];
    casadi_real w[mompc_eta_error_SZ_W + 1];
    mompc_eta_error(arg, res, iw, w, 0);
}

void mompc_wrap_heading(double xi[MOMPC_NX]) {
    double e[3];
    eta_error(xi, e);
    const double delta = e[2];
    const double wrapped = delta - 2.0 * MOMPC_PI * ceil((delta - MOMPC_PI) / (2.0 * MOMPC_PI));
    xi[2] += wrapped - delta;
}

double mompc_logistic_weight(const double xi[MOMPC_NX], double beta) {
    double e[3];
    eta_error(xi, e);
    e[2] = remainder(e[2], 2.0 * MOMPC_PI);
    double sum = 0.0;
    for (int i = 0; i < 3; ++i) sum += LOGISTIC_A[i] * (e[i] * e[i]);
    const double er = sqrt(sum);
    return 1.0 / (1.0 + exp(-beta * er));
}
