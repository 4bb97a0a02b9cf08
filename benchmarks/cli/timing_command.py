"""``python -m benchmarks timing``: the timing protocol over a stored study
(:mod:`benchmarks.studies.timing`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from formulations.errors import ConfigError

EXAMPLES = """
examples:
  # after `python -m benchmarks suite --config default --out reports/out`
  python -m benchmarks timing --out reports/out
  # more passes, on CPU 0
  python -m benchmarks timing --passes 5 --cpu 0 --out reports/out
"""


def add_timing_parser(command: Callable[[str, str], Any], count: Callable[[str], int]) -> None:
    """Add the command through ``command(name, help) -> parser`` (``count`` parses an
    integer >= 1)."""
    from benchmarks.studies.timing import PASSES, STEPS, WARMUP_PASSES

    timing = command("timing", "time a stored study's runs again on one pinned CPU, solvers "
                     "interleaved pass by pass -> DIR/timing.csv")  # fmt: skip
    timing.add_argument("--config", default="default",
                        help="the config whose runs DIR holds (default: default)")  # fmt: skip
    timing.add_argument("--passes", type=count, default=PASSES,
                        help=f"timed passes (default {PASSES})")  # fmt: skip
    timing.add_argument("--warmup", type=int, default=WARMUP_PASSES,
                        help=f"discarded passes first (default {WARMUP_PASSES})")  # fmt: skip
    timing.add_argument("--steps", type=count, default=STEPS,
                        help=f"steps of each timed closed loop (default {STEPS})")  # fmt: skip
    timing.add_argument("--cpu", type=int, default=None,
                        help="the CPU to pin to (default: the last one allowed)")  # fmt: skip
    timing.add_argument("--out", required=True, type=Path,
                        help="the study's folder (its results.csv and runs/)")  # fmt: skip


def cmd_timing(args: argparse.Namespace) -> int:
    from benchmarks.studies.timing import summarise, timing_study

    if args.warmup < 0:
        raise ConfigError(f"--warmup: expected an integer >= 0, got {args.warmup}")
    if not (args.out / "results.csv").is_file():
        raise ConfigError(f"--out: {args.out} holds no study (no results.csv); run "
                          f"`python -m benchmarks suite --config {args.config} --out "
                          f"{args.out}` first")  # fmt: skip

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    rows = timing_study(args.out, args.config, args.passes, args.warmup, args.steps, args.cpu,
                        progress=say)  # fmt: skip
    summary = summarise(rows, None).sort_values("median_ms")
    for r in summary.itertuples():
        replay = "" if r.replay_equal else "; NOT the stored run"
        say(
            f"{r.solver_label}: {r.median_ms:.3f} ms [{r.median_lo_ms:.3f}, "
            f"{r.median_hi_ms:.3f}] over {r.passes} passes{replay}"
        )
    unequal = int((~summary.replay_equal).sum())
    if unequal:
        say(
            f"timing: {unequal} solvers did not repeat their stored runs (their decisions "
            "depend on something the inputs do not fix)"
        )
    return 0
