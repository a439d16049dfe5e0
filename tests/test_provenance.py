"""tb3nav.provenance: the one sha256 / git revision / atomic write used by training, eval,
export and the benchmarks."""

from __future__ import annotations

import errno
import hashlib
import os
import stat
from pathlib import Path

import pytest

from tb3nav import provenance as P

REPO = Path(__file__).resolve().parents[1]


def test_sha256_file_matches_hashlib(tmp_path):
    f = tmp_path / "blob"
    data = os.urandom(3 * (1 << 20) + 17)  # several read blocks
    f.write_bytes(data)
    assert P.sha256_file(f) == hashlib.sha256(data).hexdigest()


def test_git_revision_of_the_source_tree_and_outside_git(tmp_path):
    rev = P.git_revision()
    if (REPO / ".git").exists():
        assert len(rev) == 40 and int(rev, 16) >= 0
        assert rev.startswith(P.git_revision(short=True))
    assert P.git_revision(tmp_path) == ""


def test_atomic_write_replaces_whole_file_with_mode_0644(tmp_path):
    p = tmp_path / "a" / "out.json"
    P.atomic_write_text(p, "one\n")
    P.atomic_write_text(p, "two\n")
    assert p.read_text() == "two\n"
    assert stat.S_IMODE(p.stat().st_mode) == 0o644
    assert [f.name for f in p.parent.iterdir()] == ["out.json"]


def test_failed_write_keeps_the_previous_file(tmp_path):
    p = tmp_path / "out.bin"
    p.write_bytes(b"previous")

    def full(f):
        f.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(P.AtomicWriteError, match="model .*out.bin.*No space left.*previous model") as info:
        P.atomic_write_bytes(p, full, what="model")
    assert info.value.errno == errno.ENOSPC
    assert p.read_bytes() == b"previous"
    assert [f.name for f in tmp_path.iterdir()] == ["out.bin"]


def test_temp_beside_and_commit(tmp_path):
    out = tmp_path / "m.onnx"
    tmp = P.temp_beside(out)
    assert tmp.parent == tmp_path and tmp.name.startswith(".m.onnx.") and tmp.name.endswith(".tmp")
    tmp.write_bytes(b"model")
    P.commit(tmp, out)
    assert out.read_bytes() == b"model" and not tmp.exists()
