"""The PMP's Newton loop in Python: the oracle that the C controller (solvers/pmp/
pmp_controller.c, the suite's implementation) is tested against, evaluation by evaluation
the same compiled CasADi functions in the same order (tests/test_pmp_oracle.py).

:class:`PythonPmpNewton` is :class:`solvers.pmp.newton.PmpNewtonSolver` with this loop as
its ``solve``: the warm or cold start, the inertia correction (exact, Gauss-Newton or
shifted matrix), the Armijo line search on the barrier objective, the time budget and the
status, for both linear algebras (the dense one by LAPACK's Cholesky through scipy).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg.lapack as lapack

from formulations.numeric import BufferedFunction
from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status, Stopwatch
from solvers.compiled import compile_located
from solvers.pmp.graphs import (
    ARMIJO,
    DENSE_OPTIMISATION,
    GAUSS_NEWTON,
    LINE_SEARCH_TRIALS,
    MU_FIRST,
    MU_MAX,
    RICCATI_OPTIMISATION,
    max_interior_step,
)
from solvers.pmp.newton import PmpNewtonSolver, RiccatiWarmStart


def dense_direction(
    H: FloatArray, F: FloatArray, width: FloatArray, mu: float
) -> FloatArray | None:
    """``d`` from ``(D H D + mu I) D^-1 d = -D F`` with D = diag(width), or None if the
    matrix is not positive definite (Cholesky fails)."""
    Hs = H * width[:, None] * width[None, :]
    if mu:
        Hs = Hs + mu * np.eye(Hs.shape[0])
    factor, info = lapack.dpotrf(Hs, lower=0)
    if info != 0:
        return None
    d, _ = lapack.dpotrs(factor, -F * width)
    step: FloatArray = np.asarray(d, dtype=float) * width
    return step


@dataclass
class NewtonIterate:
    """One Newton iteration's evaluations at the current inputs: residual ``F`` (4N,),
    direction ``d`` (None if no positive definite matrix was found), barrier objective
    ``phi``, the regularisation ``mu`` used, and (Riccati) the fraction-to-boundary step
    ``t``, the predicted states (flat, column-major (7, N+1)) at ``U``, the trial point of
    step length ``t`` (its inputs, flat stage-major, objective and states), the residual
    norm, step norm and slope ``F^T d``, the stage gains ``K`` (flat column-major (4, 7N)),
    the linearised state changes ``dX`` (flat column-major (7, N)), the costates ``Lam`` of
    the rollout and
    their predicted changes ``dLam`` (flat column-major (7, N-1)) (see
    :func:`build_iteration`); ``grid`` is the exponent j of a shift ``mu_0 MU_GROWTH^j``.
    With the Riccati step the arrays are views of a compiled function's output buffers:
    valid until the next-but-one evaluation of the same function."""

    F: FloatArray
    d: FloatArray | None
    phi: float
    mu: float
    t: float | None = None
    phi_trial: float | None = None
    X: FloatArray | None = None
    X_trial: FloatArray | None = None
    residual: float | None = None
    step: float | None = None
    slope: float | None = None
    U_trial: FloatArray | None = None
    K: FloatArray | None = None
    dX: FloatArray | None = None
    Lam: FloatArray | None = None
    dLam: FloatArray | None = None
    grid: int = -1


@dataclass
class PythonPmpNewton(PmpNewtonSolver):
    """The PMP solver with the Python Newton loop (see the module docstring)."""

    def setup(self, problem: Problem) -> None:
        """The C controller's set-up, and every function the Python loop evaluates."""
        super().setup(problem)
        roles = self._functions(problem)
        funcs = list(roles.values())
        if self.compiled:
            tag = f"pmp_{self.linear_solver}_N{problem.N}"
            level = DENSE_OPTIMISATION if self.linear_solver == "dense" else RICCATI_OPTIMISATION
            funcs = compile_located(tag, funcs, level).functions
        compiled = dict(zip(roles, funcs, strict=True))
        fn = {role: BufferedFunction(f) for role, f in compiled.items()}
        self._step_fn = fn["iteration"]
        self._residual, self._merit, self._states = fn["residual"], fn["merit"], fn["states"]
        self._trial = fn.get("trial")
        self._warm_fn = fn.get("warm_start")
        self._gn_fn = fn.get("gauss_newton_iteration")
        # a second buffer per iteration function: an iterate's arrays are views of the
        # buffer's outputs and stay valid while the other buffer is evaluated
        self._spare = {role: BufferedFunction(compiled[role]) for role in
                       ("iteration", "gauss_newton_iteration") if role in compiled}  # fmt: skip
        self._buffers: dict[str, list[BufferedFunction]] = {
            role: [fn[role], spare] for role, spare in self._spare.items()
        }
        self._no_costates = np.zeros(problem.nx * (problem.N - 1))
        self._no_gains = np.zeros(problem.nu * problem.nx * problem.N)

    def starting_inputs(self, xi0: FloatArray, warm_start: SolveResult | None,
                        shift: bool = True) -> FloatArray:  # fmt: skip
        """Where :meth:`solve` starts, flat stage-major (4N,): lifted and after a solve of
        this solver, the feedback warm start (:func:`solvers.pmp.feedback.build_warm_start`)
        from ``xi0``; otherwise :meth:`initial_guess`."""
        previous = self._previous(warm_start)
        if shift and previous is not None and self._warm_fn is not None:
            assert warm_start is not None
            U0: FloatArray = self._warm_fn(xi0, warm_start.x.T, warm_start.states.T, previous.K,
                                           self._theta)[0]  # fmt: skip
            return U0.copy()
        return self.initial_guess(xi0, warm_start, shift).ravel()

    def starting_costates(self, warm_start: SolveResult | None, shift: bool = True
                          ) -> FloatArray | None:  # fmt: skip
        """The Hessian's costate estimates (flat column-major (7, N-1)) at the first
        iteration: lifted and shifted from a solve of this solver, its estimates advanced by
        one stage (the last repeated); otherwise None (the rollout's, and the solve runs
        the plain iteration)."""
        previous = self._previous(warm_start)
        if previous is None or not self._lifting or not shift:
            return None
        assert self._problem is not None
        L = previous.costates.reshape(self._problem.nx, -1, order="F")
        return np.hstack([L[:, 1:], L[:, -1:]]).ravel(order="F")

    def _direction(
        self, xi0: FloatArray, u: FloatArray, alpha: float, mu: float, gauss_newton: bool = False,
        costates: FloatArray | None = None,
    ) -> NewtonIterate:  # fmt: skip
        """The iteration's evaluations at ``u`` with regularisation ``mu`` and (Riccati)
        the Hessian's costate estimates ``costates`` (None: the rollout's); its direction
        None if the Newton matrix is not positive definite."""
        if self.linear_solver == "dense":
            F, dF, phi_arr = self._step_fn(xi0, u, alpha, self.gamma, self._theta)
            d = dense_direction(dF.reshape(F.size, F.size, order="F"), F, self._width, mu)
            return NewtonIterate(F.copy(), d, float(phi_arr[0]), mu)
        role = "gauss_newton_iteration" if gauss_newton and self._gn_fn is not None else "iteration"
        pair = self._buffers[role]
        pair.reverse()  # alternate: the other buffer's iterate stays valid
        lam_h = self._no_costates if costates is None else costates
        (F, d, phi, pivot, t, phi_trial, X, X_trial, res, step, slope, U_trial, K, dX, Lam,
         dLam) = pair[0](xi0, u, alpha, mu, lam_h, float(costates is not None),
                         self.gamma, self._theta)  # fmt: skip
        ok = pivot[0] > 0.0 and math.isfinite(step[0])
        if not ok:
            return NewtonIterate(F, None, float(phi[0]), mu, X=X, Lam=Lam)
        return NewtonIterate(F, d, float(phi[0]), mu, float(t[0]), float(phi_trial[0]), X,
                             X_trial, float(res[0]), float(step[0]), float(slope[0]), U_trial,
                             K, dX, Lam, dLam)  # fmt: skip

    def newton_step(
        self, xi0: FloatArray, u: FloatArray, alpha: float, mu_last: float = 0.0,
        costates: FloatArray | None = None, grid: int = 0,
    ) -> NewtonIterate:  # fmt: skip
        """The Newton iteration at ``u`` with inertia correction: the exact direction (its
        Hessian with the costate estimates ``costates``; None: the rollout's), else the
        Gauss-Newton one (``mu`` reported as :data:`GAUSS_NEWTON`) or, failing that or with
        ``indefinite="shift"``, the exact matrix shifted by the smallest mu of
        :data:`MU_FIRST` (its search starts at the exponent ``grid``, which leaves the
        result unchanged: a larger shift of a positive definite matrix is positive
        definite)."""
        it = self._direction(xi0, u, alpha, 0.0, costates=costates)
        if it.d is not None:
            return it
        if self._gn_fn is not None:
            gn = self._direction(xi0, u, alpha, 0.0, gauss_newton=True)
            if gn.d is not None:
                gn.mu = GAUSS_NEWTON
                return gn
            it = gn
        if not np.all(np.isfinite(it.F)):
            return it
        mu0 = max(MU_FIRST, mu_last / 3.0)
        found: NewtonIterate | None = None
        descending: bool | None = None
        j = max(0, grid)
        while math.ldexp(mu0, 3 * j) <= MU_MAX:  # mu0 MU_GROWTH^j, exactly
            trial = self._direction(xi0, u, alpha, math.ldexp(mu0, 3 * j), costates=costates)
            if trial.d is not None:
                trial.grid, found = j, trial
                if j == 0 or descending is False:
                    break
                descending, j = True, j - 1  # a smaller shift may do
            elif descending:
                break  # the one above is the smallest
            else:
                descending, it, j = False, trial, j + 1
        return found if found is not None else it

    def _trial_point(
        self,
        xi0: FloatArray,
        u: FloatArray,
        it: NewtonIterate,
        t: float,
        alpha: float,
        lifted: bool,
    ) -> tuple[FloatArray, float, FloatArray | None]:
        """The line search's point of step length ``t`` along ``it``: its inputs (flat
        stage-major), barrier objective and predicted states (None where not evaluated).
        ``lifted``: the closed-loop rollout (:mod:`solvers.pmp.feedback`); otherwise
        ``u + t d``."""
        assert it.d is not None
        if t == it.t and it.U_trial is not None and it.phi_trial is not None:
            return it.U_trial, it.phi_trial, it.X_trial  # evaluated with the direction
        if self._trial is not None and it.X is not None and it.K is not None and it.dX is not None:
            K = it.K if lifted else self._no_gains
            U_t, phi_t, X_t = self._trial(xi0, u, it.X, K, it.d, it.dX, t, alpha, self.gamma,
                                          self._theta)  # fmt: skip
            return U_t.copy(), float(phi_t[0]), X_t.copy()
        trial = u + t * it.d
        return trial, float(self._merit(xi0, trial, alpha, self.gamma, self._theta)[0][0]), None

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        if self._problem is None:
            raise RuntimeError("PmpNewtonSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        u = self.starting_inputs(xi0, warm_start, shift)
        costates = self.starting_costates(warm_start, shift)
        lifted = costates is not None  # the lifted iteration: a warm start of this solver
        previous = self._previous(warm_start)
        grid = previous.grid if previous is not None else 0  # where the first shift search starts
        first_grid = -1
        status, message = Status.ITERATION_LIMIT, "iteration limit"
        res = step = phi = math.nan
        nit = 0
        mu = 0.0
        gn_steps = 0
        states: FloatArray | None = None  # predicted states at the returned u, if known
        it: NewtonIterate | None = None
        watch = Stopwatch(self._budget)
        while True:
            if nit and not watch.another():
                status, message = Status.DEADLINE, "time budget: last accepted iterate"
                break
            it = self.newton_step(xi0, u, alpha, mu, costates, grid if nit == 0 else 0)
            if nit == 0:
                first_grid = it.grid
            phi, mu = it.phi, it.mu
            costates = it.Lam if lifted else None  # the rollout's, until a step is taken
            states = it.X
            gn_steps += mu == GAUSS_NEWTON
            res = self.residual_norm(it.F, phi) if it.residual is None else it.residual
            stop, scaled = self._stop(it, res)
            step = step if scaled is None else scaled  # a failed iteration keeps the last one's
            if stop is not None:
                status, message = stop
                break
            if nit == self.max_iter:
                break
            accepted = self._line_search(xi0, u, it, alpha, lifted)
            if accepted is None:
                status, message = Status.NUMERICAL_ERROR, "line search failed"
                break
            u, states, t = accepted
            if lifted and it.Lam is not None and it.dLam is not None:
                costates = it.Lam + t * it.dLam  # as the step's subproblem predicts them
            nit += 1
            watch.lap()
            if self.realtime and nit == self.max_iter:
                status, message = Status.SUCCESS, "step budget used (residual before last step)"
                break
        return self._result(xi0, u, phi, status, message, nit,
                            {"residual": res, "newton_step": step,
                             "gauss_newton_steps": float(gn_steps)}, states,
                            self._warm_start_after(it, costates, first_grid))  # fmt: skip

    def _stop(self, it: NewtonIterate, res: float
              ) -> tuple[tuple[Status, str] | None, float | None]:  # fmt: skip
        """Whether the iteration stops at ``it`` (residual ``res``): (status and message,
        or None to go on; the Newton step's scaled size, None without a direction)."""
        if not (math.isfinite(res) and math.isfinite(it.phi)):
            return (Status.NUMERICAL_ERROR, "non-finite residual"), None
        if it.d is None:
            return (Status.NUMERICAL_ERROR, "Newton matrix not positive definite"), None
        step = float(np.max(np.abs(it.d) / self._width)) if it.step is None else it.step
        if step <= self.step_tol:
            return (Status.SUCCESS, "converged"), step
        return None, step

    def _line_search(
        self, xi0: FloatArray, u: FloatArray, it: NewtonIterate, alpha: float, lifted: bool
    ) -> tuple[FloatArray, FloatArray | None, float] | None:
        """Backtracking along ``it``'s direction from its fraction-to-boundary step until
        the barrier objective decreases by the Armijo fraction of the slope (at once when
        the decrease would be below the objective's round-off): (the accepted inputs, a
        copy; their predicted states or None; the step length), or None after
        ``LINE_SEARCH_TRIALS`` halvings."""
        assert it.d is not None
        t = it.t if it.t is not None else max_interior_step(u, it.d, self._lb, self._ub)
        slope = float(it.F @ it.d) if it.slope is None else it.slope
        resolvable = -slope > 1e3 * np.finfo(float).eps * max(1.0, abs(it.phi))
        for _ in range(LINE_SEARCH_TRIALS):
            trial, phi_trial, trial_states = self._trial_point(xi0, u, it, t, alpha, lifted)
            if not resolvable or phi_trial <= it.phi + ARMIJO * t * slope:
                # a copy, not a view of an iteration buffer: the next call overwrites it
                return trial.copy(), trial_states, t
            t *= 0.5
        return None

    @staticmethod
    def _warm_start_after(it: NewtonIterate | None, costates: FloatArray | None,
                          first_grid: int) -> RiccatiWarmStart | None:  # fmt: skip
        """What the next solve starts from: the last iteration's feedback gains and the
        costates (``costates`` where known, else the iteration's), None if not finite."""
        if it is None or it.K is None or it.Lam is None:
            return None
        lam = costates if costates is not None else it.Lam
        if np.isfinite(it.K).all() and np.isfinite(lam).all():
            return RiccatiWarmStart(it.K.copy(), lam.copy(), first_grid)
        return None


def python_twin(solver: PmpNewtonSolver, problem: Problem) -> PythonPmpNewton:
    """A :class:`PythonPmpNewton` with ``solver``'s options, set up on ``problem``."""
    options = {f.name: getattr(solver, f.name) for f in dataclasses.fields(solver) if f.init
               and not f.name.startswith("_")}  # fmt: skip
    twin = PythonPmpNewton(**options)
    twin.setup(problem)
    return twin
