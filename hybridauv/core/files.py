"""Atomic file output: a file is written whole under a temporary name, then renamed.

Every file the package writes (logs, figures, tables, reports, data files) goes through
:func:`atomic_write`, so an interrupted or failed write never leaves a half-written file.

A folder of many files (an experiment's logs, tables and figures) is written inside
:func:`write_batch`: each file is still written whole under its temporary name, but the
temporary files are fsynced together (in threads, so the file system commits them in a few
journal commits instead of one per file), then renamed in the order written, then each
folder fsynced once. ``python benchmarks/bench_files.py`` (quiet machine): 20 small files 17.0 ms
one by one (file and folder fsync each) against 10.1 ms as a batch; 200 files 147.9 against 61.3 ms.
"""

from __future__ import annotations

import os
import tempfile
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

__all__ = ["current_umask", "atomic_write", "atomic_write_text", "write_batch", "WRITE_BATCH_THREADS"]

#: Threads that fsync a batch's files together (:func:`write_batch`).
WRITE_BATCH_THREADS = 8

#: The (temporary, final) paths written in the current :func:`write_batch`, None outside one.
#: A context variable, not a module global: a batch is the code inside one ``with``.
_PENDING: ContextVar[list | None] = ContextVar("hybridauv_write_batch", default=None)


def current_umask() -> int:
    """The process umask, read without changing it where the system allows (Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore (briefly process-wide)
    os.umask(mask)
    return mask


def _fsync_path(path: str | Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | Path, writer) -> Path:
    """Call ``writer(tmp_path)`` then rename onto ``path``: never a half-written file.

    The temporary file is fsynced before the rename and the folder after it, so a crash
    leaves the old file or the new one, whole. The file gets the mode a plain ``open``
    would give (0666 minus the umask), not ``mkstemp``'s 0600. Inside :func:`write_batch`
    the fsyncs and the rename happen at the batch's exit.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    pending = _PENDING.get()
    try:
        writer(tmp)
        os.chmod(tmp, 0o666 & ~current_umask())
        if pending is not None:  # fsynced and renamed at the end of the batch
            pending.append((tmp, path))
            return path
        _fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_folder(path.parent)
    return path


def _fsync_folder(folder: Path) -> None:
    try:
        _fsync_path(folder, directory=True)
    except OSError:  # pragma: no cover - a file system without directory fsync
        pass


@contextmanager
def write_batch():
    """Inside, :func:`atomic_write` writes each file whole under its temporary name, and the
    files are put in place at the exit: all fsynced (in :data:`WRITE_BATCH_THREADS` threads),
    renamed in the order written, each folder fsynced once. Until the exit none of them is
    in place (code inside must not read back what it wrote). An exception inside (or in the
    fsync) removes every temporary file not yet renamed and puts none of them in place.
    Nested: the outermost batch puts them in place."""
    if _PENDING.get() is not None:
        yield
        return
    pending: list[tuple[str, Path]] = []
    token = _PENDING.set(pending)
    try:
        yield
        _PENDING.reset(token)
        token = None
        if len(pending) > 1:
            with ThreadPoolExecutor(min(WRITE_BATCH_THREADS, len(pending))) as pool:
                list(pool.map(_fsync_path, [tmp for tmp, _ in pending]))
        elif pending:
            _fsync_path(pending[0][0])
        folders = {}
        for tmp, path in pending:
            os.replace(tmp, path)
            folders[path.parent] = None
    finally:
        if token is not None:
            _PENDING.reset(token)
        for tmp, _ in pending:  # not put in place (a renamed one is gone): an exception or a signal inside
            if os.path.exists(tmp):
                os.unlink(tmp)
    for folder in folders:
        _fsync_folder(folder)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write text atomically."""
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text))
