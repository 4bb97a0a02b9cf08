"""The whole study of ``make bench``: the studies of :func:`benchmarks.studies.registry.studies` in
order, then the report, with the wall time of each stage written to ``DIR/stages.json``
(the report shows them), and the machine's speed at the start: the perf gate's fixed
calibration workload (:func:`benchmarks.gate.timing.calibrate`, ms; a slower hour reads
more), by which benches of different hours compare.

A stage is one study, or several consecutive ones whose numbers are not timings (the
physical limit, the Pareto fronts and the conformance verdicts), run side by side. Each
runs its commands (``python -m benchmarks ...``, the ones docs/cli.md lists) as child
processes: the suites and the precision sweep alone on their own pools of two workers, the
horizon study and the timing protocol alone on one pinned CPU once their solvers are set
up, the export alone. Beside the stages, from the start, ``compile-ahead`` sets up the
later studies' solvers at the lowest CPU priority (:mod:`benchmarks.studies.compile_ahead`),
so that gcc uses the cores the stages leave idle; its record in stages.json is marked
``background``.
"""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from benchmarks.exit_codes import EXIT_FINDINGS, EXIT_INTERRUPTED, meaning
from benchmarks.gate.timing import calibrate
from benchmarks.harness.io import write_json
from benchmarks.studies.contract import Study
from benchmarks.studies.registry import ahead_of_time, grouped, not_run, select_studies
from solvers.gcc_compile import COMPILE_LOG_ENV

STAGES_JSON = "stages.json"
"""Written by ``bench``: the wall and CPU time of each stage."""

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Stage:
    """One step of ``bench``: a name, what it does (one line) and its commands (argument
    lists of ``python -m benchmarks``), run side by side when there are several."""

    name: str
    what: str
    commands: tuple[tuple[str, ...], ...]


def stage_of(studies: list[Study], out: Path) -> Stage:
    """The stage that runs ``studies`` (one, or several side by side) into ``out``."""
    if len(studies) == 1:
        s = studies[0]
        return Stage(s.title, s.what, s.commands(str(out)))
    return Stage(", ".join(s.title for s in studies),
                 "; ".join(s.what for s in studies)
                 + " (side by side: their results are not timings)",
                 tuple(argv for s in studies for argv in s.commands(str(out))))  # fmt: skip


def bench_stages(out: Path, only: str | None = None) -> list[Stage]:
    """The stages of ``make bench`` writing into ``out``, in order (``only``: the
    comma-separated names of the studies to run, see ``bench --list``)."""
    return [stage_of(group, out) for group in grouped(select_studies(only))]


def _command_line(argv: tuple[str, ...]) -> str:
    return "python -m benchmarks " + " ".join(argv)


