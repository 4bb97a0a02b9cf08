"""docs/cli.md's TLS cluster, as separate processes on loopback: ``tls-certs`` makes a private
CA and the certificates, ``dask scheduler`` and ``dask worker`` start with them, and the
suite given ``--tls-dir`` runs through them with the local pool's numbers; a client or a
worker without a certificate of that CA is refused by the scheduler."""

from __future__ import annotations

import os
import re
import socket
import ssl
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.test_distributed import DASK, ROOT, _free_port, _same_results, _stop, _suite

pytest.importorskip("distributed")

START_TIMEOUT_S = 60.0
TINY = ('solvers = ["pmp", "ipopt"]\nscenarios = ["paper"]\nsteps = 5\n'
        'policies = [{kind = "logistic", beta = 1.0}]\n')  # fmt: skip


def tls_args(tls: str, role: str) -> list[str]:
    """docs/cli.md's certificate options of ``role`` (scheduler or worker), folder ``tls``."""
    return ["--tls-ca-file", f"{tls}/ca.pem", "--tls-cert", f"{tls}/{role}.pem",
            "--tls-key", f"{tls}/{role}-key.pem"]  # fmt: skip


def scheduler_args(port: int, tls: str) -> list[str]:
    """docs/cli.md's TLS scheduler command, on ``port``."""
    return ["scheduler", "--protocol", "tls", "--host", "127.0.0.1", "--port", str(port),
            "--no-dashboard", *tls_args(tls, "scheduler")]  # fmt: skip


def worker_args(address: str, tls: str, n: int = 1) -> list[str]:
    """docs/cli.md's TLS worker command: ``n`` processes of one thread each."""
    return ["worker", address, "--nworkers", str(n), "--nthreads", "1", "--no-dashboard",
            *tls_args(tls, "worker")]  # fmt: skip


def test_the_docs_give_these_commands() -> None:
    readme = (ROOT / "docs" / "cli.md").read_text()
    assert "python -m benchmarks tls-certs --out tls" in readme
    assert " ".join([".venv/bin/dask", *scheduler_args(8786, "tls")]) in readme
    assert " ".join([".venv/bin/dask", *worker_args("tls://127.0.0.1:8786", "tls", 2)]) in readme
    assert "--scheduler tls://127.0.0.1:8786 --tls-dir tls" in readme


def _certificates(out: Path) -> Path:
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "tls-certs", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    for name in ("ca", "scheduler", "worker", "client"):
        assert (out / f"{name}.pem").is_file()
        if name != "ca":
            assert (out / f"{name}-key.pem").stat().st_mode & 0o077 == 0  # owner only
    return out


def _workers(address: str, tls: Path) -> int:
    import distributed

    security = distributed.Security(
        tls_ca_file=str(tls / "ca.pem"), tls_client_cert=str(tls / "client.pem"),
        tls_client_key=str(tls / "client-key.pem"), require_encryption=True,
    )  # fmt: skip
    with distributed.Client(address, security=security, timeout="30s") as client:
        return len(client.scheduler_info()["workers"])


