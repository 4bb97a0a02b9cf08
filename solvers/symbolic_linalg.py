"""Dense linear algebra unrolled into CasADi SX graphs, for the small stage blocks of the
Riccati recursions (the PMP's Newton step, the SQP's convexification)."""

from __future__ import annotations

import casadi as ca


def cholesky_solve(G: ca.SX, R: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(G^-1 R, smallest Cholesky pivot)`` for a small symmetric ``G`` (n x n) and ``R``
    (n x m), by an unrolled Cholesky factorisation ``G = L L^T`` and two triangular solves.
    A pivot <= 0 means ``G`` is not positive definite: the solve is then invalid (its
    square roots are floored at 1e-300 so that it stays finite) and the caller must not
    use it."""
    n = G.shape[0]
    L = [[ca.SX(0.0)] * n for _ in range(n)]
    pivots = []
    for j in range(n):
        d = G[j, j] - sum((L[j][k] ** 2 for k in range(j)), ca.SX(0.0))
        pivots.append(d)
        L[j][j] = ca.sqrt(ca.fmax(d, 1e-300))
        for i in range(j + 1, n):
            L[i][j] = (G[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0.0))) / L[j][j]
    cols = []
    for c in range(R.shape[1]):
        y: list[ca.SX] = []
        for i in range(n):  # L y = r
            y.append((R[i, c] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0.0))) / L[i][i])
        x = [ca.SX(0.0)] * n
        for i in range(n - 1, -1, -1):  # L^T x = y
            x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0.0))) / L[i][i]
        cols.append(ca.vertcat(*x))
    smallest = pivots[0]
    for v in pivots[1:]:
        smallest = ca.fmin(smallest, v)
    return ca.horzcat(*cols), smallest
