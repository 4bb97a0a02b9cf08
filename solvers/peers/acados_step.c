/* One controller step of an acados OCP solver in one C call: the measured state, the stage
 * parameters and the primal-dual initial guess in, the solution and acados's own statistics
 * out. Built by solvers/peers/acados_ocp.py with gcc together with the solver that acados_template
 * generated for this problem (model name mompc_acados), and called through ctypes: the
 * per-stage set/get of acados's Python interface (a ctypes call each) happen here, in C.
 *
 * Layouts (row-major, stage after stage): x (N+1) x nx, u N x nu, pi N x nx (the dynamics
 * multipliers), p (N+1) x np with p_k = [s_r,k, v_sr,k, alpha, theta] (theta: the problem's
 * runtime parameters, the same at every stage). Stats out: [time_tot (s, acados's own
 * clock), SQP iterations, cost at the solution, res_stat, res_eq, res_ineq, res_comp, the
 * whole call (s, this function's own monotonic clock)].
 *
 * A step updates the first STEP_NP entries of each p_k (s_r,k, v_sr,k, alpha); the whole
 * vectors, theta with them, are set once (mompc_acados_set_parameters).
 *
 * The options that acados reads at every solve are set once after creation
 * (mompc_acados_set_option), the partial condensing horizon by making the solver again
 * (mompc_acados_set_cond_n): the generated code does not depend on them.
 *
 * With quiet != 0 the process's standard output is pointed at /dev/null around acados's
 * calls (acados prints warnings and failures with printf), and restored after.
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime, dup under -std=c99 */
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#include "acados_c/ocp_nlp_interface.h"
#include "acados_solver_mompc_acados.h"

#define NX MOMPC_ACADOS_NX
#define NU MOMPC_ACADOS_NU
#define NP MOMPC_ACADOS_NP
#define NSTAGES MOMPC_ACADOS_N
#define STEP_NP 3 /* the entries of p_k that change from step to step: s_r,k, v_sr,k, alpha */

static int STEP_INDEX[STEP_NP] = {0, 1, 2};

typedef struct {
    mompc_acados_solver_capsule *capsule;
    ocp_nlp_config *config;
    ocp_nlp_dims *dims;
    ocp_nlp_in *in;
    ocp_nlp_out *out;
    ocp_nlp_solver *solver;
} handle_t;

static int quiet_begin(int quiet) {
    int saved, devnull;
    if (!quiet) return -1;
    fflush(stdout);
    saved = dup(1);
    devnull = open("/dev/null", O_WRONLY);
    if (saved < 0 || devnull < 0) {
        if (saved >= 0) close(saved);
        if (devnull >= 0) close(devnull);
        return -1;
    }
    dup2(devnull, 1);
    close(devnull);
    return saved;
}

static void quiet_end(int saved) {
    if (saved < 0) return;
    fflush(stdout);
    dup2(saved, 1);
    close(saved);
}

/* The dimensions this library was generated for: [N, nx, nu, np]. */
void mompc_acados_dims(int *out) {
    out[0] = NSTAGES;
    out[1] = NX;
    out[2] = NU;
    out[3] = NP;
}

void *mompc_acados_open(int quiet) {
    handle_t *h = calloc(1, sizeof(handle_t));
    int saved = quiet_begin(quiet), status;
    if (h == NULL) return NULL;
    h->capsule = mompc_acados_acados_create_capsule();
    status = mompc_acados_acados_create(h->capsule);
    quiet_end(saved);
    if (status != 0) {
        mompc_acados_acados_free_capsule(h->capsule);
        free(h);
        return NULL;
    }
    h->config = mompc_acados_acados_get_nlp_config(h->capsule);
    h->dims = mompc_acados_acados_get_nlp_dims(h->capsule);
    h->in = mompc_acados_acados_get_nlp_in(h->capsule);
    h->out = mompc_acados_acados_get_nlp_out(h->capsule);
    h->solver = mompc_acados_acados_get_nlp_solver(h->capsule);
    return h;
}

void mompc_acados_close(void *handle) {
    handle_t *h = handle;
    if (h == NULL) return;
    mompc_acados_acados_free(h->capsule);
    mompc_acados_acados_free_capsule(h->capsule);
    free(h);
}

