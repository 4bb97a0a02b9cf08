"""The exit statuses of ``python -m benchmarks`` (docs/cli.md, "Exit status")."""

EXIT_OK = 0
"""The command did what it was asked and found nothing negative."""

EXIT_FINDINGS = 1
"""The command ran to its end and stored its results, some of them negative: a suite with
stopped runs (crashed, timed out, out of memory), a solver that does not conform, a
difference or a regression found, a run that diverged."""

EXIT_USAGE = 2
"""Bad input: one line ``error: ...`` on stderr, before any work."""

EXIT_FAILED = 3
"""The work could not be done, for a reason named in one line ``error: ...`` (an outside
tool failed, a measurement could not be made)."""

EXIT_INTERNAL = 70
"""An unhandled error in the suite's own code (a bug): its traceback on stderr."""

EXIT_INTERRUPTED = 130
"""Interrupted (Ctrl-C or SIGTERM); what was stored is kept."""


MEANINGS = {
    EXIT_FINDINGS: "its results stored, some negative (stopped runs, verdicts, differences)",
    EXIT_USAGE: "bad input",
    EXIT_FAILED: "the work could not be done",
    EXIT_INTERNAL: "an unhandled error (a bug; its traceback is in the log)",
    EXIT_INTERRUPTED: "interrupted",
}


def meaning(status: int) -> str:
    """What exit ``status`` of ``python -m benchmarks`` (or of a child killed by signal
    ``-status``) says, in a few words."""
    if status < 0:
        return f"killed by signal {-status}"
    return MEANINGS.get(status, f"exit status {status}")
