"""``python -m benchmarks``: the suite's command line.

Solves are timed single-threaded: the BLAS thread pools are limited to one thread before
numpy loads (inherited by the suite's worker processes). Measured: SciPy's L-BFGS-B in the
example plugin ran 2-7x slower with OpenBLAS's default of one thread per core on this
shared 2-core machine; the registered solvers' times are unchanged.
"""

import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from benchmarks.cli.main import main  # noqa: E402  (after the thread limits)

sys.exit(main())
