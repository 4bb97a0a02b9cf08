"""Solvers of the MO-MPC problem: one Protocol, one result type, a registry by stable name."""
