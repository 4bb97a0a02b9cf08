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
# PMP against IPOPT on the same barrier-augmented objective: |dU| / |U| (2-norms). The
# barrier makes the Newton matrix ill-conditioned (cond ~1e10 in range-scaled inputs), and
# IPOPT at tol 1e-10 is the limit: measured worst 1.5e-7 over the 40 seeded solves.
PMP_VS_BARRIER_IPOPT_U_REL = 1e-6
# Costs count as the same local minimum within this relative difference.
SAME_MINIMUM_COST_REL = 1e-8
# Seeded states (of 40 solves) allowed to reach a different local minimum than IPOPT.
DISTINCT_MINIMA_MAX = 2
# Barrier bias of the cost against the constrained optimum, per active bound, in gammas
# (theory: about 1 gamma per active bound, from w - lb = gamma / |dJ/dw|).
BARRIER_COST_GAMMAS_PER_BOUND = 3.0
# First input of the barrier solution against the constrained one, fraction of the range.
BARRIER_FIRST_INPUT_FRAC = 1e-3
# PMP closed loop against IPOPT's: path RMS relative difference and mean-surge difference.
CLOSED_LOOP_PATH_RMS_REL = 0.05
CLOSED_LOOP_SURGE_ABS = 0.005
# Real-time variants against their converged counterpart: path RMS relative difference.
REALTIME_PATH_RMS_REL = 0.10
# SQP against IPOPT's optimum (issue 4): relative cost and first input (fraction of range).
SQP_COST_REL = 1e-6
SQP_FIRST_INPUT_FRAC = 1e-4
# Hand-built QP against the cvxpy statement: step (fraction of range) and multipliers
# (relative to the largest); OSQP polished vs Clarabel at 1e-10.
QP_STEP_FRAC = 1e-6
QP_MULTIPLIER_REL = 1e-6
# Pareto fronts of different solvers at equal alpha: relative J1 and J2 difference (PMP
# carries its gamma = 1e-4 barrier bias: measured 2.1e-7 at the paper's initial state).
PARETO_SAME_FRONT_REL = 1e-5
# Eq. (22): the value may exceed its bound by this relative amount (solver tolerance).
VALUE_BOUND_REL = 1e-6
# Lexicographic by weight (root search to 0.1 % of eps) against IPOPT's direct epsilon
# constraint: relative J2 difference.
LEX_J2_REL = 2e-3
# The exported C controller's closed loop against the Python-called solver's (same
# scenario, beta = 1): states (m, rad, m/s, ...). The C mirrors the solver's arithmetic
# order and the CasADi functions are generated from the same graphs (measured: 0, equal
# bit for bit, pmp and pmp-rt on the paper scenario).
EXPORT_TRAJECTORY_ABS = 1e-6
# An exact QP solution (the Riccati active set, once its working set is the active set):
# KKT residuals (stationarity relative to the largest range-scaled gradient entry, rows
# and boxes in m and range fractions, wrong-signed multipliers) at round-off.
QP_KKT_REL = 1e-10
# The same solver through two interfaces (OSQP's C API and its Python interface): step
# (fraction of range) and multipliers (relative to the largest).
SAME_SOLVER_REL = 1e-12
# Plant trajectories of the SQP's C iterations against its Python loop (m): the same
# branches on the same numbers, summation order aside.
FUSED_VS_PYTHON_M = 1e-9
# The C convexification sweep against numpy's (relative to the largest entry): the same
# operations, numpy's products summed by BLAS in its own order.
C_SWEEP_REL = 1e-11
# A converged solver's closed-loop plant trajectory against IPOPT's (m).
CLOSED_LOOP_VS_IPOPT_M = 1e-6
# The lifted and the plain PMP iteration converge to the same solutions (step_tol 1e-9 of
# each input's range): closed-loop positions, m (measured 1e-10 at N = 40, 15 steps).
LIFTED_VS_PLAIN_POSITION_ABS = 1e-8
# The feedback warm start without a deviation against the plain shift, fraction of each
# input's range (the same Euler step in two compiled kernels: round-off only).
WARM_START_SHIFT_FRAC = 1e-9
