"""The one table of test tolerances, with the reason for each."""

# First-order certificate of an NLP solution: |dJ/dw_i| (w_i's range) / |J| on free inputs.
# IPOPT stops at tol = 1e-8 on the scaled NLP error; the reduced gradient inherits ~1e-7.
STATIONARITY_REL = 1e-6
# An input counts as "at a bound" within this fraction of its range.
ACTIVE_BOUND_FRAC = 1e-6
# Perturbation test: relative size of feasible perturbations and the cost slack allowed.
PERTURBATION_FRAC = 1e-4
PERTURBATION_COST_REL = 1e-9
# Finite-difference derivative checks (central differences, step 1e-6): relative error.
FD_REL = 1e-6
# The closed-loop test criteria of issue 2 (from the paper's behaviour).
CONVERGENCE_DEADLINE_S = 1.5
ALPHA_FINAL_MAX = 0.55
FF_SURGE_TOL = 0.02
ABSOLUTE_SURGE_MAX = 0.9
