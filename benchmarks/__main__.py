"""``python -m benchmarks``: the suite's command line.

Solves are timed single-threaded: the BLAS thread pools are limited to one thread before
numpy loads (inherited by the suite's worker processes), since a thread per core slows
small solves on a shared machine (docs/timing.md, "Single-threaded BLAS"). An unhandled
error exits with :data:`~benchmarks.exit_codes.EXIT_INTERNAL`, so that status 1 means a
negative result only (:mod:`benchmarks.exit_codes`).
"""

import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import traceback  # noqa: E402

from benchmarks.cli.main import main  # noqa: E402  (after the thread limits)
from benchmarks.exit_codes import EXIT_INTERNAL  # noqa: E402

try:
    status = main()
except Exception:  # a bug in the suite's own code: not the exit status of a negative result
    traceback.print_exc()
    status = EXIT_INTERNAL
sys.exit(status)
