"""The MO-MPC value function along a closed loop: a controller quantity, kept apart from
the plant-only scores of :mod:`benchmarks.harness.scores`.

``V(t) = alpha_t J1(t) + (1 - alpha_t) J2(t)`` with the objectives of the applied solution
recomputed on the Euler rollout from the measured state (the run log's predicted J1, J2).
The stability argument of the paper's section V asks for ``V`` to be non-increasing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

VALUE_RTOL = 1e-6
"""An increase ``V(t) > V(t-1) (1 + VALUE_RTOL)`` counts; smaller ones are solver noise."""


def value_trace(alpha: NDArray[np.float64], j1: NDArray[np.float64],
                j2: NDArray[np.float64]) -> NDArray[np.float64]:  # fmt: skip
    """``V(t)`` per sampling instant (NaN where the solve failed)."""
    return np.asarray(alpha) * np.asarray(j1) + (1.0 - np.asarray(alpha)) * np.asarray(j2)


def value_trace_scores(
    alpha: NDArray[np.float64], j1: NDArray[np.float64], j2: NDArray[np.float64],
    shifted: NDArray[np.float64],
) -> dict[str, Any]:  # fmt: skip
    """Counts over consecutive finite values.

    ``value_increases``: steps where V rose, ``V(t) > V(t-1) (1 + VALUE_RTOL)``;
    ``value_increase_max``: the largest relative rise (0 if none);
    ``weight_increases``: steps where the weight choice put V above the shifted previous
    solution's cost under the previous weight (``shifted``, eq. 22's bound), i.e. the part
    of a rise that a weight policy controls; the rest comes from the shifted sequence itself
    (no terminal ingredients, plant-model mismatch).
    """
    v = value_trace(alpha, j1, j2)
    prev, cur = v[:-1], v[1:]
    ok = np.isfinite(prev) & np.isfinite(cur) & (prev > 0)
    rise = np.where(ok, cur / np.where(ok, prev, 1.0) - 1.0, 0.0)
    up = rise > VALUE_RTOL
    b = np.asarray(shifted, dtype=float)[: v.size]
    has = np.isfinite(b) & np.isfinite(v[: b.size])
    over = has & (v[: b.size] > b * (1.0 + VALUE_RTOL) + VALUE_RTOL)
    return {"value_increases": int(np.sum(up)),
            "value_increase_max": float(np.max(rise[up])) if np.any(up) else 0.0,
            "weight_increases": int(np.sum(over))}  # fmt: skip
