"""Supervised local workers: a job's death costs that job alone.

A small pool of spawned worker processes runs the jobs, one at a time per worker and many
in turn (a worker keeps what it set up, e.g. compiled solvers, between jobs). The parent
waits on each busy worker's pipe and process sentinel and, every :data:`POLL_S`, checks
its wall time and its memory:

- a worker that dies inside a job (a signal such as SIGSEGV, an ``os._exit``, the kernel's
  out-of-memory killer) ends that job as a :class:`Stopped` ``crashed``, with the signal or
  the exit code;
- a job past its wall-time limit, or whose worker's resident memory passes the memory
  limit, is stopped: the worker is killed (SIGKILL) and the job ends as ``timeout`` or
  ``out-of-memory``.

Either way the worker is replaced and the other jobs go on. The job reports how far it got
through a shared counter (:class:`StepCounter`); a stopped job carries its last value.

Memory is the worker's resident set size (RSS: pages in RAM, from /proc/PID/statm), not
its address space: a limit on the address space (RLIMIT_AS) would turn the blow-up into a
``MemoryError`` inside the job (which the closed loop records as a failed solve) or a NULL
from malloc inside native code (a crash, or worse), and the address space of a process
that maps CasADi, BLAS thread buffers and compiled libraries is far above what it uses.
Sampling lets a job overshoot the limit by what it allocates in one :data:`POLL_S`.

Workers ignore SIGINT and SIGTERM (the parent stops them: a Ctrl-C that reaches the whole
process group must not look like a crash) and die with the parent (Linux
``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import multiprocessing.connection as mpc
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

J = TypeVar("J")
R = TypeVar("R")

POLL_S = 0.05
"""How often the parent checks the busy workers' wall time and memory, s."""

STOP_WAIT_S = 5.0
"""How long a worker asked to stop may take before it is killed, s."""

MAX_UNSTARTED = 3
"""Workers that die before they start their job (at start-up), per worker slot, before
the pool gives up: a worker that cannot start would be replaced for ever. Their jobs are
given to the next worker."""


class WorkerStartError(RuntimeError):
    """The workers die before they start any job (``exit_code``: the last one's)."""

    def __init__(self, exit_code: int | None) -> None:
        super().__init__(f"the worker processes die as they start (exit code {exit_code})")
        self.exit_code = exit_code


class StepCounter:
    """The job's progress as a worker shares it with the parent: a number the job sets
    (a closed loop: the sampling instant it is at, 1-based; 0 during set-up)."""

    def __init__(self, cell: Any) -> None:
        self._cell = cell

    def __call__(self, step: int) -> None:
        self._cell.value = step

    @property
    def value(self) -> int:
        return int(self._cell.value)


@dataclass(frozen=True)
class Stopped:
    """A job that did not return: ``status`` ``crashed``, ``timeout`` or ``out-of-memory``;
    ``step`` the last progress the job reported; ``exit_signal`` / ``exit_code`` how a
    crashed worker ended (None otherwise); ``elapsed_s`` from the job's start; ``limit``
    the limit passed (s or MB; None for a crash); ``rss_mb`` the worker's last sampled
    resident memory, MB."""

    status: str
    step: int
    elapsed_s: float
    exit_signal: int | None = None
    exit_code: int | None = None
    limit: float | None = None
    rss_mb: float | None = None

    def how(self) -> str:
        """How the worker ended, in words: ``was killed by signal 11 (SIGSEGV)`` or
        ``exited with code 3``."""
        if self.exit_signal is not None:
            try:
                name = f" ({signal.Signals(self.exit_signal).name})"
            except ValueError:
                name = ""
            return f"was killed by signal {self.exit_signal}{name}"
        return f"exited with code {self.exit_code}"


@dataclass(frozen=True)
class JobLimits(Generic[J]):
    """Per-job limits: ``timeout_s(job)`` the wall-time limit, s; ``memory_mb`` the
    worker's resident-memory limit, MB (None: none)."""

    timeout_s: Callable[[J], float]
    memory_mb: float | None


