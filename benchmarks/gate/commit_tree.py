"""Another commit's source tree, extracted from git into a temporary folder, for the
checks that compare the working tree with it (the performance gate, the parity check)."""

from __future__ import annotations

import subprocess
import tarfile
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from benchmarks.harness.environment import ROOT


@contextmanager
def commit_tree(commit: str) -> Iterator[tuple[Path | None, str]]:
    """(the source of ``commit`` in a temporary folder, "") while the context lasts, or
    (None, why) if this clone cannot give it (an unknown commit, a shallow clone)."""
    with tempfile.TemporaryDirectory(prefix="mompc-tree-") as tmp:
        archive = Path(tmp) / "tree.tar"
        proc = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o",
                               str(archive), commit], capture_output=True, text=True)  # fmt: skip
        if proc.returncode != 0:
            lines = proc.stderr.strip().splitlines()
            yield None, f"commit {commit[:12]} not in this clone ({lines[-1] if lines else 'git'})"
            return
        dest = Path(tmp) / "tree"
        with tarfile.open(archive) as tar:
            safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
            tar.extractall(dest, **safe)  # type: ignore[arg-type]
        yield dest, ""
