"""The compiled-function cache: entries appear whole or not at all, a corrupt or empty entry
is rebuilt, an interrupted compile leaves nothing in the cache, debris of killed processes
is swept, and a long compile says what it does and about how long it takes."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import solvers.compiled as compiled
from formulations.problem import Problem
from solvers import compile_cache, gcc_compile

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")


def _function(terms: int = 40, name: str = "cache_probe") -> ca.Function:
    """A small SX function whose value is known: sum_k sin(k x) x^k / k!, k < terms."""
    x = ca.SX.sym("x")
    expr = sum(ca.sin(k * x) * x**k / float(np.prod(np.arange(1, k + 1))) for k in range(terms))
    return ca.Function(name, [x], [expr])


def _big_function(width: int = 200, depth: int = 40) -> ca.Function:
    """A function whose C takes gcc several seconds (~1 MB): time to interrupt it."""
    x = ca.SX.sym("x", width)
    expr = x
    for _ in range(depth):
        expr = ca.sin(expr) * 1.01 + ca.cos(expr[::-1]) * 0.5
    return ca.Function("slow_probe", [x], [expr])


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setattr(compile_cache, "CACHE", folder)
    monkeypatch.delenv("MOMPC_NO_COMPILE", raising=False)
    return folder


def _entries(cache: Path) -> list[str]:
    """The cache's entries, its folder of lock files apart."""
    return sorted(p.name for p in cache.iterdir() if p.name != ".locks") if cache.is_dir() else []


