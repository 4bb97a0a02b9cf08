"""The studies that are suites of closed loops (``python -m benchmarks suite --config``):
the default study, the vehicle axis, the real-time study and the Monte-Carlo robustness
sweep."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from benchmarks.harness.store import RESULTS_CSV
from benchmarks.studies.contract import Argv, Study


def suite_argv(config: str, *extra: str, sub: str = "") -> Callable[[str], Argv]:
    """The command line of ``suite --config config`` into the output folder (``sub``
    below it)."""
    return lambda d: (("suite", "--config", config, *extra, "--out", f"{d}{sub}"),)


def _setups(config: str) -> Callable[[], list[Any]]:
    def setups() -> list[Any]:
        from benchmarks.studies.compile_ahead import suite_setups

        return suite_setups(config)

    return setups


STUDIES = (
    Study("default", "default study",
          "every solver, the paper's weightings, paper and paper-ff",
          suite_argv("default"), (RESULTS_CSV,), order=10, core=True),
    Study("vehicles", "vehicles",
          "every solver, the paper's five weightings, on each named vehicle but the Falcon "
          "(its vehicle-NAME scenario); the report ranks the solvers per vehicle",
          suite_argv("vehicles"), (RESULTS_CSV,), order=15, setups=_setups("vehicles")),
    Study("realtime", "real time",
          "the deadline mode: every scenario against the 100 ms period; the runs whose "
          "deadline never acted are also the scenarios' nominal results",
          suite_argv("realtime"), (RESULTS_CSV,), order=20, setups=_setups("realtime")),
    Study("robustness", "robustness", "the Monte-Carlo sweep of seeded initial conditions",
          suite_argv("robustness"), (RESULTS_CSV,), order=30, setups=_setups("robustness")),
)  # fmt: skip
