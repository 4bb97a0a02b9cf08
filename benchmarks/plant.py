"""The simulated truth: the continuous augmented model integrated by RK4, input held over dt.

The plant is not the prediction model: it integrates the continuous dynamics of the
scenario's ``plant_vehicle`` with classic RK4 and ``plant_substeps`` substeps per sampling
period (zero-order hold), and keeps the heading unwrapped.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.scenario import NU, NX, Scenario
from formulations.vehicle import vehicle_ode


def rk4_step(
    scenario: Scenario, duration: float | None = None, substeps: int | None = None
) -> ca.Function:
    """Compiled ``(xi (7,), w (4,)) -> xi after duration`` (default dt) under a held input."""
    h_total = scenario.dt if duration is None else duration
    n = scenario.plant_substeps if substeps is None else substeps
    xi = ca.SX.sym("xi", NX)
    w = ca.SX.sym("w", NU)
    rhs = ca.Function(
        "plant_ode", [xi, w], [ca.vertcat(vehicle_ode(scenario.plant_vehicle, xi[:6], w[:3]), w[3])]
    )
    h = h_total / n
    x = xi
    for _ in range(n):
        k1 = rhs(x, w)
        k2 = rhs(x + h / 2 * k1, w)
        k3 = rhs(x + h / 2 * k2, w)
        k4 = rhs(x + h * k3, w)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("plant_step", [xi, w], [x], ["xi", "w"], ["xi_next"])


class Plant:
    """Stateful wrapper: ``step(w)`` advances the true state by one sampling period."""

    def __init__(self, scenario: Scenario) -> None:
        self._step = rk4_step(scenario)
        self.state = np.array(scenario.initial_state, dtype=float)

    def step(self, w: NDArray[np.float64]) -> NDArray[np.float64]:
        """Apply ``w`` (4,) for one dt; returns the new state (7,)."""
        self.state = np.asarray(self._step(self.state, w), dtype=float).ravel()
        return self.state
