"""Outputs written whole or not at all, with the permissions any other tool gives them.

bpy cannot be imported here. Every output (images, saved .blend files) is written to a temporary
file beside its target and renamed over it, so a failed or interrupted write leaves neither half a
file nor a changed one; the temporary files in progress are known (``remove_partial``), so that a
signal handler can remove them before the process exits.
"""
from __future__ import annotations

import os
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

_ACTIVE: set = set()
_LOCK = threading.Lock()


def new_file_mode(path: Path) -> int:
    """The mode the output gets: an existing file's own, else 0666 less the umask (as a shell
    redirection or cp would make it; mkstemp's 0600 would survive the rename)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


@contextmanager
def replacing(path, suffix: str | None = None, create: bool = True):
    """Yield a temporary path beside ``path`` to write; on success it gets the output's mode and
    is renamed over ``path``; on any exit it is gone. create=False: the name is free, not an empty
    file (a writer that backs up what it overwrites, like Blender's save, would leave a backup)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=".aov-", suffix=path.suffix if suffix is None else suffix, dir=folder)
    os.close(fd)
    if not create:
        os.unlink(tmp)
    with _LOCK:
        _ACTIVE.add(tmp)
    try:
        yield tmp
        os.chmod(tmp, new_file_mode(path))
        os.replace(tmp, path)
    finally:
        with _LOCK:
            _ACTIVE.discard(tmp)
        for leftover in (tmp, tmp + "1"):   # and Blender's backup of it, if it made one
            if os.path.exists(leftover):
                os.unlink(leftover)


def remove_partial() -> int:
    """Remove every temporary output file still being written (a signal arrived); how many."""
    with _LOCK:
        pending = list(_ACTIVE)
        _ACTIVE.clear()
    removed = 0
    for tmp in pending:
        for leftover in (tmp, tmp + "1"):
            try:
                os.unlink(leftover)
                removed += 1
            except FileNotFoundError:
                pass
    return removed
