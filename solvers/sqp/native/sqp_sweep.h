/* The convexification sweep with shifts (sqp_sweep.c), for the SQP's C iterations. */
#ifndef SQP_SWEEP_H
#define SQP_SWEEP_H

/* The doubles of sqp_sweep's work array. */
#define SQP_SWEEP_WORK(nx, nu) \
    (6 * ((nx) + (nu)) * ((nx) + (nu)) + 3 * (nx) * (nx) + 4 * (nu) * (nu) + \
     2 * (nu) * (nx) + 4 * (nu))

int sqp_sweep(int N, int nx, int nu, const double *H, const double *HT, const double *A,
              const double *B, const double *c, const double *scale, const int *held,
              double *out_H, double *out_lin, double *P_next, double *Txw, double *P0,
              double *work);

#endif
