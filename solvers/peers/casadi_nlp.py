"""The field's NLP solvers shipped with CasADi, on the suite's multiple-shooting NLP.

- ``fatrop``: FATROP (Vanroye, Sathya, De Schutter, Decre, "FATROP: A fast constrained
  optimal control problem solver for robot trajectory optimization and control", IROS 2023),
  a structure-exploiting interior-point method (Riccati-based linear algebra on the stage
  structure that CasADi's ``structure_detection="auto"`` reads from the stage-ordered NLP of
  :mod:`solvers.multiple_shooting`).
- ``casadi-sqp``: CasADi's ``sqpmethod`` (line-search SQP with the exact Hessian of the
  Lagrangian), its QP subproblems by one of CasADi's QP plugins (``qrqp`` by default, an
  active-set method; ``osqp``, ``qpoases``, ``hpipm`` selectable).

Both get the NLP's functions compiled with gcc (:func:`solvers.compiled.compiled_nlpsol`),
the runtime parameters ``theta`` an input of the NLP (passed at every solve), so that one
library per plugin and horizon serves every scenario of the same structure; and the suite's
warm start: the previous solution shifted by one stage, primal and dual.
Cold start: the Euler rollout of ``[0, 0, 0, v_sr(s0)]``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from formulations.errors import ConfigError
from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status
from solvers.compiled import compiled_nlpsol_located
from solvers.multiple_shooting import Duals, MultipleShootingNlp
from solvers.peers.ipopt_casadi import IPOPT_STATUS, core_time
from solvers.warmstart import initial_trajectory, within_bounds

CASADI_QP_SOLVERS = ("qrqp", "osqp", "qpoases", "hpipm")
"""QP plugins of CasADi that ``casadi-sqp`` accepts (``qp_solver``)."""
QRQP_MAX_ITER = 200
"""Active-set iterations a qrqp subproblem may take (qrqp's default: 1000)."""


def check_casadi_qp(name: str) -> str:
    """``name`` if ``casadi-sqp`` can use it as its QP solver, else a ConfigError."""
    if name not in CASADI_QP_SOLVERS or not ca.has_conic(name):
        raise ConfigError(f"qp_solver: {name!r} is not a CasADi QP plugin that casadi-sqp "
                          f"takes (available: {', '.join(CASADI_QP_SOLVERS)})")  # fmt: skip
    return name


def describe_casadi_qps() -> list[tuple[str, str]]:
    """The CasADi QP plugins ``casadi-sqp`` takes that this CasADi build has, the default
    (``qrqp``) first."""
    notes = {"qrqp": "default; solves the indefinite QPs of this problem",
             "qpoases": "solves the indefinite QPs of this problem",
             "osqp": "needs a convex QP: set convexify",
             "hpipm": "needs a convex QP: set convexify"}  # fmt: skip
    return [(name, notes[name]) for name in CASADI_QP_SOLVERS if ca.has_conic(name)]


@dataclass
class _NlpsolBase(ABC):
    """One CasADi ``nlpsol`` plugin on the multiple-shooting NLP, warm-started by the
    suite's shifted primal-dual guess; subclasses give the plugin and its options.

    Parameters
    ----------
    compiled : bool
        The NLP's functions compiled with gcc (cached) instead of CasADi's virtual machine.
    """

    option_units: ClassVar[dict[str, str]] = {
        "compiled": "-",
    }
    """Each option's unit (solvers.describe)."""

    compiled: bool = True
    name: str = ""
    _ms: MultipleShootingNlp | None = field(default=None, repr=False)
    _solver: Any = field(default=None, repr=False)
    _evaluation: str = field(default="", repr=False)
    _library: Path | None = field(default=None, repr=False)

    plugin = ""

    @abstractmethod
    def plugin_options(self, ms: MultipleShootingNlp) -> dict[str, Any]:
        """The plugin's options for the NLP ``ms`` (without the NLP-wide printing ones)."""

    @abstractmethod
    def status_of(self, stats: dict[str, Any]) -> Status:
        """The suite's status from the plugin's ``stats()``."""

    def message_of(self, stats: dict[str, Any]) -> str:
        """The plugin's own status text."""
        return str(stats.get("return_status", ""))

    def settings(self) -> dict[str, Any]:
        """The constructor's options (``tol``, ...), then the plugin's as passed to it."""
        options = self.plugin_options(self._ms) if self._ms is not None else {}
        shown = {k: v for k, v in options.items() if k != "equality" and "print" not in k}
        own = {f.name: getattr(self, f.name) for f in fields(self)
               if not f.name.startswith("_") and f.name != "name"}  # fmt: skip
        return {**own, "plugin": self.plugin, **shown, "evaluation": self._evaluation,
                "transcription": "multiple_shooting",
                "warm_start": "shifted previous solution (primal and dual)"}  # fmt: skip

    def setup(self, problem: Problem) -> None:
        self._ms = ms = MultipleShootingNlp(problem)
        warm = {
            "print_time": False,
            "record_time": True,
            "error_on_fail": False,
            **self.plugin_options(ms),
        }
        if self.compiled:
            tag = f"{self.plugin}_{self.name.replace('-', '_')}_N{problem.N}"
            self._solver, self._evaluation, self._library = compiled_nlpsol_located(
                tag, self.plugin, ms.nlp, warm)  # fmt: skip
        else:
            self._solver = ca.nlpsol(self.name, self.plugin, ms.nlp, {**warm, "expand": True})
            self._evaluation, self._library = "interpreted", None

    @property
    def library(self) -> Path | None:
        """The compiled NLP's library (set up; None: interpreted), shared by every scenario
        of the same structure."""
        return self._library

    def reset(self) -> None:  # noqa: B027 (a no-op for every plugin, not a hook)
        """Nothing of this object's is kept between solves (warm starts come in as
        arguments); a QP plugin's own state inside CasADi is, out of reach (``reusable``)."""

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        ms = self._ms
        if ms is None:
            raise RuntimeError(f"{self.name}: solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        states, inputs = initial_trajectory(ms.problem, xi0, warm_start, shift)
        args: dict[str, Any] = {
            "x0": ms.pack(states, inputs), "p": ms.parameters(xi0, alpha),
            "lbx": ms.lbz, "ubx": ms.ubz, "lbg": ms.lbg, "ubg": ms.ubg,
        }  # fmt: skip
        if warm_start is not None and isinstance(warm_start.warm, Duals):
            duals = ms.shift_duals(warm_start.warm) if shift else warm_start.warm
            args["lam_x0"], args["lam_g0"] = duals.lam_x, duals.lam_g
        sol = self._solver(**args)
        stats = self._solver.stats()
        z = np.asarray(sol["x"]).ravel()
        states, inputs = ms.unpack(z)
        inputs = within_bounds(ms.problem, inputs)  # the plugins relax bounds by ~1e-8
        status = self.status_of(stats)
        if status is Status.SUCCESS and not np.all(np.isfinite(z)):
            status = Status.NUMERICAL_ERROR
        return SolveResult(
            x=inputs, states=states, fun=float(sol["f"]), status=status,
            nit=int(stats.get("iter_count", 0)), message=self.message_of(stats),
            info=core_time(stats),
            warm=Duals(np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()),
        )  # fmt: skip


@dataclass
class FatropSolver(_NlpsolBase):
    """FATROP on the stage-ordered multiple-shooting NLP (module docstring).

    Parameters
    ----------
    tol : float
        FATROP's ``tol`` (its scaled KKT error, as IPOPT's), default 1e-8.
    mu_init : float
        Initial barrier parameter. A warm start sits near the optimum, where a small
        barrier keeps the iterates there; FATROP's default (1e-1) pushes them back towards
        the middle of the bounds first (fewer iterations, the same optimum:
        docs/solvers.md, "fatrop and casadi-sqp").
    max_iter : int
        FATROP iterations per solve.
    """

    option_units: ClassVar[dict[str, str]] = {
        "tol": "dimensionless",
        "mu_init": "cost",
        "max_iter": "iterations",
    }
    """Each option's unit (solvers.describe)."""

    tol: float = 1e-8
    mu_init: float = 1e-5
    max_iter: int = 200
    name: str = "fatrop"

    plugin = "fatrop"

    def plugin_options(self, ms: MultipleShootingNlp) -> dict[str, Any]:
        return {"structure_detection": "auto", "equality": [True] * ms.ng,
                "fatrop.print_level": 0, "fatrop.tol": self.tol,
                "fatrop.mu_init": self.mu_init, "fatrop.max_iter": self.max_iter}  # fmt: skip

    def message_of(self, stats: dict[str, Any]) -> str:
        return f"fatrop return code {stats.get('return_status', '?')}"

    def status_of(self, stats: dict[str, Any]) -> Status:
        if stats.get("success", False):
            return Status.SUCCESS
        if int(stats.get("iter_count", 0)) >= self.max_iter:
            return Status.ITERATION_LIMIT
        return Status.FAILED


@dataclass
class CasadiSqpSolver(_NlpsolBase):
    """CasADi's ``sqpmethod``, exact Hessian, QP subproblems by ``qp_solver``.

    Parameters
    ----------
    qp_solver : str
        One of :data:`CASADI_QP_SOLVERS`.
    convexify : str or None
        ``sqpmethod``'s ``convexify_strategy`` (``regularize``, ``eigen-clip``,
        ``eigen-reflect``) for QP solvers that need a convex QP; None: the exact Hessian
        as it is (qrqp and qpOASES solve the indefinite QPs of this problem).
    tol_pr, tol_du : float
        ``sqpmethod``'s primal (constraint violation) and dual (stationarity) tolerances.
    max_iter : int
        SQP iterations per solve.
    qrqp_max_iter : int
        Active-set iterations a qrqp subproblem may take (qrqp's own default: 1000). A QP
        of this problem that needs more does not converge: the cap shortens failing
        solves only (docs/solvers.md).
    """

    option_units: ClassVar[dict[str, str]] = {
        "qp_solver": "-",
        "convexify": "-",
        "tol_pr": "m, rad, m/s, rad/s (constraint violation)",
        "tol_du": "cost per unit of the variables (stationarity)",
        "max_iter": "SQP iterations",
        "qrqp_max_iter": "active-set iterations per QP",
    }
    """Each option's unit (solvers.describe)."""

    qp_solver: str = "qrqp"
    convexify: str | None = None
    tol_pr: float = 1e-8
    tol_du: float = 1e-8
    max_iter: int = 100
    qrqp_max_iter: int = QRQP_MAX_ITER
    name: str = "casadi-sqp"

    plugin = "sqpmethod"

    def __post_init__(self) -> None:
        check_casadi_qp(self.qp_solver)

    def plugin_options(self, ms: MultipleShootingNlp) -> dict[str, Any]:
        quiet_by_plugin: dict[str, dict[str, Any]] = {
            "qrqp": {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "max_iter": self.qrqp_max_iter,
            },
            # OSQP's defaults (eps 1e-3, no polishing) leave steps too coarse for the SQP
            "osqp": {
                "osqp": {
                    "verbose": False,
                    "eps_abs": 1e-9,
                    "eps_rel": 1e-9,
                    "polishing": True,
                    "max_iter": 100_000,
                }
            },
            "qpoases": {"printLevel": "none"},
            "hpipm": {},
        }
        quiet = quiet_by_plugin[self.qp_solver]
        extra = {} if self.convexify is None else {"convexify_strategy": self.convexify}
        return {"qpsol": self.qp_solver, "hessian_approximation": "exact", **extra,
                "tol_pr": self.tol_pr, "tol_du": self.tol_du, "max_iter": self.max_iter,
                "print_header": False, "print_iteration": False, "print_status": False,
                "qpsol_options": {**quiet, "error_on_fail": False}}  # fmt: skip

    def status_of(self, stats: dict[str, Any]) -> Status:
        text = str(stats.get("return_status", ""))
        if stats.get("success", False):
            return Status.SUCCESS
        return IPOPT_STATUS.get(text, Status.FAILED)

    @property
    def reusable(self) -> bool:
        """Whether a run on this solver set up by an earlier run equals a run on a fresh one
        (:mod:`benchmarks.harness.solver_pool`): with ``qrqp`` it does; the other QP
        plugins are kept by CasADi between calls with their own state (qpOASES hot-starts
        from the previous call's active set), which ``reset`` cannot reach."""
        return self.qp_solver == "qrqp"
