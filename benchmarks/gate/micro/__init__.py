"""pytest-benchmark micro-benchmarks run by ``python -m benchmarks perf-check``."""
