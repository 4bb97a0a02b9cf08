"""The MO-MPC path-following problem, written once and solver-agnostic.

Everything a solver needs (dynamics, references, costs, bounds, weights) is built here as
CasADi functions by :func:`formulations.problem.build_problem`; solvers transcribe it and
never re-derive it.
"""
