"""One micro-benchmark sample of the performance gate, measured by the code of its tree.

``python -m benchmarks.gate.micro_sample --out FILE [--solvers A,B] [--names N1,N2]``
sets up the micro-benchmarks of :mod:`benchmarks.gate.micro.cases` (the warm solves of the
gated solvers, or only the cases named), then times them in ``PASSES`` round-robin passes,
each pass a ``1 / PASSES`` share of every case's rounds, and writes each case's fastest
round (s) and the sample's fastest calibration (JSON: ``{"figures": {NAME: s},
"calibration_s": s}``). On a shared machine the speed changes within a second; a case
whose rounds all ran back to back inherits the speed of that one moment, while the fastest
of rounds spread over the whole sample does not. The perf gate
(:mod:`benchmarks.gate.perf_paired`) runs this module alternately in the working tree and
in the reference commit's tree; its command line is that contract, kept stable.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

PASSES = 10
"""Round-robin passes over the cases; each runs ``rounds / PASSES`` rounds of a case."""


def sample(solvers: list[str] | None, names: list[str] | None = None,
           passes: int = PASSES) -> tuple[dict[str, float], float]:  # fmt: skip
    """(fastest round (s) per case name, fastest calibration (s)) of one sample."""
    from benchmarks.gate.micro.cases import gated_solvers, micro_cases
    from benchmarks.gate.perf_sample import calibrate
    from formulations.problem import build_problem
    from formulations.scenario import load_scenario

    problem = build_problem(load_scenario("paper"))
    cases = [c for c in micro_cases(problem, solvers if solvers is not None else gated_solvers())
             if not names or c.name in names]  # fmt: skip
    missing = sorted(set(names or []) - {c.name for c in cases})
    if missing:
        raise SystemExit(f"micro_sample: no micro-benchmark named {', '.join(missing)}")
    fastest = {c.name: math.inf for c in cases}
    calibration = calibrate(repeats=2)
    for _ in range(passes):
        for case in cases:
            for _ in range(max(1, case.rounds // passes)):
                args = case.setup()
                tic = time.perf_counter()
                case.call(*args)
                fastest[case.name] = min(fastest[case.name], time.perf_counter() - tic)
        calibration = min(calibration, calibrate(repeats=1))
    return fastest, calibration


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.gate.micro_sample",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--solvers", default=None, help="comma-separated registered names")
    parser.add_argument("--names", default="", help="comma-separated case names (default all)")
    parser.add_argument("--passes", type=int, default=PASSES, help="round-robin passes")
    args = parser.parse_args(argv)
    from benchmarks.gate.mutations import apply_mutations

    apply_mutations()
    solvers = None if args.solvers is None else [s for s in args.solvers.split(",") if s]
    names = [n for n in args.names.split(",") if n] or None
    figures, calibration = sample(solvers, names, max(1, args.passes))
    record = {"figures": figures, "calibration_s": calibration}
    args.out.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