/* Set one of acados's solver options on the created solver (ocp_nlp_solver_opts_set):
 * value points to an int, a double or a string, as acados takes field. */
void mompc_acados_set_option(void *handle, const char *field, void *value) {
    handle_t *h = handle;
    ocp_nlp_solver_opts_set(h->config, mompc_acados_acados_get_nlp_opts(h->capsule), field, value);
}

/* Make the solver again with the partial condensing horizon cond_n (a partial condensing
 * QP solver only); returns acados's status (0: done). */
int mompc_acados_set_cond_n(void *handle, int cond_n, int quiet) {
    handle_t *h = handle;
    int saved = quiet_begin(quiet), status;
    status = mompc_acados_acados_update_qp_solver_cond_N(h->capsule, cond_n);
    quiet_end(saved);
    h->solver = mompc_acados_acados_get_nlp_solver(h->capsule);
    return status;
}

/* Set every stage's whole parameter vector p (N+1) x np (theta included: it is the same over
 * a run); the steps then update the stage-varying entries only (STEP_NP). */
void mompc_acados_set_parameters(void *handle, double *p) {
    handle_t *h = handle;
    int k;
    for (k = 0; k <= NSTAGES; k++) mompc_acados_acados_update_params(h->capsule, k, p + k * NP, NP);
}

/* Forget the QP solver's memory (its warm start), as a cold start. */
void mompc_acados_reset(void *handle) {
    handle_t *h = handle;
    mompc_acados_acados_reset(h->capsule, 1);
}

int mompc_acados_step(void *handle, const double *x0, double *p, double *x, double *u, double *pi,
                      int quiet, double *stats) {
    handle_t *h = handle;
    int k, status, iterations = 0, saved;
    struct timespec start, end;
    clock_gettime(CLOCK_MONOTONIC, &start);
    ocp_nlp_constraints_model_set(h->config, h->dims, h->in, 0, "lbx", (void *)x0);
    ocp_nlp_constraints_model_set(h->config, h->dims, h->in, 0, "ubx", (void *)x0);
    for (k = 0; k <= NSTAGES; k++)
        mompc_acados_acados_update_params_sparse(h->capsule, k, STEP_INDEX, p + k * NP, STEP_NP);
    for (k = 0; k <= NSTAGES; k++) ocp_nlp_out_set(h->config, h->dims, h->out, k, "x", x + k * NX);
    for (k = 0; k < NSTAGES; k++) {
        ocp_nlp_out_set(h->config, h->dims, h->out, k, "u", u + k * NU);
        ocp_nlp_out_set(h->config, h->dims, h->out, k, "pi", pi + k * NX);
    }
    saved = quiet_begin(quiet);
    status = mompc_acados_acados_solve(h->capsule);
    ocp_nlp_eval_cost(h->solver, h->in, h->out);
    quiet_end(saved);
    for (k = 0; k <= NSTAGES; k++) ocp_nlp_out_get(h->config, h->dims, h->out, k, "x", x + k * NX);
    for (k = 0; k < NSTAGES; k++) {
        ocp_nlp_out_get(h->config, h->dims, h->out, k, "u", u + k * NU);
        ocp_nlp_out_get(h->config, h->dims, h->out, k, "pi", pi + k * NX);
    }
    ocp_nlp_get(h->config, h->solver, "time_tot", &stats[0]);
    ocp_nlp_get(h->config, h->solver, "sqp_iter", &iterations);
    stats[1] = iterations;
    ocp_nlp_get(h->config, h->solver, "cost_value", &stats[2]);
    ocp_nlp_get(h->config, h->solver, "res_stat", &stats[3]);
    ocp_nlp_get(h->config, h->solver, "res_eq", &stats[4]);
    ocp_nlp_get(h->config, h->solver, "res_ineq", &stats[5]);
    ocp_nlp_get(h->config, h->solver, "res_comp", &stats[6]);
    clock_gettime(CLOCK_MONOTONIC, &end);
    stats[7] = (double)(end.tv_sec - start.tv_sec) + 1e-9 * (double)(end.tv_nsec - start.tv_nsec);
    return status;
}
