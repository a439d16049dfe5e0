"""The replay buffer on disk beside ``last.pt`` (``bookkeeping.exact_resume``).

An uncompressed ``replay-<vector step>.npz`` of the buffer's filled rows
(:meth:`ReplayBuffer.arrays`) and ``meta`` (JSON: file, capacity, obs_dim, pos, size, the run's
counters). It is written first (atomically), then ``last.pt`` records its ``meta``, then older
files go: a crash leaves a ``last.pt`` whose replay file exists and matches it.
:func:`load_replay` checks the file against ``last.pt`` (:class:`CheckpointError` naming the
difference). The array formats: docs/training.md, "Module notes"."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from tb3nav.provenance import atomic_write_bytes
from tb3nav.training.checkpoint import CheckpointError, CheckpointWriteError
from tb3nav.training.replay import NO_TEACHER, ReplayBuffer

REPLAY_GLOB = "replay-*.npz"
# Temp files of a replay write killed mid-way (tb3nav.provenance.temp_beside's names).
REPLAY_TMP_GLOB = ".replay-*.npz.*.tmp"


def replay_name(vector_steps: int) -> str:
    """The file name of the replay saved at vector step ``vector_steps``."""
    return f"replay-{int(vector_steps):012d}.npz"


def save_replay(folder: str | os.PathLike, buffer: ReplayBuffer, counters: dict[str, Any]) -> dict[str, Any]:
    """Write ``buffer`` atomically into ``folder`` (see the module docstring); the ``meta`` that
    ``last.pt`` must record. :class:`CheckpointWriteError` if the write fails (the previous
    replay file and ``last.pt`` are intact)."""
    folder = Path(folder)
    name = replay_name(counters["vector_steps"])
    meta = {"file": name, "capacity": buffer.capacity, "obs_dim": buffer.obs_dim, "pos": int(buffer.pos),
            "size": int(buffer.size), "vector_steps": int(counters["vector_steps"]),
            "env_steps": int(counters["env_steps"]), "episodes": int(counters["episodes"])}
    arrays = buffer.arrays()

    def write(f) -> None:
        np.savez(f, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)

    atomic_write_bytes(folder / name, write, what="replay buffer", error=CheckpointWriteError)
    return {**meta, "bytes": (folder / name).stat().st_size}


def remove_stale_replays(folder: str | os.PathLike, keep: str | None) -> None:
    """Remove the replay files (and killed writes' temp files) in ``folder`` other than ``keep``."""
    folder = Path(folder)
    for p in [*folder.glob(REPLAY_GLOB), *folder.glob(REPLAY_TMP_GLOB)]:
        if p.name != keep:
            p.unlink(missing_ok=True)


def load_replay(folder: str | os.PathLike, buffer: ReplayBuffer, meta: dict[str, Any]) -> None:
    """Refill ``buffer`` from the replay file that ``last.pt``'s ``meta`` names;
    :class:`CheckpointError` if it is missing, unreadable or not the one ``last.pt`` recorded."""
    path = Path(folder) / str(meta.get("file", ""))
    if not meta.get("file") or not path.is_file():
        raise CheckpointError(f"replay buffer {path}: no such file (last.pt was saved with it)")
    if path.stat().st_size != int(meta.get("bytes", -1)):
        raise CheckpointError(f"replay buffer {path}: {path.stat().st_size} bytes, last.pt recorded "
                              f"{meta.get('bytes')} (not the file saved with last.pt)")
    try:
        with np.load(path, allow_pickle=False) as z:
            saved = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except Exception as exc:  # zipfile/numpy raise many types for torn files
        raise CheckpointError(f"replay buffer {path}: cannot be read ({type(exc).__name__}: {exc})") from None
    want = {k: v for k, v in meta.items() if k != "bytes"}
    diff = sorted(k for k in set(want) | set(saved) if want.get(k) != saved.get(k))
    if diff:
        raise CheckpointError(f"replay buffer {path}: {', '.join(f'{k} {saved.get(k)!r}' for k in diff)}; "
                              f"last.pt recorded {', '.join(f'{k} {want.get(k)!r}' for k in diff)}")
    if (saved["capacity"], saved["obs_dim"]) != (buffer.capacity, buffer.obs_dim):
        raise CheckpointError(f"replay buffer {path}: capacity {saved['capacity']} x {saved['obs_dim']}, this run's "
                              f"buffer {buffer.capacity} x {buffer.obs_dim}")
    if {"expert", "action"} <= set(arrays) and "teacher_action" not in arrays:  # written before teacher labels
        arrays["teacher_action"] = np.where(arrays.pop("expert"), arrays["action"], NO_TEACHER).astype(np.int64)
    try:
        buffer.restore(arrays, saved["pos"], saved["size"])
    except ValueError as exc:
        raise CheckpointError(f"replay buffer {path}: {exc}") from None
