"""``python -m benchmarks``: the suite's command line.

Solves are timed single-threaded: the BLAS thread pools are limited to one thread before
numpy loads (inherited by the suite's worker processes), since a thread per core slows
small solves on a shared machine (docs/timing.md, "Single-threaded BLAS").
"""

import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from benchmarks.cli.main import main  # noqa: E402  (after the thread limits)

sys.exit(main())