def _wait_until(condition: object, what: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return
        time.sleep(0.3)
    raise AssertionError(f"{what} after {START_TIMEOUT_S} s")


@contextmanager
def tls_cluster(tmp: Path, tls: Path) -> Iterator[tuple[str, Path]]:
    """A TLS scheduler and one certified worker process (repository root, PYTHONPATH);
    yields the address and the scheduler's log; stops the worker first, then the
    scheduler."""
    port = _free_port()
    address = f"tls://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = tmp / "scheduler.log"
    started: list[subprocess.Popen[bytes]] = []

    def start(args: list[str], name: str) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen([str(DASK), *args], cwd=ROOT, env=env,
                                stdout=subprocess.DEVNULL, stderr=(tmp / name).open("wb"),
                                start_new_session=True)  # fmt: skip
        started.append(proc)
        return proc

    try:
        scheduler = start(scheduler_args(port, str(tls)), log.name)

        def listening() -> bool:
            assert scheduler.poll() is None, log.read_text()
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", port)) == 0

        _wait_until(listening, "no scheduler on its port")
        start(worker_args(address, str(tls)), "worker.log")
        _wait_until(lambda: _workers(address, tls) == 1, "the certified worker is not in")
        yield address, log
    finally:
        for proc in reversed(started):
            _stop(proc)


def _first_byte(context: ssl.SSLContext, raw: socket.socket) -> str:
    """What a TLS client without a certificate gets back: "refused" when the scheduler
    closes the connection or fails the handshake, else the byte it answered."""
    try:
        with context.wrap_socket(raw) as conn:
            conn.sendall(b"x")
            byte = conn.recv(1)
    except (ssl.SSLError, OSError):
        return "refused"
    return "refused" if byte == b"" else repr(byte)


@pytest.mark.slow
def test_a_tls_cluster_runs_certified_clients_only(tmp_path: Path) -> None:
    """Certified, the suite's rows equal the local pool's; a client with no certificate,
    one with a certificate of another CA and a worker with one are each refused."""
    tls = _certificates(tmp_path / "tls")
    stranger = _certificates(tmp_path / "stranger")  # a CA of its own
    foreign = tmp_path / "foreign"  # trusts the cluster's CA, presents the stranger's pair
    foreign.mkdir()
    (foreign / "ca.pem").write_bytes((tls / "ca.pem").read_bytes())
    for name in ("client.pem", "client-key.pem", "worker.pem", "worker-key.pem"):
        (foreign / name).write_bytes((stranger / name).read_bytes())
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    local = _suite("--config", str(config), "--workers", "1", "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    with tls_cluster(tmp_path, tls) as (address, log):
        remote = _suite("--config", str(config), "--scheduler", address, "--tls-dir", str(tls),
                        "--out", str(tmp_path / "tls-out"))  # fmt: skip
        assert remote.returncode == 0, remote.stderr
        refused = {
            "none": _suite("--config", str(config), "--scheduler", address,
                           "--out", str(tmp_path / "x")),
            "foreign": _suite("--config", str(config), "--scheduler", address,
                              "--tls-dir", str(foreign), "--out", str(tmp_path / "x")),
        }  # fmt: skip
        # a client that speaks TLS but presents no certificate, below Dask
        context = ssl.create_default_context(cafile=str(tls / "ca.pem"))
        context.check_hostname = False
        port = int(address.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            answer = _first_byte(context, raw)
        assert answer == "refused", answer
        worker = subprocess.run([str(DASK), *worker_args(address, str(foreign))], cwd=ROOT,
                                env={**os.environ, "PYTHONPATH": str(ROOT)},
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert worker.returncode != 0
        assert _workers(address, tls) == 1  # only the certified one
    scheduler_log = log.read_text()
    for name in ("scheduler.log", "worker.log"):  # stopped workers first: quietly
        assert "Traceback" not in (tmp_path / name).read_text(), name
    _same_results(tmp_path / "local", tmp_path / "tls-out")
    for name, proc in refused.items():
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, (name, proc.stderr)
    none, foreign = refused["none"].stderr, refused["foreign"].stderr
    assert none.startswith(f"error: --scheduler: {address} takes only clients with a "
                           "certificate of its CA: give --tls-dir")  # fmt: skip
    assert foreign.startswith(f"error: --scheduler: {address} refused this client's certificate")
    assert not (tmp_path / "x").exists()
    handshakes = re.findall(r"TLS handshake failed with remote .*?: \[SSL: (\w+)\]", scheduler_log)
    assert "PEER_DID_NOT_RETURN_A_CERTIFICATE" in handshakes  # the raw client
    assert handshakes.count("CERTIFICATE_VERIFY_FAILED") >= 2  # the foreign client and worker


def test_a_plain_tcp_scheduler_off_loopback_is_warned_about() -> None:
    from benchmarks.harness.tls import plain_tcp_warning

    assert plain_tcp_warning("tcp://127.0.0.1:8786") is None
    assert plain_tcp_warning("tcp://localhost:8786") is None
    assert plain_tcp_warning("tls://10.0.0.1:8786") is None
    warning = plain_tcp_warning("tcp://10.0.0.1:8786")
    assert warning is not None and "anyone who reaches its port can run code" in warning
