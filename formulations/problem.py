"""Build the MO-MPC optimal control problem of a problem spec as CasADi functions.

This is the single transcription-free statement of the problem (docs/problem.md). Shapes
follow CasADi's column convention: a state ``xi`` is (7, 1) ``[x, y, psi, u, v, r, s]``, an
input ``w`` is (nu, 1): the vehicle's ``k`` force inputs and the path speed ``v_s`` (the
Falcon's ``[F_u, F_v, F_r, v_s]``, nu = 4; ``nu = k + 1``); horizon sequences are (7, N+1)
and (nu, N).

With the spec's ``estimate_current`` (off in the paper's scenarios) the prediction model
carries an estimate of the ocean current, ``xi = [x, y, psi, u, v, r, s, c_x, c_y]`` (9,):
``x' = u cos psi - v sin psi + c_x``, ``y' = u sin psi + v cos psi + c_y``, ``c' = 0``, a
current constant over the horizon that the closed loop's observer sets at each sampling
instant through the measured state (:meth:`Problem.augment`). Every solver sees it only
through these functions; the costs never weigh it.

Objectives (eq. 15-16, a plain sum over k = 0..N-1 plus the terminal term)::

    J_i = sum_k |r_i,k|^2_{W_i} + |e_i,N|^2_{P_i},   W_i = diag(Q_i, R_i)

with residuals ``r_1,k = [xi_k - xi_p(s_k, v_s,k); w_k - w_ref,1]`` and
``r_2,k = [xi_k - xi_t(s_r,k, v_sr,k); w_k - w_ref,2]``. Every cost is a weighted sum of
squared residuals, which the Gauss-Newton solvers exploit through :attr:`Problem.stage_residual`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.graph_memo import per_process
from formulations.manifold import desired_path_speed, feedforward_thrust, manifold_state
from formulations.matrix_vehicle import MatrixVehicle
from formulations.measured import wrap_heading_function
from formulations.numeric import BufferedFunction
from formulations.parameters import (
    STRUCTURE_FIELDS,
    SymbolicParts,
    bind,
    parameter_names,
    parameter_values,
    structure_key,
    symbolic_parts,
)
from formulations.scenario import Scenario
from formulations.spec import NX, ProblemSpec
from formulations.vehicle import VehicleParams, as_matrix_vehicle, n_inputs, vehicle_ode

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ProblemFunctions:
    """The problem's functions, documented on :class:`Problem` (and, with ``theta`` last,
    in :class:`ParametricFunctions`)."""

    ode: ca.Function
    step: ca.Function
    speed_reference: ca.Function
    stage_residual: ca.Function
    terminal_residual: ca.Function
    stage_costs: ca.Function
    terminal_costs: ca.Function
    horizon_costs: ca.Function
    objectives: ca.Function
    trajectory: ca.Function
    eta_error: ca.Function


FUNCTIONS = tuple(f.name for f in dataclasses.fields(ProblemFunctions))
"""The names of the problem's functions, each in :class:`Problem` and (``theta`` last) in
:class:`ParametricFunctions`."""


@dataclass(frozen=True)
class ParametricFunctions(ProblemFunctions):
    """The problem's functions (:data:`FUNCTIONS`, documented on :class:`Problem`) with the
    runtime parameters ``theta`` (:mod:`formulations.parameters`) as their last input: the
    one definition the functions of :class:`Problem` are bound from. Problems whose
    scenarios differ only in ``theta`` (the path's coefficients, the vehicle's, the desired
    surge) share these very objects, and a solver that compiles
    them with ``theta`` as an input builds one library for all of them."""

    theta_names: tuple[str, ...]
    nx: int


@dataclass(frozen=True)
class Problem(ProblemFunctions):
    """Compiled problem functions of one problem spec; every solver consumes these, and
    nothing of the experiment (the plant, its disturbances, the duration) reaches a solver
    through them.

    Attributes
    ----------
    spec : ProblemSpec
        The definition this was built from (no plant: :mod:`formulations.spec`).
    nx, nu, N : int
        State size (7; 9 with the current estimate), input size (the vehicle's inputs and
        ``v_s``: 4 for the Falcon), horizon (stages).
    dt : float
        Sampling period, s.
    lb, ub : ndarray (nu,)
        Input bounds.
    ode : Function ``(xi, w) -> xi_dot``
        Augmented continuous model (prediction vehicle).
    step : Function ``(xi, w) -> xi_next``
        Explicit Euler prediction model ``xi + dt * ode(xi, w)``.
    speed_reference : Function ``s0 -> (s_r (1, N+1), v_sr (1, N+1))``
        The speed-assignment reference, restarted from the measured ``s0``.
    stage_residual : Function ``(xi, w, s_r, v_sr, alpha) -> R (2 (7 + nu),)``
        Weighted residual with ``alpha L_1 + (1 - alpha) L_2 = |R|^2``.
    terminal_residual : Function ``(xi_N, w_last, s_r, v_sr, alpha) -> R (14,)``
        Weighted terminal residual with ``alpha E_1 + (1 - alpha) E_2 = |R|^2``.
    stage_costs : Function ``(xi, w, s_r, v_sr) -> (L_1, L_2)``
    terminal_costs : Function ``(xi_N, w_last, s_r, v_sr) -> (E_1, E_2)``
    horizon_costs : Function ``(X (7, N+1), U (nu, N), s0) -> (J_1, J_2)``
        Both objectives of given state and input sequences (multiple-shooting form); the
        speed reference restarts from ``s0``, the measured path parameter.
    objectives : Function ``(xi0, U (nu, N)) -> (J_1, J_2)``
        Both objectives on the Euler rollout from ``xi0`` (single-shooting form).
    trajectory : Function ``(xi0, U (nu, N)) -> X (7, N+1)``
        That Euler rollout.
    eta_error : Function ``xi -> (3,)``
        ``[x - p_x(s), y - p_y(s), psi - p_psi(s)]``, heading not wrapped.
    theta : ndarray
        The runtime parameters' values (``parametric.theta_names``), bound in the
        functions above.
    parametric : ParametricFunctions
        The same functions with ``theta`` as their last input.
    graph_key : tuple
        What the functions above are built from (:func:`graph_key_of`): problems with the
        same key have the same functions, and solvers build their own graphs from them once
        per process (:mod:`formulations.graph_memo`).
    """

    spec: ProblemSpec
    nx: int
    nu: int
    N: int
    dt: float
    lb: FloatArray
    ub: FloatArray
    theta: FloatArray = field(compare=False, repr=False)
    parametric: ParametricFunctions = field(compare=False, repr=False)
    graph_key: tuple[object, ...] = field(default=(), compare=False, repr=False)

    @property
    def estimates_current(self) -> bool:
        """The prediction model carries a current estimate (states 7 and 8, m/s)."""
        return self.nx > NX

    def augment(self, measured: FloatArray, current: FloatArray | None = None) -> FloatArray:
        """The solvers' state from a measured plant state ``[x, y, psi, u, v, r, s]`` (7,):
        itself, or with the current estimate ``current`` (2,, m/s, earth frame; zeros if
        None) appended when the prediction model carries one."""
        out = np.asarray(measured, dtype=float)
        if not self.estimates_current:
            return out
        estimate = np.zeros(2) if current is None else np.asarray(current, dtype=float)
        return np.concatenate([out[:NX], estimate])

    def _buffered(self, name: str) -> BufferedFunction:
        """The function ``name`` evaluated on numpy buffers, made on first use, without a
        plain call's conversions (the closed loop evaluates these at every sampling
        instant)."""
        cache: dict[str, BufferedFunction] = self.__dict__.setdefault("_buffers", {})
        if name not in cache:
            cache[name] = BufferedFunction(getattr(self, name))
        return cache[name]

    def pose_error(self, xi: FloatArray) -> FloatArray:
        """:attr:`eta_error` at ``xi`` (3,), evaluated on numpy buffers (a copy)."""
        out: FloatArray = self._buffered("eta_error")(np.asarray(xi, float))[0].copy()
        return out

    def measured_function(self, key: str, build: Callable[[ca.Function], ca.Function]
                          ) -> BufferedFunction:  # fmt: skip
        """``build(eta_error)`` (:mod:`formulations.measured`) on numpy buffers, made on
        first use and kept under ``key``."""
        cache: dict[str, BufferedFunction] = self.__dict__.setdefault("_measured", {})
        if key not in cache:
            cache[key] = BufferedFunction(build(self.eta_error))
        return cache[key]

    def wrap_heading(self, xi: FloatArray) -> FloatArray:
        """Shift the measured ``psi`` by 2 pi k so that ``psi - p_psi(s)`` is in (-pi, pi]
        (:func:`formulations.measured.wrap_heading_function`)."""
        wrap = self.measured_function("wrap_heading", wrap_heading_function)
        out: FloatArray = wrap(np.asarray(xi, dtype=float))[0].copy()
        return out

    def evaluate(
        self, xi0: FloatArray, inputs: FloatArray, alpha: float
    ) -> tuple[float, float, float]:
        """``(alpha J1 + (1 - alpha) J2, J1, J2)`` of ``inputs`` (N, nu) on the Euler rollout."""
        j1, j2 = (float(v[0]) for v in self._buffered("objectives")(
            np.asarray(xi0, float), np.asarray(inputs, float).T))  # fmt: skip
        return alpha * j1 + (1.0 - alpha) * j2, j1, j2

    def euler_step(self, xi: FloatArray, w: FloatArray) -> FloatArray:
        """``step`` evaluated on numpy buffers, without a plain call's conversions (the
        shift of every warm start calls it once per sampling instant)."""
        out: FloatArray = self._buffered("step")(np.asarray(xi, float),
                                                 np.asarray(w, float))[0].copy()  # fmt: skip
        return out

    def rollout(self, xi0: FloatArray, inputs: FloatArray) -> FloatArray:
        """States (N+1, 7) of the Euler model from ``xi0`` under ``inputs`` (N, nu)."""
        inputs = np.asarray(inputs, dtype=float)
        if inputs.shape[0] == self.N:  # one call of the expanded N-step map
            return np.asarray(self.trajectory(np.asarray(xi0, float), inputs.T)).T.copy()
        states = np.empty((inputs.shape[0] + 1, self.nx))
        states[0] = xi0
        for k, w in enumerate(inputs):
            states[k + 1] = np.asarray(self.step(states[k], w)).ravel()
        return states


def _speed_reference(spec: ProblemSpec, parts: SymbolicParts) -> ca.Function:
    """``(s0, theta) -> (s_r (1, N+1), v_sr (1, N+1))``: the speed-assignment reference
    ``s_r,k+1 = s_r,k + dt v_sr(s_r,k)``, ``s_r,0 = s0`` (k = 0..N)."""
    N, dt = spec.horizon, spec.dt
    s0 = ca.SX.sym("s0")
    sr_seq, vsr_seq = [s0], []
    for k in range(N + 1):
        vsr_seq.append(desired_path_speed(parts.path, sr_seq[k], parts.surge_ref))
        if k < N:
            sr_seq.append(sr_seq[k] + dt * vsr_seq[k])
    return ca.Function(
        "speed_reference",
        [s0, parts.theta],
        [ca.horzcat(*sr_seq), ca.horzcat(*vsr_seq)],
        ["s0", "theta"],
        ["s_r", "v_sr"],
    )


def _stage_functions(spec: ProblemSpec, parts: SymbolicParts, xi: ca.SX, w: ca.SX,
                     s_r: ca.SX, v_sr: ca.SX, alpha: ca.SX, state: ca.SX
                     ) -> dict[str, ca.Function]:  # fmt: skip
    """The two objectives' stage and terminal costs and their weighted residuals, in the
    symbols given (``state``: the part of ``xi`` the costs weigh; ``theta`` last)."""
    path, veh, W = parts.path, parts.vehicle, spec.cost_weights
    W1 = ca.DM(list(W.Q1) + list(W.R1))
    W2 = ca.DM(list(W.Q2) + list(W.R2))
    P1, P2 = ca.DM(list(W.P1)), ca.DM(list(W.P2))

    def input_reference(s: ca.SX, sdot: ca.SX, path_speed_ref: ca.SX) -> ca.SX:
        if spec.input_penalty == "absolute":
            return ca.SX.zeros(spec.nu)
        return ca.vertcat(feedforward_thrust(veh, path, s, sdot), path_speed_ref)

    s_k, vs_k = xi[6], w[spec.nu - 1]
    r1 = ca.vertcat(
        state - manifold_state(path, s_k, vs_k),
        w - input_reference(s_k, vs_k, desired_path_speed(path, s_k, parts.surge_ref)),
    )
    r2 = ca.vertcat(state - manifold_state(path, s_r, v_sr),
                    w - input_reference(s_r, v_sr, v_sr))  # fmt: skip
    e1 = state - manifold_state(path, s_k, vs_k)  # at stage N, vs_k is the last stage's v_s
    e2 = state - manifold_state(path, s_r, v_sr)

    theta = parts.theta
    args, names = [xi, w, s_r, v_sr], ["xi", "w", "s_r", "v_sr"]
    return {
        "stage_costs": ca.Function(
            "stage_costs", [*args, theta],
            [ca.sumsqr(ca.sqrt(W1) * r1), ca.sumsqr(ca.sqrt(W2) * r2)],
            [*names, "theta"], ["L1", "L2"],
        ),
        "terminal_costs": ca.Function(
            "terminal_costs", [*args, theta],
            [ca.sumsqr(ca.sqrt(P1) * e1), ca.sumsqr(ca.sqrt(P2) * e2)],
            [*names[:1], "w_last", *names[2:], "theta"], ["E1", "E2"],
        ),
        "stage_residual": ca.Function(
            "stage_residual", [*args, alpha, theta],
            [ca.vertcat(ca.sqrt(alpha * W1) * r1, ca.sqrt((1 - alpha) * W2) * r2)],
            [*names, "alpha", "theta"], ["R"],
        ),
        "terminal_residual": ca.Function(
            "terminal_residual", [*args, alpha, theta],
            [ca.vertcat(ca.sqrt(alpha * P1) * e1, ca.sqrt((1 - alpha) * P2) * e2)],
            ["xi", "w_last", "s_r", "v_sr", "alpha", "theta"], ["R"],
        ),
    }  # fmt: skip


def _horizon_functions(nx: int, nu: int, N: int, theta: ca.SX, step: ca.Function,
                       speed_reference: ca.Function, stage_costs: ca.Function,
                       terminal_costs: ca.Function) -> dict[str, ca.Function]:  # fmt: skip
    """Both objectives over a horizon, in multiple-shooting (``horizon_costs``) and
    single-shooting form (``objectives``), and the Euler rollout (``trajectory``), each
    with ``theta`` last."""
    X = ca.SX.sym("X", nx, N + 1)
    U = ca.SX.sym("U", nu, N)
    s0_seq = ca.SX.sym("s0")
    sr, vsr = speed_reference(s0_seq, theta)
    J1, J2 = ca.SX(0), ca.SX(0)
    for k in range(N):
        l1, l2 = stage_costs(X[:, k], U[:, k], sr[k], vsr[k], theta)
        J1, J2 = J1 + l1, J2 + l2
    e1_N, e2_N = terminal_costs(X[:, N], U[:, N - 1], sr[N], vsr[N], theta)
    horizon_costs = ca.Function("horizon_costs", [X, U, s0_seq, theta], [J1 + e1_N, J2 + e2_N],
                                ["X", "U", "s0", "theta"], ["J1", "J2"])  # fmt: skip
    xi0 = ca.SX.sym("xi0", nx)
    states = [xi0]
    for k in range(N):
        states.append(step(states[k], U[:, k], theta))
    objectives = ca.Function(
        "objectives", [xi0, U, theta], list(horizon_costs(ca.horzcat(*states), U, xi0[6], theta)),
        ["xi0", "U", "theta"], ["J1", "J2"],
    )  # fmt: skip
    trajectory = ca.Function("trajectory", [xi0, U, theta], [ca.horzcat(*states)],
                             ["xi0", "U", "theta"], ["X"])  # fmt: skip
    return {"horizon_costs": horizon_costs, "objectives": objectives, "trajectory": trajectory}


GRAPH_FIELDS = ("path", "vehicle", "input_penalty", "dt", "horizon", "surge_ref",
                "cost_weights", "bounds", "estimate_current")  # fmt: skip
"""The fields of a problem spec that its functions are built from: all but its name and
its expected start."""


def graph_key_of(spec: ProblemSpec) -> tuple[object, ...]:
    """``spec``'s :data:`GRAPH_FIELDS`, in that order."""
    return tuple(getattr(spec, name) for name in GRAPH_FIELDS)


