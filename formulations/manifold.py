"""Zero-path-error manifold (paper eq. 11), desired path speed (eq. 19), feed-forward thrust.

All functions return CasADi expressions of the path parameter ``s`` (m of path parameter)
and the path speed ``sdot`` (1/s).
"""

from __future__ import annotations

import casadi as ca

from formulations.paths import Path
from formulations.vehicle import ModelTerms, inverse_dynamics


def manifold_state(path: Path, s: ca.SX, sdot: ca.SX) -> ca.SX:
    """Reference augmented state ``[p_x, p_y, p_psi, p_u, 0, p_r, s]`` (7,) on the manifold.

    ``p_u = |p'| sdot`` (m/s) and ``p_r = (p_x' p_y'' - p_y' p_x'') / |p'|^2 sdot`` (rad/s);
    the seventh entry is ``s`` itself, so the path-parameter error against it is zero.
    """
    p, dp, ddp = path.frame(s)
    speed = ca.norm_2(dp)
    curvature_rate = (dp[0] * ddp[1] - dp[1] * ddp[0]) / (speed**2)
    return ca.vertcat(p, path.heading(s, dp), speed * sdot, 0, curvature_rate * sdot, s)


def desired_path_speed(path: Path, s: ca.SX, surge: float | ca.SX) -> ca.SX:
    """``v_sr(s) = u_r / |p'(s)|`` (1/s): the path speed that gives surge ``u_r`` (m/s)."""
    _, dp, _ = path.frame(s)
    return surge / ca.norm_2(dp)


def feedforward_thrust(vehicle: ModelTerms, path: Path, s: ca.SX, sdot: ca.SX) -> ca.SX:
    """Inputs (3,) that hold the vehicle on the manifold at constant path speed ``sdot``
    (the thrust; a matrix vehicle's inputs ``B^-1 tau``).

    Inverse dynamics at ``v = 0, u = p_u, r = p_r`` with ``u' = dp_u/ds sdot`` and
    ``r' = dp_r/ds sdot`` (docs/problem.md, the ``deviation`` input penalty).
    """
    s_sym = ca.SX.sym("s")
    sd_sym = ca.SX.sym("sdot")
    ref = manifold_state(path, s_sym, sd_sym)
    nu_ref = ca.vertcat(ref[3], ref[4], ref[5])
    dnu_ds = ca.jacobian(nu_ref, s_sym)
    tau = inverse_dynamics(vehicle, nu_ref, dnu_ds * sd_sym)
    return ca.substitute([tau], [s_sym, sd_sym], [s, sdot])[0]
