"""A timing worker of the paired performance gate, measuring with the code of its tree.

``python -m benchmarks.gate.perf_worker [--solvers A,B] [--no-micro]`` sets up the timing
units of :mod:`benchmarks.gate.timing` (the quick suite's gated solvers and, unless
``--no-micro``, the micro-benchmarks), then serves, one JSON object a line:

- it writes ``{"figures": [NAME, ...]}`` once set up;
- for each request ``{"pass": [NAME, ...]}`` read from stdin it times one pass of each
  named unit and writes ``{NAME: seconds, ...}``;
- it exits at the end of stdin.

The gate (:mod:`benchmarks.gate.perf_paired`) runs one worker in the working tree and one
in the reference commit's tree and alternates their passes, so that both trees meet the
same moments of a shared machine's load. The protocol is written on a duplicate of the
process's original stdout; the solvers' own prints (IPOPT's banner) go to stderr. This
module's command line and protocol are the contract between trees, kept stable.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any, TextIO


def _protocol_stream() -> TextIO:
    """The original stdout for the protocol; file descriptor 1 then points at stderr."""
    sys.stdout.flush()
    stream = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    return stream


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.gate.perf_worker",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--solvers", default="", help="comma-separated registered names")
    parser.add_argument("--no-micro", action="store_true", help="no micro-benchmark units")
    args = parser.parse_args(argv)
    out = _protocol_stream()
    from benchmarks.gate.mutations import apply_mutations
    from benchmarks.gate.timing import Unit, micro_units, suite_units

    apply_mutations()
    solvers = [s for s in args.solvers.split(",") if s] or None
    units: dict[str, Unit] = {u.name: u for u in suite_units(solvers)}
    if not args.no_micro:
        units.update((u.name, u) for u in micro_units(solvers))
    out.write(json.dumps({"figures": list(units)}) + "\n")
    for line in sys.stdin:
        request: dict[str, Any] = json.loads(line)
        unknown = [n for n in request.get("pass", []) if n not in units]
        if unknown:
            print(f"perf_worker: no timing unit named {', '.join(unknown)}", file=sys.stderr)
            return 2
        out.write(json.dumps({n: units[n].one_pass() for n in request["pass"]}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
