"""TLS for the Dask path: a private certificate authority, the certificates of the
scheduler, the workers and the client, and the client's side of ``suite --scheduler tls://``.

A scheduler started with ``--tls-ca-file ca.pem --tls-cert scheduler.pem --tls-key
scheduler-key.pem`` accepts only peers that present a certificate signed by that CA:
Dask's TLS contexts require the peer's certificate on both ends of every connection
(``ssl.CERT_REQUIRED``; ``distributed.Security``), so a client or a worker without one, or
with one from another CA, fails the handshake and never reaches the scheduler. Dask
verifies the chain, not host names, so the certificates name their role only.

The certificates are made with the ``openssl`` binary (no Python dependency): ECDSA keys on
P-256, SHA-256 signatures. Private keys are written readable by their owner only.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from formulations.errors import ConfigError

CA = "ca.pem"
CA_KEY = "ca-key.pem"
ROLES = ("scheduler", "worker", "client")
"""Who gets a certificate: ``ROLE.pem`` and ``ROLE-key.pem`` each."""
DEFAULT_DAYS = 365
_KEY = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
_LEAF_EXTENSIONS = """basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature, keyEncipherment
extendedKeyUsage = serverAuth, clientAuth
subjectAltName = DNS:localhost, IP:127.0.0.1
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid, issuer
"""
"""Every role both serves and connects (a worker listens for its peers and dials the
scheduler), hence both key usages."""


def certificate_files(tls_dir: Path, role: str) -> tuple[Path, Path]:
    """``(certificate, private key)`` of ``role`` in ``tls_dir``."""
    return tls_dir / f"{role}.pem", tls_dir / f"{role}-key.pem"


def _openssl(args: list[str], cwd: Path) -> None:
    """Run ``openssl ARGS`` in ``cwd`` with files created private (umask 077)."""
    proc = subprocess.run(["openssl", *args], cwd=cwd, capture_output=True, text=True,
                          umask=0o077, timeout=60)  # fmt: skip
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
        raise RuntimeError(f"tls-certs: openssl {args[0]} failed: {last}")


def check_certificate_dir(out: Path) -> None:
    """A ConfigError unless ``out`` can take a new CA: no ``ca.pem`` there already (a new CA
    would silently lock out every machine holding the old certificates) and ``openssl``
    on PATH."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"out: {out} is a file, not a folder")
    if (out / CA).exists():
        raise ConfigError(f"out: {out / CA} exists: a new CA would lock out every machine that "
                          "holds the certificates of the old one; remove the folder or choose "
                          "another --out")  # fmt: skip
    if shutil.which("openssl") is None:
        raise ConfigError("tls-certs: the openssl binary is not on PATH (install openssl)")


def make_certificates(out: Path, days: int = DEFAULT_DAYS) -> list[Path]:
    """A private CA (``ca.pem``, ``ca-key.pem``) and, signed by it, a certificate and key per
    role of :data:`ROLES`, valid ``days`` days, written to ``out``. Returns the files.
    The files appear only once all are made (built in a temporary folder, then moved)."""
    check_certificate_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out, prefix=".tls-") as tmp:
        work = Path(tmp)
        _openssl(["req", "-x509", *_KEY, "-keyout", CA_KEY, "-out", CA, "-days", str(days),
                  "-subj", "/CN=mompc-bench private CA",
                  "-addext", "basicConstraints=critical,CA:TRUE",
                  "-addext", "keyUsage=critical,keyCertSign,cRLSign"], work)  # fmt: skip
        (work / "leaf.cnf").write_text(_LEAF_EXTENSIONS)
        files = [work / CA, work / CA_KEY]
        for role in ROLES:
            cert, key = (p.name for p in certificate_files(work, role))
            _openssl(["req", *_KEY, "-keyout", key, "-out", f"{role}.csr",
                      "-subj", f"/CN=mompc-bench {role}"], work)  # fmt: skip
            _openssl(["x509", "-req", "-in", f"{role}.csr", "-CA", CA, "-CAkey", CA_KEY,
                      "-CAcreateserial", "-days", str(days), "-extfile", "leaf.cnf",
                      "-out", cert], work)  # fmt: skip
            files += [work / cert, work / key]
        for file in files:
            if file.name.endswith(".pem") and not file.name.endswith("-key.pem"):
                file.chmod(0o644)  # certificates are public; keys stay 0600
            file.replace(out / file.name)
    return [out / f.name for f in files]


def use_client_certificate(tls_dir: Path) -> None:
    """Make ``tls_dir``'s client certificate (and its CA) this process's Dask TLS
    configuration, encryption required: every Dask client made afterwards
    (``distributed.Client(address)``) presents it. ConfigError if a file is missing."""
    import dask

    cert, key = certificate_files(tls_dir, "client")
    for file in (tls_dir / CA, cert, key):
        if not file.is_file():
            raise ConfigError(f"tls-dir: {file} not found (a folder written by "
                              "`python -m benchmarks tls-certs`)")  # fmt: skip
    dask.config.set({"distributed.comm.require-encryption": True,
                     "distributed.comm.tls.ca-file": str(tls_dir / CA),
                     "distributed.comm.tls.client.cert": str(cert),
                     "distributed.comm.tls.client.key": str(key)})  # fmt: skip


def client_has_certificate() -> bool:
    """Whether this process's Dask configuration gives a client certificate and a CA
    (from :func:`use_client_certificate`, a Dask config file or ``DASK_*`` variables)."""
    import distributed

    dask: Any = distributed  # untyped
    security = dask.Security()  # reads the Dask configuration
    return bool(security.tls_ca_file and security.tls_client_cert)


def handshake_refusal(address: str, exc: BaseException) -> str | None:
    """What a failed TLS connection to ``address`` means, or None when ``exc`` is not a
    TLS handshake failure. Dask reports a scheduler certificate that the client's CA did
    not sign as "TLS certificate does not match"; a scheduler that refuses the client's
    certificate closes the connection in the handshake (an ``SSL...Error``)."""
    text = str(exc)
    if not address.startswith("tls://"):
        return None
    if "certificate does not match" in text or "CERTIFICATE_VERIFY_FAILED" in text:
        return (f"scheduler: {address} presented a certificate that this client's CA did not "
                "sign: give --tls-dir the folder of the CA that the scheduler's certificate "
                "comes from")  # fmt: skip
    if "SSL" in text:
        return (f"scheduler: {address} refused this client's certificate in the TLS handshake "
                "(it accepts only certificates signed by its own CA): give --tls-dir the "
                "folder its certificates were made in")  # fmt: skip
    return None


_LOOPBACK = ("127.", "localhost", "[::1]")


def plain_tcp_warning(address: str) -> str | None:
    """The warning for a ``tcp://`` scheduler off loopback (None otherwise): unencrypted,
    and it runs the code of whoever reaches its port."""
    if not address.startswith("tcp://") or address[len("tcp://") :].startswith(_LOOPBACK):
        return None
    return (
        f"{address} is plain tcp: anyone who reaches its port can run code on the "
        "cluster and read the traffic; use tls:// with certificates (tls-certs, docs/cli.md: "
        "A Dask cluster)"
    )
