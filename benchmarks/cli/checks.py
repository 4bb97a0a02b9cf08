"""The solver-check commands of the command line: ``conformance``, ``precision``, ``certify``.

They share the solver specs of the other commands (registered names, plugins, options)
and add ``registered``: every available registered solver, in registry order.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from benchmarks.harness.io import write_csv
from benchmarks.harness.isolation import JobLimits, StepCounter, Stopped, supervise
from benchmarks.studies.conformance import Candidate
from formulations.errors import ConfigError
from solvers.reference import SolverRef, split_refs
from solvers.registry import REGISTRY, check_solver_name

EXIT_NONCONFORMING = 1


def add_check_parsers(command: Callable[[str, str], Any], spec_help: str,
                      count: Callable[[str], int]) -> None:  # fmt: skip
    """Add the three commands through ``command(name, help) -> parser`` (``count`` parses
    an integer >= 1)."""
    conf = command("conformance", "judge solvers on the certified set and two "
                   "closed loops; exit 1 if one does not conform")  # fmt: skip
    conf.add_argument("--solver", required=True,
                      help=f"{spec_help}; several comma-separated, or 'registered' for "
                      "every available registered solver")  # fmt: skip
    conf.add_argument("--set", type=Path, default=None,
                      help="a certified set (default: benchmarks/data/certified.json)")  # fmt: skip
    conf.add_argument("--per-class", type=count, default=None,
                      help="judge only this many instances per class (default: all)")  # fmt: skip
    conf.add_argument("--out", type=Path, default=None,
                      help="store the results in DIR/conformance*.csv for the report")  # fmt: skip
    conf.add_argument("--no-fail", action="store_true",
                      help="exit 0 whatever the verdicts (the report shows them)")  # fmt: skip
    conf.add_argument("--workers", type=count, default=1,
                      help="solvers judged side by side, local processes (default 1)")  # fmt: skip

    prec = command("precision", "work-precision: each solver's accuracy knob "
                   "swept over the certified set -> DIR/precision.csv")  # fmt: skip
    prec.add_argument("--solvers", required=True,
                      help="comma-separated specs, or 'registered' for every available "
                      "registered solver that declares an accuracy knob")  # fmt: skip
    prec.add_argument("--set", type=Path, default=None, help="a certified set (default: shipped)")
    prec.add_argument("--per-class", type=count, default=None,
                      help="only this many instances of each class (default: all)")  # fmt: skip
    prec.add_argument("--workers", type=count, default=1,
                      help="solvers swept side by side in local processes (default 1)")  # fmt: skip
    prec.add_argument("--out", required=True, type=Path)

    certify = command("certify", "regenerate the certified open-loop problem set")
    certify.add_argument(
        "--out",
        required=True,
        type=Path,
        help="the file to write (shipped: benchmarks/data/certified.json)",
    )


def in_order(fn: Callable[..., Any], items: list[Any], workers: int, *args: Any) -> Iterator[Any]:
    """``fn(item, *args)`` for each item, in the items' order, on ``workers`` local
    processes (here, one after the other, with one worker)."""
    if workers <= 1 or len(items) <= 1:
        yield from (fn(item, *args) for item in items)
        return
    with cf.ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn")
    ) as pool:
        yield from pool.map(fn, items, *([a] * len(items) for a in args))


def _call(job: tuple[Callable[..., Any], Any, tuple[Any, ...]], _: StepCounter) -> Any:
    fn, item, args = job
    return fn(item, *args)


def isolated_in_order(fn: Callable[..., Any], items: list[Any], workers: int, *args: Any
                      ) -> Iterator[Any]:  # fmt: skip
    """``fn(item, *args)`` for each item, in the items' order, each in a supervised worker
    process (``workers`` of them, one at least, :mod:`benchmarks.harness.isolation`): an
    item whose process dies or passes the memory limit
    (:data:`~benchmarks.harness.suite.DEFAULT_MEMORY_LIMIT_MB`) is a
    :class:`~benchmarks.harness.isolation.Stopped`, the others go on."""
    from benchmarks.harness.suite import DEFAULT_MEMORY_LIMIT_MB

    jobs = [(fn, item, args) for item in items]
    index = {id(job): i for i, job in enumerate(jobs)}
    done: dict[int, Any] = {}
    limits: JobLimits[Any] = JobLimits(lambda _: math.inf, DEFAULT_MEMORY_LIMIT_MB)
    following = 0
    for job, result in supervise(jobs, _call, min(max(1, workers), len(jobs)), limits):
        done[index[id(job)]] = result
        while following in done:
            yield done.pop(following)
            following += 1


def stopped_text(stop: Stopped) -> str:
    """What became of a check whose process ended: ``its process was killed by signal 11
    (SIGSEGV) after 3.2 s``."""
    if stop.status == "crashed":
        return f"its process {stop.how()} after {stop.elapsed_s:.1f} s"
    return f"its process passed the memory limit of {stop.limit:g} MB after {stop.elapsed_s:.1f} s"


def candidates(text: str, where: str) -> list[Candidate]:
    """The solvers named by a comma-separated list of specs (``registered`` expands);
    ``where``: the option the errors name."""
    out = []
    for item in split_refs(text):
        if item == "registered":
            out += [Candidate(SolverRef(name)) for name, spec in REGISTRY.items()
                    if spec.available()]  # fmt: skip
        else:
            out.append(Candidate(SolverRef.parse(item, where)))
    if not out:
        raise ConfigError(f"{where}: give at least one solver")
    return out


def _cmd_conformance(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmarks.studies import conformance_tables as tables
    from benchmarks.studies.certified_set import DATA, load_set
    from benchmarks.studies.conformance import check, stopped_verdict

    chosen = candidates(args.solver, "--solver")  # validates every spec first
    path = args.set or DATA
    cset = load_set(path)
    unexpected = []
    n = len(cset.instances) if args.per_class is None else f"{args.per_class} per class of"
    results = isolated_in_order(check, chosen, args.workers, cset, args.per_class)
    for candidate, result in zip(chosen, results, strict=True):
        print(f"\nconformance of {candidate.label}: {n} instances of {path} (sha256 "
              f"{cset.sha256[:12]}...), {len(cset.closed_loops)} closed loops",
              file=sys.stderr)  # fmt: skip
        rows, loops, verdict = (([], [], stopped_verdict(candidate, stopped_text(result)))
                                if isinstance(result, Stopped) else result)  # fmt: skip
        frame, loop_frame = pd.DataFrame(rows), pd.DataFrame(loops)
        print(f"tolerances: {verdict.tolerance_text}", file=sys.stderr)
        if rows:
            print(tables.text_table(tables.class_table(frame), tables.CLASS_COLUMNS),
                  file=sys.stderr)  # fmt: skip
        if loops:
            print(tables.text_table(tables.loop_table(loop_frame), tables.LOOP_COLUMNS),
                  file=sys.stderr)  # fmt: skip
        print(verdict.line(), file=sys.stderr)
        if not verdict.conforms and not verdict.declared:
            unexpected.append(candidate.label)
        if args.out is not None:
            summary = pd.DataFrame([tables.verdict_row(verdict, frame, cset.sha256)])
            tables.store(args.out, frame, loop_frame, summary)
    if len(chosen) > 1:
        tail = f"; not conforming: {', '.join(unexpected)}" if unexpected else ""
        print(f"\n{len(chosen) - len(unexpected)} of {len(chosen)} solvers conform or are "
              f"declared not to{tail}", file=sys.stderr)  # fmt: skip
    return EXIT_NONCONFORMING if unexpected and not args.no_fail else 0


def _cmd_precision(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmarks.studies import precision
    from benchmarks.studies.certified_set import DATA, load_set
    from benchmarks.studies.conformance import select
    from benchmarks.studies.precision import PRECISION_CSV, PRECISION_INSTANCES_CSV
    from reports.figures import work_precision

    chosen = candidates(args.solvers, "--solvers")
    cset = load_set(args.set or DATA)
    instances = select(cset.instances, args.per_class)
    frames = []
    swept = []
    for c in chosen:
        spec = check_solver_name(c.ref.name)
        if spec.accuracy_option is None:
            print(f"{c.label}: skipped, it declares no accuracy knob ({spec.contract})",
                  file=sys.stderr)  # fmt: skip
            continue
        swept.append(c)
    tic = time.perf_counter()
    results = in_order(_sweep, swept, args.workers, cset, instances)
    for c, rows in zip(swept, results, strict=True):
        spec = check_solver_name(c.ref.name)
        frames.append(rows)
        summary = precision.summarise(rows)
        print(f"{c.label}: {len(summary)} settings of {spec.accuracy_option} x "
              f"{len(instances)} instances ({time.perf_counter() - tic:.0f} s since the start)",
              file=sys.stderr)  # fmt: skip
        for r in summary.itertuples():
            print(f"  {r.point}: median {r.time_median_ms:.2f} ms, cost gap median "
                  f"{r.cost_gap_median:.1e} max {r.cost_gap_max:.1e}, first input median "
                  f"{r.first_input_median:.1e} max {r.first_input_max:.1e}, "
                  f"{r.not_success} not success", file=sys.stderr)  # fmt: skip
    if not frames:
        raise ConfigError("--solvers: none of them declares an accuracy knob")
    rows = pd.concat(frames, ignore_index=True)
    write_csv(args.out / PRECISION_INSTANCES_CSV, rows)
    table = precision.summarise(rows)
    write_csv(args.out / PRECISION_CSV, table)
    figure = work_precision(table, args.out)
    print(f"wrote {args.out / PRECISION_CSV} and {figure}", file=sys.stderr)
    return 0


def _sweep(candidate: Candidate, cset: Any, instances: list[Any]) -> Any:
    """:func:`benchmarks.studies.precision.sweep` of one candidate (a picklable task)."""
    from benchmarks.studies import precision

    return precision.sweep(candidate.ref.name, dict(candidate.ref.options), cset, instances)


def _cmd_certify(args: argparse.Namespace) -> int:
    from benchmarks.studies.certified_set import (
        Plan,
        build_document,
        certify_instances,
        reference_closed_loops,
        write_set,
    )  # fmt: skip

    plan = Plan()
    total = len(plan.scenarios) * len(plan.weightings) * len(plan.steps)
    more = ", ".join(f"{n + 2} on {s}" for s, n in plan.scenario_starts)
    print(f"certify: {total} instances, {plan.random_starts + 2} starts each ({more}), then "
          f"{len(plan.closed_loops)} reference closed loops", file=sys.stderr)  # fmt: skip
    tic = time.perf_counter()
    done = [0]

    def progress(line: str) -> None:
        done[0] += 1
        print(f"  [{done[0]}/{total}] {line}", file=sys.stderr)

    instances = certify_instances(plan, progress)
    loops = reference_closed_loops(plan)
    command = f"python -m benchmarks certify --out {args.out}"
    doc = build_document(plan, instances, loops, command, time.perf_counter() - tic)
    write_set(args.out, doc)
    several = sum(len(i.minima) > 1 for i in instances)
    print(f"wrote {args.out}: {len(instances)} instances ({several} with several local minima), "
          f"sha256 {doc['sha256'][:16]}..., {time.perf_counter() - tic:.0f} s",
          file=sys.stderr)  # fmt: skip
    return 0


CHECK_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "conformance": _cmd_conformance, "precision": _cmd_precision, "certify": _cmd_certify,
}  # fmt: skip
