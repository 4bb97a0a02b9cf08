"""A measurement, not part of the problem definition: vehicle-otter's closed loop with the
zero-path-error manifold replaced by one with the vehicle's own steady sideslip
(docs/problem.md, Named vehicles: the Otter's manifold paragraph).

The sideslip manifold keeps the path's position, speed ``U = |p'| sdot`` and turn rate
``p_r``, and asks for the sway ``v_ref`` at which the Otter's sway equation balances in a
steady turn, ``(M_11 u + M_13 r) r + D_21 u + D_23 r + D_q23 |r| r + d_1 v + d_2 |v| v = 0``
(``d_1``, ``d_2`` the linear and quadratic sway damping; solved in closed form with ``|c|``
smoothed at 0.01 N, three fixed-point passes for ``u_ref = sqrt(U^2 - v_ref^2)``), and the
heading ``p_psi - atan2(v_ref, u_ref)`` that points the velocity along the tangent. The
feed-forward input follows from the same state. The script substitutes this manifold for
the suite's in its own process only, with its own compile cache.

Run from the repository's root::

    python examples/sideslip_manifold.py ipopt pmp

It prints path RMS (m), speed RMS (m/s) and failed solves per solver (240 steps, logistic
beta = 1).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MOMPC_CACHE", tempfile.mkdtemp(prefix="mompc-sideslip-"))

import formulations.manifold as manifold
import formulations.problem as problem
from formulations.named_vehicles import otter
from formulations.paths import Path as Curve

VEHICLE = otter()
M, D1, D2 = (np.array(m) for m in (VEHICLE.M, VEHICLE.D_linear, VEHICLE.D_quadratic))
ZERO_SWAY = manifold.manifold_state


def sideslip_state(path: Curve, s: Any, sdot: Any) -> Any:
    """``[p_x, p_y, p_psi - beta, u_ref, v_ref, p_r, s]``: the manifold with the Otter's
    steady sideslip ``beta = atan2(v_ref, u_ref)`` (module docstring)."""
    ref = ZERO_SWAY(path, s, sdot)
    speed, r = ref[3], ref[5]
    v: Any = 0.0
    u: Any = speed
    for _ in range(3):
        u = ca.sqrt(ca.fmax(speed**2 - v**2, 1e-9))
        c = (M[0, 0] * u + M[0, 2] * r) * r + D1[1, 0] * u + D1[1, 2] * r
        c = c + D2[1, 2] * ca.fabs(r) * r
        c_abs = ca.sqrt(c**2 + 1e-4)
        v = -c / c_abs * 2 * c_abs / (D1[1, 1] + ca.sqrt(D1[1, 1] ** 2 + 4 * D2[1, 1] * c_abs))
    return ca.vertcat(ref[0], ref[1], ref[2] - ca.atan2(v, u), u, v, ref[5], ref[6])


def main(solvers: list[str]) -> None:
    manifold.manifold_state = sideslip_state  # the feed-forward's manifold
    setattr(problem, "manifold_state", sideslip_state)  # noqa: B010 (the costs' manifold)
    from benchmarks.harness.cases import CaseConfig, run_case
    from benchmarks.policies.policy_spec import PolicySpec

    for name in solvers:
        case = CaseConfig(solver=name, policy=PolicySpec.of_value("logistic", 1.0),
                          scenario="vehicle-otter")  # fmt: skip
        summary = run_case(case)[0]
        print(f"{name}: path RMS {summary['path_rms_m']:.4g} m, speed RMS "
              f"{summary['speed_rms']:.4g} m/s, failed solves {summary['failures']}")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:] or ["ipopt", "pmp"])
