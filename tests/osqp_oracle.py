"""The oracle of OSQP's C wrapper (``solvers/sqp/native/osqp_qp.c``): the same OSQP,
equilibration, settings and retry through OSQP's Python interface, against which the
tests compare the C API's steps and iterations."""

from __future__ import annotations

from typing import Any

import numpy as np

from solvers.sqp.backends.base import QpResult
from solvers.sqp.backends.osqp_backend import OsqpBackend
from solvers.sqp.transcription import QpData, QpTranscription


class PythonOsqp:
    """``backend``'s QP solver (OSQP's own polish; set up by :meth:`OsqpBackend.setup`
    first) through OSQP's Python interface: equilibrated by the backend's scaling, ADMM
    from ``d = 0`` with the last multipliers, re-solved once at ``eps_retry`` when the
    polish fails."""

    def __init__(self, backend: OsqpBackend, qp: QpTranscription, first: QpData) -> None:
        import osqp

        self.eps, self.eps_retry, max_iter, check, refine, ruiz, rho = backend.options()
        self._s, self._r, self._P_factor, self._A_factor = backend.scaling(qp, first)
        P, A = qp.matrices(first)
        P.data = first.P_data * self._P_factor
        A.data = first.A_data * self._A_factor
        self._solver: Any = osqp.OSQP()
        self._solver.setup(
            P=P, q=self._s * first.q, A=A, l=self._r * first.lower, u=self._r * first.upper,
            verbose=False, eps_abs=self.eps, eps_rel=self.eps, polishing=True,
            polish_refine_iter=refine, warm_starting=True, max_iter=max_iter,
            check_termination=check, scaling=ruiz, rho=rho,
        )  # fmt: skip
        self._zero = np.zeros(qp.n)

    def solve(self, data: QpData) -> QpResult:
        """One QP, as the C wrapper solves it (no time limit)."""
        solver = self._solver
        solver.update(Px=data.P_data * self._P_factor, Ax=data.A_data * self._A_factor,
                      q=self._s * data.q, l=self._r * data.lower,
                      u=self._r * data.upper)  # fmt: skip
        solver.warm_start(x=self._zero)
        res = solver.solve(raise_error=False)
        iterations = int(res.info.iter)
        retried = res.info.status_polish != 1
        if retried:
            solver.update_settings(eps_abs=self.eps_retry, eps_rel=self.eps_retry)
            res = solver.solve(raise_error=False)
            iterations += int(res.info.iter)
            solver.update_settings(eps_abs=self.eps, eps_rel=self.eps)
        status = str(res.info.status)
        ok = (status == "solved" and (res.info.status_polish == 1 or retried)
              and res.x is not None and bool(np.all(np.isfinite(res.x))))  # fmt: skip
        d = self._s * np.asarray(res.x, dtype=float) if ok else np.zeros(data.q.size)
        y = self._r * np.asarray(res.y, dtype=float) if ok else np.zeros(data.lower.size)
        return QpResult(d, y, ok, status, iterations, 0.0, 0.0)
