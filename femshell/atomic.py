"""Atomic file writes: a temporary file beside the target, then :func:`os.replace`.

An interrupted write leaves the target either as it was or complete, never half written.  The
temporary file is created the way ``open(path, "w")`` creates a file (``os.open`` with mode 0666,
which the kernel reduces by the process umask, or by the folder's default ACL), so the result is
as readable as any other file the user writes: :func:`tempfile.mkstemp` would give 0600.  Creating
it so reads no umask: ``os.umask`` can only be read by changing it, which races with every other
thread creating a file meanwhile.  A replaced file gets this fresh mode, as a new file would.

Imports nothing of femshell, so every layer may use it (the mesh cache as well as the run folder).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

__all__ = ["atomic_path", "write_atomic"]

#: attempts at a fresh temporary name before giving up (names are 32 random bits)
_ATTEMPTS = 100


def _create_beside(path: Path, suffix: str) -> Path:
    """A new, empty, closed file ``.<name>.<random><suffix>`` in ``path``'s folder, created with
    mode 0666 under the umask (exclusive creation: never an existing file or a symlink)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(_ATTEMPTS):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}{suffix}"
        try:
            os.close(os.open(tmp, flags, 0o666))
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"no free temporary name beside {str(path)!r}")


@contextlib.contextmanager
def atomic_path(path, suffix: str = ".tmp"):
    """Yield the path of a new empty file beside ``path`` (ending in ``suffix``, for writers that
    pick their format by it); on a clean exit it replaces ``path``, on an exception it is removed.

    Write to the yielded path by name (``open(tmp, "w")``, ``meshio.write(tmp, ...)``): the file
    keeps the mode it was created with (:mod:`femshell.atomic`).
    """
    path = Path(path)
    tmp = _create_beside(path, suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically, flushed to the disk
    before the rename so that the new name never points at unwritten data."""
    mode, encoding = ("wb", None) if isinstance(data, bytes) else ("w", "utf-8")
    with atomic_path(path) as tmp, open(tmp, mode, encoding=encoding) as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
