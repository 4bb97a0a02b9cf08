"""Python references the suite's C implementations are tested against."""
