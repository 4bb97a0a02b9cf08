"""The outside peer: do-mpc (Lucia et al., J. Process Control 2017) on the same problem.

do-mpc is set up the way its users set it up, from this suite's one problem definition:
a ``discrete`` model whose right-hand side is the Euler step of
:attr:`formulations.problem.Problem.step`, the stage cost
``alpha L1 + (1 - alpha) L2`` as ``lterm`` and the terminal cost as ``mterm``, input bounds
as its bounds, and alpha with the speed reference ``(s_r,k, v_sr,k)`` as time-varying
parameters set before each step (the reference restarts from the measured s). Two things
are needed to state exactly this problem in do-mpc's form:

- ``mterm`` sees only the state, but ``E1`` depends on the last stage's path speed: the
  model carries one extra state ``vs_last`` with ``vs_last+ = v_s`` (it enters no stage cost).
- ``rterm`` (do-mpc's input-change penalty) is set to zero.

Its IPOPT gets the suite's settings (tol 1e-8, exact Hessian, ``honor_original_bounds``).
Warm start: the primal guess every solver here gets (the previous solution shifted by one
stage) written into do-mpc's ``opt_x_num``; do-mpc passes its own last multipliers, which
its IPOPT (without ``warm_start_init_point``) does not use. ``warm_start=None`` is do-mpc's
cold start, ``[xi0, w = (0, ..., 0, v_sr(s0))]`` (every force 0) at every stage. The timed call is
``make_step``, do-mpc's whole step.

At its fastest, as a user who times it would set it up: the warm start, the time-varying
parameters and the solution go through the structures' flat indices (computed once at set-up)
in one vector each, since an entry-by-entry structure access costs more than IPOPT's solve
here; do-mpc stores no multipliers or solver statistics of its own (the result takes them
from the solver).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray, SolveResult, Status
from solvers.peers.ipopt_casadi import IPOPT_STATUS
from solvers.warmstart import initial_trajectory


def _import_do_mpc() -> Any:
    with warnings.catch_warnings():  # its optional features (ONNX, OPC UA, torch) warn
        warnings.simplefilter("ignore")
        import do_mpc
    # do-mpc calls numpy on CasADi values; CasADi >= 3.7.2 then prints a notice about its
    # legacy behaviour, which is the behaviour every module here already gets. Keep it, quietly.
    set_mode = getattr(ca.GlobalOptions, "setNumpyMode", None)
    if set_mode is not None:
        set_mode(-1)
    return do_mpc


@dataclass
class DoMpcSolver:
    """do-mpc's MPC controller on the suite's problem (see module docstring).

    Parameters
    ----------
    tol : float
        IPOPT's ``tol`` (scaled NLP error) inside do-mpc.
    max_iter : int
        IPOPT iterations per solve.
    """

    option_units: ClassVar[dict[str, str]] = {
        "tol": "dimensionless",
        "max_iter": "iterations",
    }
    """Each option's unit (solvers.describe)."""

    tol: float = 1e-8
    max_iter: int = 200
    name: str = "dompc"
    _problem: Problem | None = field(default=None, repr=False)
    _mpc: Any = field(default=None, repr=False)
    _tvp: dict[str, Any] = field(default_factory=dict, repr=False)
    _x_index: Any = field(default=None, repr=False)
    _u_index: Any = field(default=None, repr=False)

    def settings(self) -> dict[str, Any]:
        do_mpc = _import_do_mpc()
        return {"tol": self.tol, "max_iter": self.max_iter, "do_mpc": do_mpc.__version__,
                "model": "discrete (Euler step)",
                "warm_start": "shifted previous solution (primal)"}  # fmt: skip

    def setup(self, problem: Problem) -> None:
        do_mpc = _import_do_mpc()
        self._problem = problem
        model = do_mpc.model.Model("discrete", "SX")
        model.set_variable("_x", "xi", (problem.nx, 1))
        model.set_variable("_x", "vs_last", (1, 1))
        model.set_variable("_u", "w", (problem.nu, 1))
        for name in ("alpha", "s_r", "v_sr"):
            model.set_variable("_tvp", name)
        xi, w = model.x["xi"], model.u["w"]
        model.set_rhs("xi", problem.step(xi, w))
        model.set_rhs("vs_last", w[problem.nu - 1])
        model.setup()
        xi, vs_last, w = model.x["xi"], model.x["vs_last"], model.u["w"]
        alpha, s_r, v_sr = model.tvp["alpha"], model.tvp["s_r"], model.tvp["v_sr"]
        L1, L2 = problem.stage_costs(xi, w, s_r, v_sr)
        E1, E2 = problem.terminal_costs(xi, ca.vertcat(ca.SX.zeros(problem.nu - 1), vs_last),
                                        s_r, v_sr)  # fmt: skip
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = problem.N
        mpc.settings.t_step = problem.dt
        mpc.settings.store_full_solution = False
        mpc.settings.store_lagr_multiplier = False
        mpc.settings.store_solver_stats = []
        mpc.settings.nlpsol_opts = {
            "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": self.tol, "ipopt.max_iter": self.max_iter,
            "ipopt.honor_original_bounds": "yes",
        }  # fmt: skip
        mpc.set_objective(lterm=alpha * L1 + (1 - alpha) * L2, mterm=alpha * E1 + (1 - alpha) * E2)
        mpc.set_rterm(w=0.0)
        mpc.bounds["lower", "_u", "w"] = problem.lb
        mpc.bounds["upper", "_u", "w"] = problem.ub
        template = mpc.get_tvp_template()
        tvp_index = {name: np.ravel([template.f["_tvp", k, name] for k in range(problem.N + 1)])
                     for name in ("alpha", "s_r", "v_sr")}  # fmt: skip
        values = np.zeros(template.master.shape[0])
        self._tvp = {"alpha": 0.5, "s0": 0.0}

        def tvp_fun(_t: float) -> Any:
            s_ref, v_ref = problem.speed_reference(self._tvp["s0"])
            values[tvp_index["alpha"]] = self._tvp["alpha"]
            values[tvp_index["s_r"]] = s_ref
            values[tvp_index["v_sr"]] = v_ref
            template.master = ca.DM(values)
            return template

        mpc.set_tvp_fun(tvp_fun)
        mpc.setup()
        self._mpc = mpc
        self._x_index = np.array([mpc.opt_x.f["_x", k, 0] for k in range(problem.N + 1)])
        self._u_index = np.array([mpc.opt_x.f["_u", k, 0] for k in range(problem.N)])

    def reset(self) -> None:
        """Forget do-mpc's stored solution (the next solve is cold)."""
        if self._mpc is not None:
            self._mpc.flags["initial_run"] = False

    def solve(
        self, xi0: FloatArray, alpha: float, warm_start: SolveResult | None = None,
        shift: bool = True,
    ) -> SolveResult:  # fmt: skip
        p, mpc = self._problem, self._mpc
        if p is None or mpc is None:
            raise RuntimeError("DoMpcSolver.solve called before setup")
        xi0 = np.asarray(xi0, dtype=float)
        x0 = np.concatenate([xi0, [0.0]])
        self._tvp.update(alpha=float(alpha), s0=float(xi0[6]))
        if warm_start is None:
            _, v_ref = p.speed_reference(float(xi0[6]))
            mpc.x0 = x0
            mpc.u0 = np.array([*np.zeros(p.nu - 1), np.clip(float(v_ref[0]), p.lb[-1], p.ub[-1])])
            mpc.set_initial_guess()
            mpc.flags["initial_run"] = False  # no multipliers from an earlier solve
        else:  # the same primal guess every solver gets: shifted, or as it is (continuation)
            states, inputs = initial_trajectory(p, xi0, warm_start, shift)
            last = inputs[np.maximum(np.arange(p.N + 1) - 1, 0), -1]
            guess = np.asarray(mpc.opt_x_num.master, dtype=float).ravel()
            guess[self._x_index] = np.column_stack([states, last])
            guess[self._u_index] = inputs
            mpc.opt_x_num.master = ca.DM(guess)
        mpc.make_step(x0)
        stats = mpc.solver_stats
        inputs = np.asarray(mpc.opt_x_num.master, dtype=float).ravel()[self._u_index]
        status = IPOPT_STATUS.get(stats["return_status"], Status.FAILED)
        if status is Status.SUCCESS and not np.all(np.isfinite(inputs)):
            status = Status.NUMERICAL_ERROR
        return SolveResult(
            x=inputs, states=p.rollout(xi0, inputs), fun=p.evaluate(xi0, inputs, alpha)[0],
            status=status, nit=int(stats["iter_count"]), message=str(stats["return_status"]),
        )  # fmt: skip
