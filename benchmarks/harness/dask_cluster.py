"""A suite's runs on a Dask cluster: the cluster checked before the first run (scheduler
importing the suite, workers on the client's code), the runs mapped onto it, a run that
kills every worker it is given a crashed row, a lost scheduler an error."""

from __future__ import annotations

import logging
from collections.abc import Generator
from concurrent.futures import CancelledError
from typing import Any

from benchmarks.harness.environment import (
    code_stamp,
)
from benchmarks.harness.outcome import stopped_outcome
from benchmarks.harness.run_task import (
    Outcome,
    Task,
    WorkerMismatch,
    execute_case,
    row_base,
    stamp_difference,
)
from formulations.errors import ConfigError

SETUP_HINT = ("start the scheduler and the workers from the repository root with "
              "PYTHONPATH=$PWD (README: Run a study)")  # fmt: skip


class ClusterError(ConfigError):
    """The Dask cluster cannot run the suite (unreachable, no workers, wrong code)."""


def _first_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def check_cluster(client: Any, address: str, stamp: dict[str, Any], wait_s: float = 30.0) -> int:
    """Before any run: the scheduler can import the suite's modules, at least one worker is
    connected and every worker runs the client's code (``stamp``). Returns the number of
    workers; raises :class:`ClusterError` or :class:`WorkerMismatch`."""
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except Exception:  # distributed raises its own TimeoutError
        raise ClusterError(f"scheduler: no worker connected to {address} within "
                           f"{wait_s:g} s; {SETUP_HINT}") from None  # fmt: skip
    try:
        client.run_on_scheduler(code_stamp)
        stamps: dict[str, dict[str, Any]] = client.run(code_stamp)
    except Exception as exc:  # the scheduler or a worker could not load the function
        raise ClusterError(f"scheduler: the cluster at {address} cannot load the suite's "
                           f"code ({_first_line(exc)}); {SETUP_HINT}") from None  # fmt: skip
    for worker, theirs in sorted(stamps.items()):
        difference = stamp_difference(stamp, theirs)
        if difference:
            raise WorkerMismatch(
                f"scheduler: worker {worker} runs {difference}: its numbers would be stored "
                "under this client's stamp; start the workers from this checkout (same "
                "commit, same changes) and environment"
            )
    return len(stamps)


def connect(address: str) -> Any:
    """A Dask client of the scheduler at ``address``, the cluster checked
    (:func:`check_cluster`); raises :class:`ClusterError` if it cannot run the suite."""
    import distributed

    from benchmarks.harness.tls import client_has_certificate, handshake_refusal

    dask: Any = distributed  # untyped
    if address.startswith("tls://") and not client_has_certificate():
        raise ClusterError(f"scheduler: {address} takes only clients with a certificate of its "
                           "CA: give --tls-dir DIR, the folder `python -m benchmarks tls-certs` "
                           "wrote (README: Run a study)")  # fmt: skip
    try:
        client = dask.Client(address, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(handshake_refusal(address, exc) or f"scheduler: cannot connect to "
                           f"{address} ({_first_line(exc)})") from None  # fmt: skip
    try:
        check_cluster(client, address, code_stamp())
    except BaseException:
        client.close()
        raise
    return client


def dask_results(tasks: list[Task], address: str) -> Generator[Outcome, None, None]:
    """Every task's outcome from the Dask cluster at ``address``: a worker lost in a run
    has Dask compute the run again elsewhere; a run that kills every worker it is given
    (Dask's KilledWorker) is a crashed row; a lost scheduler (its futures cancelled or a
    result's transfer broken) is a :class:`ClusterError`."""
    import distributed

    dask: Any = distributed  # untyped
    client = connect(address)
    futures: list[Any] = []
    lost = False
    try:
        futures = client.map(execute_case, tasks, pure=False)
        of = dict(zip(futures, tasks, strict=True))
        for future in dask.as_completed(futures):
            try:
                yield future.result()
            except dask.KilledWorker as exc:  # the run killed every worker it was given
                why = f"the Dask workers that ran it died ({_first_line(exc)})"
                yield Outcome({**row_base(of[future]), **stopped_outcome("crashed", why)})
    except (CancelledError, OSError) as exc:  # the scheduler is gone: so is every future
        # (cancelled, or a result's transfer broken: Dask's CommClosedError is an OSError;
        # a run's own exceptions are rows, execute_case never raises)
        lost = True
        raise ClusterError(
            f"scheduler: lost the connection to {address} ({_first_line(exc)}); "
            "the runs completed so far are stored: start the scheduler and the "
            "workers again and run the same command to complete the rest"
        ) from None
    except BaseException:
        if not lost:
            client.cancel(futures)
        raise
    finally:
        if lost:  # the client's reconnection, cancelled on close, would log tracebacks
            logging.disable(logging.ERROR)
        try:
            client.close()
        finally:
            if lost:
                logging.disable(logging.NOTSET)
