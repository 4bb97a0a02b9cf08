"""What a solver promises, as classes of tolerance: the yardsticks of ``conformance``.

Every solver declares one contract (``SolverSpec.contract``, or a plugin's class attribute
``contract``); conformance never names a solver.

``converged``
    One cold solve returns the constrained optimum of the certified instance (a certified
    local minimum, the global one or another) with every input within its bounds. A wrong
    answer fails whatever the status says; under SUCCESS it is also reported as a status
    that claims success where the answer is wrong.
``barrier``
    The same for the optimum of the log-barrier problem ``f - gamma sum_k b(w_k)``, whose
    bias against the constrained optimum is about ``gamma`` per active bound (the barrier
    solution sits at ``w - lb = gamma / |df/dw|`` of each active bound); inputs strictly
    inside. ``gamma`` is read from the solver's ``settings()["gamma"]``.
``real-time``
    A fixed budget per sampling instant (one Newton step, one QP): from a cold start the
    answer is not an optimum and is not judged as one. Judged: finite inputs within their
    bounds, and the closed loops.

Closed loops (paper and paper-ff, logistic beta = 1, the whole 20 s) are judged against
IPOPT's reference in the certified set for every contract: path RMS, mean surge,
convergence to the path, no bound violated (failed solves are counted, not judged: their
effect shows in the scores).
"""

from __future__ import annotations

from dataclasses import dataclass

from formulations.errors import ConfigError


@dataclass(frozen=True)
class Tolerances:
    """One contract's tolerances.

    Attributes
    ----------
    contract : str
    judge_optimum : bool
        Whether the open-loop answer must be a certified minimum.
    cost_rel : float
        Allowed cost gap to the certified minimum, relative to its cost.
    gammas_per_bound : float
        Barrier only: further allowed gap, in units of the solver's gamma per active bound
        of the certified minimum (at least one bound counted).
    first_input_frac : float
        Allowed error of the first input (the one applied), fraction of each input's range.
    strictly_inside : bool
        Inputs must not touch their bounds (a log barrier is undefined there).
    path_rms_rel : float
        Closed loop: allowed relative difference of the path RMS after convergence from
        the reference closed loop's.
    surge_abs : float
        Closed loop: allowed difference of the mean surge over the second half, m/s.
    """

    contract: str
    judge_optimum: bool
    cost_rel: float
    gammas_per_bound: float
    first_input_frac: float
    strictly_inside: bool
    path_rms_rel: float
    surge_abs: float

    def allowed_gap(self, cost: float, active: int, gamma: float) -> float:
        """The allowed cost gap above a certified minimum of ``cost`` with ``active``
        active bounds (absolute, cost units)."""
        return self.cost_rel * max(abs(cost), 1.0) + self.gammas_per_bound * gamma * max(active, 1)

    def describe(self, gamma: float | None = None) -> str:
        """One line for the console and the report."""
        if not self.judge_optimum:
            opt = "open loop: finite inputs within their bounds (no optimum claimed)"
        else:
            bias = (f" + {self.gammas_per_bound:g} gamma per active bound (gamma = {gamma:g})"
                    if self.gammas_per_bound else "")  # fmt: skip
            inside = "strictly inside" if self.strictly_inside else "within"
            opt = (f"cost gap <= {self.cost_rel:g} relative{bias}, first input within "
                   f"{self.first_input_frac:g} of its range, inputs {inside} their bounds "
                   "(a wrong answer under status success is reported)")  # fmt: skip
        return (
            f"{self.contract}: {opt}; closed loops: path RMS within "
            f"{self.path_rms_rel:.0%} and mean surge within {self.surge_abs:g} m/s of "
            "the reference, converged, no violation"
        )


CONVERGED = Tolerances(
    "converged", judge_optimum=True, cost_rel=1e-6, gammas_per_bound=0.0,
    first_input_frac=1e-4, strictly_inside=False, path_rms_rel=0.05, surge_abs=0.005,
)  # fmt: skip
"""The SQP issue's yardstick (cost 1e-6 relative, first input 1e-4 of the range) and the
PMP closed-loop comparison (path RMS 5 %, mean surge 5 mm/s)."""

BARRIER = Tolerances(
    "barrier", judge_optimum=True, cost_rel=1e-6, gammas_per_bound=3.0,
    first_input_frac=1e-3, strictly_inside=True, path_rms_rel=0.05, surge_abs=0.005,
)  # fmt: skip
"""Theory: about 1 gamma of cost per active bound; 3 leaves room for the curvature of
weakly active ones. The first input moves by up to 1e-3 of its range (docs/adding-a-solver.md,
"Conformance")."""

REAL_TIME = Tolerances(
    "real-time", judge_optimum=False, cost_rel=0.0, gammas_per_bound=0.0,
    first_input_frac=0.0, strictly_inside=False, path_rms_rel=0.10, surge_abs=0.01,
)  # fmt: skip
"""One iteration per instant tracks the converged closed loop within 10 % of path RMS
(the real-time tests' yardstick)."""

CONTRACT_TOLERANCES = {t.contract: t for t in (CONVERGED, BARRIER, REAL_TIME)}


def tolerances(contract: str) -> Tolerances:
    """The tolerances of ``contract``; a ConfigError for an unknown one."""
    if contract not in CONTRACT_TOLERANCES:
        raise ConfigError(f"contract: expected one of {', '.join(CONTRACT_TOLERANCES)}, "
                          f"got {contract!r}")  # fmt: skip
    return CONTRACT_TOLERANCES[contract]
