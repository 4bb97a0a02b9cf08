"""The studies of make bench, registered in registry.py, and the commands behind
them (horizon, pareto, physical limit, conformance, precision, export)."""