def _die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux only)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _serve(conn: Any, cell: Any, work: Callable[[Any, StepCounter], Any],
           setup: Callable[[], object] | None) -> None:  # fmt: skip
    """A worker: ``setup()`` once, then receive a job, send ``("started", None)``, run
    ``work(job, counter)``, send ``("done", result)`` or ``("raised", exception)``;
    ``None`` or a closed pipe ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _die_with_parent()
    if setup is not None:
        setup()
    counter = StepCounter(cell)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        counter(0)
        conn.send(("started", None))
        try:
            reply: tuple[str, Any] = ("done", work(job, counter))
        except Exception as exc:  # the parent decides what a raising job means
            reply = ("raised", exc)
        try:
            conn.send(reply)
        except Exception as exc:  # an unpicklable result or exception
            conn.send(("raised", RuntimeError(f"{type(exc).__name__}: {exc}")))


def resident_mb(pid: int) -> float | None:
    """The resident set size of process ``pid``, MB (None where /proc cannot tell)."""
    try:
        with open(f"/proc/{pid}/statm") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


class _Worker:
    """One worker process, its pipe, its progress cell and the job it runs (if any)."""

    def __init__(self, ctx: Any, work: Callable[[Any, StepCounter], Any],
                 setup: Callable[[], object] | None = None) -> None:  # fmt: skip
        self.cell = ctx.RawValue("i", 0)
        self.conn, theirs = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(theirs, self.cell, work, setup),
                                   daemon=True)  # fmt: skip
        self.process.start()
        theirs.close()
        self.job: Any = None
        self.acked = False
        self.started = 0.0
        self.rss: float | None = None

    def give(self, job: Any) -> bool:
        """Send ``job``; False if the worker is gone."""
        try:
            self.conn.send(job)
        except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
            return False
        self.job, self.started, self.rss, self.acked = job, time.monotonic(), None, False
        return True

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(STOP_WAIT_S)
        self.conn.close()

    def stop(self) -> None:
        """End an idle worker: ask, then kill."""
        with contextlib.suppress(BrokenPipeError, ConnectionResetError, OSError):
            self.conn.send(None)
        self.process.join(STOP_WAIT_S)
        self.kill()

    def stopped(self, status: str, limit: float | None = None) -> Stopped:
        """The running job as :class:`Stopped`, the worker ended (killed unless dead)."""
        if status == "crashed":
            self.process.join(STOP_WAIT_S)
        code = self.process.exitcode
        self.kill()
        sig = -code if code is not None and code < 0 else None
        return Stopped(status, int(self.cell.value), time.monotonic() - self.started,
                       exit_signal=sig if status == "crashed" else None,
                       exit_code=code if status == "crashed" and sig is None else None,
                       limit=limit, rss_mb=self.rss)  # fmt: skip


def supervise(jobs: list[J], work: Callable[[J, StepCounter], R], workers: int,
              limits: JobLimits[J], setup: Callable[[], object] | None = None
              ) -> Iterator[tuple[J, R | Stopped]]:  # fmt: skip
    """Run ``work(job, counter)`` for every job on ``workers`` supervised processes (spawn
    context; ``work`` and ``setup``, which each worker calls once before its first job,
    must be importable by name); yields ``(job, result)`` as each ends, the result a
    :class:`Stopped` for a job that crashed or passed a limit. An exception ``work``
    raises is raised here (after the workers are stopped)."""
    ctx = multiprocessing.get_context("spawn")
    pending: deque[J] = deque(jobs)
    pool: list[_Worker] = []
    unstarted = 0
    try:
        while pending or any(w.job is not None for w in pool):
            while pending and len(pool) < workers:
                pool.append(_Worker(ctx, work, setup))
            for w in [w for w in pool if w.job is None]:
                if not pending:
                    break
                if w.give(pending[0]):
                    pending.popleft()
            busy = [w for w in pool if w.job is not None]
            ready = set(mpc.wait([s for w in busy for s in (w.conn, w.process.sentinel)],
                                 timeout=POLL_S))  # fmt: skip
            for w in [w for w in pool if w.job is None and not w.process.is_alive()]:
                pool.remove(w)  # died idle: replaced at the top of the loop if jobs remain
            for w in busy:
                job, result = w.job, _check(w, ready, limits)
                if result is _UNSTARTED:  # the worker died before it started the job
                    unstarted += 1
                    if unstarted > MAX_UNSTARTED * workers:
                        raise WorkerStartError(w.process.exitcode)
                    pending.appendleft(job)
                if isinstance(result, Stopped) or result is _UNSTARTED:
                    pool.remove(w)  # replaced at the top of the loop if jobs remain
                if result is not _RUNNING and result is not _UNSTARTED:
                    yield job, result
    finally:
        for w in pool:
            (w.kill if w.job is not None else w.stop)()


_RUNNING = object()
"""What :func:`_check` says of a job still running."""

_UNSTARTED = object()
"""What :func:`_check` says of a job whose worker died before it started the job."""


def _unstarted(w: _Worker) -> object:
    w.process.join(STOP_WAIT_S)
    w.kill()
    return _UNSTARTED


def _check(w: _Worker, ready: set[Any], limits: JobLimits[Any]) -> Any:
    """What became of busy worker ``w``'s job: :data:`_RUNNING`, its result (the
    worker idle again), :class:`Stopped` or :data:`_UNSTARTED` (the worker ended). A job's
    exception is raised."""
    job = w.job
    while w.conn in ready or w.conn.poll():
        try:
            kind, payload = w.conn.recv()
        except (EOFError, OSError):
            return w.stopped("crashed") if w.acked else _unstarted(w)
        if kind == "started":  # the job's clock starts now (the worker's start-up excluded)
            w.started, w.acked, ready = time.monotonic(), True, set()
            continue
        w.job = None
        if kind == "raised":
            raise payload
        return payload
    if w.process.sentinel in ready or not w.process.is_alive():
        return w.stopped("crashed") if w.acked else _unstarted(w)
    limit = limits.timeout_s(job)
    if time.monotonic() - w.started > limit:
        return w.stopped("timeout", limit)
    if limits.memory_mb is not None:
        w.rss = resident_mb(w.process.pid) or w.rss
        if w.rss is not None and w.rss > limits.memory_mb:
            return w.stopped("out-of-memory", limits.memory_mb)
    return _RUNNING
