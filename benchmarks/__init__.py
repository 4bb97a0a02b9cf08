"""Closed-loop harness, scores, results store and command line of the benchmark suite."""
