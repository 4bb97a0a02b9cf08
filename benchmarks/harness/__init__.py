"""The harness: one closed-loop case against the plant (cases, closed_loop, plant,
scores), the suites that run many of them (suite, suite_config) and their store."""
