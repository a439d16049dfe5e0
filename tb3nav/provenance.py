"""Provenance of artefacts: file sha256, the source tree's git revision, atomic writes.

The one module that training, evaluation, export and the benchmarks use to name what produced a
file and to write it so that a crash leaves the old file or the new one, never a torn one: a
temp file in the destination's folder, flushed and fsynced, ``os.replace`` (mode 0644), the folder
fsynced; a failed write removes the temp file and raises :class:`AtomicWriteError` (an
``OSError``) naming the path. Standard library only (the robot's runtime may import it)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from pathlib import Path
from typing import IO, Callable

_HERE = Path(__file__).resolve().parent


class AtomicWriteError(OSError):
    """Writing a file failed (e.g. no space left); the previous file, if any, is intact."""


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def git_revision(start: str | os.PathLike | None = None, short: bool = False) -> str:
    """``git rev-parse HEAD`` of the tree holding ``start`` (default: tb3nav's source tree);
    ``""`` when it is not a git checkout or git is missing."""
    folder = Path(start) if start is not None else _HERE
    args = ["git", "-C", str(folder), "rev-parse", *(["--short"] if short else []), "HEAD"]
    try:
        out = subprocess.run(args, capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip()


def fsync_dir(folder: str | os.PathLike) -> None:
    """fsync a directory so a rename inside it is durable (no-op where unsupported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def temp_beside(path: str | os.PathLike) -> Path:
    """A new empty temp file ``.<name>.*.tmp`` in ``path``'s folder (created if missing).

    For writers that must check a file before it replaces ``path`` (see :func:`commit`);
    the caller removes it if it is not committed.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    return Path(name)


def commit(tmp: str | os.PathLike, path: str | os.PathLike, mode: int = 0o644) -> None:
    """Put the finished temp file ``tmp`` in place as ``path`` (same folder) atomically.

    ``mode``: mkstemp makes files 0600; artefacts are meant to be shared and read.
    """
    path = Path(path)
    os.chmod(tmp, mode)
    os.replace(tmp, path)
    fsync_dir(path.parent if str(path.parent) else Path("."))


def atomic_write_bytes(
    path: str | os.PathLike, write: Callable[[IO[bytes]], object], what: str = "file",
    error: type[AtomicWriteError] = AtomicWriteError,
) -> None:
    """Atomically create ``path`` by calling ``write(fileobj)`` on a temp file beside it.

    Raises ``error`` (an :class:`AtomicWriteError`) naming ``what`` and ``path`` if writing
    fails; the temp file is removed and an existing ``path`` is left untouched.
    """
    path = Path(path)
    tmp = temp_beside(path)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        commit(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, AtomicWriteError):
            err = error(f"{what} {path}: write failed ({exc.strerror or exc}); "
                        f"the previous {what} (if any) is intact")
            err.errno = exc.errno
            raise err from exc
        raise


def atomic_write_text(path: str | os.PathLike, text: str, what: str = "file") -> None:
    """:func:`atomic_write_bytes` of ``text`` encoded as UTF-8."""
    data = text.encode("utf-8")
    atomic_write_bytes(path, lambda f: f.write(data), what=what)
