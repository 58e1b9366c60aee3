"""Small I/O helpers shared by every writer: atomic file writes, JSON-lines records, folder locks,
key=value summaries.

Every file etn writes for keeps (episodes, ledgers, configs, checkpoints, metrics)
goes through :func:`atomic_target` or one of the ``atomic_write_*`` helpers built
on it; no writer has temp-file code of its own.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every platform has directory fds)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_target(path: str | Path):
    """Yield a temporary path beside ``path``; on success fsync it and rename it over ``path``.

    A writer killed at any moment leaves either the old file or the new one,
    never a partial file (only a hidden ``.<name>.*.tmp`` that readers ignore and
    :func:`clean_temp_files` removes). An exception inside the block (also a
    ``KeyboardInterrupt``) deletes the temp file and leaves ``path`` untouched.
    The folder is fsynced after the rename, so the new file survives a power cut.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_target`)."""
    with atomic_target(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_target`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_npz(path: str | Path, arrays: Mapping[str, Any], compressed: bool = True) -> None:
    """Write ``arrays`` as a numpy ``.npz`` archive at ``path`` atomically (:func:`atomic_target`).

    ``np.savez_compressed`` (or ``np.savez``) writes to a file object, so the name is
    exactly ``path`` (numpy adds no ``.npz`` suffix to it).
    """
    import numpy as np

    save = np.savez_compressed if compressed else np.savez
    with atomic_target(path) as tmp:
        with open(tmp, "wb") as f:
            save(f, **arrays)


def temp_files(folder: str | Path) -> list[Path]:
    """The hidden ``.<name>.*.tmp`` files that ``atomic_target`` writers left in ``folder`` (sorted)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp") and p.is_file())


def clean_temp_files(folder: str | Path) -> list[Path]:
    """Delete the temp files of killed writers in ``folder``; returns what was removed.

    Only call this while holding the folder's lock (``folder_lock``): a live writer's
    temp file would be deleted under it.
    """
    removed = []
    for entry in temp_files(folder):
        try:
            entry.unlink()
            removed.append(entry)
        except FileNotFoundError:
            pass
    return removed


class FolderLocked(ValueError):
    """Another live process holds a folder's lock."""


LOCK_NAME = ".lock"


@contextmanager
def folder_lock(folder: str | Path, what: str, wait: bool = False):
    """Hold an exclusive lock on ``folder`` (file ``folder/.lock``, holding the holder's pid).

    A second writer gets :class:`FolderLocked` naming ``what`` and the holder's pid, or, with
    ``wait=True``, says on stderr whom it waits for (one ``warning:`` line) and blocks until
    the holder is done: for a caller that needs the folder filled rather than to fill it
    itself (two ``etn bench learn`` cells on one task's demonstrations). The lock is an
    ``flock``, which the kernel drops when its process dies, so a stale lock file left by a
    killed process is simply taken over. On systems without ``fcntl`` there is no lock.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    path = Path(folder) / LOCK_NAME
    with open(path, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            if not wait:
                raise FolderLocked(f"{folder}: another {what} (pid {holder}) is writing to this folder") from None
            warn(f"{folder}: waiting for another {what} (pid {holder}) to finish writing to this folder")
            fcntl.flock(f, fcntl.LOCK_EX)
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                f.seek(0)
                f.truncate()
            fcntl.flock(f, fcntl.LOCK_UN)


def append_json_line(path: str | Path, record: dict) -> None:
    """Append ``record`` as one JSON line to ``path`` (created with its folder if missing).

    One ``os.write`` in append mode, then ``fsync``: concurrent writers do not interleave
    their lines, and a crash leaves at most a last line without its newline, which
    ``read_json_lines`` reports and skips.
    """
    import json

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (json.dumps(record) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def read_json_lines(path: str | Path, what: str) -> list[tuple[int, Any]]:
    """(line number, value) of every non-empty line of the JSON-lines file ``path``.

    ``ValueError`` naming the file (and line) when it cannot be read or a line is not JSON;
    a last line cut short by a crash (``append_json_line``) is skipped with a warning.
    ``what`` names the records in the messages ("learn records").
    """
    import json

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ValueError(f"{path}: cannot read {what} ({err.strerror or err})") from None
    lines = text.split("\n")
    out = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append((number, json.loads(line)))
        except ValueError:
            if number == len(lines):  # the last line, with no newline: a write cut short
                warn(f"{path}:{number}: an incomplete last line was skipped")
                continue
            raise ValueError(f"{path}:{number}: not a JSON line") from None
    return out


def warn(message: str) -> None:
    """One ``warning: ...`` line on stderr (kept clear of tqdm bars)."""
    import sys

    from tqdm import tqdm

    tqdm.write(f"warning: {message}", file=sys.stderr)


def summary_line(fields: dict) -> str:
    """One line of ``key=value`` pairs (floats with 4 significant digits), for scripts."""
    parts = []
    for key, value in fields.items():
        if isinstance(value, float):
            value = f"{value:.4g}"
        parts.append(f"{key}={value}")
    return " ".join(parts)