def _compile_elsewhere(cache: Path) -> None:
    """Build the probe's entry in another process (this one must not have it loaded: a
    library overwritten in place under a process that mapped it crashes that process)."""
    code = ("import solvers.compiled as c\nfrom tests.test_compiled import _function\n"
            "c.compile_functions('probe', [_function()])\n")  # fmt: skip
    env = {**os.environ, "MOMPC_CACHE": str(cache), "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True, timeout=120)


@pytest.mark.parametrize("content", [b"", b"\x7fELF but cut short", b"not a library at all"])
def test_an_empty_or_corrupt_entry_is_rebuilt(cache: Path, content: bytes) -> None:
    f = _function()
    _compile_elsewhere(cache)
    (library,) = cache.glob("probe-*.so")
    library.write_bytes(content)  # what a crash, a full disk or a bad copy could leave
    again, note = compiled.compile_functions("probe", [f])
    assert note == "gcc -O1"
    assert library.read_bytes()[:4] == b"\x7fELF" and library.stat().st_size > 1000
    assert float(again[0](0.7)) == pytest.approx(float(f(0.7)), rel=1e-12)
    assert _entries(cache) == [library.name]


def test_debris_of_killed_processes_is_swept(cache: Path) -> None:
    cache.mkdir()
    old = time.time() - 2 * compile_cache.LEGACY_TEMP_AGE_S
    dead = cache / ".probe-0123.so.99999999.tmp"  # no such process
    legacy = cache / "tmpabcd1234.so.tmp"  # the 0-byte partial of the previous naming
    mine = cache / f".probe-4567.so.{os.getpid()}.tmp"  # a copy in progress: kept
    young = cache / "tmpyoung.so.tmp"
    for path in (dead, legacy, mine, young):
        path.write_bytes(b"")
    for path in (dead, legacy, mine):
        os.utime(path, (old, old))
    compiled.compile_functions("probe", [_function()])
    left = _entries(cache)
    assert dead.name not in left and legacy.name not in left
    assert mine.name in left and young.name in left


def test_a_long_compile_says_what_and_how_long(
    cache: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(gcc_compile, "ANNOUNCE_S", 0.0)
    monkeypatch.setattr(gcc_compile, "machine_load", lambda: (0.0, 2))  # an idle machine
    compiled.compile_functions("probe", [_function()])
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (f"compiling probe (0.0 MB of C) with gcc -O1: about 0 s, once "
                      f"(cached in {cache})")  # fmt: skip
    assert err[1].startswith("compiled probe in ")
    compiled.compile_functions("probe", [_function()])  # cached: silent
    assert capsys.readouterr().err == ""
    with gcc_compile.compiling_for("pmp on scenario heavy"):  # what a solver's set-up says
        compiled.compile_functions("probe", [_function(terms=3)])
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("compiling probe for pmp on scenario heavy (0.0 MB of C)")
    assert err[1].startswith("compiled probe for pmp on scenario heavy in ")


def test_the_estimate_follows_the_level_and_the_load(
    cache: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """gcc spends more per MB at -O2/-O3 than at -O1/-Og; a compile that would pass the
    threshold only because the machine is loaded is announced, with the load."""
    mb = 1_000_000
    assert gcc_compile.estimate_s(mb, "-Og") < gcc_compile.estimate_s(mb, "-O1") \
        < gcc_compile.estimate_s(mb, "-O2") < gcc_compile.estimate_s(mb, "-O3")  # fmt: skip
    assert gcc_compile.optimisation_level(("-O2", "-fPIC", "-O3")) == "-O3"
    idle = gcc_compile.estimate_s(0)
    monkeypatch.setattr(gcc_compile, "ANNOUNCE_S", 2 * idle)
    monkeypatch.setattr(gcc_compile, "machine_load", lambda: (0.0, 2))
    compiled.compile_functions("probe", [_function()])
    assert capsys.readouterr().err == ""  # below the threshold on an idle machine
    monkeypatch.setattr(gcc_compile, "machine_load", lambda: (6.0, 2))
    compiled.compile_functions("probe", [_function(terms=3)])
    err = capsys.readouterr().err.splitlines()
    said = re.fullmatch(r"compiling probe \(0\.0 MB of C\) with gcc -O1: about (\d+) s, once "
                        r"\(cached in .*\); about (\d+) s on an idle core, the load is 6\.0 "
                        r"on 2 cores", err[0])  # fmt: skip
    assert said is not None, err
    assert int(said[1]) == round(3 * idle) and int(said[2]) == round(idle)
    assert err[1].startswith("compiled probe in ")


def test_a_c_source_is_announced_at_the_level_gcc_applies(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """A hand-written C source whose flags set -O3 over the default -O2: announced and
    logged as -O3, and said when built, as the generated functions' compiles are."""
    source = tmp_path / "probe.c"
    source.write_text("double probe(double x) { return 2.0 * x; }\n")
    log = tmp_path / "compiles.log"
    monkeypatch.setenv(gcc_compile.COMPILE_LOG_ENV, str(log))
    monkeypatch.setattr(gcc_compile, "ANNOUNCE_S", 0.0)
    monkeypatch.setattr(gcc_compile, "machine_load", lambda: (0.0, 2))
    gcc_compile.compile_c_source("c_probe", source, ("-O3",), what="the probe")
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("compiling the probe (0.0 MB of C) with gcc -O3: about 0 s, once")
    assert err[1].startswith("compiled the probe in ")
    tag, size, level, _ = log.read_text().split("\t")
    assert (tag, int(size), level) == ("c_probe", len(source.read_bytes()), "-O3")


SCRIPT = """
import signal
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if the runner ignores SIGINT
import solvers.compiled as c
from tests.test_compiled import _big_function
c.compile_functions("slow_probe", [_big_function()])
"""


def _descendants(pid: int) -> list[int]:
    """The processes started by ``pid`` and theirs (gcc and its passes), from /proc."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
        for child in children:
            out += [child, *_descendants(child)]
    return out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_an_interrupted_compile_leaves_nothing_in_the_cache(tmp_path: Path, sig: int) -> None:
    """Stopped while gcc runs (Ctrl-C, or killed outright), the cache holds no file: gcc
    writes into a private temporary folder and the entry is renamed in whole."""
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "MOMPC_CACHE": str(cache), "TMPDIR": str(tmp), "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    gcc: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not gcc:
            time.sleep(0.05)
            gcc = _descendants(proc.pid) if list(tmp.glob("mompc-compile-*/*.c")) else []
        assert gcc, "gcc never started"
        time.sleep(0.3)
        assert proc.poll() is None, "the compile ended before it could be interrupted"
        gcc = _descendants(proc.pid)
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in gcc:  # orphaned by SIGKILL: stop them (this test started them)
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    assert _entries(cache) == []
    if sig == signal.SIGINT:  # the interrupted process cleaned its own temporary folder
        assert not list(tmp.glob("mompc-compile-*"))


def test_two_callers_of_one_library_compile_it_once(
    cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import threading

    calls = []
    gcc = gcc_compile.run_gcc

    def counted(*args: object, **kwargs: object) -> Path:
        calls.append(args[2])
        time.sleep(0.5)  # hold the lock long enough for the other caller to wait on it
        return gcc(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(gcc_compile, "run_gcc", counted)
    notes: list[str] = []
    threads = [threading.Thread(target=lambda: notes.append(
        compiled.compile_library("probe", [_function()])[1])) for _ in range(2)]  # fmt: skip
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert notes == ["gcc -O1", "gcc -O1"] and calls == ["probe"]
    assert len(_entries(cache)) == 1


def test_one_process_compiles_and_loads_the_same_graphs_once(
    cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    generated = []
    library = compiled.compile_library

    def counted(*args: object, **kwargs: object) -> tuple[Path | None, str]:
        generated.append(args[0])
        return library(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(compiled, "compile_library", counted)
    f = _function(name="memo_probe")
    first, note = compiled.compile_functions("memo", [f])
    again, _ = compiled.compile_functions("memo", [_function(name="memo_probe")])
    other, _ = compiled.compile_functions("memo", [_function(terms=3, name="memo_probe")])
    assert note == "gcc -O1" and generated == ["memo", "memo"]  # the changed graph only
    assert float(again[0](0.3)) == float(first[0](0.3)) == pytest.approx(float(f(0.3)))
    assert float(other[0](0.3)) != float(first[0](0.3))


def _linearisation_probe(paper: Problem) -> ca.Function:
    """The paper's Gauss-Newton stage blocks (the residual's Jacobian and J^T J, the Euler
    step's Jacobian): multiply-add chains where a fused multiply-add would round apart."""
    p = paper.parametric
    x, w = ca.SX.sym("x", paper.nx), ca.SX.sym("w", paper.nu)
    sr, vsr, alpha = ca.SX.sym("sr"), ca.SX.sym("vsr"), ca.SX.sym("alpha")
    theta = ca.SX.sym("theta", len(p.theta_names))
    xw = ca.vertcat(x, w)
    J = ca.jacobian(p.stage_residual(x, w, sr, vsr, alpha, theta), xw)
    A = ca.jacobian(p.step(x, w, theta), xw)
    return ca.Function("fma_probe", [x, w, sr, vsr, alpha, theta], [J.T @ J, A])


def test_the_cpu_flags_change_no_bit_of_a_result(
    cache: Path, paper: Problem, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Built for this CPU (``gcc_compile.CPU_FLAGS``) and for the generic one, the same
    function gives the same bits on 300 random points; the two builds are two entries."""
    probe = _linearisation_probe(paper)
    native, _ = compiled.compile_library("fma_probe", [probe], "-O2")
    monkeypatch.setattr(gcc_compile, "CPU_FLAGS", ())
    generic, _ = compiled.compile_library("fma_probe", [probe], "-O2")
    assert native is not None and generic is not None and native != generic
    a, b = ca.external("fma_probe", str(native)), ca.external("fma_probe", str(generic))
    rng = np.random.default_rng(7)
    for _ in range(300):
        args = [0.3 * rng.normal(size=paper.nx), rng.normal(size=paper.nu),
                rng.uniform(0, 10), rng.uniform(0.5, 1.5), rng.uniform(0.01, 0.99),
                paper.theta * (1 + 0.1 * rng.normal(size=paper.theta.size))]  # fmt: skip
        for out_a, out_b in zip(a(*args), b(*args), strict=True):
            assert np.isfinite(np.array(out_a)).all()
            assert np.array_equal(np.array(out_a), np.array(out_b))


def test_a_library_built_on_another_cpu_is_not_loaded(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cache key holds the CPU's identity: the same source and flags on another CPU
    name another entry."""
    here = gcc_compile.cache_digest(b"int f(void);", ("-O2",))
    monkeypatch.setattr(gcc_compile, "cpu_identity", lambda: "model name : another CPU")
    assert gcc_compile.cache_digest(b"int f(void);", ("-O2",)) != here