def build_problem(source: ProblemSpec | Scenario) -> Problem:
    """Every CasADi function of the optimal control problem of ``source`` (a spec, or a
    scenario's :attr:`~formulations.scenario.Scenario.spec`: its experiment stays out);
    untimed; built once per process for each :func:`graph_key_of`, the functions
    shared; the parametric ones once for each
    :func:`~formulations.parameters.structure_key`."""
    spec = source.spec if isinstance(source, Scenario) else source
    return dataclasses.replace(_problem_of(*graph_key_of(spec)), spec=spec)


@per_process
def _problem_of(*key: object) -> Problem:
    """The problem of the values of :data:`GRAPH_FIELDS`: the parametric functions of
    their structure with their ``theta`` bound."""
    fields: dict[str, Any] = dict(zip(GRAPH_FIELDS, key, strict=True))
    spec = ProblemSpec(**fields)
    parametric = _parametric_of(*structure_key(spec))
    theta = parameter_values(spec)
    bound = {name: bind(getattr(parametric, name), theta) for name in FUNCTIONS}
    return Problem(
        spec=spec, nx=parametric.nx, nu=spec.nu, N=spec.horizon, dt=spec.dt,
        lb=np.array(spec.bounds.lower), ub=np.array(spec.bounds.upper), **bound,
        theta=theta, parametric=parametric, graph_key=key,
    )  # fmt: skip


