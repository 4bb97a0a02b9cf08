"""CasADi/IPOPT: multiple shooting over the Euler prediction model with the exact Hessian.

Method: interior-point NLP solver IPOPT (Wachter and Biegler, Math. Program. 106, 2006) on
the multiple-shooting NLP of :mod:`solvers.multiple_shooting`.

The runtime parameters ``theta`` are an input of the NLP, passed at every solve: compiled,
one library per horizon serves every scenario of the same structure.

Warm start: the previous primal and dual solution shifted by one stage (IPOPT's
``warm_start_init_point``). Cold start: the Euler rollout of ``[0, 0, 0, v_sr(s0)]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from formulations.problem import Problem
from solvers.base import (
    CORE_TIME,
    J1_MULTIPLIER,
    FloatArray,
    SolveResult,
    Status,
    Stopwatch,
    check_time_budget,
)
from solvers.compiled import compiled_nlpsol_located
from solvers.multiple_shooting import Duals, MultipleShootingNlp
from solvers.warmstart import initial_trajectory

WALL_TIME_FRACTION = 1.0
"""IPOPT's ``max_wall_time`` as a fraction of the time budget: the backstop behind the
iteration callback's stopping rule (:class:`BudgetCallback`), which plans to use
:data:`~solvers.base.BUDGET_USE` of it."""

IPOPT_STATUS = {
    # IPOPT's return_status -> the suite's vocabulary (also used for do-mpc's IPOPT)
    "Solve_Succeeded": Status.SUCCESS,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_WallTime_Exceeded": Status.DEADLINE,
    "User_Requested_Stop": Status.DEADLINE,  # only the time budget's callback asks
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Restoration_Failed": Status.NUMERICAL_ERROR,
    "Error_In_Step_Computation": Status.NUMERICAL_ERROR,
    "Invalid_Number_Detected": Status.NUMERICAL_ERROR,
}


def core_time(stats: dict[str, Any]) -> dict[str, float]:
    """``{CORE_TIME: s}`` from a CasADi solver's ``stats()`` recorded with
    ``record_time``: CasADi's own wall clock around the whole solve (the plugin and the
    functions it calls, not the call from Python); empty without it."""
    total = stats.get("t_wall_total")
    return {CORE_TIME: float(total)} if total is not None else {}


class BudgetCallback(ca.Callback):
    """IPOPT's iteration callback under a time budget: after each iteration it asks the
    solve's :class:`~solvers.base.Stopwatch` whether another fits (time so far plus the
    longest iteration so far within 0.8 of the budget) and otherwise stops IPOPT
    (``User_Requested_Stop``). ``max_wall_time`` alone is checked only after an iteration
    has overrun. The Python callback costs time at every iteration, so it is installed only
    under a budget (docs/solvers.md, "Deadlines")."""

    def __init__(self, name: str, sizes: dict[str, int]) -> None:
        ca.Callback.__init__(self)
        self._sizes = sizes
        self.watch = Stopwatch(None)
        self.construct(name, {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> Any:
        return ca.Sparsity.dense(self._sizes.get(str(ca.nlpsol_out(i)), 0), 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[int]:
        self.watch.lap()
        return [0 if self.watch.another() else 1]


@dataclass
class IpoptSolver:
    """IPOPT on the multiple-shooting NLP.

    Parameters
    ----------
    tol : float
        IPOPT's ``tol`` (scaled NLP error), default 1e-8.
    max_iter : int
        Iteration cap per solve.
    compiled : bool
        The NLP's functions compiled with gcc (cached) instead of CasADi's virtual machine.
        Off by default: IPOPT's time goes into its own iterations and MUMPS, not into the
        function evaluations, and compiling them did not make it faster (docs/solvers.md,
        "fatrop and casadi-sqp").
    barrier_gamma : float or None
        If set, add the PMP solver's log barrier ``-gamma sum_k b(w_k)`` to the objective:
        IPOPT then solves exactly the barrier-augmented problem of ``pmp`` (a reference
        for tests, not a registered variant).

    Under a time budget (:meth:`set_time_budget`) IPOPT gets an iteration callback that
    stops it before an iteration that would not fit (:class:`BudgetCallback`) and the
    budget as ``max_wall_time``; stopped, it returns its current iterate (inside the
    bounds, as every interior-point iterate): status DEADLINE.
    """

    option_units: ClassVar[dict[str, str]] = {
        "tol": "dimensionless",
        "max_iter": "iterations",
        "barrier_gamma": "cost",
        "compiled": "-",
    }
    """Each option's unit (solvers.describe)."""

    tol: float = 1e-8
    max_iter: int = 200
    barrier_gamma: float | None = None
    compiled: bool = False
    name: str = "ipopt"
    _problem: Problem | None = field(default=None, repr=False)
    _cold: Any = field(default=None, repr=False)
    _warm: Any = field(default=None, repr=False)
    _evaluation: str = field(default="interpreted (CasADi VM)", repr=False)
    _budget: float | None = field(default=None, repr=False)
    _library: Path | None = field(default=None, repr=False)

    def set_time_budget(self, seconds: float | None) -> None:
        """Wall time (s) a solve may take (None: none); rebuilds the IPOPT instances with
        their ``max_wall_time`` when it changes (untimed, like :meth:`setup`)."""
        budget = check_time_budget(seconds)
        if budget == self._budget:
            return
        self._budget = budget
        if self._problem is not None:
            self.setup(self._problem)

    def settings(self) -> dict[str, Any]:
        return {
            "tol": self.tol, "max_iter": self.max_iter, "hessian": "exact",
            "transcription": "multiple_shooting", "barrier_gamma": self.barrier_gamma,
            "evaluation": self._evaluation,
            "max_wall_time": None if self._budget is None else WALL_TIME_FRACTION * self._budget,
        }  # fmt: skip

    def setup(self, problem: Problem) -> None:
        self._problem = problem
        self._ms = MultipleShootingNlp(problem, self.barrier_gamma)
        common: dict[str, Any] = {
            "expand": True, "print_time": False, "record_time": True, "error_on_fail": False,
            "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": self.tol,
            "ipopt.max_iter": self.max_iter, "ipopt.honor_original_bounds": "yes",
        }  # fmt: skip
        if self.barrier_gamma is not None:
            # IPOPT relaxes bounds by 1e-8 by default; the log barrier is undefined there.
            common["ipopt.bound_relax_factor"] = 0.0
        self._callback: BudgetCallback | None = None
        self._bounded_callback: BudgetCallback | None = None
        if self._budget is not None:
            common["ipopt.max_wall_time"] = WALL_TIME_FRACTION * self._budget
            self._callback = self._budget_callback("ipopt_budget", self._ms)
            common["iteration_callback"] = self._callback
        warm: dict[str, Any] = {
            **common,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_bound_frac": 1e-9,
            "ipopt.warm_start_slack_bound_frac": 1e-9,
            "ipopt.warm_start_slack_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9,
            "ipopt.mu_init": 1e-5,
        }
        self._cold, self._warm, self._library = self._nlpsol("ipopt", self._ms, common, warm)
        # The epsilon-constraint variant (J1 <= j1_max as one extra row), built on first use.
        self._bounded_opts = (common, warm)
        self._bounded: tuple[MultipleShootingNlp, Any, Any] | None = None

    @property
    def library(self) -> Path | None:
        """The compiled NLP's library (set up; None: interpreted), shared by every scenario
        of the same structure."""
        return self._library

    def reset(self) -> None:
        """Nothing is kept between solves; warm starts come in as arguments."""

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        return self._solve(xi0, alpha, warm_start, shift, None)

    def solve_bounded(
        self, xi0: FloatArray, alpha: float, j1_max: float,
        warm_start: SolveResult | None = None, shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        """Minimise ``alpha J1 + (1 - alpha) J2`` subject to ``J1 <= j1_max`` (one extra
        inequality row: the epsilon-constraint problem of lexicographic MO-MPC)."""
        return self._solve(xi0, alpha, warm_start, shift, float(j1_max))

    @staticmethod
    def _budget_callback(name: str, ms: MultipleShootingNlp) -> BudgetCallback:
        """The iteration callback for the NLP ``ms`` (the sizes of nlpsol's outputs)."""
        n, ng = ms.lbz.size, ms.ng
        n_p = int(ms.nlp["p"].numel())
        return BudgetCallback(name, {"x": n, "f": 1, "g": ng, "lam_x": n, "lam_g": ng,
                                     "lam_p": n_p})  # fmt: skip

    def _solvers(self, bounded: bool) -> tuple[MultipleShootingNlp, Any, Any]:
        """(transcription, cold, warm nlpsol) of the plain or the J1-bounded NLP."""
        if not bounded:
            return self._ms, self._cold, self._warm
        if self._bounded is None:
            common, warm = self._bounded_opts
            ms = MultipleShootingNlp(self._ms.problem, self.barrier_gamma, j1_bounded=True)
            if self._budget is not None:  # its own sizes (one more row and parameter)
                callback = self._budget_callback("ipopt_bounded_budget", ms)
                self._bounded_callback = callback
                common = {**common, "iteration_callback": callback}
                warm = {**warm, "iteration_callback": callback}
            self._bounded = (ms, *self._nlpsol("ipopt_bounded", ms, common, warm)[:2])
        return self._bounded

    def _nlpsol(self, tag: str, ms: MultipleShootingNlp, cold: dict[str, Any],
                warm: dict[str, Any]) -> tuple[Any, Any, Path | None]:  # fmt: skip
        """(cold, warm) IPOPT instances on ``ms``'s NLP, compiled if ``self.compiled``, and
        their library (None: interpreted)."""
        if not self.compiled:
            return (ca.nlpsol(f"{tag}_cold", "ipopt", ms.nlp, cold),
                    ca.nlpsol(f"{tag}_warm", "ipopt", ms.nlp, warm), None)  # fmt: skip
        name = f"{tag}_N{ms.N}{'' if self.barrier_gamma is None else '_barrier'}"
        built = []
        for options in (cold, warm):
            plain = {k: v for k, v in options.items() if k != "expand"}
            solver, self._evaluation, library = compiled_nlpsol_located(name, "ipopt", ms.nlp,
                                                                        plain)  # fmt: skip
            built.append(solver)
        return built[0], built[1], library  # one library: the options do not change the C

    def _solve(self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None,
               shift: bool, j1_max: float | None) -> SolveResult:  # fmt: skip
        p = self._problem
        if p is None:
            raise RuntimeError("IpoptSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        bounded = j1_max is not None
        ms, cold, warm = self._solvers(bounded)
        args: dict[str, Any] = {"p": ms.parameters(xi0, alpha, j1_max), "lbx": ms.lbz,
                                "ubx": ms.ubz, "lbg": ms.lbg, "ubg": ms.ubg}  # fmt: skip
        states, inputs = initial_trajectory(p, xi0, warm_start, shift)
        if warm_start is None or not isinstance(warm_start.warm, Duals):
            solver = cold
        else:
            duals = ms.shift_duals(warm_start.warm) if shift else warm_start.warm
            n_dyn = ms.n_dynamics
            extra = duals.lam_g[n_dyn:] if duals.lam_g.size > n_dyn else np.zeros(1)
            args["lam_x0"] = duals.lam_x
            args["lam_g0"] = np.r_[duals.lam_g[:n_dyn], extra if bounded else []]
            solver = warm
        args["x0"] = ms.pack(states, inputs)
        for callback in (self._callback, self._bounded_callback):
            if callback is not None:
                callback.watch = Stopwatch(self._budget)
        sol = solver(**args)
        stats = solver.stats()
        z = np.asarray(sol["x"]).ravel()
        states, inputs = ms.unpack(z)
        status = IPOPT_STATUS.get(stats["return_status"], Status.FAILED)
        if status is Status.SUCCESS and not np.all(np.isfinite(z)):
            status = Status.NUMERICAL_ERROR
        lam_g = np.asarray(sol["lam_g"]).ravel()
        info = {J1_MULTIPLIER: float(lam_g[-1])} if bounded else {}
        info.update(core_time(stats))
        return SolveResult(
            x=inputs, states=states, fun=float(sol["f"]), status=status,
            nit=int(stats["iter_count"]), message=str(stats["return_status"]), info=info,
            warm=Duals(np.asarray(sol["lam_x"]).ravel(), lam_g),
        )  # fmt: skip