def _children_cpu_s() -> float:
    """User and system CPU time (s) of every finished child process and its descendants."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_stage(stage: Stage, compile_log: Path | None = None, logs: Path | None = None
              ) -> tuple[float, float, int]:  # fmt: skip
    """Run the stage's commands side by side from the repository root; returns (wall time
    in s, CPU time of its processes in s, the first non-zero exit status or 0). Their gcc
    runs are appended to ``compile_log`` (see :func:`compile_totals`). Several commands
    write their output into ``logs``/NAME.log each (one command: to this terminal), and
    the last line of each is printed when they are done."""
    env = dict(os.environ)
    if compile_log is not None:
        compile_log.parent.mkdir(parents=True, exist_ok=True)
        compile_log.write_text("", encoding="utf-8")
        env[COMPILE_LOG_ENV] = str(compile_log)
    files = _log_files(stage, logs) if len(stage.commands) > 1 and logs is not None else []
    tic, cpu = time.perf_counter(), _children_cpu_s()
    with contextlib.ExitStack() as stack:
        sinks = [stack.enter_context(f.open("w", encoding="utf-8")) for f in files]
        procs = [subprocess.Popen([sys.executable, "-m", "benchmarks", *argv], cwd=ROOT, env=env,
                                  stdout=sinks[i] if sinks else None,
                                  stderr=subprocess.STDOUT if sinks else None)
                 for i, argv in enumerate(stage.commands)]  # fmt: skip
        codes = [p.wait() for p in procs]
    for path, code in zip(files, codes, strict=False):
        lines = path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        print(
            f"bench:   {path.stem}: {lines[-1] if lines else '(no output)'}"
            f"{'' if code == 0 else f' (exit {code})'}; all of it in {path}",
            file=sys.stderr,
        )
    status = next((c for c in codes if c != 0), 0)
    return time.perf_counter() - tic, _children_cpu_s() - cpu, status


def _log_files(stage: Stage, logs: Path) -> list[Path]:
    """One log file per command of ``stage``, named by its command and its last argument
    that is a folder name (``pareto-paper-ff``)."""
    logs.mkdir(parents=True, exist_ok=True)
    names = []
    for argv in stage.commands:
        tail = Path(argv[argv.index("--out") + 1]).name if "--out" in argv else ""
        names.append(argv[0] if tail in ("", logs.parent.name) else f"{argv[0]}-{tail}")
    return [logs / f"{name}.log" for name in names]


def compile_totals(compile_log: Path) -> dict[str, Any]:
    """From a compile log (tag, bytes, level, seconds a line): the number of gcc runs, their
    summed wall time (s; runs side by side overlap) and the three longest."""
    runs = []
    if compile_log.exists():
        for line in compile_log.read_text(encoding="utf-8").splitlines():
            fields = line.split("\t")
            if len(fields) == 4:
                runs.append((fields[0], float(fields[3])))
    runs.sort(key=lambda r: -r[1])
    return {"compiles": len(runs), "compile_s": round(sum(s for _, s in runs), 1),
            "longest_compiles": [f"{tag} {s:.1f} s" for tag, s in runs[:3]]}  # fmt: skip


def stage_record(stage: Stage, seconds: float, cpu_s: float, status: int, load: float
                 ) -> dict[str, Any]:  # fmt: skip
    """The JSON record of one finished stage (``load``: the 1-minute load average when it
    started, the other processes' share of the machine included)."""
    return {"name": stage.name, "what": stage.what, "seconds": round(seconds, 1),
            "cpu_s": round(cpu_s, 1), "load": round(load, 2), "status": status,
            "commands": [_command_line(a) for a in stage.commands]}  # fmt: skip


def _minutes_seconds(text: str) -> float:
    """``1m2.5s`` (the shell's ``times``) in seconds."""
    minutes, _, seconds = text.strip().rstrip("s").partition("m")
    return float(minutes) * 60.0 + float(seconds)


def install_record(path: Path, start: float) -> dict[str, Any]:
    """The install stage from ``path`` as the Makefile writes it: the epoch time (s) make
    started, the 1-minute load then, the shell's ``times`` (its own, then its children's
    user and system time: the install's CPU time); ``start`` is when bench started."""
    lines = path.read_text(encoding="utf-8").split("\n")
    since, load = float(lines[0]), float(lines[1])
    cpu = sum(_minutes_seconds(t) for t in lines[3].split()) if len(lines) > 3 else None
    return {"name": "install", "what": INSTALL_WHAT, "seconds": round(start - since, 1),
            "cpu_s": None if cpu is None else round(cpu, 1), "load": round(load, 2),
            "status": 0, "commands": ["make .venv/.installed"]}  # fmt: skip


INSTALL_WHAT = "make .venv/.installed: the virtual environment, created on first use"


AHEAD_NICE = 19
"""The compile-ahead process's niceness: the lowest priority, idle cores only."""


@dataclass
class Background:
    """A command of ``python -m benchmarks`` running beside the stages, since ``started``
    (epoch s); ``ended`` is set by :meth:`note_if_done` at the end of the stage during
    which it finished."""

    proc: subprocess.Popen[bytes]
    argv: tuple[str, ...]
    started: float
    ended: float | None = None

    def note_if_done(self) -> None:
        """Record the time now if the process has exited (it is left unreaped, so that its
        CPU time is not counted in the running stage's)."""
        if self.ended is None and hasattr(os, "waitid"):
            done = os.waitid(os.P_PID, self.proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
            if done is not None:
                self.ended = time.time()


def ahead_argv(only: str | None) -> tuple[str, ...] | None:
    """The ``compile-ahead`` command for the selected studies after the first stage
    (:func:`benchmarks.studies.registry.ahead_of_time`); None when none has set-ups."""
    studies = ahead_of_time(select_studies(only))
    return ("compile-ahead", "--only", ",".join(s.name for s in studies)) if studies else None


def ahead_last_stage(only: str | None) -> int:
    """The index of the last stage of ``bench`` with a study whose solvers are compiled
    ahead (-1 when none): nothing later needs the compile-ahead process."""
    later = {s.name for s in ahead_of_time(select_studies(only))}
    groups = grouped(select_studies(only))
    return max((i for i, g in enumerate(groups) if any(s.name in later for s in g)), default=-1)


def start_compile_ahead(argv: tuple[str, ...], out: Path) -> Background:
    """Start ``argv`` (a ``compile-ahead`` command) in the background, at niceness
    :data:`AHEAD_NICE`, its output in ``out``/.logs/compile-ahead.log and its gcc runs in
    ``out``/.compiles/ahead.log."""
    (out / ".logs").mkdir(parents=True, exist_ok=True)
    (out / ".compiles").mkdir(parents=True, exist_ok=True)
    env = {**os.environ, COMPILE_LOG_ENV: str(out / ".compiles" / "ahead.log")}
    (out / ".compiles" / "ahead.log").write_text("", encoding="utf-8")
    with (out / ".logs" / "compile-ahead.log").open("w", encoding="utf-8") as log:
        proc = subprocess.Popen([sys.executable, "-m", "benchmarks", *argv], cwd=ROOT, env=env,
                                stdout=log, stderr=subprocess.STDOUT,
                                preexec_fn=lambda: os.nice(AHEAD_NICE))  # fmt: skip
    return Background(proc, argv, time.time())


def finish_compile_ahead(ahead: Background, out: Path) -> dict[str, Any]:
    """Stop the compile-ahead process if it still runs (the studies compile what it had
    not; :func:`run_bench` calls this before the last stage that needs it); its record for
    stages.json, marked ``background`` (its wall time, to the end of
    the stage during which it finished, overlapped the stages')."""
    proc = ahead.proc
    cpu = _children_cpu_s()  # before poll(), which reaps a finished process
    running = proc.poll() is None
    if running:
        proc.terminate()
    proc.wait()
    record = {"name": "compile ahead", "background": True,
              "what": "the later studies' solvers set up (gcc compiling their generated C) "
              "beside the stages, at the lowest CPU priority"
              + (" (stopped once the studies that need it were done)" if running else ""),
              "seconds": round((ahead.ended or time.time()) - ahead.started, 1),
              "cpu_s": round(_children_cpu_s() - cpu, 1),
              "load": None, "status": 0 if running else proc.returncode,
              "commands": [_command_line(ahead.argv)]}  # fmt: skip
    return {**record, **compile_totals(out / ".compiles" / "ahead.log")}


def run_bench(
    out: Path, since: float | None = None, install: Path | None = None, only: str | None = None
) -> int:
    """Run every stage into ``out`` (``only``: those of the named studies), writing
    ``out``/stages.json after each. The install (or the check that nothing needs
    installing) is a stage too: from ``install``, the Makefile's record
    (:func:`install_record`), or from ``since``, the epoch time (s) at which ``make
    bench`` started (wall time only). Returns the exit status."""
    stages = bench_stages(out, only)
    start = time.time()
    records: list[dict[str, Any]] = []
    if install is not None:
        records.append(install_record(install, start))
    elif since is not None:
        records.append({"name": "install", "what": INSTALL_WHAT,
                        "seconds": round(start - since, 1), "cpu_s": None,
                        "load": round(os.getloadavg()[0], 2), "status": 0,
                        "commands": ["make .venv/.installed"]})  # fmt: skip
    ran = [s.name for s in select_studies(only)]
    doc: dict[str, Any] = {"started": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                           "calibration_ms": round(calibrate() * 1e3, 2),
                           "studies": ran, "not_run": [s.title for s in not_run(ran)],
                           "stages": records}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    argv = ahead_argv(only)
    ahead = start_compile_ahead(argv, out) if argv is not None else None
    if ahead is not None:
        print(f"bench: compile ahead: the later studies' solvers set up in the background at "
              f"the lowest CPU priority ({out / '.logs' / 'compile-ahead.log'})",
              file=sys.stderr)  # fmt: skip
    last = ahead_last_stage(only)

    def after_stage(index: int) -> None:
        """Note the background process's end; stop and record it before the last stage
        whose solvers it sets up: that stage sets them up itself (the horizon study, every
        point before it times any), and nothing compiles beside its timed runs."""
        nonlocal ahead
        if ahead is None:
            return
        ahead.note_if_done()
        if index >= last - 1:
            records.append(finish_compile_ahead(ahead, out))
            ahead = None

    try:
        status = _run_stages(stages, records, doc, out, after_stage)
    finally:
        if ahead is not None:
            records.append(finish_compile_ahead(ahead, out))
            write_json(out / STAGES_JSON, doc)
    if status != EXIT_INTERRUPTED and status >= 0:
        print(f"bench: {doc['total_s']:.0f} s in all; stage times in {out / STAGES_JSON}",
              file=sys.stderr)  # fmt: skip
    return status


def _run_stages(stages: list[Stage], records: list[dict[str, Any]], doc: dict[str, Any],
                out: Path, after_stage: Callable[[int], None]) -> int:  # fmt: skip
    """Run ``stages`` in order, appending each one's record to ``records``, calling
    ``after_stage`` with its index and writing ``doc`` (which holds the records) after
    each. A stage that exits non-zero is recorded with its status and the next one runs
    (a study that fails costs its own results, not the others'); only an interruption
    stops them. Returns 0, :data:`~benchmarks.exit_codes.EXIT_FINDINGS` when every
    failing stage only found negative results, else the first other non-zero status."""
    failed: list[tuple[str, int]] = []
    for index, stage in enumerate(stages):
        print(f"bench: {stage.name}: {stage.what}", file=sys.stderr)
        load = os.getloadavg()[0]
        compile_log = out / ".compiles" / f"{len(records)}.log"
        seconds, cpu_s, status = run_stage(stage, compile_log, out / ".logs")
        records.append({**stage_record(stage, seconds, cpu_s, status, load),
                        **compile_totals(compile_log)})  # fmt: skip
        after_stage(index)
        doc["total_s"] = round(sum(r["seconds"] for r in records if not r.get("background")), 1)
        write_json(out / STAGES_JSON, doc)
        print(f"bench: {stage.name}: {seconds:.0f} s"
              + ("" if status == 0 else f", exit {status}: {meaning(status)}"),
              file=sys.stderr)  # fmt: skip
        if status == EXIT_INTERRUPTED or status < 0:
            return status
        if status != 0:
            failed.append((stage.name, status))
    if not failed:
        return 0
    print("bench: stages that exited non-zero (the others ran; see their logs above): "
          + "; ".join(f"{name} ({meaning(code)})" for name, code in failed),
          file=sys.stderr)  # fmt: skip
    return next((c for _, c in failed if c != EXIT_FINDINGS), EXIT_FINDINGS)