@per_process
def _parametric_of(path: object, *key: object) -> ParametricFunctions:
    """The parametric functions of a :func:`~formulations.parameters.structure_key` (the
    vehicle a template of its model kind: ``theta`` holds every coefficient)."""
    n = len(STRUCTURE_FIELDS)
    matrix = len(key) > n  # the key ends with "matrix" (and k if below 3)
    fields: dict[str, Any] = dict(zip(STRUCTURE_FIELDS, key[:n], strict=True))
    vehicle: VehicleParams | MatrixVehicle = VehicleParams()
    if matrix:
        vehicle = as_matrix_vehicle(VehicleParams())
        if len(key) > n + 1:
            vehicle = _template_inputs(vehicle, int(key[n + 1]))  # type: ignore[call-overload]
    template = ProblemSpec(path=path, vehicle=vehicle, **fields)  # type: ignore[arg-type]
    return _build_parametric(template)


def _template_inputs(vehicle: MatrixVehicle, k: int) -> MatrixVehicle:
    """``vehicle`` with the first ``k`` columns of its ``B`` (a template: ``theta`` holds
    every coefficient)."""
    return dataclasses.replace(vehicle, B=tuple(row[:k] for row in vehicle.B),
                               inputs=vehicle.inputs[:k], units=vehicle.units[:k])  # fmt: skip


