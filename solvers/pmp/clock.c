/* The monotonic clock of the PMP controller's time budget in the suite's build
 * (MOMPC_CLOCK=mompc_monotonic_s, solvers/pmp/native.py): CLOCK_MONOTONIC, the clock of
 * Python's time.perf_counter on Linux. Not part of the standalone export. */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

double mompc_monotonic_s(void);

double mompc_monotonic_s(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}
