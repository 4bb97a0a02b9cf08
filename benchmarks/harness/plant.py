"""The simulated truth: the continuous augmented model integrated by RK4, input held over dt.

The plant is not the prediction model: it integrates the continuous dynamics of the
experiment's ``plant_vehicle`` (:class:`~formulations.experiment.Experiment`) with classic
RK4 and ``plant_substeps`` substeps per sampling period (zero-order hold), and keeps the
heading unwrapped. What only the plant knows
(:class:`~formulations.experiment.PlantDisturbance`): an ocean current added to the
kinematics (optionally turning at a constant rate), actuator saturation, and seeded
measurement noise on what the controller is given.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.experiment import Experiment, PlantDisturbance
from formulations.graph_memo import per_process
from formulations.numeric import BufferedFunction
from formulations.spec import NX
from formulations.vehicle import Vehicle, n_inputs, vehicle_ode


def vehicle_dynamics(experiment: Experiment) -> ca.Function:
    """The plant's vehicle ``(x (6,), f (k,), t) -> x_dot`` (``f`` its ``k`` inputs): the
    experiment's ``plant_vehicle`` plus its ocean current (earth frame, turning at its
    rate) in the kinematics."""
    return _vehicle_dynamics(experiment.plant, experiment.plant_vehicle)


def _vehicle_dynamics(plant: PlantDisturbance, vehicle: Vehicle) -> ca.Function:
    x, tau, t = ca.SX.sym("x", 6), ca.SX.sym("tau", n_inputs(vehicle)), ca.SX.sym("t")
    cx, cy = plant.current
    turn = plant.current_turn_rate * t
    current = ca.vertcat(cx * ca.cos(turn) - cy * ca.sin(turn),
                         cx * ca.sin(turn) + cy * ca.cos(turn), ca.SX.zeros(4))  # fmt: skip
    return ca.Function("plant_vehicle", [x, tau, t],
                       [vehicle_ode(vehicle, x, tau) + current])  # fmt: skip


def rk4(rhs: ca.Function, x: Any, u: Any, t: Any, h: Any) -> Any:
    """One classic RK4 step of ``x' = rhs(x, u, t)`` over ``h`` (symbolic or numeric)."""
    k1 = rhs(x, u, t)
    k2 = rhs(x + h / 2 * k1, u, t + h / 2)
    k3 = rhs(x + h / 2 * k2, u, t + h / 2)
    k4 = rhs(x + h * k3, u, t + h)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_step(
    experiment: Experiment, duration: float | None = None, substeps: int | None = None
) -> ca.Function:
    """Compiled ``(xi (7,), w (nu,), t) -> xi after duration`` (default dt) under a held
    input, from time ``t`` (s; it matters only with a turning current). Built once per
    process for each plant, duration and substep count."""
    h_total = experiment.dt if duration is None else duration
    n = experiment.plant_substeps if substeps is None else substeps
    return _rk4_step(experiment.plant, experiment.plant_vehicle, float(h_total), int(n))


@per_process
def _rk4_step(plant: PlantDisturbance, vehicle_params: Vehicle, h_total: float, n: int
              ) -> ca.Function:  # fmt: skip
    k = n_inputs(vehicle_params)
    xi = ca.SX.sym("xi", NX)
    w = ca.SX.sym("w", k + 1)
    t = ca.SX.sym("t")
    vehicle = _vehicle_dynamics(plant, vehicle_params)
    ode = ca.Function("plant_ode", [xi, w, t],
                      [ca.vertcat(vehicle(xi[:6], w[:k], t), w[k])])  # fmt: skip
    h = h_total / n
    x = xi
    for i in range(n):
        x = rk4(ode, x, w, t + i * h, h)
    return ca.Function("plant_step", [xi, w, t], [x], ["xi", "w", "t"], ["xi_next"])


class Plant:
    """Stateful wrapper: ``step(w)`` advances the true state by one sampling period;
    ``measure()`` is what the controller sees (the true state plus seeded noise). It
    starts at the experiment's initial state, t = 0."""

    def __init__(self, experiment: Experiment, seed: int = 0) -> None:
        self._step = BufferedFunction(rk4_step(experiment))
        self._dt = experiment.dt
        self._noise = np.asarray(experiment.plant.noise_std, dtype=float)
        self._limit = experiment.plant.thrust_limit
        self._rng = np.random.default_rng(seed)
        self.t = 0.0
        self.state = np.array(experiment.initial_state, dtype=float)

    def actuate(self, w: NDArray[np.float64]) -> NDArray[np.float64]:
        """The input the actuators deliver: the vehicle's inputs (all but the last, ``v_s``)
        clipped at the plant's limit, if any."""
        w = np.asarray(w, dtype=float)
        if self._limit is None:
            return w
        out = w.copy()
        out[:-1] = np.clip(out[:-1], -self._limit, self._limit)
        return out

    def measure(self) -> NDArray[np.float64]:
        """The measured state (7,): true state plus zero-mean Gaussian noise."""
        measured: NDArray[np.float64] = self.state.copy()
        if np.any(self._noise):
            measured += self._rng.normal(0.0, 1.0, NX) * self._noise
        return measured

    def step(self, w: NDArray[np.float64]) -> NDArray[np.float64]:
        """Apply ``w`` (nu,) for one dt; returns the new true state (7,)."""
        self.state = self._step(self.state, self.actuate(w), self.t)[0].copy()
        self.t += self._dt
        return self.state