def _build_parametric(spec: ProblemSpec) -> ParametricFunctions:
    """The problem's functions with the runtime parameters ``theta`` as their last input."""
    parts = symbolic_parts(spec)
    theta = parts.theta
    N, dt = spec.horizon, spec.dt

    nx = NX + 2 if spec.estimate_current else NX
    k = n_inputs(spec.vehicle)
    xi = ca.SX.sym("xi", nx)
    w = ca.SX.sym("w", k + 1)
    s_r = ca.SX.sym("s_r")
    v_sr = ca.SX.sym("v_sr")
    alpha = ca.SX.sym("alpha")

    xi_dot = ca.vertcat(vehicle_ode(parts.vehicle, xi[:6], w[:k]), w[k])
    if spec.estimate_current:  # the current moves the vehicle over ground, stays constant
        xi_dot = ca.vertcat(xi_dot[:2] + xi[NX:], xi_dot[2:], ca.SX.zeros(2))
    state = xi if nx == NX else xi[:NX]  # what the costs weigh
    ode = ca.Function("ode", [xi, w, theta], [xi_dot], ["xi", "w", "theta"], ["xi_dot"])
    step = ca.Function("step", [xi, w, theta], [xi + dt * xi_dot], ["xi", "w", "theta"],
                       ["xi_next"])  # fmt: skip
    speed_reference = _speed_reference(spec, parts)
    costs = _stage_functions(spec, parts, xi, w, s_r, v_sr, alpha, state)
    horizon = _horizon_functions(nx, k + 1, N, theta, step, speed_reference, costs["stage_costs"],
                                 costs["terminal_costs"])  # fmt: skip

    ref0 = manifold_state(parts.path, xi[6], ca.SX(0.0))
    eta_error = ca.Function("eta_error", [xi, theta], [xi[:3] - ref0[:3]], ["xi", "theta"],
                            ["e"])  # fmt: skip
    return ParametricFunctions(
        theta_names=parameter_names(spec), nx=nx, ode=ode, step=step,
        speed_reference=speed_reference, **costs, **horizon, eta_error=eta_error,
    )  # fmt: skip
