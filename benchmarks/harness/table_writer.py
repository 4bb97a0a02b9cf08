"""The suite's summary table rewritten in the background as runs arrive.

Rewriting ``results.csv`` costs time in proportion to the rows it holds, so a suite that
rewrote it after every run would spend time in proportion to the square of its runs. A
:class:`TableWriter` rewrites it from a background thread at most every
:data:`TABLE_EVERY_S`: the latest rows are on disk at most that long after their run ended
(also while a long run holds the workers), and at once when the suite ends, fails or is
interrupted (:meth:`TableWriter.close`). The traces are written by the caller as each run
arrives; a suite killed outright (SIGKILL) loses at most the last interval's rows, whose
runs the same command then computes again.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.harness.store import save_results

TABLE_EVERY_S = 2.0
"""Least time between two rewrites of the table while runs arrive, s."""

Rows = list[dict[str, Any]]


class TableWriter:
    """Writes ``root``'s summary table from the rows last given to :meth:`submit`, from a
    thread, at most every ``every_s``; :meth:`close` writes the final rows itself."""

    def __init__(self, root: Path, every_s: float = TABLE_EVERY_S) -> None:
        self.root, self.every_s = root, every_s
        self._cond = threading.Condition()
        self._pending: Rows | None = None
        self._closed = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name="results-table", daemon=True)
        self._thread.start()

    def submit(self, rows: Rows) -> None:
        """The rows the table is to hold (a list the caller no longer changes)."""
        with self._cond:
            self._pending = rows
            self._cond.notify()

    def _next(self, last: float) -> Rows | None:
        """The rows to write once ``every_s`` has passed since ``last``; None when closed."""
        with self._cond:
            self._cond.wait_for(lambda: self._pending is not None or self._closed)
            wait = last + self.every_s - time.monotonic()
            if wait > 0:
                self._cond.wait_for(lambda: self._closed, timeout=wait)
            if self._closed:
                return None
            rows, self._pending = self._pending, None
            return rows

    def _loop(self) -> None:
        last = -float("inf")
        while (rows := self._next(last)) is not None:
            try:
                save_results(self.root, rows)
            except BaseException as exc:  # raised again by close(), in the caller's thread
                self._error = exc
                return
            last = time.monotonic()

    def close(self, rows: Rows) -> pd.DataFrame:
        """Stop the thread (after the write it is doing) and write ``rows``; returns the
        table as written. Raises what a background write raised."""
        with self._cond:
            self._closed = True
            self._pending = None
            self._cond.notify_all()
        self._thread.join()
        if self._error is not None:
            raise self._error
        return save_results(self.root, rows)
