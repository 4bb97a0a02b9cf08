"""``python -m benchmarks parity``: a refactoring's parity check against another commit
(:mod:`benchmarks.gate.parity`)."""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

EXAMPLES = """
examples:
  # every registered solver and variant, 60 steps, in this tree and in HEAD's
  python -m benchmarks parity --base HEAD
  # a smaller config of your own, against an older commit, the stores kept
  python -m benchmarks parity --base main~3 --config my.toml --out out/parity
"""
EXIT_DIFFERENT = 1


def add_parity_parser(command: Callable[[str, str], Any], count: Callable[[str], int]) -> None:
    """Add the command through ``command(name, help) -> parser`` (``count`` parses an
    integer >= 1)."""
    parity = command("parity", "the same closed loops in this tree and another commit's, "
                     "compared to the last bit; exit 1 if any differs")  # fmt: skip
    parity.add_argument("--base", required=True, help="the commit to compare with (e.g. HEAD)")
    parity.add_argument("--config", default="parity",
                        help="a named suite config or FILE.toml (default: parity)")  # fmt: skip
    parity.add_argument("--workers", type=count, default=2,
                        help="local processes per tree (default 2)")  # fmt: skip
    parity.add_argument("--out", type=Path, default=None,
                        help="keep both trees' stores in DIR/mine and DIR/base")  # fmt: skip


def cmd_parity(args: argparse.Namespace) -> int:
    from benchmarks.gate.parity import parity
    from benchmarks.harness.suite_config import CONFIG_DIR, load_suite_config

    named = CONFIG_DIR / f"{args.config}.toml"
    # both trees run this tree's config file (the other commit may not have it)
    config = str((named if not Path(args.config).suffix else Path(args.config)).resolve())
    cases = load_suite_config(args.config).cases  # checked before either tree runs
    with tempfile.TemporaryDirectory(prefix="mompc-parity-") as tmp:
        out = args.out if args.out is not None else Path(tmp)
        print(f"parity: {len(cases)} runs in this tree and in {args.base}'s", file=sys.stderr)
        differences = parity(args.base, out, config, args.workers)
    for d in differences:
        size = "" if d.largest != d.largest else f" (largest difference {d.largest:.3g})"
        print(f"{d.key}: {d.what}{size}")
    runs = len({d.key for d in differences})
    print(f"parity: {runs} of {len(cases)} runs differ from {args.base}'s"
          if runs else f"parity: all {len(cases)} runs equal to {args.base}'s to the last bit",
          file=sys.stderr)  # fmt: skip
    return EXIT_DIFFERENT if runs else 0
