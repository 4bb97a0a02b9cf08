"""The score catalogue: every score a run records, declared once with its unit, format,
direction and meaning; the store, the tables, the parity check and the docs' test read it.

``kind`` says what decides a value: ``outcome`` and ``score`` the code and the inputs only
(deterministic: the run hash stands for them), ``timing`` the machine and its load.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Kind = Literal["outcome", "score", "timing"]
Better = Literal["lower", "higher", "neither"]


@dataclass(frozen=True)
class Score:
    """One score: its key (``summary.json`` and ``results.csv``), a title and a short
    column header, its unit ("" for none), its cell format, which way is better, what
    decides it, one line of meaning (docs/scores.md has the definitions) and whether
    every results table holds it (``required``: the store refuses a table without it)."""

    name: str
    title: str
    short: str
    unit: str
    format: str
    better: Better
    kind: Kind
    doc: str
    required: bool = True

    def label(self) -> str:
        """The title with its unit: ``path RMS after convergence (m)``."""
        return f"{self.title} ({self.unit})" if self.unit else self.title

    def header(self) -> str:
        """The short header with its unit: ``conv. (s)``."""
        return f"{self.short} ({self.unit})" if self.unit and len(self.unit) < 8 else self.short


SCORES: tuple[Score, ...] = (
    Score("status", "status", "status", "", "{}", "neither", "outcome",
          "how the run went: ok, failures, diverged, error"),
    Score("success", "success", "success", "", "{}", "higher", "outcome",
          "converged, moving along the path, no bound violated, not diverged",
          required=False),
    Score("failures", "failed solves", "failed", "", "{:.0f}", "lower", "outcome",
          "steps whose solve neither converged nor stopped at its time budget"),
    Score("message", "message", "message", "", "{}", "neither", "outcome",
          "the outcome in one line", required=False),
    Score("convergence_time_s", "convergence time", "conv.", "s", "{:.1f}", "lower", "score",
          "the first instant after which the path error stays below the convergence radius "
          "(5 cm on the Falcon, 5 % of the vehicle's length)"),
    Score("convergence_radius_m", "convergence radius", "radius", "m", "{:g}", "neither",
          "score", "the path error below which a run counts as converged: 5 % of its "
          "prediction vehicle's length", required=False),
    Score("path_rms_m", "path RMS after convergence", "path RMS", "m", "{:.4f}", "lower",
          "score", "RMS of the path error from the convergence time on"),
    Score("path_max_m", "path max after convergence", "path max", "m", "{:.4f}", "lower",
          "score", "largest path error from the convergence time on"),
    Score("path_progress", "progress along the path", "progress", "", "{:.2f}", "higher",
          "score", "path speed over the second half as a share of the desired one",
          required=False),
    Score("speed_mean", "mean surge, second half", "mean surge", "m/s", "{:.3f}", "neither",
          "score", "mean surge velocity over the second half"),
    Score("speed_rms", "surge RMS error, second half", "speed RMS", "m/s", "{:.3f}", "lower",
          "score", "RMS of the surge's deviation from the desired one over the second half"),
    Score("constraint_margin", "constraint margin", "margin", "fraction of range", "{:.1e}",
          "higher", "score",
          "smallest distance of an applied input to its bounds (< 0: violated)"),
    Score("violations", "bound violations", "viol.", "", "{:.0f}", "lower", "score",
          "applied input entries outside their bounds"),
    Score("effort", "effort", "effort", "N^2 s", "{:.0f}", "lower", "score",
          "sum of the squared thrusts times dt"),
    Score("iterations_median", "median iterations", "iter.", "", "{:g}", "lower", "score",
          "median iterations of the warm-started solves"),
    Score("solve_first_ms", "first solve", "first", "ms", "{:.2f}", "lower", "timing",
          "the cold-started first solve"),
    Score("solve_median_ms", "median solve", "median", "ms", "{:.3f}", "lower", "timing",
          "median over the warm-started solves"),
    Score("solve_p95_ms", "p95 solve", "p95", "ms", "{:.3f}", "lower", "timing",
          "95th percentile over the warm-started solves"),
    Score("solve_p99_ms", "p99 solve", "p99", "ms", "{:.3f}", "lower", "timing",
          "99th percentile over the warm-started solves", required=False),
    Score("solve_max_ms", "max solve", "max", "ms", "{:.2f}", "lower", "timing",
          "the worst step, the first included"),
    Score("core_time_median_ms", "median core time", "core", "ms", "{:.3f}", "lower", "timing",
          "median of the solver's own clock over the warm-started solves, where it has one",
          required=False),
    Score("deadline_misses", "late decisions", "late", "", "{:.0f}", "lower", "timing",
          "steps whose decision took longer than the deadline (without one: dt)",
          required=False),
    Score("realtime_ok", "every solve within dt", "within dt", "", "{}", "higher", "timing",
          "every solve, the first included, took at most dt", required=False),
)  # fmt: skip
"""Every score, in the order the single-run report lists them."""

BY_NAME = {s.name: s for s in SCORES}

DETERMINISTIC = tuple(s.name for s in SCORES if s.kind != "timing")
"""The scores the code and the inputs decide: equal for equal run hashes."""


def column(name: str, header: str | None = None) -> tuple[str, str, str]:
    """``(key, header, format)`` of score ``name`` for a table (``header``: another)."""
    s = BY_NAME[name]
    return s.name, header if header is not None else s.header(), s.format
